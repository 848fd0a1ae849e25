"""One statistics batch from parameters: the goals, each in both modes, on one set of
simulated worlds in this process, returned as the results JSON ``batchlfd stats --out``
writes (README, "Statistics results"). No UI and no argument parsing here: the TUI calls
:func:`run_batch` in a worker thread and hears of its progress through callbacks.

A callback may stop the batch by raising :class:`BatchCancelled`: the (goal, mode) runs that
finished are kept, the results say ``"interrupted": true`` and name the goals left
unfinished (``unfinished_goals``, as ``stats`` does on Ctrl-C).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

from batchlfd.errors import BatchLfdError
from batchlfd.execute.execution import REPLAN_BUDGET
from batchlfd.execute.stats import ModeResult, run_goal
from batchlfd.learn.learning import ActionSchema
from batchlfd.scene import Scenario

MODES = ("open-loop", "error-handling")


class BatchError(BatchLfdError, ValueError):
    """Batch parameters the simulation cannot use (names the parameter and the problem)."""


class BatchCancelled(BatchLfdError):
    """Raised by a progress callback to stop the batch; the finished runs are kept."""


@dataclass(frozen=True)
class BatchParameters:
    """What ``stats`` takes from its options. ``perturb`` is a preset of the scenario or
    ``name=rate[:magnitude],...``; ``batch``: worlds simulated at once (None: all ``worlds``)."""

    goals: tuple[str, ...]
    worlds: int
    perturb: str = "default"
    seed: int = 0
    device: str = "cpu"
    planner: str = "pyperplan"
    max_replans: int = 5
    start_jitter_m: float = 0.0
    dt_ms: float = 2.0
    batch: int | None = None
    planner_timeout_s: float = 60.0
    extra: dict = field(default_factory=dict)  # more top-level keys of the results JSON

    @property
    def slots(self) -> int:
        return min(self.batch or self.worlds, self.worlds)


def perturbation_spec(text: str, scenario: Scenario, label: str = "perturbations"):
    """The PerturbationSpec of a preset name of ``scenario`` or of ``name=rate[:magnitude],...``;
    a BatchError starting with `label` otherwise."""
    from batchlfd.execute.sim.perturbations import PerturbationSpec

    preset = scenario.perturbation_presets.get(text)
    if preset is None and "=" not in text:
        known = ", ".join(scenario.perturbation_presets) or "none"
        raise BatchError(
            f"{label}: {text!r} is neither a preset of {scenario.name} ({known}) "
            "nor name=rate[:magnitude],..."
        )
    try:
        return PerturbationSpec.parse(preset if preset is not None else text)
    except ValueError as exc:
        raise BatchError(f"{label}: {exc}") from None


def available_devices() -> list[str]:
    """``cpu``, then every CUDA device Warp finds (``cuda:0``, ...)."""
    import warp as wp

    wp.init()
    return ["cpu", *(str(d) for d in wp.get_cuda_devices())]


def check_parameters(params: BatchParameters, scenario: Scenario) -> None:
    """Raise BatchError for the first parameter that cannot run, before any work."""
    from batchlfd.plan.solve import PLANNERS

    if not params.goals:
        raise BatchError("goals: choose at least one goal")
    for g in params.goals:
        if g not in scenario.goals:
            raise BatchError(f"goals: unknown goal {g!r} (known: {', '.join(scenario.goals)})")
    for name, value in (("worlds", params.worlds), ("batch", params.batch)):
        if value is not None and value < 1:
            raise BatchError(f"{name} must be at least 1, got {value}")
    if params.seed < 0:
        raise BatchError(f"seed must be 0 or more, got {params.seed}")
    if params.planner not in PLANNERS:
        raise BatchError(f"planner: unknown {params.planner!r} (choose from {', '.join(PLANNERS)})")
    perturbation_spec(params.perturb, scenario)


def results_json(
    params: BatchParameters,
    scenario: Scenario,
    device: str,
    per_goal: dict[str, dict[str, ModeResult]],
    unfinished: Sequence[str] = (),
    with_worlds: bool = True,
    events: str = "failed",
    slots: int | None = None,
) -> dict:
    """The results in the shape of ``stats --out``; ``unfinished`` names the goals a
    cancellation or an interrupt left incomplete; `with_worlds` and `events` as in
    `ModeResult.to_json`; `slots`, the worlds simulated at once, if not `params.slots`."""
    interrupted = {"interrupted": True, "unfinished_goals": list(unfinished)} if unfinished else {}
    return {
        "scenario": scenario.name,
        "robot": robot_json(scenario),
        "worlds": params.worlds,
        "batch": params.slots if slots is None else slots,
        "perturb": params.perturb,
        "seed": params.seed,
        "device": device,
        "max_replans": params.max_replans,
        "replan_budget": REPLAN_BUDGET,
        "start_jitter_m": params.start_jitter_m,
        "dt_ms": params.dt_ms,
        "goals": {
            g: {m: r.to_json(with_worlds, events=events) for m, r in modes.items()}
            for g, modes in per_goal.items()
        },
        **params.extra,
        **interrupted,
    }


def robot_json(scenario: Scenario) -> dict:
    """Which robot ran: its name, model, robot table and description file."""
    from batchlfd.robots import load_robot

    spec = load_robot(scenario.robot.description)
    return {"name": spec.name, "model": spec.model, "table": spec.path,
            "description": spec.description}  # fmt: skip


# progress(goal, mode, done, total): rollouts of (goal, mode) stopped so far, of total.
Progress = Callable[[str, str, int, int], None]
# finished(goal, mode, result): a (goal, mode) run is complete.
Finished = Callable[[str, str, ModeResult], None]


def run_batch(
    params: BatchParameters,
    scenario: Scenario,
    schemas: Sequence[ActionSchema],
    progress: Progress | None = None,
    finished: Finished | None = None,
) -> dict:
    """Run every goal of ``params`` in both modes, one (goal, mode) after another on one
    set of ``params.slots`` worlds, with one plan cache, as ``stats`` without ``--ray``
    does; returns the results JSON (:func:`results_json`). ``progress`` is called as
    rollouts stop and ``finished`` as each (goal, mode) completes; either may raise
    BatchCancelled, which ends the batch with the finished runs. Raises BatchError for bad
    parameters and DeviceError for a device that is not there."""
    from batchlfd.execute.sim.worlds import ArmWorlds, SimConfig, SimError
    from batchlfd.kernels.evaluator import resolve_device
    from batchlfd.learn.domain import build_domain
    from batchlfd.plan.planner import Planner

    check_parameters(params, scenario)
    spec = perturbation_spec(params.perturb, scenario)
    device = resolve_device(params.device)
    try:
        config = SimConfig.with_step(params.dt_ms / 1e3, robot=scenario.robot.description)
    except SimError as exc:
        raise BatchError(f"dt_ms: {exc}") from None
    if not schemas:
        raise BatchError("no learned actions to execute (a domain without its actions.json?)")
    planner = Planner(
        build_domain(list(schemas)), scenario.cube_names, params.planner, params.planner_timeout_s
    )
    per_goal: dict[str, dict[str, ModeResult]] = {}
    report = (lambda g, m, done, total, _ex=None: progress(g, m, done, total)) if progress else None
    try:
        planner.start_workers(params.slots)  # while the simulation is built
        sim = ArmWorlds(scenario.edges_m, params.slots, device=device, config=config)
        for goal in params.goals:
            for mode in MODES:
                res = run_goal(
                    scenario, goal, schemas, params.worlds, spec, params.seed, device,
                    params.max_replans, planner, sim_worlds=sim, progress=report,
                    jitter_m=params.start_jitter_m, batch=params.slots, modes=(mode,),
                )[mode]  # fmt: skip
                per_goal.setdefault(goal, {})[mode] = res
                if finished is not None:
                    finished(goal, mode, res)
    except BatchCancelled:
        pass
    finally:
        planner.close()
    unfinished = [g for g in params.goals if len(per_goal.get(g, {})) < len(MODES)]
    return results_json(params, scenario, device, per_goal, unfinished)
