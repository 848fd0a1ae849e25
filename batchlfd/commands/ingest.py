"""The CLI's ways in for real demonstrations: ``import`` (a ROS 2 bag to a recording),
``export`` (a recording to a bag) and ``record --listen`` (a live TCP stream to a recording).

:func:`add_parsers` adds the three subcommands to the main parser's subparsers; each
command function takes the parsed ``args``, prints its own output on stdout (progress and
problems on stderr) and returns an exit code. Bad input raises a
:class:`~batchlfd.errors.BatchLfdError`, which the main CLI prints as one line (exit 1).
"""

from __future__ import annotations

import argparse
import sys

from batchlfd.arguments import positive_float as _positive_float
from batchlfd.errors import RecordingError


def _gap_periods(text: str) -> float:
    v = _positive_float(text)
    if v < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1 (a frame period), got {text}")
    return v


def _address(text: str) -> tuple[str, int]:
    from batchlfd.demo.listen import parse_address
    from batchlfd.errors import BatchLfdError

    try:
        return parse_address(text)
    except BatchLfdError as exc:
        raise argparse.ArgumentTypeError(str(exc).removeprefix("--listen: ")) from None


def cmd_import(args) -> int:
    from batchlfd.commands.common import output_file
    from batchlfd.demo.bag_import import import_bag
    from batchlfd.demo.bag_map import load_map
    from batchlfd.demo.recording import save_demonstration

    output_file(args.output, "-o", replace=args.force)  # before any work
    bag_map = load_map(args.map) if args.map else None
    result = import_bag(args.bag, bag_map, rate_hz=args.rate, max_gap_periods=args.max_gap_periods)
    demo = result.demo
    held = "named by the bag" if result.bag_map.held_topic else "inferred from geometry"
    print(f"{args.bag}: {demo.frame_count} frames at {demo.rate_hz:g} Hz "
          f"({demo.duration_s:.2f} s), cubes {', '.join(demo.cube_names)}, held cube {held} "
          f"(map: {result.bag_map.label})")  # fmt: skip
    for gap in result.gaps:
        print(f"gap: {gap.text()}")
    try:
        save_demonstration(demo, args.output)
    except OSError as exc:
        raise RecordingError(f"{args.output}: cannot write ({exc.strerror or exc})") from None
    print(f"wrote {args.output} ({len(result.gaps)} gaps)")
    return 0


def cmd_export(args) -> int:
    from batchlfd.demo.bag_export import export_bag
    from batchlfd.demo.bag_map import load_map
    from batchlfd.demo.recording import load_demonstration

    demo = load_demonstration(args.demo)
    bag_map = load_map(args.map) if args.map else None
    path = export_bag(demo, args.output, bag_map, storage=args.storage, replace=args.force)
    print(f"wrote {path} ({args.storage}): {demo.frame_count} frames, {demo.duration_s:.2f} s")
    return 0


def cmd_record(args) -> int:
    from batchlfd.demo.listen import Listener

    host, port = args.listen
    listener = Listener(host, port, args.output, recognise_every_s=args.recognise_every,
                        overwrite=args.force)  # fmt: skip
    try:
        bound_host, bound_port = listener.address
        print(f"listening on {bound_host}:{bound_port}; writing {args.output}",
              file=sys.stderr, flush=True)  # fmt: skip
        summary = listener.record()
    finally:
        listener.close()
    print(f"{summary.out}: {summary.frames} frames from {summary.peer or 'no client'} "
          f"({summary.lines} lines, {summary.bad_lines} bad, {summary.ended}); "
          f"{len(summary.episodes)} episodes")  # fmt: skip
    if summary.interrupted:
        return 130
    if not summary.frames:
        raise RecordingError(f"{summary.out}: no frames recorded "
                             f"({summary.lines} lines received, {summary.bad_lines} bad)")  # fmt: skip
    return 0


def add_parsers(sub) -> None:
    """Add ``import``, ``export`` and ``record`` to an argparse subparsers object."""
    from batchlfd.demo.bag_map import STORAGES

    s = sub.add_parser("import", help="read a ROS 2 bag (MCAP or sqlite3) as a recording")
    s.add_argument("bag", help="bag directory (metadata.yaml beside .mcap/.db3) or an .mcap file")
    s.add_argument("-o", "--output", required=True, help="recording to write (.jsonl)")
    s.add_argument("--map", help="MAP.toml: topics and frames of the hand and cubes "
                                 "(default: what `export` writes)")  # fmt: skip
    s.add_argument("--rate", type=_positive_float, help="frame rate to resample to (Hz; "
                   "default: the map's, the bag's recording header's, else the hand's rate)")  # fmt: skip
    s.add_argument("--max-gap-periods", type=_gap_periods,
                   help="report a body silent for longer than this many frames (default 2)")  # fmt: skip
    s.add_argument("--force", action="store_true", help="replace the output file if it exists")
    s.set_defaults(func=cmd_import)

    s = sub.add_parser("export", help="write a recording as a ROS 2 bag (Foxglove, ros2 bag play)")
    s.add_argument("demo", help="recording (.jsonl)")
    s.add_argument("-o", "--output", required=True, help="bag directory to create")
    s.add_argument("--map", help="MAP.toml naming the frames and topics to write")
    s.add_argument("--storage", choices=STORAGES, default="mcap")
    s.add_argument("--force", action="store_true", help="replace the bag if it exists")
    s.set_defaults(func=cmd_export)

    s = sub.add_parser("record", help="record a live stream of the recording format over TCP")
    s.add_argument("--listen", required=True, type=_address, metavar="HOST:PORT",
                   help="address to listen on (port 0: any free port, printed)")  # fmt: skip
    s.add_argument("-o", "--output", required=True, help="recording to write (.jsonl)")
    s.add_argument("--recognise-every", type=_positive_float, default=2.0, metavar="S",
                   help="recognise episodes over what has arrived every S seconds")  # fmt: skip
    s.add_argument("--force", action="store_true", help="replace the output file if it exists")
    s.set_defaults(func=cmd_record)
