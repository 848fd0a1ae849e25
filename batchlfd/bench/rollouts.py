"""Rollout benchmark: full goal rollouts with perturbations and error handling, timed.

Two parts, each row naming the world count and whether the step loop is a CUDA graph:

* `run_rollout_bench`: full rollouts of one goal in every world (both modes, or those
  asked for): success rate, wall seconds, world-steps per second, full rollouts per
  minute, and where the wall time went (simulate / observe / plan / decide, from
  `BatchExecutor.timing`);
* `step_sweep`: step throughput alone, every world running a PICK: world-steps per second
  over `frames` frames, and the split of one frame into phase machine, IK and physics
  (`ArmWorlds.profile_frame`, each part synchronised on its own).

With mujoco-warp, both parts also report the solver's load (`SolverLoad`): its iterations per
world, the slowest world's, constraint rows and contacts, sampled after every `ArmWorlds.run`
call. On CUDA the solver iterates while any world is still solving, so the slowest world's
count is what a batched step pays.

Usage: ``python -m batchlfd.bench.rollouts --device cuda:0 --worlds 1024 16384 [--no-graph]
[--sweep]``; rows go to stderr as JSON lines as they finish, and all rows to stdout.

This module holds the rollout part; the others are beside it, and importable from here:
`step_sweep` (`batchlfd.bench.step_sweep`), `SolverLoad` (`batchlfd.bench.solver_load`),
`Rows` (`batchlfd.bench.rows`), the learned scenario, presets and ``--set`` overrides
(`batchlfd.bench.rollout_setup`), the Ray scaling run (`batchlfd.bench.ray_scaling`), and
the options of ``python -m`` (`batchlfd.bench.rollouts_cli`).
"""

from __future__ import annotations

import time
from collections import Counter

from batchlfd.bench.ray_scaling import ray_scaling
from batchlfd.bench.rollout_setup import _learned, env_overrides, preset_spec, sim_overrides
from batchlfd.bench.rows import Rows, _emit
from batchlfd.bench.solver_load import SolverLoad
from batchlfd.bench.step_sweep import step_sweep
from batchlfd.execute.stats import warm_up

# What other code imports from here; each part lives in the module named above.
__all__ = [
    "Rows",
    "SolverLoad",
    "_emit",
    "_goal_still_holds",
    "_learned",
    "_progress_reporter",
    "env_overrides",
    "preset_spec",
    "ray_scaling",
    "run_rollout_bench",
    "sim_overrides",
    "step_sweep",
]


def run_rollout_bench(
    device: str,
    worlds_list: list[int],
    goal: str = "goal3",
    preset: str = "default",
    seed: int = 0,
    max_replans: int = 5,
    planner_name: str = "pyperplan",
    graph: bool = True,
    modes: tuple[str, ...] = ("open-loop", "error-handling"),
    hold_s: float = 5.0,
    rollouts_per_world: int = 1,
    dt_s: float = 0.002,
    overrides: dict | None = None,
    jitter_m: float = 0.0,
    progress_s: float = 15.0,
    rows: Rows | None = None,
    domain: str | None = None,
    robot: str | None = None,
) -> list[dict]:
    """Full rollouts per world count (`rollouts_per_world` rollouts per simulated world: a
    world that stops takes the next rollout); after the last mode, the worlds are stepped
    `hold_s` more seconds with the arms at rest, and a "hold" row says in how many of the
    successful rollouts still in a world the goal still holds (are finished towers stable?).
    Each mode's row is emitted (stderr, JSON line) as soon as it ends, and a "progress" row
    at most every `progress_s` while it runs, so a run cut short still leaves its rate. The
    kernels are compiled (and the graph captured) before any timing starts. Rows go into
    `rows` as they come (a new `Rows` if not given), which is returned. `domain`: the actions
    to run (a directory, actions.json or domain.pddl; default: learned from the shipped
    demonstrations); `robot`: a shipped robot or a robot table (default: the scenario's)."""
    from batchlfd.execute.sim.worlds import ArmWorlds, SimConfig
    from batchlfd.execute.stats import run_goal

    scenario, schemas, planner = _learned(planner_name, domain, robot)
    spec = preset_spec(scenario, preset)
    if rollouts_per_world < 1:
        raise ValueError(f"rollouts per world must be at least 1, got {rollouts_per_world}")
    config = SimConfig.with_step(
        dt_s, cuda_graph=graph, robot=scenario.robot.description, **(overrides or {})
    )
    rows = Rows() if rows is None else rows
    planner.start_workers(max(worlds_list))  # while the first model is built and warmed up
    for w in worlds_list:
        t0 = time.perf_counter()
        sim = ArmWorlds(scenario.edges_m, w, device=device, config=config)
        build_s = time.perf_counter() - t0
        t0 = time.perf_counter()
        warm_up(sim, scenario, monitor=True)  # compilation and graph capture, not timed
        warmup_s = time.perf_counter() - t0
        common = {
            "part": "rollouts", "robot": sim.robot.name, "slots": w,
            "graph": graph and sim.is_cuda, "decide_while_stepping": sim.decides_while_stepping,
            "plan_while_stepping": sim.plans_while_stepping,
            "goal": goal,
            "preset": preset, "dt_ms": 1e3 * config.dt_s, "overrides": overrides or {},
            **sim.solver_settings, "start_jitter_m": jitter_m, "seed": seed,
            "build_s": round(build_s, 2), "warmup_s": round(warmup_s, 2),
            "planner": planner.planner, "planner_workers": planner.workers,
            "domain": domain or "demonstrated", "actions": len(schemas),
        }  # fmt: skip
        for mode in modes:
            # One line at most every `progress_s`: what a run cut short still tells.
            with SolverLoad(sim) as load:
                report = _progress_reporter(common, mode, sim, progress_s, load, rows)
                res = run_goal(
                    scenario, goal, schemas, w * rollouts_per_world, spec, seed, device,
                    max_replans, planner, sim_worlds=sim, modes=(mode,), batch=w,
                    jitter_m=jitter_m, progress=report,
                )  # fmt: skip
            m = res[mode]
            _emit(common | _mode_row(m, w) | {"solver_load": load.summary()}, rows)
        if hold_s > 0:
            held, of = _goal_still_holds(sim, scenario, goal, m, hold_s)
            _emit(common | {"part": "hold", "mode": modes[-1], "hold_s": hold_s,
                            "goal_holds_after_hold": held, "hold_of": of}, rows)  # fmt: skip
        del sim
    return rows


