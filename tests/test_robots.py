"""Robots from their descriptions: the shipped A0509 (MJCF) and Panda (URDF from
example-robot-data), goal1 with each, and every kind of bad description refused in one line."""

import json
import shutil
from importlib import resources
from pathlib import Path

import numpy as np
import pytest

from batchlfd.cli import main
from batchlfd.errors import RobotError
from batchlfd.robots import load_robot, shipped_robots

A0509_DIR = Path(str(resources.files("batchlfd.scenarios").joinpath("robots", "a0509")))


def layout(name: str):
    from batchlfd.execute.sim.robot import robot_layout

    return robot_layout(load_robot(name))


def test_the_shipped_robots_are_listed():
    assert shipped_robots() == ["a0509", "panda"]


def test_the_a0509_description_has_the_published_kinematics():
    """The MJCF gives the A0509's modified DH lengths (d1 0.1555, a2 0.409, d4 0.367 m) and its
    joint ranges, measured on the imported model, not read from the file."""
    lay = layout("a0509")
    assert lay.arm_coord_count == 6 and lay.coord_count == 8
    assert lay.shoulder_height_m == pytest.approx(0.1555, abs=1e-6)
    assert lay.upper_arm_m == pytest.approx(0.409, abs=1e-6)
    assert lay.forearm_m == pytest.approx(0.367, abs=1e-6)
    # wrist centre to flange 0.124 m, a 30 mm palm, the TCP 32 mm below it
    assert lay.tcp_from_wrist_m == pytest.approx(0.186, abs=1e-6)
    assert np.rad2deg(lay.joint_upper[:6]) == pytest.approx(
        [360, 360, 150, 360, 360, 360], abs=1e-4
    )
    assert lay.finger_travel_m == pytest.approx(0.045, abs=1e-7)
    assert lay.tool_rot_xyzw == pytest.approx((0.0, 0.0, 0.0, 1.0))
    assert (lay.yaw_coord, lay.flange_coord) == (0, 5)


def test_the_panda_comes_from_example_robot_data_with_its_own_limits():
    spec = load_robot("panda")
    assert "example-robot-data" in spec.description and spec.description.endswith("panda.urdf")
    lay = layout("panda")
    assert lay.arm_coord_count == 7 and lay.coord_count == 9
    assert lay.finger_travel_m == pytest.approx(0.04)
    assert lay.joint_upper[3] == pytest.approx(-0.0698)  # the Panda's elbow never straightens
    assert lay.velocity_limit[:4] == pytest.approx([2.175] * 4)
    # The hand closes along its y axis: the tool frame is turned a quarter turn in it.
    assert abs(lay.tool_rot_xyzw[2]) == pytest.approx(np.sqrt(0.5), abs=1e-6)
    assert lay.shoulder_height_m == pytest.approx(0.333, abs=1e-6)


def test_the_home_pose_of_each_robot_points_the_tool_down_at_the_home_tcp():
    import newton

    from batchlfd.execute.sim.config import SimConfig
    from batchlfd.execute.sim.robot import add_robot, home_joint_q
    from batchlfd.scene import quat_matrix

    for name in ("a0509", "panda"):
        spec = load_robot(name)
        q = home_joint_q(spec, SimConfig().home_tcp_m)
        b = newton.ModelBuilder()
        newton.solvers.SolverMuJoCo.register_custom_attributes(b)
        lay = add_robot(b, spec, q, 0.04)
        model = b.finalize(device="cpu")
        state = model.state()
        newton.eval_fk(model, model.joint_q, model.joint_qd, state)
        hand = state.body_q.numpy()[lay.hand_body]
        rot = quat_matrix(hand[3:7]) @ quat_matrix(lay.tool_rot_xyzw)
        tcp = hand[:3] + quat_matrix(hand[3:7]) @ np.asarray(lay.tcp_offset_m)
        assert tcp == pytest.approx(SimConfig().home_tcp_m, abs=1e-3), name
        assert rot[:, 2] == pytest.approx([0.0, 0.0, -1.0], abs=1e-3), name


