"""The physics solvers of `ArmWorlds` (`solver=`), and how each steps the batched state.

    "mujoco_warp"  SolverMuJoCo on mujoco-warp, all worlds in one batched step
                   (`batched_solver`). On CUDA the frame (phase kernel + IK + `substeps`
                   physics steps) is captured in one CUDA graph. This is "auto" on CUDA.
    "mujoco_cpu"   MuJoCo C (`use_mujoco_cpu=True`): MuJoCo C only simulates a one-world
                   model, so each world gets its own SolverMuJoCo over a shared one-world
                   model (`WorldSolvers`); their states are copied to/from the batched
                   state every frame, so kernels (phase machine, IK, predicates,
                   perturbations) still see one batched state. This is "auto" on CPU.

Measured on a 2-core CPU (Warp CPU device, kernels compiled, 4 cubes, dt 2 ms, 10
substeps, 8 IK iterations per frame, during a PICK), ms per physics step of the whole
batch including phase kernel and IK:
    worlds          1      4      16
    mujoco_cpu     1.9    5.2    20.5   (~530-780 world-steps/s)
    mujoco_warp   17.1   22.4    29.8   (~60-540 world-steps/s)
so "auto" on CPU is mujoco_cpu; past ~16 worlds the two converge and the GPU is the
place for large batches. (That was before MuJoCo C stepped a frame's later substeps on its
own data, which made its frame 2.83 times as fast: `benchmarks/mujoco_c_frame.py`.) With the phase durations of that time one skill took ~1400-1450
physics steps (2.8-2.9 s simulated); with today's phases a Pick takes about 3.1 s, a Stack 2.1 s.
"""

from collections.abc import Sequence

import mujoco
import mujoco_warp as mjw
import newton
import numpy as np
import warp as wp

from batchlfd.execute.sim.config import SimConfig


def solver_options(config: SimConfig, elliptic_cones: bool) -> dict:
    """SolverMuJoCo arguments shared by both solver paths."""
    jacobian = {1: "sparse", 0: "dense"}.get(config.sparse_jacobian, "auto")
    return {
        "jacobian": jacobian,
        "solver": "newton",
        "integrator": "implicitfast",
        "cone": "elliptic" if elliptic_cones else "pyramidal",
        "impratio": config.impratio,
        "iterations": config.solver_iterations,
        "ls_iterations": config.solver_ls_iterations,
    }


def set_noslip(solver: newton.solvers.SolverMuJoCo, iterations: int) -> None:
    """Turn on MuJoCo's no-slip pass with `iterations` (nothing for 0)."""
    # Newton 1.8 has no argument for it; both MuJoCo models read it at every step.
    if iterations <= 0:
        return
    for model in (getattr(solver, "mj_model", None), getattr(solver, "mjw_model", None)):
        if model is not None:
            model.opt.noslip_iterations = iterations


def batched_solver(
    model: newton.Model, config: SimConfig, elliptic_cones: bool, noslip_iterations: int
) -> newton.solvers.SolverMuJoCo:
    """One mujoco-warp solver stepping every world of `model`."""
    solver = newton.solvers.SolverMuJoCo(
        model,
        nconmax=config.contact_count_max,
        njmax=config.constraint_count_max,
        **solver_options(config, elliptic_cones),
    )
    set_noslip(solver, noslip_iterations)
    if not config.box_box_ccd:
        # Read by mujoco-warp's collision driver at each call (so also at graph capture).
        solver.mjw_model.opt.disableflags |= int(mjw.DisableBit.NATIVECCD)
    if config.deterministic:
        # Read when each step picks its kernels (so also at graph capture).
        solver.mjw_model.opt.deterministic = int(mjw.DeterminismType.ALL)
    return solver


def step_substeps(
    solver, s0: newton.State, s1: newton.State, control: newton.Control, substeps: int, dt_s: float
) -> None:
    """`substeps` physics steps of `dt_s` [s] from `s0`, ending in `s0` (`s1` is scratch)."""
    a, b = s0, s1
    for _ in range(substeps):
        solver.step(a, b, control, None, dt_s)
        a, b = b, a
    if a is not s0:
        for name in ("joint_q", "joint_qd", "body_q", "body_qd"):
            wp.copy(getattr(s0, name), getattr(s1, name))


