"""How often do plans succeed? Batch statistics with and without error handling.

For each goal, the same N worlds (same seed, same perturbations) run twice: the first plan
open-loop, then with the Fig. 3 error handling. Success rates come with 95% Wilson score
intervals.
"""

from __future__ import annotations

import math
import time
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from batchlfd.learn.learning import ActionSchema
from batchlfd.scene import Scenario

# Simulated seconds an action may run before it is judged (4,000 steps of 2 ms).
ACTION_BUDGET_S = 8.0
# Simulated seconds a dead end (no plan from the observed state) must persist before a world
# stops "unsolvable": a cube slid off a tower by a displacement is in the air for a moment
# and a knocked tower settles (H100: 4 in 10 of the unsolvable stops of 16,384 worlds saw a
# cube resting on nothing; in a 2,048-world run each such cube printed was on the table later).
SETTLE_S = 0.5


def wilson_interval(successes: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """95% Wilson score interval of a binomial proportion."""
    if n == 0:
        return (0.0, 1.0)
    p = successes / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return (max(0.0, centre - half), min(1.0, centre + half))


@dataclass
class ModeResult:
    mode: str  # "open-loop" or "error-handling"
    worlds: int  # rollouts
    successes: int
    mean_replans: float
    planner_calls: int
    cache_hits: int
    failures: dict
    wall_s: float
    world_steps: int  # physics steps summed over the rollouts, each from its start to its stop
    logs: list
    timing: dict = field(default_factory=dict)  # wall seconds by part (BatchExecutor.timing)
    slots: int = 0  # worlds simulated at once (0: one per rollout)
    slot_rollout: list = field(default_factory=list)  # the log each world ran last
    batch_steps: int = 0  # physics steps the batch took (every world stepped each of them)
    slot_steps: int = 0  # world-steps simulated: per batch, its worlds times its steps, summed
    replays: list = field(default_factory=list)  # batchlfd.execute.replay.Replay, kept ones
    # The tail's batches (`run_goal`), in order: worlds and physics steps of each.
    tail_batches: list = field(default_factory=list)

    def causes(self) -> dict[str, int]:
        """Failed rollouts by cause (`batchlfd.execute.explain`), most frequent first."""
        from batchlfd.execute.explain import explain

        return _by_count(Counter(explain(log.to_json()).kind for log in self.logs if not log.success))

    @property
    def rate(self) -> float:
        return self.successes / self.worlds if self.worlds else 0.0

    @property
    def busy_fraction(self) -> float | None:
        """Of the world-steps simulated, the share that advanced a rollout (the rest stepped
        worlds whose rollout had stopped, waiting for the batch's slowest); None if unknown."""
        return self.world_steps / self.slot_steps if self.slot_steps > 0 else None

    def to_json(self, with_worlds: bool = True, events: str = "all") -> dict:
        """The mode's statistics; `with_worlds` adds the per-world entries, each failed one
        with its cause, and with ``events="failed"`` only failed worlds keep their events
        (successful ones are summarised: a results file of 65,536 worlds stays small)."""
        from batchlfd.execute.explain import explain

        lo, hi = wilson_interval(self.successes, self.worlds)
        out = {
            "mode": self.mode,
            "worlds": self.worlds,
            "successes": self.successes,
            "success_rate": self.rate,
            "wilson95": [lo, hi],
            "mean_replans": self.mean_replans,
            "planner_calls": self.planner_calls,
            "cache_hits": self.cache_hits,
            "failures": self.failures,
            "wall_s": self.wall_s,
            "slots": self.slots or self.worlds,
            "world_steps": self.world_steps,
            "world_steps_per_s": self.world_steps / self.wall_s if self.wall_s > 0 else 0.0,
            "rollouts_per_min": 60.0 * self.worlds / self.wall_s if self.wall_s > 0 else 0.0,
            "timing_s": self.timing,
        }
        if self.busy_fraction is not None:
            out["busy_fraction"] = round(self.busy_fraction, 4)
        if self.tail_batches:
            out["tail_batches"] = self.tail_batches
        if with_worlds:
            worlds = []
            causes: Counter = Counter()
            for log in self.logs:
                entry = log.to_json(events=events == "all" or not log.success)
                if not log.success:
                    cause = explain(log.to_json())
                    entry["cause"] = cause.to_json()
                    causes[cause.kind] += 1
                worlds.append(entry)
            out["causes"] = _by_count(causes)
            out["events_kept"] = events
            out["per_world"] = worlds
        return out

    @classmethod
    def from_json(cls, data: dict, rollout_steps: Sequence[int] | None = None) -> ModeResult:
        """The result `to_json()` wrote (with its per-world logs); `rollout_steps` gives each
        log's world-steps, which the per-world JSON does not carry."""
        from batchlfd.execute.execution import WorldLog

        steps = list(rollout_steps) if rollout_steps is not None else [0] * len(data["per_world"])
        logs = [
            WorldLog(
                w["world"],
                list(w["events"]),
                w["outcome"],
                w["replans"],
                w["actions"],
                n,
                replay=w.get("replay"),
            )
            for w, n in zip(data["per_world"], steps, strict=True)
        ]
        return cls(
            mode=data["mode"], worlds=data["worlds"], successes=data["successes"],
            mean_replans=data["mean_replans"], planner_calls=data["planner_calls"],
            cache_hits=data["cache_hits"], failures=dict(data["failures"]), wall_s=data["wall_s"],
            world_steps=data["world_steps"], logs=logs, timing=dict(data["timing_s"]),
            slots=data["slots"],
        )  # fmt: skip


def _by_count(counts: Counter) -> dict[str, int]:
    """Most frequent first, ties by name."""
    return dict(sorted(counts.items(), key=lambda kv: (-kv[1], kv[0])))


def summarise(logs: Sequence) -> dict:
    """What a mode's statistics are made of, from its rollouts' logs in rollout order: the
    same logs give the same numbers however they were split into shards."""
    return {
        "worlds": len(logs),
        "successes": sum(log.success for log in logs),
        "mean_replans": float(np.mean([log.replans for log in logs])) if logs else 0.0,
        "failures": dict(Counter(log.outcome for log in logs if not log.success)),
        "world_steps": sum(int(log.steps) for log in logs),
    }


def _splitmix64(x: np.ndarray) -> np.ndarray:
    """SplitMix64's output function on uint64 arrays (wrapping arithmetic)."""
    x = x + np.uint64(0x9E3779B97F4A7C15)
    x = (x ^ (x >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    x = (x ^ (x >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return x ^ (x >> np.uint64(31))


def rollout_uniform(seed: int, rollouts: np.ndarray, count: int) -> np.ndarray:
    """(len(rollouts), count) numbers uniform in [0, 1) that depend on (seed, rollout, k)
    only: a counter-based hash, so a shard draws its own rollouts' numbers, equal to those
    the whole run draws for them."""
    key = _splitmix64(np.array([int(seed) & 0xFFFFFFFFFFFFFFFF], np.uint64))
    r = _splitmix64(key ^ np.asarray(rollouts, np.uint64).reshape(-1, 1))
    bits = _splitmix64(r + np.arange(count, dtype=np.uint64)[None, :])
    return (bits >> np.uint64(11)).astype(np.float64) * 2.0**-53


def start_poses(
    scenario: Scenario, worlds: int, jitter_m: float, seed: int, first_rollout: int = 0
) -> tuple[np.ndarray, np.ndarray]:
    """Robot-side start poses of rollouts `first_rollout` .. `first_rollout + worlds - 1`,
    optionally with an xy jitter of each tower drawn per rollout from (seed, rollout) alone
    (`rollout_uniform`), so a rollout starts alike in any shard and any batch."""
    names = scenario.cube_names
    pos = np.repeat(scenario.robot_start.positions(names)[None], worlds, axis=0)
    quat = np.repeat(scenario.robot_start.quats(names)[None], worlds, axis=0)
    if jitter_m > 0:
        towers = scenario.robot_start.stacks()
        rollouts = np.arange(first_rollout, first_rollout + worlds)
        u = rollout_uniform(seed, rollouts, 2 * len(towers)).reshape(worlds, len(towers), 2)
        for t, tower in enumerate(towers):
            idx = [names.index(c) for c in tower]
            pos[:, idx, :2] += ((2.0 * u[:, t] - 1.0) * jitter_m)[:, None, :]
    return pos, quat


def run_goal(
    scenario: Scenario,
    goal: str,
    schemas: Sequence[ActionSchema],
    worlds: int,
    spec,
    seed: int,
    device: str,
    max_replans: int,
    planner,
    sim_worlds=None,
    progress: Callable | None = None,
    jitter_m: float = 0.0,
    modes: Sequence[str] = ("open-loop", "error-handling"),
    on_event: Callable[[str, int, dict], None] | None = None,
    batch: int | None = None,
    rollouts: tuple[int, int] | None = None,
    replay=None,
    replay_every: int = 1,
    tail_worlds: int | None = None,
) -> dict:
    """Both modes (or those in `modes`) for one goal; returns {"open-loop": ModeResult,
    "error-handling": ModeResult}. `on_event(mode, rollout, event)` sees each event as it
    happens. With `rollouts=(first, stop)`, only those rollouts of the run's `worlds` run (a
    shard: their start poses and perturbations are theirs in the whole run). With `batch`
    below the shard's rollouts, only `batch` worlds are simulated at once and each one that
    stops takes the next rollout (`sim_worlds`, if given, has that many worlds).
    `progress(goal, mode, done, total, executor)` is called as rollouts stop; the
    BatchExecutor carries the live `timing` and `outcomes`. With `replay` (a
    `batchlfd.execute.replay.ReplayChoice`) the poses of the chosen rollouts are recorded
    every `replay_every` control frames (`ModeResult.replays`).

    The tail: once every rollout has begun and at most `tail_worlds` worlds are still busy
    (default `tail_limit`), those rollouts run again from their start in a batch sized to
    them, once (`ModeResult.tail_batches`); a rollout's events do not depend on its
    batch, and a batch of few worlds steps several times faster on a GPU than a large one
    with few busy. Off where events or poses are heard as they happen."""
    from batchlfd.execute.execution import BatchExecutor
    from batchlfd.execute.replay import PoseRecorder
    from batchlfd.execute.sim.perturbations import Perturber
    from batchlfd.execute.sim.worlds import ArmWorlds, SimConfig
    from batchlfd.kernels.evaluator import PredicateEvaluator
    from batchlfd.plan.problem import scenario_goal

    scenario = scenario.for_goal(goal)  # a requested demonstration's goal starts from its scene
    first, stop = (0, worlds) if rollouts is None else (int(rollouts[0]), int(rollouts[1]))
    if not 0 <= first < stop <= worlds:
        raise ValueError(f"rollouts {first}..{stop - 1} are not within the run's {worlds}")
    count = stop - first
    goal_atoms = scenario_goal(scenario, goal)
    slots = min(batch or count, count)
    sim = sim_worlds or ArmWorlds(
        scenario.edges_m, slots, device=device, config=SimConfig(robot=scenario.robot.description)
    )
    if sim.world_count != slots:
        raise ValueError(f"the simulation has {sim.world_count} worlds, expected {slots}")
    evaluator = PredicateEvaluator(scenario.edges_m, scenario.robot.base_m, device=device)
    pos, quat = start_poses(scenario, count, jitter_m, seed, first)
    results = {}
    tail = tail_limit(sim, slots) if tail_worlds is None else int(tail_worlds)
    if on_event is not None or replay is not None:
        tail = 0  # events and poses are heard as they happen: no rollout runs twice
    for mode in modes:
        eh = {"open-loop": False, "error-handling": True}[mode]
        hits0, calls0 = planner.cache.hits, planner.calls
        t0 = time.perf_counter()
        recorder = None
        if replay is not None:
            recorder = PoseRecorder(sim.world_count, sim.cube_count, sim.config.dt_s,
                                    replay_every, replay, frame_steps=sim.config.substeps)  # fmt: skip

        def executor(worlds, mode=mode, eh=eh, recorder=recorder):
            return BatchExecutor(
                worlds, planner, schemas, evaluator, Perturber(worlds, spec, seed=seed),
                error_handling=eh, max_replans=max_replans,
                steps_per_action=round(ACTION_BUDGET_S / worlds.config.dt_s),
                settle_steps=round(SETTLE_S / worlds.config.dt_s),
                on_event=(lambda w, ev, m=mode: on_event(m, w, ev)) if on_event else None,
                recorder=recorder,
            )  # fmt: skip

        report = None
        if progress:
            report = lambda done, total, ex, m=mode: progress(goal, m, done, total, ex)  # noqa: E731
        run = _run_rollouts(sim, executor, goal_atoms, pos, quat, first + np.arange(count),
                            report, tail, 0)  # fmt: skip
        wall = time.perf_counter() - t0
        results[mode] = ModeResult(
            mode=mode,
            **summarise(run.logs),
            planner_calls=planner.calls - calls0,
            cache_hits=planner.cache.hits - hits0,
            wall_s=wall,
            logs=run.logs,
            timing={k: round(v, 3) for k, v in run.timing.items()},
            slots=slots,
            slot_rollout=[int(r) for r in run.slot_rollout],
            batch_steps=run.batch_steps,
            slot_steps=run.slot_steps,
            replays=recorder.kept if recorder is not None else [],
            tail_batches=run.tail_batches,
        )
    return results


# The tail of a batch (`run_goal`): on CUDA, once at most 1/TAIL_FRACTION of its worlds are
# busy and no rollout is left to begin, the busy ones run again in a batch of their own; a
# batch below 2 * TAIL_MIN_WORLDS is not split (its step is launch-bound: H100, a PICK's step
# at 1,024 worlds took about a third of one at 16,384). A tail batch is not split again: its
# rollouts all began at its first step, so a split would run each of them again for as many
# steps as the batch has run, and between batches of 1/8 of the worlds the step does not get
# cheap enough to pay for that. Measured on an H200 (goal3, 16,384 worlds refilled to 65,536
# rollouts): the 2,041-world tail batch stepped in 1.28 ms, its own tail of 251 worlds in
# 0.87 ms; those 251 ran again for 35,200 steps (30.6 s) where 13,900 more steps of the
# 2,041-world batch (17.8 s) would have ended them. With one tail batch, the same run's tail
# (2,044 worlds, 35,200 steps) simulated for 44.6 s against 58.0 s (BENCHMARKS.md, "Rollouts").
TAIL_FRACTION = 8
TAIL_MIN_WORLDS = 512


def tail_limit(sim, slots: int) -> int:
    """Busy worlds at which a batch of `slots` hands its last rollouts to a smaller one (0:
    never): CUDA batches of at least 2 * TAIL_MIN_WORLDS."""
    if not getattr(sim, "is_cuda", False) or slots < 2 * TAIL_MIN_WORLDS:
        return 0
    return slots // TAIL_FRACTION


@dataclass
class _Run:
    logs: list
    timing: dict
    slot_rollout: np.ndarray
    batches: list  # {"worlds", "steps"} of each batch, the first one first, then its tail's

    @property
    def batch_steps(self) -> int:
        return sum(b["steps"] for b in self.batches)

    @property
    def slot_steps(self) -> int:
        return sum(b["worlds"] * b["steps"] for b in self.batches)

    @property
    def tail_batches(self) -> list:
        return self.batches[1:]


def _run_rollouts(sim, executor, goal_atoms, pos, quat, ids, report, tail: int, done0: int) -> _Run:
    """Rollouts `ids` (their start poses `pos`, `quat`) on `sim`, refilled; the last ones
    that are still busy at `tail` busy worlds run again in a batch of their own (`run_goal`).
    `report(done, total, executor)` hears of stopped rollouts, `done0` already counted."""
    from batchlfd.execute.sim.worlds import ArmWorlds

    slots, count = sim.world_count, len(ids)
    sim.reset(pos[:slots], quat[:slots])
    ex = executor(sim)
    steps0 = sim.step_count
    total = done0 + count
    logs = ex.run(
        goal_atoms,
        progress=(lambda d, _t: report(done0 + d, total, ex)) if report else None,
        starts=(pos, quat) if slots < count else None,
        rollout_ids=ids,
        tail_worlds=tail if 0 < tail < slots else 0,
    )
    run = _Run(logs, dict(ex.timing), ex.slot_rollout, [{"worlds": slots, "steps": sim.step_count - steps0}])
    left = ex.unfinished
    if left:
        small = ArmWorlds(sim.cube_edges_m, len(left), device=sim.device, config=sim.config)
        sub = _run_rollouts(small, executor, goal_atoms, pos[left], quat[left], ids[left], report,
                            0, total - len(left))  # fmt: skip (a tail batch is not split again)
        for k, r in enumerate(left):
            run.logs[r] = sub.logs[k]
        for k, v in sub.timing.items():
            run.timing[k] = run.timing.get(k, 0.0) + v
        run.batches += sub.batches
        del small
    return run


def bar(rate: float, width: int = 30) -> str:
    full = round(rate * width)
    return "█" * full + "·" * (width - full)


def print_stats(console, per_goal: dict, header: str) -> None:
    """The statistics table; names from files and arguments are printed as they are."""
    from rich.markup import escape
    from rich.table import Table

    t = Table(title=escape(header), title_justify="left", padding=(0, 1))
    for col in ("goal", "mode", "ok", "95% CI", "repl", "plan", "hits", "s", "st/s", "busy"):
        t.add_column(col, no_wrap=True)
    failures = []
    for goal, modes in per_goal.items():
        for m in modes.values():
            lo, hi = wilson_interval(m.successes, m.worlds)
            mode = "handled" if m.mode == "error-handling" else "open"
            if m.failures:
                causes = m.causes()
                failures.append(
                    f"  {escape(goal)} {mode}: "
                    + ", ".join(f"{escape(k)} {v}" for k, v in sorted(m.failures.items()))
                    + (
                        "; caused by " + ", ".join(f"{escape(k)} {v}" for k, v in causes.items())
                        if causes
                        else ""
                    )
                )
            t.add_row(
                escape(goal),
                mode,
                f"{m.successes}/{m.worlds}",
                f"{lo:.0%}-{hi:.0%}",
                f"{m.mean_replans:.2f}",
                str(m.planner_calls),
                str(m.cache_hits),
                f"{m.wall_s:.0f}",
                f"{m.world_steps / m.wall_s:,.0f}" if m.wall_s else "-",
                f"{m.busy_fraction:.0%}" if m.busy_fraction is not None else "-",
            )
    console.print(t)
    console.print("failures by cause:" if failures else "failures by cause: none")
    for line in failures:
        console.print(line)
    console.print(
        "open = first plan open-loop; handled = Fig. 3 error handling; ok = worlds that reached the goal; "
        "repl = mean replans; plan = planner calls, hits = plan-cache hits; s = wall seconds; st/s = world-steps "
        "a second; busy = share of the simulated world-steps that advanced a rollout"
    )
    console.print("success rate by goal (Fig. 6 style):")
    for goal, modes in per_goal.items():
        for m in modes.values():
            console.print(f"  {escape(goal):<8} {m.mode:<15} {bar(m.rate)} {m.rate:6.1%}")


def warm_up(sim, scenario, monitor: bool = False) -> None:
    """Two frames of a PICK in every world: the step kernels are compiled and the graph
    captured. With `monitor`, also one launch of every perturbation kernel and of the
    predicate kernel (what the executor launches besides the step)."""
    import numpy as np

    from batchlfd.kernels.skills import SkillKind

    w = sim.world_count
    pos, quat = start_poses(scenario, w, 0.0, 0)
    sim.reset(pos, quat)
    kind = np.full(w, SkillKind.PICK)
    green = scenario.cube_names.index("green")
    if monitor:
        from batchlfd.execute.execution import Observer
        from batchlfd.execute.sim.perturbations import PerturbationSpec, Perturber
        from batchlfd.kernels.evaluator import PredicateEvaluator

        every = dict.fromkeys(PerturbationSpec.names(), 0.5)
        perturber = Perturber(sim, PerturbationSpec.from_mapping(every))
        perturber.before_action(kind)
        evaluator = PredicateEvaluator(scenario.edges_m, scenario.robot.base_m, device=sim.device)
        Observer(evaluator, scenario.cube_names).states(perturber.noisy(sim.observe()), [0])
        perturber.between_actions()
        sim.reset(pos, quat)
    sim.command(kind, np.full(w, green), np.full(w, -1), np.zeros((w, 2)))
    sim.run(2 * sim.config.substeps, until="steps")
    sim.observe()
