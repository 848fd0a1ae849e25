"""Simulation layer: model building, skills executed by the phase machine, perturbations.

Physics runs on the CPU (MuJoCo C, one solver per world) with 1-2 worlds and 4 cubes.
"""

import mujoco
import mujoco_warp as mjw
import numpy as np
import pytest
import warp as wp

from batchlfd.execute.sim import ArmWorlds, SimError, SkillKind, SkillStatus
from batchlfd.execute.sim.perturbations import PerturbationSpec, Perturber
from batchlfd.execute.sim.robot import home_joint_q, load_robot
from batchlfd.kernels.skill_phases import SkillParams, place_pose

EDGE_M = 0.05
RED, BLUE, GREEN, YELLOW = range(4)
TABLE_POS_M = np.array(
    [[0.45, -0.15, 0.025], [0.55, 0.10, 0.025], [0.40, 0.25, 0.025], [0.62, -0.30, 0.025]]
)


def yaw_quat(yaw_rad: float) -> np.ndarray:
    return np.array([0.0, 0.0, np.sin(0.5 * yaw_rad), np.cos(0.5 * yaw_rad)])


def scene(world_count: int, yaw_rad: tuple[float, ...] = ()) -> tuple[np.ndarray, np.ndarray]:
    pos = np.tile(TABLE_POS_M, (world_count, 1, 1))
    quat = np.tile([0.0, 0.0, 0.0, 1.0], (world_count, 4, 1))
    for w, yaw in enumerate(yaw_rad):
        quat[w, :] = yaw_quat(yaw)
    return pos, quat


@pytest.fixture(scope="module")
def worlds() -> ArmWorlds:
    return ArmWorlds(np.full(4, EDGE_M), world_count=2, device="cpu")


def run_skill(worlds: ArmWorlds, kind: SkillKind, a: int, b: int = -1, xy=(0.0, 0.0)) -> np.ndarray:
    w = worlds.world_count
    worlds.command(np.full(w, kind), np.full(w, a), np.full(w, b), np.tile(xy, (w, 1)))
    return worlds.run(4000)


# -- fast ---------------------------------------------------------------------------------


def test_home_pose_points_the_hand_down_and_refuses_what_is_out_of_reach():
    from batchlfd.errors import RobotError

    a0509 = load_robot("a0509")
    q = home_joint_q(a0509, (0.35, 0.0, 0.30))
    assert q.shape == (6,)
    # the A0509's hand points down when its pitch joints sum to pi (a spherical wrist)
    assert q[1] + q[2] + q[4] == pytest.approx(np.pi, abs=1e-4)
    with pytest.raises(RobotError, match="out of a0509's reach"):
        home_joint_q(a0509, (0.95, 0.0, -0.186))


def test_reset_and_observe_give_the_requested_scene(worlds: ArmWorlds):
    pos, quat = scene(2, yaw_rad=(0.0, 0.3))
    worlds.reset(pos, quat)
    obs = worlds.observe()
    assert obs.cube_pos_m.shape == (2, 4, 3)
    assert obs.cube_quat_xyzw.shape == (2, 4, 4)
    np.testing.assert_allclose(obs.cube_pos_m, pos, atol=1e-5)
    np.testing.assert_allclose(np.abs(obs.cube_quat_xyzw[1, 0]), np.abs(yaw_quat(0.3)), atol=1e-5)
    np.testing.assert_allclose(obs.hand_pos_m, [[0.35, 0.0, 0.30]] * 2, atol=1e-4)
    assert not obs.hand_closed.any()
    assert (obs.held == -1).all()
    assert obs.finite.all()


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"descend_s": 0.0}, "descend_s must be positive"),
        ({"approach_height_m": 0.0}, "approach_height_m must be positive"),
        ({"grasp_depth_m": 0.1}, "must be above grasp_depth_m"),
        ({"substeps": 0}, "substeps must be at least 1"),
    ],
)
def test_sim_config_rejects_settings_that_would_stall_a_phase(change: dict, message: str):
    from batchlfd.execute.sim.worlds import SimConfig

    with pytest.raises(SimError, match=message):
        SimConfig(**change)


def test_reset_rejects_wrong_shapes(worlds: ArmWorlds):
    with pytest.raises(SimError, match="shape"):
        worlds.reset(np.zeros((2, 3, 3)), np.zeros((2, 3, 4)))


RESET_ARRAYS = (
    "state.joint_q", "state.joint_qd", "state.body_q", "state.body_qd", "control.joint_target_q",
    "ik_joint_q", "skill_kind", "skill_status", "phase", "phase_time", "finger_target", "fault",
    "tcp_target", "rot_target", "place_offset_m",
)  # fmt: skip


def per_world(worlds: ArmWorlds) -> dict[str, np.ndarray]:
    """Every array `reset_worlds` may write, as (world_count, -1)."""
    out = {}
    for name in RESET_ARRAYS:
        obj = worlds
        for part in name.split("."):
            obj = getattr(obj, part)
        out[name] = obj.numpy().reshape(worlds.world_count, -1).copy()
    return out


