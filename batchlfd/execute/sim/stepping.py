"""The control frame of `ArmWorlds` (batchlfd.execute.sim.worlds) and the loop over it.

A frame is the phase machine kernel (`batchlfd.kernels.skills`), `ik_iterations` IK
iterations to joint targets, and `substeps` physics steps (`batchlfd.execute.sim.solvers`);
on CUDA it is captured once as a CUDA graph and replayed.
"""

import time
from collections.abc import Callable

import numpy as np
import warp as wp

from batchlfd.execute.sim.config import SimError
from batchlfd.execute.sim.solvers import step_substeps
from batchlfd.kernels import arm_state, skills
from batchlfd.kernels.skills import SkillStatus


class FrameStepping:
    """Base class of `ArmWorlds` that runs its control frames, over the state, controller
    arrays and solvers `ArmWorlds.__init__` sets up (not usable alone)."""

    _status_origin = 0  # the step count the status-read grid is counted from

    @property
    def status_period_steps(self) -> int:
        """Physics steps between the skill status reads of `run` (`status_check_frames`
        frames; on CUDA at least 10, since each read is a host sync)."""
        return self.config.status_read_frames(self.is_cuda) * self.config.substeps

    def start_status_grid(self) -> int:
        """From now on `run` reads the skill status only at step counts a whole number of
        `status_period_steps` from the current one (and at the end of each call); returns
        that period. An executor that starts every call on this grid, with a step count
        that is a multiple of the period, sees each world's action end at the first grid
        step after it, whatever the other worlds do: a rollout's timeline then does not
        depend on its neighbours even when the status is read only every few frames."""
        self._status_origin = self.step_count
        return self.status_period_steps

    def run(
        self,
        max_steps: int,
        until: str = "all",
        on_frame: Callable[[], None] | None = None,
    ) -> np.ndarray:
        """Step physics for at most `max_steps` physics steps (whole frames), until no world
        is RUNNING (`until="all"`) or until at least one of the worlds RUNNING at the call
        has stopped (`until="any"`, for executors that start each world's next skill as
        soon as its last one ends), or for all of them (`until="steps"`); returns (W,)
        int32 SkillStatus values. The status is read on the grid of `start_status_grid`
        and after the last frame. `on_frame` is called after each control frame (pose
        recording)."""
        if max_steps < 1:
            raise SimError(f"max_steps must be >= 1, got {max_steps}")
        if until not in ("all", "any", "steps"):
            raise SimError(f"until must be 'all', 'any' or 'steps', got {until!r}")
        if until == "steps":
            self.advance(max_steps, on_frame)
            return self.read_status()
        self._push_to_solver()
        substeps = self.config.substeps
        frames = -(-max_steps // substeps)
        period = self.status_period_steps
        running = self.skill_status.numpy() == SkillStatus.RUNNING
        for f in range(frames):
            self._frame()
            self.step_count += substeps
            if on_frame is not None:
                on_frame()
            on_grid = (self.step_count - self._status_origin) % period == 0
            if on_grid or f == frames - 1:
                still = self.skill_status.numpy()[running] == SkillStatus.RUNNING
                if not still.any() or (until == "any" and not still.all()):
                    break
        return self.read_status()

    @property
    def decides_while_stepping(self) -> bool:
        """Whether an executor decides for the worlds whose action ended while the worlds
        step on (`SimConfig.decide_while_stepping`; on CUDA unless set)."""
        return self.config.decides_while_stepping(self.is_cuda)

    @property
    def plans_while_stepping(self) -> bool:
        """Whether an executor deciding while the worlds step lets a world wait on its planner
        call while the others step on (`SimConfig.plan_while_stepping`)."""
        return self.config.plans_while_stepping(self.is_cuda)

    def stepped(self) -> bool:
        """Whether the steps queued by the last `advance` have run (always, off CUDA, where
        `advance` runs them before it returns)."""
        event = getattr(self, "_advanced", None)
        return event is None or event.is_complete

    def advance(self, max_steps: int, on_frame: Callable[[], None] | None = None) -> None:
        """Queue `max_steps` physics steps (whole frames) and return without waiting for
        them: on CUDA the host goes on while the device steps, and the next read of the
        device (`read_status`, `observe`) waits for them. Commands given meanwhile take
        effect after these steps."""
        if max_steps < 1:
            raise SimError(f"max_steps must be >= 1, got {max_steps}")
        self._push_to_solver()
        substeps = self.config.substeps
        for _ in range(-(-max_steps // substeps)):
            self._frame()
            self.step_count += substeps
            if on_frame is not None:
                on_frame()
        if self.is_cuda:
            stream = wp.get_stream(self.device)
            self._advanced = stream.record_event(getattr(self, "_advanced", None))

    def read_status(self) -> np.ndarray:
        """(W,) int32 SkillStatus values, once every queued step and command has run."""
        return self.skill_status.numpy().copy()

    def _frame(self) -> None:
        if self.is_cuda and self.config.cuda_graph:
            if self._graph is None:
                with wp.ScopedCapture(device=self.device) as capture:
                    self._control_and_physics()
                self._graph = capture.graph
            wp.capture_launch(self._graph)
        else:
            self._control_and_physics()

    def profile_frame(self, frames: int = 10) -> dict[str, float]:
        """Seconds per frame of each part of the step loop, timed one part at a time with a
        device synchronisation around each (no CUDA graph): "skills" (phase machine),
        "ik" (`ik_iterations` LM iterations + joint targets), "physics" (`substeps` solver
        steps). The state advances as in `run`."""
        self._push_to_solver()
        parts = {"skills": self._control, "ik": self._ik, "physics": self._physics_all}
        total = dict.fromkeys(parts, 0.0)
        for _ in range(frames):
            for name, part in parts.items():
                wp.synchronize_device(self.device)
                t0 = time.perf_counter()
                part()
                wp.synchronize_device(self.device)
                total[name] += time.perf_counter() - t0
            self.step_count += self.config.substeps
        return {name: t / frames for name, t in total.items()}

    def _control_and_physics(self) -> None:
        self._control()
        self._ik()
        self._physics_all()

    def _control(self) -> None:
        d = self.device
        wp.launch(
            skills.skill_step_kernel,
            dim=self.world_count,
            inputs=[
                self.params, self.bodies_per_world, self.layout.hand_body, self.tcp_xform,
                self.cube_body_start, self.cube_count, self.cube_edges, self.state_0.body_q,
                self.skill_kind, self.cube_a, self.cube_b, self.place_xy, self.fault,
                self.place_offset_m, self.ik_joint_q,
            ],
            outputs=[
                self.skill_status, self.phase, self.phase_time, self.start_pos, self.start_rot,
                self.grasp_offset, self.tcp_target, self.rot_target, self.finger_target,
            ],
            device=d,
        )  # fmt: skip

    def _ik(self) -> None:
        d = self.device
        self.ik_solver.step(self.ik_joint_q, self.ik_joint_q, iterations=self.config.ik_iterations)
        wp.launch(
            arm_state.write_joint_targets_kernel,
            dim=(self.world_count, self.layout.coord_count),
            inputs=[
                self.coords_per_world,
                self.layout.arm_coord_count,
                self.velocity_limit,
                self.config.frame_dt_s,
                self.ik_joint_q,
                self.finger_target,
            ],
            outputs=[self.control.joint_target_q],
            device=d,
        )

    def _physics_all(self) -> None:
        c = self.config
        if self.solver is not None:
            step_substeps(self.solver, self.state_0, self.state_1, self.control, c.substeps, c.dt_s)
        else:
            self._world_solvers.step(self.state_0, self.control, c.substeps, c.dt_s)

    def _push_to_solver(self) -> None:
        if not self._dirty:
            return
        if self._world_solvers is not None:
            # MuJoCo C silently resets a world whose state is not finite, which would hide the
            # fault from `observe().finite`; such worlds are not stepped until `reset`.
            self._world_solvers.push(self.state_0, frozen=~self.observe().finite)
        self._dirty = False
