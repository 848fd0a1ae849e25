"""Perturbations injected into the simulated worlds, each with a rate and a magnitude.

    grasp_failure      rate per PICK/UNSTACK: the fingers reopen right after closing, so the
                       cube slips out (magnitude unused).
    drop               rate per STACK/RELEASE: the gripper opens halfway through the move
                       (magnitude unused).
    placement_error    rate per STACK/RELEASE: the place target is offset by `magnitude`
                       metres in a random horizontal direction (a stacked cube may fall).
    displace           rate per action: between actions someone slides a random cube (not
                       the held one) by `magnitude` metres.
    out_of_reach       rate per action: a random cube is moved to `0.9 m + magnitude` from
                       the robot base (beyond the arm's 0.9 m reach).
    observation_noise  rate per observation: Gaussian noise of std `magnitude` metres on
                       the observed cube positions (a copy; the simulation is untouched).

Everything is seeded per world and per action (`batchlfd.kernels.perturb`): the same seed
and the same sequence of calls give the same run.
"""

from dataclasses import dataclass, fields, replace

import numpy as np
import warp as wp

from batchlfd.execute.sim.worlds import ArmWorlds, Observation, world_indices
from batchlfd.kernels import perturb

REACH_M = 0.9


# A perturbation moves a cube by at most this (m): farther is off the table.
MAX_MAGNITUDE_M = 1.0


@dataclass(frozen=True)
class PerturbationSpec:
    """(rate in [0, 1], magnitude >= 0 [m]) per perturbation; see the module docstring."""

    grasp_failure: tuple[float, float] = (0.0, 0.0)
    drop: tuple[float, float] = (0.0, 0.0)
    placement_error: tuple[float, float] = (0.0, 0.02)
    displace: tuple[float, float] = (0.0, 0.05)
    out_of_reach: tuple[float, float] = (0.0, 0.05)
    observation_noise: tuple[float, float] = (0.0, 0.002)

    def __post_init__(self):
        for f in fields(self):
            rate, magnitude = getattr(self, f.name)
            if not 0.0 <= rate <= 1.0:
                raise ValueError(f"perturbation {f.name!r}: rate {rate} is outside [0, 1]")
            if not 0.0 <= magnitude <= MAX_MAGNITUDE_M:
                raise ValueError(
                    f"perturbation {f.name!r}: magnitude {magnitude} m is outside "
                    f"[0, {MAX_MAGNITUDE_M:g}] m"
                )

    @classmethod
    def names(cls) -> tuple[str, ...]:
        return tuple(f.name for f in fields(cls))

    @classmethod
    def from_mapping(cls, values: dict) -> "PerturbationSpec":
        """From {name: rate} or {name: (rate, magnitude)} (e.g. a scenario file table)."""
        spec = cls()
        changes = {}
        for name, value in values.items():
            if name not in cls.names():
                raise ValueError(f"unknown perturbation {name!r}; known: {', '.join(cls.names())}")
            if isinstance(value, int | float):
                value = (float(value), getattr(spec, name)[1])
            rate, magnitude = value
            changes[name] = (float(rate), float(magnitude))
        return replace(spec, **changes)

    @classmethod
    def parse(cls, text: str) -> "PerturbationSpec":
        """Parse `name=rate[:magnitude],...`, e.g. `drop=0.05,placement_error=0.1:0.02`."""
        values = {}
        for item in filter(None, (part.strip() for part in text.split(","))):
            name, sep, value = item.partition("=")
            name = name.strip()
            if not sep or not value.strip():
                raise ValueError(f"perturbation {item!r} is not of the form name=rate[:magnitude]")
            if name in values:
                raise ValueError(f"perturbation {name!r} is given twice")
            rate_text, _, magnitude_text = value.partition(":")
            try:
                rate = float(rate_text)
                magnitude = float(magnitude_text) if magnitude_text else None
            except ValueError:
                raise ValueError(
                    f"perturbation {item!r}: rate and magnitude must be numbers"
                ) from None
            if name not in cls.names():
                raise ValueError(f"unknown perturbation {name!r}; known: {', '.join(cls.names())}")
            values[name] = rate if magnitude is None else (rate, magnitude)
        return cls.from_mapping(values)

    def as_dict(self) -> dict[str, tuple[float, float]]:
        return {f.name: getattr(self, f.name) for f in fields(self)}