def _mode_row(m, slots: int) -> dict:
    row = m.to_json(with_worlds=False)
    events = [e for log in m.logs for e in log.events]
    steps = [e["steps"] for e in events if e["kind"] == "action"]
    stops = Counter(f"{e['outcome']}: {e.get('reason', '')}" for e in events if e["kind"] == "stop")
    # What the unsolvable stops' observed states showed (`dead_end_situations` kinds).
    dead_ends = Counter(
        kind for e in events if e["kind"] == "stop" for kind in e.get("seen_kinds", [])
    )
    literals = Counter(
        f"{e['check']} {lit}" for e in events if e["kind"] == "check" and not e["ok"]
        for lit in e["failed"]
    )  # fmt: skip
    # Replans in all per rollout, by outcome: how many rollouts recovered past a budget that
    # counted every replan.
    replans = {}
    for log in m.logs:
        by = replans.setdefault(log.outcome, Counter())
        by[log.replans] += 1
    return row | {
        "replans_by_outcome": {o: dict(sorted(c.items())) for o, c in sorted(replans.items())},
        "physics_steps": m.batch_steps,
        "busy_fraction": m.busy_fraction,
        "mean_steps_per_rollout": sum(steps) / m.worlds,
        "mean_actions": len(steps) / m.worlds,
        "mean_steps_per_action": sum(steps) / max(1, len(steps)),
        "max_steps_per_action": max(steps, default=0),
        "stops": dict(stops.most_common(8)),
        "failed_literals": dict(literals.most_common(8)),
        "unsolvable_seen": dict(dead_ends),
    }


def _progress_reporter(common: dict, mode: str, sim, every_s: float, load=None, rows=None):
    """A run_goal progress callback that emits a "progress" row at most every `every_s`
    (with `load`, a SolverLoad, its summary so far), kept as `rows.progress` if given."""
    t0 = time.perf_counter()
    steps0 = sim.step_count
    last = [t0]

    def report(goal, _mode, done, total, executor=None) -> None:
        now = time.perf_counter()
        if now - last[0] < every_s and done < total:
            return
        last[0] = now
        wall = now - t0
        live = {} if executor is None else {
            # Where the time went so far, and how the stopped rollouts ended: a run cut short
            # keeps its split (H100 run 5 lost it).
            "timing_s": {k: round(v, 3) for k, v in executor.timing.items()},
            "outcomes": dict(executor.outcomes),
            "planner_calls": executor.planner.calls,
            "unsolvable_seen": dict(executor.dead_ends),
        }  # fmt: skip
        if load is not None:
            live["solver_load"] = load.summary()
        _emit(common | {
            "part": "progress", "mode": mode, "done": done, "total": total,
            "elapsed_s": round(wall, 2), "physics_steps": sim.step_count - steps0,
            "rollouts_per_min": 60.0 * done / wall if wall > 0 else 0.0,
            "world_steps_per_s": (sim.step_count - steps0) * sim.world_count / wall if wall > 0 else 0.0,
        } | live, rows)  # fmt: skip

    return report


def _goal_still_holds(sim, scenario, goal: str, last, hold_s: float) -> tuple[int, int]:
    """(successful rollouts still in a world whose goal still holds, of how many)."""
    from batchlfd.execute.execution import Observer
    from batchlfd.kernels.evaluator import PredicateEvaluator
    from batchlfd.plan.problem import scenario_goal

    sim.run(max(1, round(hold_s / sim.config.dt_s)), until="steps")
    evaluator = PredicateEvaluator(scenario.edges_m, scenario.robot.base_m, device=sim.device)
    # The successful rollouts still in a world (with refills, each world's last one).
    ok = [w for w, r in enumerate(last.slot_rollout) if last.logs[r].success]
    states = Observer(evaluator, scenario.cube_names).states(sim.observe(), ok)
    atoms = scenario_goal(scenario, goal)
    return int(sum(atoms <= states[w] for w in ok)), len(ok)


if __name__ == "__main__":
    import sys

    from batchlfd.bench.rollouts_cli import main

    sys.exit(main())