@pytest.mark.slow
@pytest.mark.parametrize("robot", ["a0509", "panda"])
def test_goal1_is_reached_with_each_robot(robot):
    """No perturbation: error handling reaches goal1. With the default perturbations, error
    handling reaches it in a perturbed rollout and in at least as many as open loop."""
    from batchlfd.bench.rollout_setup import _learned, preset_spec
    from batchlfd.execute.stats import run_goal

    scenario, schemas, planner = _learned("pyperplan", robot=robot)
    assert scenario.robot.description == robot
    calm = run_goal(scenario, "goal1", schemas, 1, preset_spec(scenario, "none"), 0, "cpu", 5,
                    planner, modes=("error-handling",))["error-handling"]  # fmt: skip
    assert calm.successes == 1, calm.logs[0].outcome
    rough = run_goal(scenario, "goal1", schemas, 4, preset_spec(scenario, "default"), 0, "cpu", 5,
                     planner, batch=4)  # fmt: skip
    eh, ol = rough["error-handling"], rough["open-loop"]
    perturbed_and_reached = [
        log for log in eh.logs
        if log.outcome == "success" and any(e["kind"] == "perturbation" for e in log.events)
    ]  # fmt: skip
    assert perturbed_and_reached, [log.outcome for log in eh.logs]
    assert eh.successes >= ol.successes


def test_stats_results_and_replays_say_which_robot_ran(tmp_path, capsys):
    from batchlfd.execute.results import load_results

    out = tmp_path / "r.json"
    code = main(["stats", "--goal", "goal1", "--worlds", "1", "--perturb", "none", "--robot",
                 "panda", "--out", str(out), "--max-replans", "0", "--dt-ms", "4", "--replay",
                 "all"])  # fmt: skip
    capsys.readouterr()
    assert code == 0
    robot = load_results(out)["robot"]
    assert robot["name"] == "panda" and robot["model"] == "Franka Emika Panda"
    assert robot["description"].endswith("panda.urdf")
    replays = sorted((tmp_path / "r.replays").glob("*.jsonl"))
    assert replays
    assert json.loads(replays[0].read_text().splitlines()[0])["replay"]["robot"] == "panda"


# --- bad descriptions: one line naming the file and what is wrong, exit 1 -----------------


def one_line_error(capsys, argv, *patterns):
    assert main(argv) == 1
    err = capsys.readouterr().err.strip()
    assert "Traceback" not in err
    assert len(err.splitlines()) == 1, err
    for p in patterns:
        assert p in err, err
    return err


def robot_table(tmp_path: Path, description: str, **changes) -> Path:
    """A copy of the A0509's robot table in `tmp_path` naming `description`."""
    text = (A0509_DIR / "robot.toml").read_text()
    text = text.replace('description = "a0509.xml"', f'description = "{description}"')
    for key, value in changes.items():
        lines = [ln for ln in text.splitlines() if not ln.startswith(f"{key} =")]
        text = "\n".join([*lines, f"{key} = {json.dumps(value)}"]) + "\n"
    path = tmp_path / "robot.toml"
    path.write_text(text)
    return path


def run_with(robot: str) -> list[str]:
    return ["run", "--goal", "goal1", "--perturb", "none", "--robot", robot]


def test_an_unknown_robot_or_a_missing_table_is_refused(tmp_path, capsys):
    one_line_error(capsys, run_with("ur5e"), "ur5e: no such robot", "a0509, panda")
    one_line_error(capsys, run_with(str(tmp_path / "none" / "robot.toml")), "no such robot")


def test_a_description_alone_is_refused_with_what_to_write(capsys):
    one_line_error(capsys, run_with(str(A0509_DIR / "a0509.xml")), "robot table", "docs/robots.md")


def test_a_missing_description_file_is_named(tmp_path, capsys):
    one_line_error(capsys, run_with(str(robot_table(tmp_path, "gone.urdf"))),
                   "robot.description", "gone.urdf does not exist")  # fmt: skip


def test_malformed_xml_is_named(tmp_path, capsys):
    (tmp_path / "bad.xml").write_text("<mujoco><worldbody><body name='x'></worldbody>")
    one_line_error(
        capsys, run_with(str(robot_table(tmp_path, "bad.xml"))), "bad.xml", "malformed XML"
    )


def test_a_mesh_that_cannot_be_read_is_named(tmp_path, capsys):
    (tmp_path / "junk.stl").write_bytes(b"\x00\x01 not a mesh")
    urdf = tmp_path / "r.urdf"
    urdf.write_text(
        '<robot name="r"><link name="base"><collision><geometry><mesh filename="junk.stl"/>'
        "</geometry></collision></link></robot>"
    )
    one_line_error(
        capsys, run_with(str(robot_table(tmp_path, "r.urdf"))), "junk.stl", "cannot be read"
    )


def test_a_missing_mesh_is_named(tmp_path, capsys):
    urdf = tmp_path / "r.urdf"
    urdf.write_text(
        '<robot name="r"><link name="base"><collision><geometry><mesh filename="meshes/no.stl"/>'
        "</geometry></collision></link></robot>"
    )
    one_line_error(capsys, run_with(str(robot_table(tmp_path, "r.urdf"))), "no.stl does not exist")


