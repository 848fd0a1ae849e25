"""Settings of the simulated worlds (`SimConfig`) and the error they raise (`SimError`).

Friction cones are elliptic on MuJoCo C and pyramidal on mujoco-warp
(`SimConfig.elliptic_cones`), where the elliptic cones' Hessian term took three quarters of
the GPU step. `impratio` stays 1: at 100 the pinched cube was squeezed upward out of the
pads. On MuJoCo C, MuJoCo's no-slip pass (5 iterations) runs after each solve: without it
the soft contacts let a tower at rest creep (0.3-0.4 mm per 5 s, on MuJoCo C and on
mujoco-warp's CPU device alike), and the pass removes it (tests/test_sim.py). On
mujoco-warp it is off by default (`SimConfig.noslip_iterations`): there it cost half the
physics step on an H100, and with the analytic box-box collider below towers stand
without it (4,096 open-loop goal3 rollouts on an H100: all 4,096 succeeded and stood 5 s
later, with the pass or without). The pass had gone on because on an H200 only 17% of
finished goal3 towers still stood 5 s later; those ran on the CCD box-box collider.

Box-box contacts on mujoco-warp go through its analytic box-box collider, as on MuJoCo C
(`SimConfig.box_box_ccd`). mujoco-warp 4.0 sends them to its convex (CCD) collider by
default, and with that a cube resting squarely on an equal cube, as the scenario's towers
start, sank into it by up to 25 mm within 2 s at rest and could swap places with it. That
broke the Unstack of about 30% of goal3 rollouts without perturbations (4,096 worlds on an
H100: 85.1% open-loop; 17 of 24 on mujoco-warp's CPU device, 88 of 88 after).
"""

from dataclasses import dataclass

SOLVERS = ("auto", "mujoco_warp", "mujoco_cpu")
NOSLIP_MUJOCO_C = 5  # the no-slip pass's iterations on MuJoCo C by default


class SimError(RuntimeError):
    """Invalid simulation setup or command (message says what to change)."""


# More physics steps per control frame than this (a step under 0.2 ms) only costs time.
MAX_SUBSTEPS = 100