class Perturber:
    """Applies a `PerturbationSpec` to an `ArmWorlds`, seeded by `seed`.

    Per action: `before_action(kind)` before `ArmWorlds.run` (sets the faults and place
    offsets the phase machine reads), then `between_actions()` once the action is over
    (moves cubes); use `observe()` instead of `ArmWorlds.observe()` for noisy observations.
    """

    def __init__(self, worlds: ArmWorlds, spec: PerturbationSpec, seed: int = 0):
        self.worlds = worlds
        self.spec = spec
        self.seed = int(seed) & 0x3FFFFFFF
        d = worlds.device
        self._action = wp.zeros(worlds.world_count, dtype=wp.int32, device=d)
        self._observation = wp.zeros(worlds.world_count, dtype=wp.int32, device=d)
        self._moved = wp.zeros(worlds.world_count, dtype=wp.int32, device=d)
        self._held = wp.zeros(worlds.world_count, dtype=wp.int32, device=d)
        self._noisy = wp.zeros((worlds.world_count, worlds.cube_count), dtype=wp.vec3, device=d)
        # The rollout each world runs: its random streams are the rollout's, not the world's.
        self._rollout = wp.array(np.arange(worlds.world_count, dtype=np.int32), device=d)

    def restart(self, worlds: np.ndarray, rollouts: np.ndarray) -> None:
        """Worlds `worlds` (indices) start rollouts `rollouts` (ids, same length): their
        action and observation counters go back to zero and they draw from those rollouts'
        streams, so a rollout's perturbations do not depend on the world that runs it."""
        worlds = world_indices(worlds, self.worlds.world_count, "restart")
        rollouts = np.asarray(rollouts, dtype=np.int32).reshape(-1)
        if worlds.shape != rollouts.shape:
            raise ValueError(f"restart: {len(worlds)} worlds for {len(rollouts)} rollouts")
        if len(worlds) == 0:
            return
        d = self.worlds.device
        wp.launch(
            perturb.restart_streams_kernel,
            dim=len(worlds),
            inputs=[wp.array(worlds, dtype=wp.int32, device=d), wp.array(rollouts, dtype=wp.int32, device=d)],
            outputs=[self._rollout, self._action, self._observation],
            device=d,
        )

    def before_action(self, kind: np.ndarray) -> None:
        """Sample the grasp failure / drop / placement error of the action each world starts
        now (kind (W,) SkillKind; worlds with NONE keep theirs)."""
        w = self.worlds
        s = self.spec
        kind_wp = wp.array(np.asarray(kind, dtype=np.int32), dtype=wp.int32, device=w.device)
        wp.launch(
            perturb.sample_action_faults_kernel,
            dim=w.world_count,
            inputs=[self.seed, s.grasp_failure[0], s.drop[0], s.placement_error[0], s.placement_error[1],
                    self._action, self._rollout, kind_wp],
            outputs=[w.fault, w.place_offset_m],
            device=w.device,
        )  # fmt: skip

    def between_actions(
        self, acted: np.ndarray | None = None, held: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Displace / push cubes out of reach in the worlds whose action just ended (`acted`
        (W,) bool, default all), never the held cube (`held` (W,) from an observation of the
        current state; observed here when not given); returns the moved cube per world (W,)
        for each (-1 none), and advances those worlds' action counters."""
        w = self.worlds
        s = self.spec
        acted = np.ones(w.world_count, bool) if acted is None else np.asarray(acted, bool)
        if acted.shape != (w.world_count,):
            raise ValueError(f"acted must have shape ({w.world_count},), got {acted.shape}")
        acting = wp.array(acted.astype(np.int32), dtype=wp.int32, device=w.device)
        self._held.assign(w.observe().held if held is None else np.asarray(held, np.int32))
        common = [
            w.cube_count,
            w.coords_per_world,
            w.dofs_per_world,
            w.cube_coord_start,
            w.cube_dof_start,
        ]
        outputs = [self._moved, w.state.joint_q, w.state.joint_qd]
        displaced = np.full(w.world_count, -1, np.int32)
        pushed = np.full(w.world_count, -1, np.int32)
        if s.displace[0] > 0.0:
            wp.launch(
                perturb.displace_cube_kernel,
                dim=w.world_count,
                inputs=[self.seed, s.displace[0], s.displace[1], *common, self._action,
                        self._rollout, self._held, acting],
                outputs=outputs,
                device=w.device,
            )
            displaced = self._moved.numpy().copy()
        if s.out_of_reach[0] > 0.0:
            wp.launch(
                perturb.push_out_of_reach_kernel,
                dim=w.world_count,
                inputs=[self.seed, s.out_of_reach[0], REACH_M + s.out_of_reach[1], *common, w.cube_edges,
                        self._action, self._rollout, self._held, acting],
                outputs=outputs,
                device=w.device,
            )  # fmt: skip
            pushed = self._moved.numpy().copy()
        if np.any(displaced >= 0) or np.any(pushed >= 0):
            w.notify_state_changed()
        self._advance(self._action, np.flatnonzero(acted))
        return displaced, pushed

    def _advance(self, counter: wp.array, worlds: np.ndarray) -> None:
        """counter[w] += 1 for the distinct world indices `worlds`, on the device."""
        if len(worlds):
            d = self.worlds.device
            wp.launch(
                perturb.advance_counter_kernel,
                dim=len(worlds),
                inputs=[wp.array(np.asarray(worlds, np.int32), dtype=wp.int32, device=d)],
                outputs=[counter],
                device=d,
            )

    def observe(self) -> Observation:
        """`ArmWorlds.observe()` with observation noise on the cube positions."""
        return self.noisy(self.worlds.observe())

    def noisy(self, obs: Observation, which=None) -> Observation:
        """A copy of `obs` (a true observation) with observation noise on the cube positions.
        Only the worlds in `which` (indices, default all: the ones whose observation is used)
        advance their observation counters, so a rollout's noise depends on its own history."""
        rate, std = self.spec.observation_noise
        if rate <= 0.0 or std <= 0.0:
            return obs
        w = self.worlds
        clean = wp.array(obs.cube_pos_m.astype(np.float32), dtype=wp.vec3, device=w.device)
        wp.launch(
            perturb.observation_noise_kernel,
            dim=(w.world_count, w.cube_count),
            inputs=[self.seed, rate, std, self._observation, self._rollout, clean],
            outputs=[self._noisy],
            device=w.device,
        )
        which = np.arange(w.world_count) if which is None else np.unique(np.asarray(which))
        self._advance(self._observation, world_indices(which, w.world_count, "noisy"))
        return replace(obs, cube_pos_m=self._noisy.numpy().astype(np.float64))