def check_reset_worlds(worlds: ArmWorlds, target: int) -> None:
    """Reset world `target` mid-pick: every other world is bit-for-bit unchanged, and every
    field of `target` has its reset value."""
    w = worlds.world_count
    pos, quat = scene(w)
    worlds.reset(pos, quat)
    worlds.command(np.full(w, SkillKind.PICK), np.zeros(w), np.full(w, -1), np.zeros((w, 2)))
    assert (worlds.run(40, until="steps") == SkillStatus.RUNNING).all()
    worlds.fault.assign(np.full(w, 1, np.int32))
    worlds.place_offset_m.assign(np.full((w, 2), 0.01, np.float32))
    before = per_world(worlds)
    moved = TABLE_POS_M[::-1].copy()
    q = np.array([0.0, 0.0, 0.2, 0.4])  # not normalised: reset normalises it
    worlds.reset_worlds(np.array([target]), moved[None], np.tile(q, (1, 4, 1)))
    after = per_world(worlds)
    others = np.arange(w) != target
    for name in RESET_ARRAYS:
        assert np.array_equal(after[name][others], before[name][others]), name
    home = worlds._arm_q_wp.numpy()
    arm = worlds.cube_coord_start
    got = {name: v[target] for name, v in after.items()}
    np.testing.assert_array_equal(got["state.joint_q"][:arm], home)
    cubes = np.concatenate([moved, np.tile(q / np.linalg.norm(q), (4, 1))], axis=1).reshape(-1)
    np.testing.assert_allclose(got["state.joint_q"][arm:], cubes, atol=1e-6)
    assert not got["state.joint_qd"].any()
    np.testing.assert_array_equal(got["control.joint_target_q"][:arm], home)
    np.testing.assert_array_equal(got["ik_joint_q"], home)
    assert got["skill_kind"][0] == SkillKind.NONE and got["skill_status"][0] == SkillStatus.IDLE
    assert got["phase"][0] == 0 and got["phase_time"][0] == 0.0 and got["fault"][0] == 0
    assert got["finger_target"][0] == worlds.config.finger_open_m
    assert not got["place_offset_m"].any()
    np.testing.assert_allclose(got["tcp_target"], [0.35, 0.0, 0.30], atol=1e-4)
    hand = got["state.body_q"].reshape(-1, 7)[worlds.layout.hand_body]
    np.testing.assert_allclose(got["rot_target"], hand[3:], atol=1e-6)
    obs = worlds.observe()
    np.testing.assert_allclose(obs.cube_pos_m[target], moved, atol=1e-5)
    np.testing.assert_allclose(obs.hand_pos_m[target], [0.35, 0.0, 0.30], atol=1e-4)
    # the reset world holds still while the others' picks go on
    status = worlds.run(20, until="steps")
    assert (status[others] == SkillStatus.RUNNING).all() and status[target] == SkillStatus.IDLE
    np.testing.assert_allclose(worlds.observe().hand_pos_m[target], [0.35, 0.0, 0.30], atol=2e-3)


def test_reset_worlds_resets_only_those_worlds(worlds: ArmWorlds):
    check_reset_worlds(worlds, target=1)
    for bad in (np.array([1, 1]), np.array([2]), np.array([True, False])):
        with pytest.raises(SimError, match="reset_worlds"):
            worlds.reset_worlds(bad, np.zeros((len(bad), 4, 3)), np.zeros((len(bad), 4, 4)))


def test_mujoco_c_steps_a_frame_on_its_own_data_as_step_by_step_through_the_solver():
    """`SimConfig.substeps_on_mujoco_data`: a frame's later substeps run on MuJoCo's data
    alone; a PICK in two worlds ends where SolverMuJoCo.step at every substep takes it
    (that path rounds the state to float32 between substeps)."""
    from batchlfd.execute.sim.worlds import SimConfig

    runs = []
    for on_data in (True, False):
        worlds = ArmWorlds(np.full(4, EDGE_M), 2, device="cpu", solver="mujoco_cpu",
                           config=SimConfig.with_step(0.004, substeps_on_mujoco_data=on_data))  # fmt: skip
        worlds.reset(*scene(2))
        worlds.command(np.full(2, int(SkillKind.PICK)), np.array([RED, BLUE]),
                       np.zeros(2, np.int32), np.zeros((2, 2)))  # fmt: skip
        status = worlds.run(4000, until="all")
        runs.append((status, worlds.observe(), worlds.step_count))
    (status_a, obs_a, steps_a), (status_b, obs_b, steps_b) = runs
    assert (status_a == SkillStatus.DONE).all() and (status_a == status_b).all()
    assert steps_a == steps_b
    assert (obs_a.held == np.array([RED, BLUE])).all() and (obs_a.held == obs_b.held).all()
    np.testing.assert_allclose(obs_a.cube_pos_m, obs_b.cube_pos_m, atol=2e-4)
    np.testing.assert_allclose(obs_a.hand_pos_m, obs_b.hand_pos_m, atol=2e-4)


@pytest.mark.slow
def test_reset_worlds_on_mujoco_warp():
    """The GPU path (one batched mujoco-warp model, the solver's masked reset), here on Warp's
    CPU device; and the bench's solver-load sample of it."""
    worlds = ArmWorlds(np.full(4, EDGE_M), 3, device="cpu", solver="mujoco_warp")
    # The no-slip pass is off by default on mujoco-warp (it cost half the step on an H100).
    assert worlds.noslip_iterations == 0
    assert int(worlds.solver.mjw_model.opt.noslip_iterations) == 0
    # Pyramidal friction cones on mujoco-warp (the elliptic ones' Hessian term was 74% of the
    # GPU step), elliptic on MuJoCo C.
    assert worlds.elliptic_cones is False
    assert int(worlds.solver.mjw_model.opt.cone) == int(mujoco.mjtCone.mjCONE_PYRAMIDAL)
    check_reset_worlds(worlds, target=1)
    # The bench's solver load reads mujoco-warp's own counters of this model.
    from batchlfd.bench.rollouts import SolverLoad

    with SolverLoad(worlds) as load:
        worlds.run(worlds.config.substeps, until="steps")
    summary = load.summary()
    assert summary["samples"] == 1 and summary["iterations_max"] >= 1
    assert sum(summary["iterations_histogram"].values()) == 3  # one count per world
    # four cubes resting on the table touch it at their corners
    assert summary["contacts_per_world_mean"] >= 4 and summary["constraint_rows_mean"] > 0


