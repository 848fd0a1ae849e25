"""The ``batchlfd`` command: thin subcommands over library calls.

Library errors (:class:`batchlfd.errors.BatchLfdError`) become one-line messages and exit
code 1; ``plan`` exits with the code of its status (see ``EXIT_CODES``); bad arguments exit 2.
"""

from __future__ import annotations

import argparse
import json
import sys
import warnings
from pathlib import Path

from rich.console import Console

from batchlfd.errors import BatchLfdError

console = Console(highlight=False)
err_console = Console(stderr=True, highlight=False)


def _positive_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not v > 0:
        raise argparse.ArgumentTypeError(f"must be positive, got {text}")
    return v


def _nonneg_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not v >= 0:
        raise argparse.ArgumentTypeError(f"must be non-negative, got {text}")
    return v


# --- synth -------------------------------------------------------------------------------

def cmd_synth(args) -> int:
    from batchlfd.recording import save_demonstration
    from batchlfd.scenario import load_scenario
    from batchlfd.synth import synthesise

    scenario = load_scenario(args.scenario)
    demo = synthesise(scenario, args.goal, seed=args.seed, rate_hz=args.rate, noise_mm=args.noise_mm)
    out = Path(args.output)
    out.parent.mkdir(parents=True, exist_ok=True)
    save_demonstration(demo, out)
    skills = ", ".join(demo.meta.get("skills", []))
    console.print(f"wrote {out}: {demo.frame_count} frames, {demo.duration_s:.1f} s at {demo.rate_hz:g} Hz ({skills})")
    return 0


# --- learn -------------------------------------------------------------------------------

def print_learning(learned, analyses) -> None:
    from rich.table import Table

    from batchlfd.report import literal_text

    for a in analyses:
        rec = a.recognition
        t = Table(title=f"{a.demo.name}: {len(rec.episodes)} episodes", title_justify="left")
        for col in ("#", "skill", "objects", "frames", "time (s)"):
            t.add_column(col)
        for ep in rec.episodes:
            t0, t1 = a.demo.t_s[ep.start_frame], a.demo.t_s[ep.end_frame]
            t.add_row(str(ep.index), ep.name, ", ".join(o for _, o in ep.objects),
                      f"{ep.start_frame}-{ep.end_frame}", f"{t0:.2f}-{t1:.2f}")
        console.print(t)
        for s in rec.unrecognised:
            console.print(f"  [yellow]unrecognised frames {s.start_frame}-{s.end_frame}: {s.reason}[/]")
        pt = rec.programming_time_s(a.demo)
        if pt is not None:
            console.print(f"  programming time (first interaction to end of last skill): {pt:.1f} s")
    t = Table(title=f"learned actions ({learned.mode} mode)", title_justify="left", show_lines=True)
    for col in ("action", "parameters", "preconditions", "effects", "support"):
        t.add_column(col)
    for sc in learned.schemas:
        t.add_row(
            sc.name,
            " ".join(f"{p} - {ty}" for p, ty in sc.parameters),
            "\n".join(literal_text(lit) for lit in sorted(sc.preconditions)),
            "\n".join(literal_text(lit) for lit in sorted(sc.effects, key=lambda x: (x[2], x[0]))),
            str(sc.support),
        )
    console.print(t)
    for w in learned.warnings:
        console.print(f"[yellow]warning: {w}[/]")


def cmd_learn(args) -> int:
    from batchlfd.domain import write_domain
    from batchlfd.pipeline import learn_from_files

    learned, analyses = learn_from_files(args.demos, mode=args.mode, device=args.device)
    domain_path, actions_path = write_domain(learned.schemas, args.output)
    if args.format == "json":
        from batchlfd.domain import schema_to_json

        print(json.dumps({
            "domain": str(domain_path),
            "actions": [schema_to_json(s) for s in learned.schemas],
            "warnings": list(learned.warnings),
            "programming_time_s": {a.demo.name: a.recognition.programming_time_s(a.demo) for a in analyses},
        }))
    else:
        print_learning(learned, analyses)
        console.print(f"wrote {domain_path} and {actions_path} ({len(learned.schemas)} actions)")
    return 0


# --- plan --------------------------------------------------------------------------------

def cmd_plan(args) -> int:
    from unified_planning.io import PDDLWriter

    from batchlfd.domain import read_domain
    from batchlfd.pipeline import robot_init_state
    from batchlfd.planning import EXIT_CODES, solve
    from batchlfd.problem import build_problem, scenario_goal
    from batchlfd.scenario import load_scenario

    domain = read_domain(args.domain)
    scenario = load_scenario(args.scenario)
    goal = scenario_goal(scenario, args.goal)
    init = robot_init_state(scenario)
    out_dir = Path(args.output) if args.output else Path(args.domain).parent
    out_dir.mkdir(parents=True, exist_ok=True)
    problem = build_problem(domain, scenario.cube_names, init, goal, name=f"{scenario.name}-{args.goal}")
    problem_path = out_dir / "problem.pddl" if not args.output else out_dir / f"problem-{args.goal}.pddl"
    PDDLWriter(problem).write_problem(str(problem_path))
    outcome = solve(domain, scenario.cube_names, init, goal, planner=args.planner, timeout_s=args.timeout)
    if args.format == "json":
        print(json.dumps(outcome.to_json()))
    else:
        print_plan(outcome, f"{scenario.name} {args.goal}")
        console.print(f"wrote {problem_path}")
    return EXIT_CODES[outcome.status]


