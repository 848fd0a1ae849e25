"""``batchlfd refine``: practice where the robot got stuck, a refined domain, and requests for
what practice could not close."""

from __future__ import annotations

import json
from pathlib import Path

from rich.markup import escape

from batchlfd.arguments import nonneg_int, positive_float
from batchlfd.commands.common import checked_device, console, err_console, output_dir, sim_config
from batchlfd.errors import DomainError, UsageError


def actions_path(domain: str) -> Path:
    """``--domain DIR|FILE``: the actions.json refine reads (support counts are evidence)."""
    p = Path(domain)
    if p.is_dir():
        p = p / "actions.json"
    elif p.suffix != ".json":
        beside = p.parent / "actions.json"
        if not beside.is_file():
            raise DomainError(f"{domain}: refine needs the actions.json learn writes beside the "
                              "domain (support counts are its evidence); none in "
                              f"{p.parent or '.'}")  # fmt: skip
        p = beside
    if not p.is_file():
        raise DomainError(f"{p}: no such actions file")
    return p


def cmd_refine(args) -> int:
    from dataclasses import replace

    from batchlfd.config import DEFAULT_PRACTICE
    from batchlfd.execute.results import load_results
    from batchlfd.files import atomic_write_text
    from batchlfd.learn.domain import load_actions, write_domain
    from batchlfd.plan.requests import askable, requests_toml
    from batchlfd.refine import refine
    from batchlfd.scenario import load_scenario

    out = output_dir(Path(args.output), "-o")
    device = checked_device(args.device)
    sim_config(args.dt_ms)
    schemas = load_actions(actions_path(args.domain))
    scenario = load_scenario(args.scenario)
    results = None
    if args.results:
        results = load_results(args.results)
        if results.get("scenario", scenario.name) != scenario.name:
            raise UsageError(f"--results: {args.results} is of scenario {results['scenario']!r}, "
                             f"not {scenario.name!r} (pass --scenario)")  # fmt: skip
    settings = DEFAULT_PRACTICE if args.worlds is None else replace(DEFAULT_PRACTICE, trials=args.worlds)
    progress = None
    if args.format == "human":
        progress = _progress()
    res = refine(schemas, scenario, results, device=device, seed=args.seed, settings=settings,
                 planner=args.planner, mode=args.mode, dt_ms=args.dt_ms,
                 progress=progress.update if progress else None,
                 results_name=args.results or "results")  # fmt: skip
    if progress:
        progress.stop()
    domain_path, actions_file = write_domain(res.schemas, out)
    report = {
        "scenario": scenario.name, "domain": str(domain_path), "device": device,
        "seed": args.seed, "trials_per_situation": settings.trials,
        "min_successes": settings.min_successes,
        "situations": len(res.closures), "closed": sum(c.status == "closed" for c in res.closures),
        "trials": len(res.trials), "successful_trials": sum(t.ok for t in res.trials),
        "actions": {"before": len(schemas), "after": len(res.schemas)},
        "closures": [c.to_json() for c in res.closures],
        "already_planning": [s.name for s in res.already_planning],
        "warnings": res.warnings,
    }  # fmt: skip
    # A request starts from an arrangement, or from the stop's observed poses; a held cube,
    # or one out of reach, is no scene to ask a person for.
    asked = askable(scenario, [c.situation for c in res.open])
    asked_ids = {id(s) for s in asked}
    report["not_requested"] = [c.situation.name for c in res.open if id(c.situation) not in asked_ids]
    requests_path = out / "requests.toml"
    if asked:
        atomic_write_text(requests_path, requests_toml(scenario, asked))
        report["requests"] = str(requests_path)
    elif requests_path.exists():
        requests_path.unlink()  # an earlier run's requests: all closed now
    atomic_write_text(out / "refine.json", json.dumps(report, indent=2) + "\n")
    if args.format == "json":
        print(json.dumps(report))
        return 0
    _print_report(res, report, schemas)
    console.print(escape(f"wrote {domain_path}, {actions_file} and {out / 'refine.json'}"
                         + (f"; requests in {requests_path}" if asked else "")))  # fmt: skip
    return 0


