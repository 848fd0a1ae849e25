"""``batchlfd synth``: a synthetic demonstration of a scenario's goal on the human side."""

from __future__ import annotations

from rich.markup import escape

from batchlfd.arguments import nonneg_float, nonneg_int, positive_float
from batchlfd.commands.common import console, output_file
from batchlfd.errors import UsageError

MAX_RATE_HZ = 1000.0  # beyond any tracker: a faster rate only multiplies the frames
MIN_RATE_HZ = 1.0  # below it a person's grasp (0.1 s to debounce) falls between two frames


def cmd_synth(args) -> int:
    from batchlfd.demo.recording import save_demonstration
    from batchlfd.demo.synth import synthesise
    from batchlfd.scenario import load_scenario

    out = output_file(args.output, "-o", replace=args.force)
    if args.rate > MAX_RATE_HZ:
        raise UsageError(f"--rate: at most {MAX_RATE_HZ:g} Hz (a tracker's rate), got {args.rate:g}")
    if args.rate < MIN_RATE_HZ:
        raise UsageError(f"--rate: at least {MIN_RATE_HZ:g} Hz (a frame a second), got {args.rate:g}")
    scenario = load_scenario(args.scenario)
    if args.goal not in scenario.goals:
        raise UsageError(f"--goal: {scenario.source or scenario.name}: unknown goal {args.goal!r} "
                         f"(known: {', '.join(scenario.goals)})")  # fmt: skip
    demo = synthesise(
        scenario, args.goal, seed=args.seed, rate_hz=args.rate, noise_mm=args.noise_mm
    )
    save_demonstration(demo, out)
    skills = ", ".join(demo.meta.get("skills", []))
    console.print(escape(
        f"wrote {out}: {demo.frame_count} frames, {demo.duration_s:.1f} s at {demo.rate_hz:g} Hz ({skills})"
    ))
    return 0


def add_parsers(sub) -> None:
    """Add ``synth`` to an argparse subparsers object."""
    s = sub.add_parser("synth", help="synthesise a demonstration of a goal on the human side")
    s.add_argument("scenario", help="scenario name (shipped) or .toml path")
    s.add_argument("--goal", required=True)
    s.add_argument("-o", "--output", required=True, help="recording to write (.jsonl)")
    s.add_argument("--force", action="store_true", help="replace the output file if it exists")
    s.add_argument("--seed", type=nonneg_int, default=0)
    s.add_argument("--rate", type=positive_float, default=90.0, help="frame rate (Hz)")
    s.add_argument("--noise-mm", type=nonneg_float, default=1.0, help="tracking noise std (mm)")
    s.set_defaults(func=cmd_synth)
