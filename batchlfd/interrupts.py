"""A long batch cut short keeps what it has finished.

Ctrl-C raises KeyboardInterrupt; `timeout` (and a job scheduler) sends SIGTERM, which by
default ends the process at once, with nothing written. Inside :func:`sigterm_interrupts`
SIGTERM raises KeyboardInterrupt too, so the commands' one handler (print what finished,
exit 130) covers both.
"""

from __future__ import annotations

import signal
from contextlib import contextmanager


def _raise_interrupt(signum, frame) -> None:
    raise KeyboardInterrupt


@contextmanager
def sigterm_interrupts():
    """Inside the block SIGTERM raises KeyboardInterrupt, as Ctrl-C does; the previous
    handler is restored after it."""
    previous = signal.signal(signal.SIGTERM, _raise_interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)