def aligned_tower_lowest_top_z_m(worlds: ArmWorlds, frames: int) -> float:
    """Lowest height [m] of the top cube of a two-cube tower (blue squarely on red, as the
    scenario's towers start) over `frames` frames at rest."""
    pos, quat = scene(worlds.world_count)
    pos[:, BLUE] = pos[:, RED] + np.array([0.0, 0.0, EDGE_M])
    worlds.reset(pos, quat)
    lowest = np.inf
    for _ in range(frames):
        worlds.run(worlds.config.substeps, until="steps")
        lowest = min(lowest, float(worlds.observe().cube_pos_m[:, BLUE, 2].min()))
    return lowest


@pytest.mark.slow
def test_a_square_tower_stands_on_mujoco_warp():
    """mujoco-warp's convex (CCD) box-box collider let the top cube of a square tower sink
    into the one below (38 mm seen) and swap places with it; the analytic collider holds it."""
    from batchlfd.execute.sim.worlds import SimConfig

    worlds = ArmWorlds(np.full(4, EDGE_M), 1, device="cpu", solver="mujoco_warp",
                       config=SimConfig.with_step(0.004))  # fmt: skip
    assert not worlds.config.box_box_ccd
    lowest = aligned_tower_lowest_top_z_m(worlds, frames=100)
    assert lowest > 1.5 * EDGE_M - 2e-3, f"the top cube sank to {lowest * 1e3:.1f} mm"


@pytest.mark.slow
def test_the_sparse_jacobian_is_chosen_on_mujoco_warp_and_a_tower_stands_on_it():
    """`SimConfig.sparse_jacobian`: MuJoCo picks the dense Jacobian for the arm and four
    cubes (32 dofs); set to 1 the solver steps with the sparse one, and the physics holds."""
    from batchlfd.execute.sim.worlds import SimConfig

    plain = ArmWorlds(np.full(4, EDGE_M), 1, device="cpu", solver="mujoco_warp",
                      config=SimConfig.with_step(0.004))  # fmt: skip
    assert plain.solver.mjw_model.nv == 32 and not plain.solver.mjw_model.is_sparse
    worlds = ArmWorlds(np.full(4, EDGE_M), 1, device="cpu", solver="mujoco_warp",
                       config=SimConfig.with_step(0.004, sparse_jacobian=1))  # fmt: skip
    assert worlds.solver.mjw_model.is_sparse
    lowest = aligned_tower_lowest_top_z_m(worlds, frames=50)
    assert lowest > 1.5 * EDGE_M - 2e-3, f"the top cube sank to {lowest * 1e3:.1f} mm"


@pytest.mark.slow
def test_a_square_tower_stands_in_mujoco_warps_deterministic_mode():
    """`SimConfig.deterministic` turns on mujoco-warp's deterministic mode (contacts sorted,
    canonical constraint rows, order-invariant reductions); the contacts are all still there:
    the tower stands as it does without it."""
    from batchlfd.execute.sim.worlds import SimConfig

    plain = ArmWorlds(np.full(4, EDGE_M), 1, device="cpu", solver="mujoco_warp",
                      config=SimConfig.with_step(0.004))  # fmt: skip
    assert int(plain.solver.mjw_model.opt.deterministic) == 0
    worlds = ArmWorlds(np.full(4, EDGE_M), 2, device="cpu", solver="mujoco_warp",
                       config=SimConfig.with_step(0.004, deterministic=True))  # fmt: skip
    assert int(worlds.solver.mjw_model.opt.deterministic) == int(mjw.DeterminismType.ALL)
    lowest = aligned_tower_lowest_top_z_m(worlds, frames=50)
    assert lowest > 1.5 * EDGE_M - 2e-3, f"the top cube sank to {lowest * 1e3:.1f} mm"


