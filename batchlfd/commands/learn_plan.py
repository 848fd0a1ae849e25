"""``batchlfd learn`` (a domain from demonstrations), ``plan`` (a goal's problem and plan) and
``pipeline`` (both over the shipped demonstrations, every goal planned)."""

from __future__ import annotations

import json
from pathlib import Path

from rich.markup import escape

from batchlfd.arguments import positive_float
from batchlfd.commands.common import (
    checked_device,
    console,
    goal_arguments,
    output_dir,
    scenario_with_goal,
)
from batchlfd.errors import BatchLfdError, UsageError

# --- learn -------------------------------------------------------------------------------


def print_learning(learned, analyses) -> None:
    from rich.table import Table

    for a in analyses:
        rec = a.recognition
        if not rec.episodes:
            console.print(f"[yellow]{escape(a.demo.name)}: no skill recognised, skipped[/]")
            for s in rec.unrecognised:
                console.print(f"  [yellow]frames {s.start_frame}-{s.end_frame}: {escape(s.reason)}[/]")
            continue
        t = Table(title=escape(f"{a.demo.name}: {len(rec.episodes)} episodes"), title_justify="left")
        for col in ("#", "skill", "objects", "frames", "time (s)"):
            t.add_column(col)
        for ep in rec.episodes:
            t0, t1 = a.demo.t_s[ep.start_frame], a.demo.t_s[ep.end_frame]
            t.add_row(
                str(ep.index),
                ep.name,
                escape(", ".join(o for _, o in ep.objects)),
                f"{ep.start_frame}-{ep.end_frame}",
                f"{t0:.2f}-{t1:.2f}",
            )
        console.print(t)
        for s in rec.unrecognised:
            console.print(
                f"  [yellow]unrecognised frames {s.start_frame}-{s.end_frame}: {escape(s.reason)}[/]"
            )
        for note in rec.notes:
            console.print(f"  {escape(note)}")
        for d in rec.close_decisions():
            console.print(f"  [yellow]close call at frame {d.frame} (margin {d.margin:.2f}): "
                          f"{escape(d.text)}[/]")  # fmt: skip
        if a.filtered is not None and a.filtered.outliers:
            console.print(f"  {a.filtered.outliers} single-frame tracking glitches replaced")
        pt = rec.programming_time_s(a.demo)
        if pt is not None:
            console.print(
                f"  programming time (first interaction to end of last skill): {pt:.1f} s"
            )
    print_actions(learned.schemas, f"learned actions ({learned.mode} mode)")
    for w in learned.warnings:
        console.print(f"[yellow]warning: {escape(w)}[/]")


def print_actions(schemas, title: str) -> None:
    """The actions as a table; support by origin where practice contributed."""
    from rich.table import Table

    from batchlfd.report import literal_compact

    t = Table(title=escape(title), title_justify="left", show_lines=True)
    for col in ("action", "parameters", "preconditions", "effects", "support"):
        t.add_column(col)
    for sc in schemas:
        by = sc.support_by_origin()
        support = str(sc.support) if not by["practice"] else (
            f"{sc.support}\n({by['demonstration']} shown,\n{by['practice']} practised)")
        t.add_row(
            escape(sc.name),
            ", ".join(f"{p.lstrip('?')}: {ty}" for p, ty in sc.parameters),
            "\n".join(literal_compact(lit) for lit in sorted(sc.preconditions)),
            "\n".join(literal_compact(lit) for lit in sorted(sc.effects, key=lambda x: (x[2], x[0]))),
            support,
        )
    console.print(t)


def recognition_report(a) -> dict:
    """What was recognised in one recording, what was not and why, and the close calls."""
    rec = a.recognition
    return {
        "path": a.demo.path,
        "frames": a.demo.frame_count,
        "episodes": [
            {"skill": ep.name, "objects": [o for _, o in ep.objects], "frames": [ep.start_frame, ep.end_frame]}
            for ep in rec.episodes
        ],
        "unrecognised": [
            {"frames": [s.start_frame, s.end_frame], "reason": s.reason} for s in rec.unrecognised
        ],
        "notes": list(rec.notes),
        "close_decisions": [
            {"frame": d.frame, "decision": d.text, "margin": round(d.margin, 3)}
            for d in rec.close_decisions()
        ],
        "glitches_replaced": a.filtered.outliers if a.filtered is not None else 0,
    }


