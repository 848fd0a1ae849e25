"""The ``batchlfd`` command: thin subcommands over library calls.

Library errors (:class:`batchlfd.errors.BatchLfdError`) become one-line messages and exit
code 1; ``plan`` exits with the code of its status (see ``EXIT_CODES``); bad arguments exit 2.
The subcommands live in :mod:`batchlfd.commands`, one module per group.
"""

from __future__ import annotations

import argparse
import os
import sys
import warnings

from batchlfd import streams
from batchlfd.commands import bench, ingest, learn_plan, refine, run, stats, synth, tui
from batchlfd.errors import BatchLfdError, UsageError


class _Parser(argparse.ArgumentParser):
    """argparse with its errors on one line (exit code 2), like every other error."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    """The parser of every subcommand, in the order ``--help`` lists them."""
    from batchlfd.execute.charts import add_chart_parser

    p = _Parser(prog="batchlfd", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for commands in (synth, learn_plan, refine, run, stats, tui, bench):
        commands.add_parsers(sub)
    add_chart_parser(sub)
    ingest.add_parsers(sub)
    return p


def main(argv: list[str] | None = None, *, native_prints_to_stderr: bool = False) -> int:
    """Run one command. `native_prints_to_stderr` (the console entry point sets it) keeps
    native code's prints, mujoco-warp's solver warnings among them, off stdout; not for the
    TUI, which draws on the terminal itself."""
    warnings.filterwarnings("ignore", category=UserWarning, module=r"unified_planning|up_pyperplan")
    # Newton 1.8 declares mujoco ~=3.17; the 4.0 wheels this project pins are what it was tested with.
    warnings.filterwarnings("ignore", message="MuJoCo dependency version mismatch")
    parser = build_parser()
    args = parser.parse_args(argv)
    if native_prints_to_stderr and args.command != "tui":
        streams.native_prints_to_stderr()
    try:
        return args.func(args)
    except UsageError as exc:
        error_line(args.command, exc)
        return 2
    except BatchLfdError as exc:
        error_line(args.command, exc)
        return 1
    except RecursionError:
        error_line(args.command, "the input is nested too deeply to read")
        return 1
    except MemoryError:
        error_line(args.command, "out of memory (try fewer worlds, frames or configurations)")
        return 1
    except KeyboardInterrupt:
        print("batchlfd: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # a bug: still one line and a documented code; BATCHLFD_DEBUG=1 shows it
        if os.environ.get("BATCHLFD_DEBUG"):
            raise
        error_line(args.command, f"internal error ({type(exc).__name__}: {exc}); "
                   "rerun with BATCHLFD_DEBUG=1 for the traceback")  # fmt: skip
        return 70


def error_line(command: str, message) -> None:
    """One line on stderr whatever the message holds: newlines folded, characters the
    terminal cannot take (a lone surrogate in a file name) escaped."""
    text = " ".join(str(message).split("\n"))
    line = f"batchlfd {command}: error: {text}\n"
    encoding = getattr(sys.stderr, "encoding", None) or "utf-8"
    sys.stderr.write(line.encode(encoding, "backslashreplace").decode(encoding))
    sys.stderr.flush()


def entry() -> int:
    """The `batchlfd` console script."""
    return main(native_prints_to_stderr=True)


if __name__ == "__main__":
    sys.exit(entry())
