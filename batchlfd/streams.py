"""Keep stdout for what a command writes: what native code prints goes to stderr.

mujoco-warp reports solver overflows ("linesearch iterations limit reached ...") with device
printf, which lands on file descriptor 1 whatever Python's ``sys.stdout`` is. On an H100 at
16,384 worlds that was 109 such lines in the first 1,800 physics steps, between the JSON rows
of ``bench rollouts --format json``. After :func:`native_prints_to_stderr`,
descriptor 1 is the process's stderr and ``sys.stdout`` writes to a copy of the old stdout, so
Python's output (tables, JSON) stays where it was and native prints become diagnostics.
"""

from __future__ import annotations

import os
import sys


def native_prints_to_stderr() -> None:
    """Point file descriptor 1 at stderr and ``sys.stdout`` at the original stdout."""
    sys.stdout.flush()
    stdout_copy = os.dup(1)
    os.dup2(2, 1)
    sys.stdout = os.fdopen(
        stdout_copy, "w", buffering=1, encoding=sys.stdout.encoding, errors=sys.stdout.errors
    )
