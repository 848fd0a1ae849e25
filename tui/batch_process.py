"""A batch in a process of its own, so that simulating worlds on the CPU never starves the
UI (Warp's CPU launches and MuJoCo C hold the interpreter while they run). No widgets here.

:func:`run_batch_process` starts the child (``python -m batchlfd.tui.batch_process``, as the
planner's worker processes are started: its own interpreter, talking over two pipes), sends
it the batch and relays its reports (progress, finished (goal, mode) runs, the results) to
the caller's callbacks. A cancel asks the child to stop at its next progress report (the
finished runs are kept); abandoning it (the UI quits) ends the child at once.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import threading
from collections.abc import Callable, Sequence
from multiprocessing.connection import Connection

from batchlfd.errors import BatchLfdError
from batchlfd.execute.batch import BatchParameters

POLL_S = 0.1


class BatchProcessError(BatchLfdError):
    """The batch's process failed (names the cause)."""


def run_batch_process(
    params: BatchParameters,
    scenario,
    schemas: Sequence,
    progress: Callable[[str, str, int, int], None],
    finished: Callable[[str, str, int, int], None],
    cancel: threading.Event,
    abandon: threading.Event | None = None,
    started: Callable[[int], None] | None = None,
) -> dict | None:
    """Run the batch in a child process; returns its results (those that finished, when
    `cancel` was set), or None when `abandon` was set (the UI is quitting: the child is
    ended at once); `started` hears the child's pid. Raises BatchLfdError with the child's
    error, BatchProcessError when the child died without a word."""
    from batchlfd.plan.workers import child_path

    env = dict(os.environ, PYTHONPATH=os.pathsep.join(child_path()))
    req_r, req_w = os.pipe()
    ans_r, ans_w = os.pipe()
    output = tempfile.TemporaryFile()  # noqa: SIM115  (closed below)
    try:
        child = subprocess.Popen(
            [sys.executable, "-P", "-m", "batchlfd.tui.batch_process", str(req_r), str(ans_w)],
            pass_fds=(req_r, ans_w), stdin=subprocess.DEVNULL, stdout=output, stderr=output,
            env=env, process_group=0,
        )  # fmt: skip
    except OSError as exc:
        for fd in (req_r, req_w, ans_r, ans_w):
            os.close(fd)
        output.close()
        raise BatchProcessError(f"cannot start the batch's process ({exc})") from None
    os.close(req_r)
    os.close(ans_w)
    if started is not None:
        started(child.pid)
    send, recv = Connection(req_w, readable=False), Connection(ans_r, writable=False)
    stopped = False
    try:
        send.send((params, scenario, tuple(schemas)))
        while True:
            if abandon is not None and abandon.is_set():
                return None
            if cancel.is_set() and not stopped:
                stopped = True
                send.send("stop")
            if not recv.poll(POLL_S):
                if child.poll() is not None:
                    raise BatchProcessError(f"the batch's process ended without results "
                                            f"(exit code {child.returncode}){_last(output)}")  # fmt: skip
                continue
            try:
                kind, *rest = recv.recv()
            except EOFError:
                child.wait(timeout=5)
                raise BatchProcessError(f"the batch's process ended without results "
                                        f"(exit code {child.returncode}){_last(output)}") from None  # fmt: skip
            if kind == "progress":
                progress(*rest)
            elif kind == "mode":
                finished(*rest)
            elif kind == "results":
                return rest[0]
            else:
                raise BatchLfdError(rest[0])
    except (BrokenPipeError, OSError) as exc:
        raise BatchProcessError(f"lost the batch's process ({exc})") from None
    finally:
        send.close()
        recv.close()
        if child.poll() is None:
            child.kill()
        child.wait(timeout=5)
        output.close()


def _last(output) -> str:
    """': ' and the last line the child printed, if any."""
    output.flush()
    output.seek(0)
    lines = output.read()[-4096:].decode("utf-8", "replace").strip().splitlines()
    return f": {lines[-1]}" if lines else ""


def main(req_fd: int, ans_fd: int) -> None:
    """The child: read the batch, run it, send each report; a "stop" from the parent ends it
    at the next progress report."""
    from batchlfd.execute.batch import BatchCancelled, run_batch

    req, ans = Connection(req_fd, writable=False), Connection(ans_fd, readable=False)
    params, scenario, schemas = req.recv()
    stop = threading.Event()

    def listen() -> None:
        try:
            while req.recv() != "stop":
                pass
        except (EOFError, OSError):
            pass  # the parent has gone: so does this batch, at its next report
        stop.set()

    threading.Thread(target=listen, daemon=True).start()

    def progress(goal, mode, done, total):
        if stop.is_set():
            raise BatchCancelled
        ans.send(("progress", goal, mode, done, total))

    def finished(goal, mode, result):
        ans.send(("mode", goal, mode, result.successes, result.worlds))
        if stop.is_set():
            raise BatchCancelled

    try:
        ans.send(("results", run_batch(params, scenario, schemas, progress, finished)))
    except BatchLfdError as exc:
        ans.send(("error", str(exc)))
    except Exception as exc:  # a bug: still one line for the UI, never a silent child
        ans.send(("error", f"internal error ({type(exc).__name__}: {exc})"))


if __name__ == "__main__":
    import warnings

    warnings.filterwarnings("ignore", message="MuJoCo dependency version mismatch")
    main(int(sys.argv[1]), int(sys.argv[2]))
