"""``batchlfd tui``: the terminal UI over a scenario, its recordings, a domain and results."""

from __future__ import annotations

from pathlib import Path

from batchlfd.commands.common import robot_argument
from batchlfd.errors import UsageError


def cmd_tui(args) -> int:
    from batchlfd.execute.results import load_results
    from batchlfd.tui.app import make_app
    from batchlfd.tui.session import demo_paths

    if args.only and not args.demo:
        raise UsageError("--only needs --demo FILE...: the recordings shown instead of the shipped ones")
    record_dir = Path(args.record_dir) if args.record_dir is not None else None
    if record_dir is not None and record_dir.exists() and not record_dir.is_dir():
        raise UsageError(f"--record-dir: {record_dir} exists and is not a directory")
    # A missing or malformed file: one line naming it, exit 1, before the UI starts.
    if args.results:
        load_results(args.results)
    if args.replay:
        from batchlfd.tui.replays import load_replay

        load_replay(args.replay)
    if args.planner_times:
        from batchlfd.tui.planner_times import load_planner_times

        load_planner_times(args.planner_times)
    app = make_app(
        scenario=args.scenario, demos=demo_paths(args.demo or (), only=args.only),
        domain=args.domain, results=args.results, record_dir=record_dir, replay=args.replay,
        planner_times=args.planner_times, request=args.request, robot=args.robot,
    )  # fmt: skip
    app.run()
    return app.return_code or 0  # Textual sets 1 when the app ended on an error


def add_parsers(sub) -> None:
    """Add ``tui`` to an argparse subparsers object."""
    s = sub.add_parser("tui", help="the terminal UI")
    s.add_argument("--scenario", default="thesis")
    robot_argument(s)
    s.add_argument("--demo", nargs="*", help="recordings to show besides the shipped ones")
    s.add_argument("--only", action="store_true", help="show the --demo recordings alone")
    s.add_argument("--domain")
    s.add_argument("--results", help="a stats --out JSON file")
    s.add_argument("--replay", metavar="FILE", help="a pose replay (stats --replay) to play back")
    s.add_argument("--planner-times", metavar="FILE",
                   help="a bench planner --format json output: Fig. 7 on the Plan screen")  # fmt: skip
    s.add_argument("--request", metavar="NAME",
                   help="with --scenario DIR/requests.toml: start from this request's scene, "
                   "so the Record screen records a demonstration of it")  # fmt: skip
    s.add_argument("--record-dir", metavar="DIR",
                   help="where the Record screen saves (default: recordings/, made at the first save)")  # fmt: skip
    s.set_defaults(func=cmd_tui)