@dataclass(frozen=True)
class SimConfig:
    """Physics and controller settings; SI units. Durations are nominal per phase [s]."""

    dt_s: float = 0.002
    substeps: int = 10
    approach_height_m: float = 0.08
    lift_height_m: float = 0.20
    retract_height_m: float = 0.08
    place_clearance_m: float = 0.004
    # A Release that leaves its cube against another lets it go this far from the other's
    # face: clear of it on the way down, touching by the predicates (contact within 4 mm).
    beside_gap_m: float = 0.0015
    grasp_depth_m: float = 0.0
    position_tolerance_m: float = 0.006
    timeout_s: float = 2.0
    # Phase durations: a goal3 rollout's peak TCP speed 0.90 m/s and joint speeds at most 62%
    # of the A0509's rated ones (its rated TCP speed is 1 m/s; benchmarks/arm_speeds.py, CPU).
    # (Shorter than the first ones, 1.0, 0.6, 0.4, 0.6, 1.2, 0.6, 0.3, 0.5 s: 0.65 m/s peak.)
    approach_s: float = 0.7
    descend_s: float = 0.35
    close_s: float = 0.25
    lift_s: float = 0.4
    move_s: float = 0.8
    place_s: float = 0.35
    open_s: float = 0.2
    retract_s: float = 0.3
    finger_open_m: float = 0.04
    finger_closed_m: float = 0.0
    home_tcp_m: tuple[float, float, float] = (0.35, 0.0, 0.30)
    # Where Pick/Unstack leave the taken cube: outside the cube area (x >= 0.25 m), so the
    # held cube is above nothing, as the learned postconditions expect.
    carry_xy_m: tuple[float, float] = (0.17, 0.0)
    reach_margin_m: float = 0.005
    ik_iterations: int = 8
    cube_density_kg_m3: float = 500.0
    cube_friction: float = 1.0
    solver_iterations: int = 20
    solver_ls_iterations: int = 20
    impratio: float = 1.0
    # MuJoCo's friction cones: 1 elliptic, 0 pyramidal, -1 the solver path's default:
    # elliptic on MuJoCo C, pyramidal on mujoco-warp, where the elliptic cones' Hessian term
    # (`_update_gradient_JTCJ_dense`) took 74% of a rollout step's GPU time (H100, 16,384
    # worlds; benchmarks/kernel_profile.py), and pyramidal cones made a PICK step 2.45x
    # faster (H200, 16,384 worlds, `bench rollouts --sweep`).
    elliptic_cones: int = -1
    # MuJoCo's constraint Jacobian: 1 sparse, 0 dense, -1 MuJoCo's choice (dense up to 32
    # dofs on mujoco-warp, up to 59 on MuJoCo C; the a0509 with four cubes has 32, so dense
    # on both solver paths), for measuring the step with the other (`throughput_gpu.sh
    # steps` and `profile`).
    sparse_jacobian: int = -1
    # MuJoCo's no-slip pass after the main solver: iterations, 0 off, or -1 for the solver
    # path's default: 5 on MuJoCo C (cheap there; it stops a tower at rest creeping), off on
    # mujoco-warp, where it cost half the step (H100) and towers stand without it.
    noslip_iterations: int = -1
    # mujoco-warp only: box-box pairs through its convex (CCD) collider instead of the
    # analytic box-box one that MuJoCo C uses. Off: with CCD, a cube resting squarely on an
    # equal cube sinks into it and the two can swap places (mujoco-warp 4.0, both devices).
    box_box_ccd: bool = False
    # MuJoCo C only: a frame's later substeps step MuJoCo's own data, the state taken back
    # once a frame (`WorldSolvers.step`: the frame 2.8 times as fast on the CPU); False: every
    # substep through SolverMuJoCo.step, which rounds the state to float32 between them.
    substeps_on_mujoco_data: bool = True
    # mujoco-warp only: its deterministic mode (DeterminismType.ALL). In mujoco-warp 4.0 that
    # makes its floating-point atomic reductions order-invariant; the contact and constraint
    # row sorting it also names are not implemented there yet, so whether a GPU then gives
    # the same result from run to run is for a measurement to say. MuJoCo C is deterministic.
    deterministic: bool = False
    # Newton's default contact gap is 0.1 m: every shape pair closer than that is a contact
    # and a constraint row in every step, though inactive. At the 4 ms step nothing here moves
    # more than about 1 cm a step, so 1 cm of gap keeps every contact that can close.
    contact_gap_m: float = 0.01
    contact_count_max: int = 128  # per world (mujoco-warp nconmax)
    # Per world (mujoco-warp njmax). 256 took under 1% off a PICK's step (H200, 16,384
    # worlds), and goal3 rollouts overflowed it (mujoco-warp drops the rows past njmax):
    # bench rows report the most rows a world used and how many worlds wanted more.
    constraint_count_max: int = 512
    status_check_frames: int = 1  # CPU; on CUDA at least 10 (host sync breaks the graph flow)
    cuda_graph: bool = True  # capture each frame in a CUDA graph on CUDA devices
    # 1: the executor decides for the worlds whose action ended while every world steps
    # on through the next status period, and its commands take effect at the end of that
    # period (one period after the observation they were decided on, whatever the host
    # took): the host's observing, checking and planning then overlap the device's
    # stepping. 0: the worlds wait for the host. -1: 1 on CUDA (where the steps run
    # asynchronously), 0 on the CPU.
    decide_while_stepping: int = -1
    # 1: deciding while stepping, a world whose observed state needs a planner call holds
    # still while the call runs in a worker process, and the others step on: the host
    # waits for the round's calls only while the device is still stepping the period, and a
    # call that outlasts it is taken up at a later look of its world. A rollout's timeline
    # then depends on how long its calls took. 0: every round waits for its calls. -1: on
    # wherever the executor decides while stepping (on CUDA unless that is set otherwise).
    plan_while_stepping: int = -1
    # The robot: a shipped robot's name or the path of a robot table (batchlfd.execute.sim.robot).
    robot: str = "a0509"

    def __post_init__(self) -> None:
        # The phase machine divides by these: a zero would stall a phase, not fail it.
        positive = ("dt_s", "approach_s", "descend_s", "close_s", "lift_s", "move_s", "place_s",
                    "open_s", "retract_s", "approach_height_m")  # fmt: skip
        for name in positive:
            if not getattr(self, name) > 0:
                raise SimError(f"SimConfig.{name} must be positive, got {getattr(self, name)}")
        if not self.substeps >= 1:
            raise SimError(f"SimConfig.substeps must be at least 1, got {self.substeps}")
        if not self.approach_height_m > self.grasp_depth_m:
            raise SimError(
                f"SimConfig.approach_height_m ({self.approach_height_m}) must be above "
                f"grasp_depth_m ({self.grasp_depth_m}): Descend goes down from one to the other"
            )

    @property
    def frame_dt_s(self) -> float:
        return self.dt_s * self.substeps

    def status_read_frames(self, cuda: bool) -> int:
        """Control frames between the skill status reads of a run (on CUDA at least 10,
        since each read is a host sync). An action's end is seen at the first read after
        it, so this decides a rollout's timeline."""
        return max(self.status_check_frames, 10) if cuda else self.status_check_frames

    def decides_while_stepping(self, cuda: bool) -> bool:
        """`decide_while_stepping`, where -1 is on CUDA only."""
        on = self.decide_while_stepping
        return cuda if on < 0 else bool(on)

    def plans_while_stepping(self, cuda: bool) -> bool:
        """`plan_while_stepping`, where -1 follows `decides_while_stepping`; never without it."""
        on = self.plan_while_stepping
        return self.decides_while_stepping(cuda) and (on < 0 or bool(on))

    @classmethod
    def with_step(cls, dt_s: float, **changes) -> "SimConfig":
        """The default config with physics step `dt_s`, keeping its control frame (the
        phase machine and IK run once per frame): substeps = frame / dt_s, which must be
        a whole number."""
        frame = cls().frame_dt_s
        if dt_s > 0 and frame / dt_s > MAX_SUBSTEPS:
            raise SimError(
                f"physics step {dt_s * 1e3:g} ms is too short: at most {MAX_SUBSTEPS} steps per "
                f"{frame * 1e3:g} ms control frame (at least {frame / MAX_SUBSTEPS * 1e3:g} ms)"
            )
        substeps = round(frame / dt_s) if dt_s > 0 else 0
        if substeps < 1 or abs(substeps * dt_s - frame) > 1e-9:
            raise SimError(
                f"physics step {dt_s * 1e3:g} ms must divide the {frame * 1e3:g} ms control frame"
            )
        return cls(dt_s=dt_s, substeps=substeps, **changes)