def cmd_learn(args) -> int:
    from batchlfd.learn.domain import write_domain
    from batchlfd.pipeline import learn_from_files

    output_dir(args.output, "-o")
    learned, analyses = learn_from_files(args.demos, mode=args.mode, device=checked_device(args.device))
    domain_path, actions_path = write_domain(learned.schemas, args.output)
    if args.format == "json":
        from batchlfd.learn.domain import schema_to_json

        print(
            json.dumps(
                {
                    "domain": str(domain_path),
                    "actions": [schema_to_json(s) for s in learned.schemas],
                    "warnings": list(learned.warnings),
                    "programming_time_s": {
                        a.demo.name: a.recognition.programming_time_s(a.demo) for a in analyses
                    },
                    "recordings": [recognition_report(a) for a in analyses],
                }
            )
        )
    else:
        print_learning(learned, analyses)
        console.print(escape(f"wrote {domain_path} and {actions_path} ({len(learned.schemas)} actions)"))
    return 0


# --- plan --------------------------------------------------------------------------------


def cmd_plan(args) -> int:
    """Problem file and plan; ``--timeout`` bounds the whole call (what is left of it after
    reading and evaluating the scene goes to the planner)."""
    import time

    from unified_planning.io import PDDLWriter

    from batchlfd.files import atomic_write_text
    from batchlfd.learn.domain import read_domain
    from batchlfd.pipeline import robot_init_state
    from batchlfd.plan.problem import build_problem, problem_name, scenario_goal
    from batchlfd.plan.solve import EXIT_CODES, PlanOutcome, solve
    from batchlfd.scenario import load_scenario

    start = time.perf_counter()
    out_dir = output_dir(args.output if args.output else Path(args.domain).parent, "-o")
    domain = read_domain(args.domain)
    scenario = scenario_with_goal(args, load_scenario(args.scenario))
    goal = _scenario_goal(scenario, args.goal, scenario_goal)
    init = robot_init_state(scenario.for_goal(args.goal))
    name = problem_name(domain)
    problem = build_problem(domain, scenario.cube_names, init, goal, name=name)
    problem_path = out_dir / "problem.pddl"
    atomic_write_text(problem_path, PDDLWriter(problem).get_problem())
    written = [problem_path]
    if domain.name != f"{name}-domain":
        # The problem names its domain "<name>-domain" (PDDLWriter's rule): write the domain
        # under that name beside it, so that the pair loads in any planner.
        pair = out_dir / "problem-domain.pddl"
        atomic_write_text(pair, PDDLWriter(problem).get_domain())
        written.append(pair)
    left = args.timeout - (time.perf_counter() - start)
    if left > 0:
        outcome = solve(domain, scenario.cube_names, init, goal, planner=args.planner, timeout_s=left)
    else:
        outcome = PlanOutcome("timeout", (), args.planner, 0.0,
                              f"no time left for {args.planner} within --timeout {args.timeout:g} s")  # fmt: skip
    if args.format == "json":
        print(json.dumps(outcome.to_json()))
    else:
        print_plan(outcome, f"{scenario.name} {args.goal}")
        console.print(f"wrote {', '.join(escape(str(p)) for p in written)}")
    return EXIT_CODES[outcome.status]


def _scenario_goal(scenario, goal: str, scenario_goal):
    if goal not in scenario.goals:
        raise UsageError(f"--goal: {scenario.source or scenario.name}: goals.{goal}: unknown goal "
                         f"(known: {', '.join(scenario.goals)})")  # fmt: skip
    return scenario_goal(scenario, goal)


def print_plan(outcome, title: str) -> None:
    colour = "green" if outcome.ok else "red"
    console.print(
        f"[bold]{escape(title)}[/]: [{colour}]{outcome.status}[/] by {outcome.planner} in {outcome.time_s:.3f} s"
    )
    for k, step in enumerate(outcome.plan, 1):
        console.print(f"  {k}. {escape(step.text())}")
    if outcome.reason and not outcome.ok:
        console.print(f"  reason: {escape(outcome.reason)}")


# --- pipeline (make run) ---------------------------------------------------------------