def test_with_the_status_read_every_few_frames_an_action_end_is_seen_at_the_next_grid_step():
    """`run` reads the skill status on the grid `start_status_grid` starts, not counted from
    the start of each call: a PICK that ends E steps after the grid's origin (status read
    every frame) is seen, with reads every 3 frames, at the first multiple of the period at
    or after E, though the call that sees it started a frame off the grid."""
    from dataclasses import replace

    from batchlfd.execute.sim.worlds import SimConfig

    def pick_seen_at(check_frames: int) -> tuple[int, int]:
        config = replace(SimConfig.with_step(0.004), status_check_frames=check_frames)
        w = ArmWorlds(np.full(4, EDGE_M), 1, device="cpu", config=config)
        pos, quat = scene(1)
        w.reset(pos, quat)
        w.run(2 * config.substeps, until="steps")  # two frames before the grid starts
        period, origin = w.start_status_grid(), w.step_count
        assert period == check_frames * config.substeps
        w.command(np.array([SkillKind.PICK]), np.array([RED]), np.array([-1]), np.zeros((1, 2)))
        w.run(config.substeps, until="steps")  # one frame: the next call starts off the grid
        status = w.run(400 * config.substeps, until="any")
        assert status[0] == SkillStatus.DONE
        return w.step_count - origin, period

    ended, _ = pick_seen_at(1)
    seen, period = pick_seen_at(3)
    assert ended % period != 0, "pick a PICK that does not end on the grid"
    assert seen == -(-ended // period) * period, (ended, seen, period)


def test_friction_cones_can_be_chosen_on_either_solver_path():
    from batchlfd.execute.sim.worlds import SimConfig

    pyramidal = ArmWorlds(np.full(4, EDGE_M), 1, device="cpu", config=SimConfig(elliptic_cones=0))
    assert pyramidal.elliptic_cones is False
    assert pyramidal._world_solvers[0].mj_model.opt.cone == mujoco.mjtCone.mjCONE_PYRAMIDAL


def test_unreachable_pick_fails_without_moving(worlds: ArmWorlds):
    pos, quat = scene(2)
    pos[0, RED, :2] = [0.85, 0.30]  # beyond a top-down grasp's reach
    worlds.reset(pos, quat)
    w = worlds.world_count
    worlds.command(
        np.array([SkillKind.PICK, SkillKind.NONE]), np.zeros(w), np.full(w, -1), np.zeros((w, 2))
    )
    status = worlds.run(50)
    assert status[0] == SkillStatus.FAILED
    assert status[1] == SkillStatus.IDLE


def test_run_until_any_returns_when_one_world_stops(worlds: ArmWorlds):
    pos, quat = scene(2)
    pos[0, RED, :2] = [0.85, 0.30]  # world 0's pick fails at once, world 1's runs on
    worlds.reset(pos, quat)
    w = worlds.world_count
    worlds.command(np.full(w, SkillKind.PICK), np.zeros(w), np.full(w, -1), np.zeros((w, 2)))
    before = worlds.step_count
    status = worlds.run(4000, until="any")
    assert status.tolist() == [SkillStatus.FAILED, SkillStatus.RUNNING]
    assert worlds.step_count - before < 100
    # a new command in world 0 leaves world 1's skill running
    worlds.command(
        np.array([SkillKind.PICK, SkillKind.NONE]), np.full(w, BLUE), np.full(w, -1), np.zeros((w, 2))
    )
    assert worlds.run(20, until="steps")[1] == SkillStatus.RUNNING
    assert worlds.step_count - before < 100 + 20 + worlds.config.substeps
    with pytest.raises(SimError, match="until"):
        worlds.run(10, until="never")


def test_a_nan_world_is_flagged_and_leaves_the_other_alone(worlds: ArmWorlds):
    pos, quat = scene(2)
    worlds.reset(pos, quat)
    q = worlds.state.joint_q.numpy()
    q[worlds.cube_coord_start] = np.nan  # world 0, cube 0, x
    worlds.state.joint_q.assign(q)
    worlds.notify_state_changed()
    obs = worlds.observe()
    assert obs.finite.tolist() == [False, True]
    np.testing.assert_allclose(obs.cube_pos_m[1], pos[1], atol=1e-5)
    w = worlds.world_count
    worlds.command(np.full(w, SkillKind.PICK), np.zeros(w), np.full(w, -1), np.zeros((w, 2)))
    assert worlds.run(10)[0] == SkillStatus.FAILED


def test_perturbation_spec_parses_rates_and_magnitudes():
    spec = PerturbationSpec.parse("drop=0.05, placement_error=0.1:0.02")
    assert spec.drop == (0.05, 0.0)
    assert spec.placement_error == (0.1, 0.02)
    assert spec.grasp_failure == (0.0, 0.0)
    assert PerturbationSpec.parse("") == PerturbationSpec()
    assert set(spec.as_dict()) == {
        "grasp_failure", "drop", "placement_error", "displace", "out_of_reach", "observation_noise",
    }  # fmt: skip


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("slip=0.1", "unknown perturbation 'slip'"),
        ("drop=1.5", "outside \\[0, 1\\]"),
        ("drop=-0.1", "outside \\[0, 1\\]"),
        ("drop", "name=rate"),
        ("drop=x", "numbers"),
        ("displace=0.1:-1", "magnitude"),
        ("drop=0.1,drop=0.2", "twice"),
    ],
)
def test_perturbation_spec_rejects_bad_text(text: str, message: str):
    with pytest.raises(ValueError, match=message):
        PerturbationSpec.parse(text)


def test_displacement_is_seeded_and_has_the_given_magnitude(worlds: ArmWorlds):
    spec = PerturbationSpec(displace=(1.0, 0.04))
    moved = []
    for _ in range(2):
        pos, quat = scene(2)
        worlds.reset(pos, quat)
        displaced, pushed = Perturber(worlds, spec, seed=7).between_actions()
        obs = worlds.observe()
        assert (displaced >= 0).all()
        assert (pushed == -1).all()
        for w, c in enumerate(displaced):
            np.testing.assert_allclose(
                np.linalg.norm(obs.cube_pos_m[w, c, :2] - pos[w, c, :2]), 0.04, atol=1e-5
            )
        moved.append(obs.cube_pos_m)
    np.testing.assert_array_equal(moved[0], moved[1])


def test_out_of_reach_moves_a_cube_beyond_the_reach(worlds: ArmWorlds):
    pos, quat = scene(2)
    worlds.reset(pos, quat)
    _, pushed = Perturber(
        worlds, PerturbationSpec(out_of_reach=(1.0, 0.05)), seed=1
    ).between_actions()
    obs = worlds.observe()
    for w, c in enumerate(pushed):
        assert np.linalg.norm(obs.cube_pos_m[w, c, :2]) == pytest.approx(0.95, abs=1e-5)