class WorldSolvers(Sequence):
    """One MuJoCo C solver per world over a shared one-world model, each with its own two
    states and control; a sequence of the solvers, world by world.

    The batched state's world i is copied in (`push`) before stepping and back out after
    each step (`step`). Counts per world are those of the batched model.
    """

    def __init__(
        self,
        template: newton.ModelBuilder,
        world_count: int,
        device: str,
        options: dict,
        noslip_iterations: int,
        coords_per_world: int,
        dofs_per_world: int,
        bodies_per_world: int,
        substeps_on_mujoco_data: bool = True,
    ):
        self.model = template.finalize(device=device)
        self.substeps_on_mujoco_data = substeps_on_mujoco_data
        self.coords_per_world = coords_per_world
        self.dofs_per_world = dofs_per_world
        self.bodies_per_world = bodies_per_world
        self.solvers = []
        self.states = []
        self.controls = []
        for _ in range(world_count):
            self.solvers.append(
                newton.solvers.SolverMuJoCo(self.model, use_mujoco_cpu=True, **options)
            )
            set_noslip(self.solvers[-1], noslip_iterations)
            self.states.append((self.model.state(), self.model.state()))
            self.controls.append(self.model.control())
        self.frozen = np.zeros(world_count, dtype=bool)

    def __len__(self) -> int:
        return len(self.solvers)

    def __getitem__(self, i):
        return self.solvers[i]

    def reset(self, worlds: np.ndarray) -> None:
        """Reset the solvers of `worlds` (K,) indices to their states as pushed."""
        for i in worlds:
            self.solvers[i].reset(self.states[i][0], flags=0)

    def push(self, state: newton.State, frozen: np.ndarray) -> None:
        """Copy each world of the batched `state` into its own state; the worlds where
        `frozen` (W,) bool is set are not stepped until the next push."""
        self.frozen = frozen
        for i in range(len(self.solvers)):
            s0 = self.states[i][0]
            for name, start, count in self._slices(i):
                wp.copy(getattr(s0, name), getattr(state, name), 0, start, count)

    def step(
        self, state: newton.State, control: newton.Control, substeps: int, dt_s: float
    ) -> None:
        """Step every unfrozen world with its joint targets from the batched `control`, then
        copy every world back into the batched `state`.

        A world's `substeps` steps (`SimConfig.substeps_on_mujoco_data`): one SolverMuJoCo
        step, which takes the world's state and joint targets into MuJoCo's data, then the
        others on MuJoCo's data alone (its float64 state, the targets held), and the state
        taken back once. SolverMuJoCo's step takes the state in and out through float32
        arrays and about a dozen Warp launches each time: on the CPU that was 65% of a
        practice run's time and MuJoCo's own step 27% (`refine` on `harsh`'s stops,
        sampled; `benchmarks/sample_stacks.py`). Where a kinematic weld is active (none
        here: Newton adds them inactive), SolverMuJoCo re-centres it before every step, so
        such a world takes every step through it."""
        cpw = self.coords_per_world
        for i, solver in enumerate(self.solvers):
            if self.frozen[i]:
                continue
            s0, s1 = self.states[i]
            ctrl = self.controls[i]
            wp.copy(ctrl.joint_target_q, control.joint_target_q, 0, i * cpw, cpw)
            if not self.substeps_on_mujoco_data or substeps == 1 or solver.mj_data.eq_active.any():
                step_substeps(solver, s0, s1, ctrl, substeps, dt_s)
                continue
            solver.step(s0, s1, ctrl, None, dt_s)
            for _ in range(substeps - 1):
                mujoco.mj_step(solver.mj_model, solver.mj_data)
            # Newton 1.8 has no public call that only reads MuJoCo's data into a state.
            solver._update_newton_state(solver.model, s0, solver.mj_data, state_prev=s1)
        for i in range(len(self.solvers)):
            s0 = self.states[i][0]
            for name, start, count in self._slices(i):
                wp.copy(getattr(state, name), getattr(s0, name), start, 0, count)

    def _slices(self, i: int):
        return (
            ("joint_q", i * self.coords_per_world, self.coords_per_world),
            ("joint_qd", i * self.dofs_per_world, self.dofs_per_world),
            ("body_q", i * self.bodies_per_world, self.bodies_per_world),
            ("body_qd", i * self.bodies_per_world, self.bodies_per_world),
        )