def cmd_pipeline(args) -> int:
    from importlib import resources

    from unified_planning.io import PDDLWriter

    from batchlfd.files import atomic_write_text
    from batchlfd.learn.domain import build_domain, write_domain
    from batchlfd.pipeline import learn_from_files, robot_init_state
    from batchlfd.plan.planner import Planner
    from batchlfd.plan.problem import build_problem, problem_name, scenario_goal
    from batchlfd.scenario import load_scenario

    out = output_dir(args.output, "-o")
    device = checked_device(args.device)
    scenario = load_scenario(args.scenario)
    demos_dir = Path(str(resources.files("batchlfd.scenarios").joinpath("demos")))
    demos = sorted(demos_dir.glob(f"{scenario.name}-*.jsonl"))
    if not demos:
        raise BatchLfdError(f"{demos_dir}: no recorded demonstrations for scenario {scenario.name}")
    console.rule(f"learning from {len(demos)} demonstrations")
    learned, analyses = learn_from_files(demos, mode=args.mode, device=device)
    print_learning(learned, analyses)
    domain_path, _ = write_domain(learned.schemas, out)
    console.print(escape(f"wrote {domain_path}"))
    domain = build_domain(learned.schemas)
    planner = Planner(domain, scenario.cube_names, args.planner, args.timeout)
    console.rule("planning the goals from the robot-side scene")
    written = []
    for k, goal in enumerate(scenario.goals, 1):
        init = robot_init_state(scenario.for_goal(goal))
        goal_atoms = scenario_goal(scenario, goal)
        # Each goal's problem beside the domain, so that a validator can check the plans.
        problem = build_problem(domain, scenario.cube_names, init, goal_atoms, name=problem_name(domain))
        path = out / f"problem-{_file_part(goal, k)}.pddl"
        atomic_write_text(path, PDDLWriter(problem).get_problem())
        written.append(path)
        print_plan(planner.plan(init, goal_atoms), goal)
    console.print(escape(f"wrote {', '.join(str(p) for p in written)}"))
    return 0


def _file_part(goal: str, k: int) -> str:
    """A goal's name as part of a file name (goal names are TOML keys: any text)."""
    safe = "".join(c if c.isalnum() or c in "-_" else "_" for c in goal)
    return safe if safe and safe == goal else f"{k}-{safe or 'goal'}"


def add_parsers(sub) -> None:
    """Add ``learn``, ``plan`` and ``pipeline`` to an argparse subparsers object."""
    from batchlfd.learn.learning import MODES
    from batchlfd.plan.solve import DEFAULT_PLANNER, PLANNERS

    s = sub.add_parser("learn", help="learn a PDDL domain from demonstrations")
    s.add_argument("demos", nargs="+", help="recordings (.jsonl)")
    s.add_argument(
        "-o", "--output", required=True, help="directory for domain.pddl and actions.json"
    )
    s.add_argument("--mode", choices=MODES, default="default")
    s.add_argument("--device", default="cpu")
    s.add_argument("--format", choices=("human", "json"), default="human")
    s.set_defaults(func=cmd_learn)

    s = sub.add_parser("plan", help="build the planning problem of a goal and plan it")
    s.add_argument("--domain", required=True, help="domain.pddl written by learn")
    s.add_argument("--scenario", default="thesis")
    goal_arguments(s)
    s.add_argument("--planner", choices=list(PLANNERS), default=DEFAULT_PLANNER)
    s.add_argument("--timeout", type=positive_float, default=60.0, help="planner timeout (s)")
    s.add_argument("--format", choices=("human", "json"), default="human")
    s.add_argument(
        "-o", "--output", help="directory for the problem file (default: beside the domain)"
    )
    s.set_defaults(func=cmd_plan)

    s = sub.add_parser("pipeline", help="learn from the shipped demonstrations and plan every goal")
    s.add_argument("--scenario", default="thesis")
    s.add_argument("--mode", choices=MODES, default="default")
    s.add_argument("--planner", choices=list(PLANNERS), default=DEFAULT_PLANNER)
    s.add_argument("--timeout", type=positive_float, default=60.0)
    s.add_argument("--device", default="cpu")
    s.add_argument("-o", "--output", default="out", help="directory for the learned domain")
    s.set_defaults(func=cmd_pipeline)
