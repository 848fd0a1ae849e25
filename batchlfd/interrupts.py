"""A long batch cut short keeps what it has finished.

Ctrl-C raises KeyboardInterrupt; `timeout` (and a job scheduler) sends SIGTERM, which by
default ends the process at once, with nothing written. Inside :func:`sigterm_interrupts`
SIGTERM raises KeyboardInterrupt too, so the commands' one handler (print what finished,
exit 130) covers both.
"""

from __future__ import annotations

import signal
from contextlib import contextmanager


class _Terminated(KeyboardInterrupt):
    """The KeyboardInterrupt that SIGTERM raises inside :func:`sigterm_interrupts`."""


def _raise_interrupt(signum, frame) -> None:
    # A SIGTERM often comes twice: `kill` of the process group reaches `timeout` too, which
    # passes it on. The first one interrupts; repeats must not cut the report short.
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    raise _Terminated


@contextmanager
def sigterm_interrupts():
    """Inside the block SIGTERM raises KeyboardInterrupt, as Ctrl-C does. When the block ends
    otherwise (normally, by Ctrl-C, by an error) the previous handler is restored. After a
    SIGTERM it stays ignored: the caller reports what finished and exits, and a second SIGTERM
    would end the process with nothing written."""
    previous = signal.signal(signal.SIGTERM, _raise_interrupt)
    terminated = False
    try:
        yield
    except _Terminated:
        terminated = True
        raise
    finally:
        if not terminated:
            signal.signal(signal.SIGTERM, previous)