def test_observation_noise_is_on_a_copy(worlds: ArmWorlds):
    pos, quat = scene(2)
    worlds.reset(pos, quat)
    noisy = Perturber(worlds, PerturbationSpec(observation_noise=(1.0, 0.01)), seed=3).observe()
    assert np.abs(noisy.cube_pos_m - pos).max() > 1e-4
    np.testing.assert_allclose(worlds.observe().cube_pos_m, pos, atol=1e-5)


# -- physics ------------------------------------------------------------------------------


@pytest.mark.slow
def test_pick_stack_unstack_release_round_trip(worlds: ArmWorlds):
    pos, quat = scene(2, yaw_rad=(0.0, 0.35))
    worlds.reset(pos, quat)
    assert (run_skill(worlds, SkillKind.PICK, RED) == SkillStatus.DONE).all()
    obs = worlds.observe()
    assert obs.held.tolist() == [RED, RED]
    assert (obs.cube_pos_m[:, RED, 2] > 0.1).all()

    assert (run_skill(worlds, SkillKind.STACK, RED, BLUE) == SkillStatus.DONE).all()
    obs = worlds.observe()
    assert (obs.held == -1).all()
    red, blue = obs.cube_pos_m[:, RED], obs.cube_pos_m[:, BLUE]
    np.testing.assert_allclose(red[:, 2] - blue[:, 2], EDGE_M, atol=0.005)
    assert (np.linalg.norm(red[:, :2] - blue[:, :2], axis=1) < 0.01).all()

    assert (run_skill(worlds, SkillKind.UNSTACK, RED, BLUE) == SkillStatus.DONE).all()
    assert worlds.observe().held.tolist() == [RED, RED]

    place = np.array([0.40, -0.05])
    assert (run_skill(worlds, SkillKind.RELEASE, RED, -1, place) == SkillStatus.DONE).all()
    obs = worlds.observe()
    np.testing.assert_allclose(obs.cube_pos_m[:, RED, 2], 0.5 * EDGE_M, atol=0.004)
    assert (np.linalg.norm(obs.cube_pos_m[:, RED, :2] - place, axis=1) < 0.01).all()
    # the other cubes stayed where they were
    np.testing.assert_allclose(
        obs.cube_pos_m[:, [BLUE, GREEN, YELLOW]], pos[:, [BLUE, GREEN, YELLOW]], atol=0.005
    )
    assert obs.finite.all()


@pytest.mark.slow
def test_stack_places_the_cube_where_it_sits_in_the_hand(worlds: ArmWorlds):
    """A cube that moves in the fingers (here: shifted 8 mm along the pads once Place has
    begun, after the grasp offset was measured at Move start and followed through Move) still
    goes down squarely onto the cube below: Place keeps following where it sits."""
    from batchlfd.kernels.skills import SkillPhase

    pos, quat = scene(2)
    worlds.reset(pos, quat)
    assert (run_skill(worlds, SkillKind.PICK, RED) == SkillStatus.DONE).all()
    w = worlds.world_count
    worlds.command(np.full(w, SkillKind.STACK), np.full(w, RED), np.full(w, BLUE), np.zeros((w, 2)))
    for _ in range(200):  # frame by frame until Place has begun in both worlds
        worlds.run(worlds.config.substeps, until="steps")
        if (worlds.phase.numpy() == SkillPhase.PLACE).all():
            break
    assert (worlds.phase.numpy() == SkillPhase.PLACE).all()
    worlds.run(worlds.config.substeps, until="steps")  # Place's first frame
    body_q = worlds.state.body_q.numpy()
    q = worlds.state.joint_q.numpy()
    for i in range(w):
        hand = body_q[i * worlds.bodies_per_world + worlds.layout.hand_body]
        x, y, z, qw = hand[3:7]
        # the hand's y axis (the pads close along its x axis), from its quaternion (x, y, z, w)
        along_pads = np.array([2 * (x * y - qw * z), 1 - 2 * (x * x + z * z), 2 * (y * z + qw * x)])
        c = i * worlds.coords_per_world + worlds.cube_coord_start + 7 * RED
        q[c : c + 3] += 0.008 * along_pads
    worlds.state.joint_q.assign(q)
    worlds.notify_state_changed()
    assert (worlds.run(4000) == SkillStatus.DONE).all()
    obs = worlds.observe()
    red, blue = obs.cube_pos_m[:, RED], obs.cube_pos_m[:, BLUE]
    np.testing.assert_allclose(red[:, 2] - blue[:, 2], EDGE_M, atol=0.005)
    off = np.linalg.norm(red[:, :2] - blue[:, :2], axis=1)
    assert (off < 0.004).all(), f"placed {np.round(off * 1e3, 1)} mm off the cube below"