def test_no_hand_link_is_named(tmp_path, capsys):
    shutil.copy(A0509_DIR / "a0509.xml", tmp_path / "a0509.xml")
    table = robot_table(tmp_path, "a0509.xml", hand="tool0")
    one_line_error(capsys, run_with(str(table)), "robot.hand", "no link 'tool0'")


def test_a_gripper_too_narrow_for_the_cubes_is_refused(tmp_path, capsys):
    text = (A0509_DIR / "a0509.xml").read_text().replace('range="0 0.045"', 'range="0 0.02"')
    (tmp_path / "a0509.xml").write_text(text)
    one_line_error(capsys, run_with(str(robot_table(tmp_path, "a0509.xml"))),
                   "opens 40 mm, too narrow for 50 mm cubes")  # fmt: skip


def test_a_malformed_robot_table_names_the_key(tmp_path, capsys):
    shutil.copy(A0509_DIR / "a0509.xml", tmp_path / "a0509.xml")
    one_line_error(capsys, run_with(str(robot_table(tmp_path, "a0509.xml", tcp_m=[0, 0]))),
                   "robot.tcp_m", "expected 3 numbers")  # fmt: skip
    one_line_error(capsys, run_with(str(robot_table(tmp_path, "a0509.xml", grip=1))),
                   "robot.grip", "unknown key")  # fmt: skip
    from batchlfd.execute.sim.robot import robot_layout

    five = robot_table(tmp_path, "a0509.xml", stiffness=[1.0] * 5, damping=[1.0] * 5,
                       home_seed_q=[0.0] * 5)  # fmt: skip
    with pytest.raises(RobotError, match=r"robot\.stiffness: 5 gains for the 6 arm joints"):
        robot_layout(load_robot(five))


def test_a_scenario_names_its_robot_and_a_bad_one_is_a_scenario_error(tmp_path):
    from batchlfd.errors import ScenarioError
    from batchlfd.scenario import load_scenario

    thesis = Path(str(resources.files("batchlfd.scenarios").joinpath("thesis.toml"))).read_text()
    text = thesis.replace('model = "Doosan A0509"\n', 'description = "panda"\n')
    (tmp_path / "s.toml").write_text(text)
    sc = load_scenario(tmp_path / "s.toml")
    assert sc.robot.description == "panda" and sc.robot.model == "Franka Emika Panda"
    (tmp_path / "t.toml").write_text(
        thesis.replace('model = "Doosan A0509"\n', 'description = "my/robot.toml"\n')
    )
    with pytest.raises(ScenarioError, match=r"robot\.description: .*no such robot"):
        load_scenario(tmp_path / "t.toml")


def test_a_cube_out_of_the_robots_reach_is_said_before_planning(tmp_path, capsys):
    thesis = Path(str(resources.files("batchlfd.scenarios").joinpath("thesis.toml"))).read_text()
    (tmp_path / "far.toml").write_text(
        thesis.replace("reach_m = 0.9", "reach_m = 0.9\nbase_m = [-0.5, 0.0, 0.0]").replace(
            "base_m = [0.0, 0.0, 0.0]\n", "", 1
        )
    )
    one_line_error(capsys, ["run", "--scenario", str(tmp_path / "far.toml"), "--goal", "goal1",
                            "--perturb", "none"], "a0509 cannot reach", "out of the robot's reach")  # fmt: skip


def test_a_replay_names_the_robot_that_ran_and_its_view_shows_it(tmp_path):
    from types import SimpleNamespace

    from batchlfd.execute.replay import Replay, save_replay
    from batchlfd.tui.replays import load_replay
    from batchlfd.tui.widgets.scene_view import render_scene

    n = 3
    cubes = np.tile([[0.4, 0.0, 0.025]], (n, 1, 1))
    log = SimpleNamespace(world=0, outcome="success", events=[{"kind": "stop", "outcome": "success", "t_s": 0.1}])
    replay = Replay(0, 0.02 * np.arange(1, n + 1), cubes, np.tile([0, 0, 0, 1.0], (n, 1, 1)),
                    np.tile([0.3, 0.0, 0.2], (n, 1)), np.zeros(n, bool), np.full(n, -1), log)  # fmt: skip
    save_replay(replay, tmp_path / "r.jsonl", ["red"], [0.05], {"goal": "goal1", "mode": "open-loop",
                                                                 "robot": "panda"})  # fmt: skip
    assert load_replay(tmp_path / "r.jsonl").robot == "panda"
    text = render_scene(60, 20, ["red"], ["#ff0000"], cubes[0], np.array([0.05]), np.array([0.3, 0.0, 0.2]),
                        False, robot="panda")  # fmt: skip
    assert text.plain.startswith("top view (x down, y across), robot panda")