class _progress:
    """A one-line progress display on stderr for practice and its check."""

    def __init__(self) -> None:
        from rich.progress import Progress

        self.bar = Progress(console=err_console, transient=True)
        self.tasks: dict[str, int] = {}
        self.bar.start()

    def update(self, stage: str, done: int, total: int) -> None:
        if stage not in self.tasks:
            self.tasks[stage] = self.bar.add_task(stage, total=total)
        self.bar.update(self.tasks[stage], completed=done, total=total)

    def stop(self) -> None:
        self.bar.stop()


def _print_report(res, report: dict, before) -> None:
    from rich.table import Table

    from batchlfd.commands.learn_plan import print_actions

    t = Table(title="dead ends and what closed them", title_justify="left", show_lines=True)
    for col in ("situation", "seen", "what the robot saw", "status", "trials ok", "closed by"):
        t.add_column(col)
    for c in res.closures:
        s = c.situation
        closed = ", ".join(c.by) or ("-" if c.status != "closed" else "the actions as they were")
        if c.status == "closed" and c.runs:
            closed += f"\nreached {c.reached}/{c.runs}"
        elif c.why:
            closed = c.why
        saw = "\n".join(s.texts[:2]) + (f"\n(+{len(s.texts) - 2} more)" if len(s.texts) > 2 else "")
        t.add_row(escape(f"{s.name} ({s.goal_name})"), str(s.seen), escape(saw or "-"),
                  c.status, f"{c.successes}/{c.trials}", escape(closed))  # fmt: skip
    console.print(t)
    print_actions(res.schemas, f"refined actions ({len(before)} before, {len(res.schemas)} now)")
    console.print(f"{report['closed']} of {report['situations']} dead ends closed; "
                  f"{report['successful_trials']} of {report['trials']} trials succeeded "
                  f"physically")  # fmt: skip
    if report["not_requested"]:
        console.print(escape(f"not requested (a cube held or out of reach, or no scene shows it): "
                             f"{', '.join(report['not_requested'])}"))  # fmt: skip
    for w in res.warnings:
        console.print(f"[yellow]warning: {escape(w)}[/]")


def add_parsers(sub) -> None:
    """Add ``refine`` to an argparse subparsers object."""
    from batchlfd.learn.learning import MODES
    from batchlfd.plan.solve import PLANNERS

    s = sub.add_parser("refine", help="practise where the robot got stuck; a refined domain "
                       "and requests for demonstrations")  # fmt: skip
    s.add_argument("--domain", required=True,
                   help="the learned domain: its directory, actions.json, or domain.pddl with "
                   "actions.json beside it")  # fmt: skip
    s.add_argument("--scenario", default="thesis")
    s.add_argument("--results", help="a stats results file whose unsolvable stops to practise")
    s.add_argument("--worlds", type=nonneg_int,
                   help="worlds (trials) per situation (default 10; 0: no practice, every dead end "
                   "becomes a request)")  # fmt: skip
    s.add_argument("--device", default="cpu", help="cpu or cuda[:N]")
    s.add_argument("--seed", type=nonneg_int, default=0)
    s.add_argument("--planner", choices=list(PLANNERS), default="pyperplan",
                   help="planner for practice and the checks (default pyperplan: many small "
                   "problems)")  # fmt: skip
    s.add_argument("--mode", choices=MODES, default="default")
    s.add_argument("--dt-ms", type=positive_float, default=4.0, help="physics step (ms)")
    s.add_argument("--format", choices=("human", "json"), default="human")
    s.add_argument("-o", "--output", required=True, help="directory for the refined domain")
    s.set_defaults(func=cmd_refine)