@pytest.mark.slow
def test_pick_beside_a_tower_leaves_the_tower_standing(worlds: ArmWorlds):
    """A cube on the table 3 cm from a three-cube tower that stands between it and the hand:
    Approach goes in above the tower's top, then Descend goes straight down, so the open
    fingers do not sweep the tower (a straight line from the hand to 80 mm above the cube
    passes through the tower's top cube)."""
    pos, quat = scene(2)
    worlds.reset(pos, quat)
    hand = worlds.observe().hand_pos_m[0]
    towards_hand = (hand[:2] - TABLE_POS_M[RED, :2]) / np.linalg.norm(hand[:2] - TABLE_POS_M[RED, :2])
    base = TABLE_POS_M[RED, :2] + (EDGE_M + 0.03) * towards_hand
    for level, cube in enumerate((YELLOW, GREEN, BLUE)):
        pos[:, cube] = [base[0], base[1], 0.5 * EDGE_M + EDGE_M * level]
    worlds.reset(pos, quat)
    worlds.run(round(0.5 / worlds.config.dt_s), until="steps")
    tower = worlds.observe().cube_pos_m[:, [YELLOW, GREEN, BLUE]]
    assert (run_skill(worlds, SkillKind.PICK, RED) == SkillStatus.DONE).all()
    obs = worlds.observe()
    assert obs.held.tolist() == [RED, RED]
    moved = np.linalg.norm(obs.cube_pos_m[:, [YELLOW, GREEN, BLUE]] - tower, axis=2).max()
    assert moved < 0.005, f"the tower moved {moved * 1e3:.1f} mm"


def test_take_grasps_a_cube_and_lifts_it_straight_up_over_where_it_stood(worlds: ArmWorlds):
    """TAKE (a practice scene's set-up) ends after the lift: the cube in the hand, straight
    above where it stood, not carried away as by a Pick."""
    pos, quat = scene(2)
    worlds.reset(pos, quat)
    assert (run_skill(worlds, SkillKind.TAKE, RED) == SkillStatus.DONE).all()
    obs = worlds.observe()
    assert obs.held.tolist() == [RED, RED]
    xy = np.linalg.norm(obs.cube_pos_m[:, RED, :2] - pos[:, RED, :2], axis=1)
    assert (xy < 0.01).all(), xy
    assert (obs.cube_pos_m[:, RED, 2] > pos[:, RED, 2] + 0.05).all()


def test_take_lifts_the_top_cube_of_a_tower_clear_of_it(worlds: ArmWorlds):
    """The top cube of a four-cube tower stands above the lift height's reach (its centre
    at 0.175 m, the lift height 0.2 m): TAKE still lifts it by the approach height, clear of
    the tower, which stays standing."""
    pos, quat = scene(2)
    for level, cube in enumerate((RED, BLUE, GREEN, YELLOW)):
        pos[:, cube] = [TABLE_POS_M[RED, 0], TABLE_POS_M[RED, 1], 0.5 * EDGE_M + EDGE_M * level]
    worlds.reset(pos, quat)
    worlds.run(round(0.5 / worlds.config.dt_s), until="steps")
    before = worlds.observe().cube_pos_m
    assert (run_skill(worlds, SkillKind.TAKE, YELLOW) == SkillStatus.DONE).all()
    obs = worlds.observe()
    assert obs.held.tolist() == [YELLOW, YELLOW]
    lift = obs.cube_pos_m[:, YELLOW, 2] - before[:, YELLOW, 2]
    assert (lift > worlds.config.approach_height_m - 0.01).all(), lift
    moved = np.linalg.norm(obs.cube_pos_m[:, [RED, BLUE, GREEN]] - before[:, [RED, BLUE, GREEN]], axis=2)
    assert moved.max() < 0.005, f"the tower moved {moved.max() * 1e3:.1f} mm"


def test_a_cube_against_another_on_the_closing_axis_is_taken_across_its_free_faces(worlds: ArmWorlds):
    """Red has green against its face towards the arm (the fingers' closing axis, square to
    red's faces and nearest the arm's azimuth): the hand turns a quarter turn and takes red
    across its free faces; green stays where it was."""
    pos, quat = scene(2)
    pos[:, GREEN] = TABLE_POS_M[RED] + [-(EDGE_M + 0.0005), 0.0, 0.0]  # red sits at azimuth -18 deg
    worlds.reset(pos, quat)
    assert (run_skill(worlds, SkillKind.PICK, RED) == SkillStatus.DONE).all()
    obs = worlds.observe()
    assert obs.held.tolist() == [RED, RED]
    moved = np.linalg.norm(obs.cube_pos_m[:, GREEN] - pos[:, GREEN], axis=1).max()
    assert moved < 0.005, f"green moved {moved * 1e3:.1f} mm"


def test_a_wound_up_flange_joint_is_unwound_by_the_next_grasp(worlds: ArmWorlds):
    """Joint 6 turned near its +360 degree limit (as grasp after grasp can leave it): the
    next Pick takes the hand yaw half a turn away, which gives the same grasp, instead of
    turning the joint into its limit, where the arm cannot follow and the Pick fails."""
    import warp as wp

    pos, quat = scene(2, yaw_rad=(np.radians(-40.0), np.radians(-40.0)))
    worlds.reset(pos, quat)
    wound = 2.0 * np.pi - np.radians(10.0)  # the same hand pose as -10 degrees
    for arr in (worlds.state_0.joint_q, worlds.control.joint_target_q):
        q = arr.numpy()
        q[[w * worlds.coords_per_world + 5 for w in range(worlds.world_count)]] += wound
        arr.assign(wp.array(q, dtype=float, device=worlds.device))
    ik = worlds.ik_joint_q.numpy()
    ik[:, 5] += wound
    worlds.ik_joint_q.assign(wp.array(ik, dtype=float, device=worlds.device))
    worlds.notify_state_changed()
    assert (run_skill(worlds, SkillKind.PICK, RED) == SkillStatus.DONE).all()
    assert worlds.observe().held.tolist() == [RED, RED]
    q6 = worlds.ik_joint_q.numpy()[:, 5]
    assert (np.abs(q6) < np.radians(270.0)).all(), np.degrees(q6)


