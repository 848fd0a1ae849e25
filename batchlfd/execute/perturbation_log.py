"""What the perturbations did, as events in the worlds' logs (docs/results.md): the controller
faults drawn for each action as it starts, the cubes moved between actions, and observation
noise when the monitor decided on a wrong state."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from batchlfd.execute.monitor import View, merge_views, state_difference


def xyz(p) -> list[float]:
    return [round(float(v), 3) for v in p]


class PerturbationLog:
    """Logs a `Perturber`'s doings for a `BatchExecutor`: `log_of(w)` is the log of the
    rollout world w runs."""

    def __init__(self, perturber, worlds, cube_names, log_of: Callable) -> None:
        self.perturber = perturber
        self.worlds = worlds
        self.cube_names = tuple(cube_names)
        self._log = log_of

    def action_faults(self, worlds: np.ndarray, s) -> None:
        """The grasp failures, drops and placement errors just drawn for the actions that
        start in `worlds` (`s`: the executor's Slots), as perturbation events, completed with
        where the cube went when the action ends."""
        spec = self.perturber.spec
        if spec.grasp_failure[0] <= 0 and spec.drop[0] <= 0 and spec.placement_error[0] <= 0:
            return
        from batchlfd.kernels.skills import Fault

        fault = self.worlds.fault.numpy()
        offset = self.worlds.place_offset_m.numpy()
        for w in worlds:
            step = s.plans[w][s.step[w]]
            base = {"action": step.text(), "cube": step.args[0]}
            if fault[w] & int(Fault.GRASP):
                s.armed[w].append(
                    self._log(w).add("perturbation", perturbation="grasp_failure", **base)
                )
            if fault[w] & int(Fault.DROP):
                s.armed[w].append(self._log(w).add("perturbation", perturbation="drop", **base))
            size = float(np.hypot(*offset[w]))
            if size > 0:
                s.armed[w].append(self._log(w).add(
                    "perturbation", perturbation="placement_error", **base,
                    magnitude_m=round(size, 4), offset_m=xyz(offset[w])))  # fmt: skip

    def between_actions(self, ended, view: View, observe: Callable) -> View:
        """Let the perturbations move cubes in the worlds `ended` (indices) whose action just
        ended, log each move, and return `view` with the moved worlds observed again."""
        acted = np.zeros(self.worlds.world_count, bool)
        acted[ended] = True
        displaced, pushed = self.perturber.between_actions(acted, view.true.held)
        moved = np.flatnonzero(acted & ((displaced >= 0) | (pushed >= 0)))
        if not len(moved):
            return view
        after = observe(moved)
        for w in moved:
            cube = int(displaced[w] if displaced[w] >= 0 else pushed[w])
            kind = "displace" if displaced[w] >= 0 else "out_of_reach"
            before, to = view.true.cube_pos_m[w, cube], after.true.cube_pos_m[w, cube]
            self._log(w).add("perturbation", perturbation=kind, cube=self.cube_names[cube],
                             magnitude_m=round(float(np.linalg.norm(to - before)), 4),
                             **{"from": xyz(before), "to": xyz(to)})  # fmt: skip
        return merge_views(view, after, moved)

    def observation_noise(self, used: list[int], view: View, true: list) -> None:
        """A decision on a noisy observation whose symbolic state differs from the true one
        is logged as the observation noise firing: the atoms it got wrong and its size (`true`:
        the true states, by world)."""
        for w in used:
            if view.states[w] != true[w]:
                err = np.linalg.norm(view.seen.cube_pos_m[w] - view.true.cube_pos_m[w], axis=1)
                self._log(w).add("perturbation", perturbation="observation_noise",
                                 cube=self.cube_names[int(np.argmax(err))],
                                 magnitude_m=round(float(err.max()), 4),
                                 wrong=state_difference(view.states[w], true[w]))  # fmt: skip
