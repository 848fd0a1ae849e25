"""``python -m batchlfd.bench.dead_ends``: error-handling success before and after ``refine``.

Stages (``--stage``, default all, each reading what the one before wrote in ``--out``):

* ``before``: every goal with error handling on every preset, with the domain given
  (``--domain``) or learned from the shipped demonstrations; ``before-PRESET.json`` per
  preset, in the format of ``stats --out`` (failed worlds keep their events).
* ``refine``: :func:`batchlfd.refine.refine` on the unsolvable stops of every preset's
  before-run; the refined domain, ``refine.json`` and any ``requests.toml`` in ``refined/``.
* ``after``: the same runs with the refined domain: ``after-PRESET.json``.

Every stage prints one row per (preset, goal, domain): rollouts, successes, the 95% Wilson
interval, the stops by outcome (unsolvable ones also by what the robot saw), rollouts per
minute; ``summary.json`` gathers the rows with the machine they ran on.

    python -m batchlfd.bench.dead_ends --device cuda:0 --worlds 16384 --out dead-ends/
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections import Counter
from importlib import resources
from pathlib import Path

STAGES = ("before", "refine", "after")


def _rows_of(res, preset: str, goal: str, domain: str) -> dict:
    from batchlfd.execute.stats import wilson_interval

    kinds: Counter = Counter()
    for log in res.logs:
        if log.outcome == "unsolvable":
            stop = log.events[-1] if log.events else {}
            kinds.update(stop.get("seen_kinds", ["none of these"]))
    lo, hi = wilson_interval(res.successes, res.worlds)
    return {
        "preset": preset, "goal": goal, "domain": domain, "rollouts": res.worlds,
        "successes": res.successes, "success_rate": res.rate, "wilson95": [lo, hi],
        "stops": dict(sorted(res.failures.items())), "unsolvable_seen": dict(sorted(kinds.items())),
        "unsolvable_rate": res.failures.get("unsolvable", 0) / res.worlds if res.worlds else 0.0,
        "rollouts_per_min": 60.0 * res.worlds / res.wall_s if res.wall_s else 0.0,
        "wall_s": round(res.wall_s, 1), "slots": res.slots,
        "busy_fraction": None if res.busy_fraction is None else round(res.busy_fraction, 4),
    }  # fmt: skip


def run_stage(args, stage: str, out: Path, machine: str) -> list[dict]:
    from batchlfd.execute.batch import BatchParameters, results_json
    from batchlfd.execute.sim.perturbations import PerturbationSpec
    from batchlfd.execute.sim.worlds import ArmWorlds, SimConfig
    from batchlfd.execute.stats import run_goal, warm_up
    from batchlfd.learn.domain import build_domain, load_actions
    from batchlfd.pipeline import learn_from_files
    from batchlfd.plan.planner import Planner
    from batchlfd.scenario import load_scenario

    scenario = load_scenario(args.scenario)
    if stage == "after":
        schemas, domain = load_actions(out / "refined" / "actions.json"), "refined"
    elif args.domain:
        schemas, domain = load_actions(Path(args.domain) / "actions.json"), "given"
    else:
        demos = sorted(Path(str(resources.files("batchlfd.scenarios").joinpath("demos")))
                       .glob(f"{scenario.name}-*.jsonl"))  # fmt: skip
        schemas, domain = learn_from_files(demos)[0].schemas, "demonstrated"
    goals = args.goals.split(",")
    slots = min(args.batch or args.worlds, args.worlds)
    config = SimConfig.with_step(args.dt_ms / 1e3, robot=scenario.robot.description)
    sim = ArmWorlds(scenario.edges_m, slots, device=args.device, config=config)
    t0 = time.perf_counter()
    warm_up(sim, scenario, monitor=True)
    print(f"{stage}: {slots} worlds built and compiled in {time.perf_counter() - t0:.0f} s",
          file=sys.stderr, flush=True)  # fmt: skip
    planner = Planner(build_domain(list(schemas)), scenario.cube_names, args.planner)
    planner.start_workers(slots)
    rows = []
    try:
        for preset in args.presets.split(","):
            text = scenario.perturbation_presets.get(preset, preset)
            spec = PerturbationSpec.parse(text)
            per_goal = {}
            for goal in goals:
                res = run_goal(scenario, goal, schemas, args.worlds, spec, args.seed, args.device,
                               args.max_replans, planner, sim_worlds=sim, batch=slots,
                               modes=("error-handling",))["error-handling"]  # fmt: skip
                per_goal[goal] = {"error-handling": res}
                row = _rows_of(res, preset, goal, domain)
                rows.append(row)
                print(json.dumps(row), file=sys.stderr, flush=True)
            params = BatchParameters(tuple(goals), args.worlds, preset, args.seed, args.device,
                                     args.planner, args.max_replans, 0.0, args.dt_ms, slots,
                                     extra={"machine": machine, "domain": domain})  # fmt: skip
            results = results_json(params, scenario, args.device, per_goal, events="failed")
            (out / f"{stage}-{preset}.json").write_text(json.dumps(results) + "\n")
    finally:
        planner.close()
    return rows


def refine_stage(args, out: Path) -> dict:
    from batchlfd.config import DEFAULT_PRACTICE
    from batchlfd.learn.domain import load_actions, write_domain
    from batchlfd.plan.requests import askable, requests_toml
    from batchlfd.refine import refine
    from batchlfd.scenario import load_scenario

    scenario = load_scenario(args.scenario)
    merged: dict = {"goals": {}}
    for preset in args.presets.split(","):
        data = json.loads((out / f"before-{preset}.json").read_text())
        for goal, modes in data["goals"].items():
            for mode, m in modes.items():
                merged["goals"].setdefault(goal, {})[f"{preset} {mode}"] = m
    schemas = load_actions(Path(args.domain) / "actions.json") if args.domain else None
    if schemas is None:
        from batchlfd.pipeline import learn_from_files

        demos = sorted(Path(str(resources.files("batchlfd.scenarios").joinpath("demos")))
                       .glob(f"{scenario.name}-*.jsonl"))  # fmt: skip
        schemas = learn_from_files(demos)[0].schemas
    from dataclasses import replace

    settings = replace(DEFAULT_PRACTICE, trials=args.refine_worlds)
    t0 = time.perf_counter()
    res = refine(schemas, scenario, merged, device=args.device, seed=args.seed, settings=settings,
                 planner=args.planner, dt_ms=args.dt_ms)  # fmt: skip
    target = out / "refined"
    write_domain(res.schemas, target)
    asked = askable(scenario, [c.situation for c in res.open])
    if asked:
        (target / "requests.toml").write_text(requests_toml(scenario, asked))
    report = {
        "situations": len(res.closures), "closed": sum(c.status == "closed" for c in res.closures),
        "not_set_up": sum(c.status == "not set up" for c in res.closures),
        "trials": len(res.trials), "successful_trials": sum(t.ok for t in res.trials),
        "actions_before": len(schemas), "actions_after": len(res.schemas),
        "wall_s": round(time.perf_counter() - t0, 1), "closures": [c.to_json() for c in res.closures],
        "warnings": res.warnings,
    }  # fmt: skip
    (target / "refine.json").write_text(json.dumps(report, indent=2) + "\n")
    print(json.dumps({k: v for k, v in report.items() if k not in ("closures", "warnings")}),
          file=sys.stderr, flush=True)  # fmt: skip
    return report


def main(argv: list[str] | None = None) -> int:
    from batchlfd.bench.predicates import machine_description
    from batchlfd.kernels.evaluator import resolve_device
    from batchlfd.streams import native_prints_to_stderr

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--worlds", type=int, default=8, help="rollouts per goal and preset")
    ap.add_argument("--batch", type=int, help="worlds at once (default: all)")
    ap.add_argument("--goals", default="goal1,goal2,goal3")
    ap.add_argument("--presets", default="default,harsh")
    ap.add_argument("--scenario", default="thesis")
    ap.add_argument("--domain", help="a learned domain's directory (default: the shipped demos)")
    ap.add_argument("--stage", choices=(*STAGES, "all"), default="all")
    ap.add_argument("--refine-worlds", type=int, default=10, help="trials per situation")
    ap.add_argument("--planner", default="pyperplan")
    ap.add_argument("--max-replans", type=int, default=5)
    ap.add_argument("--dt-ms", type=float, default=4.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", required=True, help="directory for the results")
    args = ap.parse_args(argv)
    import warnings

    # Newton 1.8 declares mujoco ~=3.17; the 4.0 wheels this project pins are what it was tested with.
    warnings.filterwarnings("ignore", message="MuJoCo dependency version mismatch")
    native_prints_to_stderr()
    args.device = resolve_device(args.device)
    machine = machine_description(args.device)
    print("machine:", machine, file=sys.stderr, flush=True)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    summary_path = out / "summary.json"
    summary = json.loads(summary_path.read_text()) if summary_path.exists() else {"rows": []}
    summary["machine"] = machine
    for stage in STAGES if args.stage == "all" else (args.stage,):
        if stage == "refine":
            rep = refine_stage(args, out)
            summary["refine"] = {k: v for k, v in rep.items() if k not in ("closures", "warnings")}
        else:
            rows = run_stage(args, stage, out, machine)
            summary["rows"] = [r for r in summary["rows"]
                               if (r["preset"], r["goal"], r["domain"]) not in
                               {(x["preset"], x["goal"], x["domain"]) for x in rows}] + rows  # fmt: skip
        summary_path.write_text(json.dumps(summary, indent=2) + "\n")
    print(json.dumps(summary))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