@pytest.mark.slow
def test_a_grasp_below_the_centre_does_not_slow_descend(worlds: ArmWorlds):
    """Descend is stretched only when Approach ended higher than over the cube alone (beside a
    tower); a grasp depth below the cube's centre lengthens the usual drop, not the phase.
    Stretching it by the drop (90 mm against 80) would add 0.075 s, 37 steps of 2 ms (the
    code before: 30 more steps); a phase ends once its time is up and the hand is within the
    position tolerance, so one more control frame (10 steps) is allowed for the deeper reach."""
    from batchlfd.execute.sim.worlds import SimConfig

    deeper = ArmWorlds(np.full(4, EDGE_M), 2, device="cpu", config=SimConfig(grasp_depth_m=-0.01))
    steps = []
    for w in (worlds, deeper):
        w.reset(*scene(2))
        start = w.step_count
        assert (run_skill(w, SkillKind.PICK, RED) == SkillStatus.DONE).all()
        assert w.observe().held.tolist() == [RED, RED]
        steps.append(w.step_count - start)
    frame = worlds.config.substeps
    assert steps[1] - steps[0] <= frame, f"Pick took {steps[1]} steps with the deeper grasp, {steps[0]} without"


@pytest.mark.slow
def test_grasp_failure_leaves_the_cube_on_the_table(worlds: ArmWorlds):
    pos, quat = scene(2)
    worlds.reset(pos, quat)
    perturber = Perturber(worlds, PerturbationSpec(grasp_failure=(1.0, 0.0)), seed=0)
    kind = np.full(2, SkillKind.PICK)
    worlds.command(kind, np.zeros(2), np.full(2, -1), np.zeros((2, 2)))
    perturber.before_action(kind)
    # the controller did its job; the cube slipped out
    assert (worlds.run(4000) == SkillStatus.DONE).all()
    obs = worlds.observe()
    assert (obs.held == -1).all()
    assert (obs.cube_pos_m[:, RED, 2] < 0.03).all()


def tower_drift_m(worlds: ArmWorlds, settle_s: float = 1.0, hold_s: float = 4.0) -> float:
    """Largest cube displacement [m] of a four-cube tower, stacked a little off-centre and
    turned, over `hold_s` after settling."""
    pos, quat = scene(2, yaw_rad=(0.05, -0.08))
    base = TABLE_POS_M[YELLOW]
    for level, (cube, dx) in enumerate(((YELLOW, 0.0), (GREEN, 0.003), (BLUE, -0.002), (RED, 0.003))):
        pos[:, cube] = base + np.array([dx, 0.002 * level, EDGE_M * level + 0.002 * (level > 0)])
    worlds.reset(pos, quat)
    dt = worlds.config.dt_s
    worlds.run(round(settle_s / dt), until="steps")
    settled = worlds.observe().cube_pos_m
    worlds.run(round(hold_s / dt), until="steps")
    return float(np.linalg.norm(worlds.observe().cube_pos_m - settled, axis=2).max())


@pytest.mark.slow
def test_a_tower_at_rest_does_not_creep(worlds: ArmWorlds):
    """MuJoCo's soft contacts let a stack slide about 0.3 mm per 5 s without the no-slip pass,
    which is on by default on MuJoCo C."""
    assert worlds.noslip_iterations == 5
    assert all(s.mj_model.opt.noslip_iterations == 5 for s in worlds._world_solvers)
    assert worlds.elliptic_cones is True
    assert all(s.mj_model.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC for s in worlds._world_solvers)
    drift = tower_drift_m(worlds)
    assert drift < 2e-5, f"tower crept by {drift * 1e3:.3f} mm"


@pytest.mark.slow
def test_a_tower_at_rest_does_not_creep_with_a_4_ms_step():
    from batchlfd.execute.sim.worlds import SimConfig

    worlds = ArmWorlds(np.full(4, EDGE_M), 2, device="cpu", config=SimConfig.with_step(0.004))
    assert worlds.config.substeps == 5 and worlds.config.frame_dt_s == pytest.approx(0.02)
    drift = tower_drift_m(worlds)
    assert drift < 2e-5, f"tower crept by {drift * 1e3:.3f} mm"


@pytest.mark.parametrize(
    ("cube_xy", "held"),
    [
        ([(0.0, 0.027)], 0),  # across the closing direction, still on the pads (BENCHMARKS run 6)
        ([(0.0, 0.05)], -1),  # beyond the pads
        ([(0.027, 0.0)], -1),  # along the closing direction: not between the pads
        ([(0.0, 0.03), (0.0, -0.01)], 1),  # two on the pads: the nearer one
    ],
)
def test_held_cube_is_the_one_on_the_pads(cube_xy, held):
    """observe_hand_kernel on a made-up world: the hand at the origin with the tool axes on the
    world's, fingers commanded closed and stopped at 50 mm by 50 mm cubes."""
    import warp as wp

    from batchlfd.kernels import arm_state

    n = len(cube_xy)
    poses = [[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]] + [[x, y, 0.0, 0.0, 0.0, 0.0, 1.0] for x, y in cube_xy]
    with wp.ScopedDevice("cpu"):
        outs = [wp.zeros(1, dtype=wp.vec3)] + [wp.zeros(1, dtype=wp.int32) for _ in range(3)]
        wp.launch(
            arm_state.observe_hand_kernel, dim=1,
            inputs=[1 + n, 0, wp.transform_identity(), 0, 2, 1, n, wp.full(n, 0.05, dtype=float),
                    0.02, 0.02, wp.array(np.array(poses, np.float32), dtype=wp.transform),
                    wp.array([0.025, 0.025], dtype=float), wp.array([0.0], dtype=float)],
            outputs=outs,
        )  # fmt: skip
        assert outs[2].numpy()[0] == held