def print_plan(outcome, title: str) -> None:
    colour = "green" if outcome.ok else "red"
    console.print(f"[bold]{title}[/]: [{colour}]{outcome.status}[/] by {outcome.planner} in {outcome.time_s:.3f} s")
    for k, step in enumerate(outcome.plan, 1):
        console.print(f"  {k}. {step.text()}")
    if outcome.reason and not outcome.ok:
        console.print(f"  reason: {outcome.reason}")


# --- pipeline (make run) -----------------------------------------------------------------

def cmd_pipeline(args) -> int:
    from importlib import resources

    from batchlfd.domain import build_domain, write_domain
    from batchlfd.pipeline import learn_from_files, robot_init_state
    from batchlfd.planning import Planner
    from batchlfd.problem import scenario_goal
    from batchlfd.scenario import load_scenario

    scenario = load_scenario(args.scenario)
    demos_dir = Path(str(resources.files("batchlfd.scenarios").joinpath("demos")))
    demos = sorted(demos_dir.glob(f"{scenario.name}-*.jsonl"))
    if not demos:
        raise BatchLfdError(f"{demos_dir}: no recorded demonstrations for scenario {scenario.name}")
    console.rule(f"learning from {len(demos)} demonstrations")
    learned, analyses = learn_from_files(demos, mode=args.mode, device=args.device)
    print_learning(learned, analyses)
    out = Path(args.output)
    domain_path, _ = write_domain(learned.schemas, out)
    console.print(f"wrote {domain_path}")
    domain = build_domain(learned.schemas)
    planner = Planner(domain, scenario.cube_names, args.planner, args.timeout)
    init = robot_init_state(scenario)
    console.rule("planning the goals from the robot-side scene")
    for goal in scenario.goals:
        outcome = planner.plan(init, scenario_goal(scenario, goal))
        print_plan(outcome, goal)
    return 0


def build_parser() -> argparse.ArgumentParser:
    from batchlfd.learning import MODES
    from batchlfd.planning import DEFAULT_PLANNER, PLANNERS

    p = argparse.ArgumentParser(prog="batchlfd", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    s = sub.add_parser("synth", help="synthesise a demonstration of a goal on the human side")
    s.add_argument("scenario", help="scenario name (shipped) or .toml path")
    s.add_argument("--goal", required=True)
    s.add_argument("-o", "--output", required=True, help="recording to write (.jsonl)")
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--rate", type=_positive_float, default=90.0, help="frame rate (Hz)")
    s.add_argument("--noise-mm", type=_nonneg_float, default=1.0, help="tracking noise std (mm)")
    s.set_defaults(func=cmd_synth)

    s = sub.add_parser("learn", help="learn a PDDL domain from demonstrations")
    s.add_argument("demos", nargs="+", help="recordings (.jsonl)")
    s.add_argument("-o", "--output", required=True, help="directory for domain.pddl and actions.json")
    s.add_argument("--mode", choices=MODES, default="default")
    s.add_argument("--device", default="cpu")
    s.add_argument("--format", choices=("human", "json"), default="human")
    s.set_defaults(func=cmd_learn)

    s = sub.add_parser("plan", help="build the planning problem of a goal and plan it")
    s.add_argument("--domain", required=True, help="domain.pddl written by learn")
    s.add_argument("--scenario", default="thesis")
    s.add_argument("--goal", required=True)
    s.add_argument("--planner", choices=list(PLANNERS), default=DEFAULT_PLANNER)
    s.add_argument("--timeout", type=_positive_float, default=60.0, help="planner timeout (s)")
    s.add_argument("--format", choices=("human", "json"), default="human")
    s.add_argument("-o", "--output", help="directory for the problem file (default: beside the domain)")
    s.set_defaults(func=cmd_plan)

    s = sub.add_parser("pipeline", help="learn from the shipped demonstrations and plan every goal")
    s.add_argument("--scenario", default="thesis")
    s.add_argument("--mode", choices=MODES, default="default")
    s.add_argument("--planner", choices=list(PLANNERS), default=DEFAULT_PLANNER)
    s.add_argument("--timeout", type=_positive_float, default=60.0)
    s.add_argument("--device", default="cpu")
    s.add_argument("-o", "--output", default="out", help="directory for the learned domain")
    s.set_defaults(func=cmd_pipeline)
    return p


def main(argv: list[str] | None = None) -> int:
    warnings.filterwarnings("ignore", category=UserWarning, module=r"unified_planning|up_pyperplan")
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except BatchLfdError as exc:
        err_console.print(f"batchlfd {args.command}: error: {exc}", markup=False)
        return 1
    except KeyboardInterrupt:
        err_console.print("batchlfd: interrupted", markup=False)
        return 130


if __name__ == "__main__":
    sys.exit(main())