@wp.kernel
def _place_against(p: SkillParams, body_q: wp.array[wp.transform], edges: wp.array[float],
                   yaw_a: float, hand_rot: wp.quat, place_xy: wp.vec2, offset: wp.vec2,
                   out_pos: wp.array[wp.vec3], out_rot: wp.array[wp.quat]):  # fmt: skip
    place, rot = place_pose(p, False, True, body_q, 0, 1, edges, edges[0], yaw_a, hand_rot, hand_rot,
                            place_xy, offset)  # fmt: skip
    out_pos[0] = place
    out_rot[0] = rot


def place_against(p, body_q, spot, offset=(0.0, 0.0)):
    """The held cube's place and the hand's orientation of a Release against cube 1."""
    out_pos, out_rot = wp.zeros(1, dtype=wp.vec3, device="cpu"), wp.zeros(1, dtype=wp.quat, device="cpu")
    down = wp.quat(0.0, 1.0, 0.0, 0.0)  # the hand pointing down, yaw 0
    wp.launch(_place_against, 1, inputs=[p, body_q, wp.array([0.05, 0.05], dtype=float, device="cpu"), 0.1,
                                         down, wp.vec2(*spot), wp.vec2(*offset), out_pos, out_rot],
              device="cpu")  # fmt: skip
    return out_pos.numpy()[0], out_rot.numpy()[0]


@pytest.mark.parametrize("yaw_b", [0.0, 0.3, -1.2])
@pytest.mark.parametrize("face", range(4))
def test_a_release_against_a_cube_takes_the_face_asked_for_with_the_fingers_along_it(yaw_b, face):
    """Cube 1 stands turned by yaw_b; a spot in front of each of its faces gives that face,
    the gap from it, the held cube (turned 10 degrees in the hand) turned to its faces, and
    the fingers (tool x) closing along the face, not across the gap."""
    p = SkillParams()
    p.beside_gap_m, p.place_clearance_m = 0.0015, 0.004
    normal = yaw_b + face * np.pi / 2
    pos_b = np.array([0.5, 0.0, 0.025])
    spot = pos_b[:2] + 0.0515 * np.array([np.cos(normal), np.sin(normal)])
    turn = lambda y: wp.quat_from_axis_angle(wp.vec3(0.0, 0.0, 1.0), float(y))  # noqa: E731
    body_q = wp.array([wp.transform(wp.vec3(0.3, 0.2, 0.2), turn(0.1)), wp.transform(wp.vec3(*pos_b), turn(yaw_b))],
                      dtype=wp.transform, device="cpu")  # fmt: skip
    place, rot = place_against(p, body_q, spot)
    d = place[:2] - pos_b[:2]
    assert np.allclose(d, 0.0515 * np.array([np.cos(normal), np.sin(normal)]), atol=1e-5)
    x, y, z, w = rot
    tool_x = np.array([1 - 2 * (y * y + z * z), 2 * (x * y + z * w), 2 * (x * z - y * w)])  # the closing axis
    # Level, and along the face up to the cube's turn in the hand (across the gap would be 1).
    assert abs(tool_x[2]) < 1e-5 and abs(tool_x[:2] @ d) / np.linalg.norm(d) <= np.sin(0.1) + 1e-4
    hand = np.arctan2(-tool_x[1], -tool_x[0])  # hand_down(yaw) turns tool x to -(cos, sin) yaw
    cube = hand + 0.1  # the held cube's yaw once the hand has turned (0.1 in the hand)
    assert abs(np.remainder(cube - yaw_b + np.pi / 4, np.pi / 2) - np.pi / 4) < 1e-5


@pytest.mark.parametrize("yaw_b", [0.0, 0.7])
def test_a_placement_error_of_a_release_against_a_cube_never_pushes_it_into_that_cube(yaw_b):
    """The `placement_error` fault shifts where a Release puts its cube; against a cube, the
    part of the shift into that cube is dropped (it drove the held cube into its neighbour):
    along the face and away from it the shift stays."""
    p = SkillParams()
    p.beside_gap_m, p.place_clearance_m = 0.0015, 0.004
    pos_b = np.array([0.5, 0.0, 0.025])
    n = np.array([np.cos(yaw_b), np.sin(yaw_b)])  # the face normal of b towards the spot
    t = np.array([-n[1], n[0]])  # along the face
    turn = lambda y: wp.quat_from_axis_angle(wp.vec3(0.0, 0.0, 1.0), float(y))  # noqa: E731
    body_q = wp.array([wp.transform(wp.vec3(0.3, 0.2, 0.2), turn(0.1)), wp.transform(wp.vec3(*pos_b), turn(yaw_b))],
                      dtype=wp.transform, device="cpu")  # fmt: skip
    spot = pos_b[:2] + 0.0515 * n
    for offset, expected in (
        (-0.01 * n, 0.0 * n),  # into b: dropped
        (0.004 * t - 0.006 * n, 0.004 * t),  # along the face and into b: the slide stays
        (0.005 * n, 0.005 * n),  # away from b: kept
    ):
        place, _ = place_against(p, body_q, spot, offset)
        assert np.allclose(place[:2] - spot, expected, atol=1e-5), (offset, place[:2] - spot)
