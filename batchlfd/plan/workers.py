"""Planner calls in parallel: worker processes that each hold the domain and plan on request.

A batch of worlds needs one planner call per distinct observed state, and pyperplan plans in
Python, so the calls of one round run one after another in the caller's process (an H200 run
of 16,384 worlds spent 18% of its wall time there). :class:`PlanWorkers` starts
`python -m batchlfd.plan.workers` children as a round needs them (up to its count), sends each
the domain's PDDL text once, and then hands out (init, goal) requests one at a time to
whichever child is free: a round's requests all at once (:meth:`PlanWorkers.solve`), or one by
one without waiting for their answers (:meth:`PlanWorkers.submit`, :meth:`PlanWorkers.receive`),
which is how an executor plans while its worlds step on.

Children are plain subprocesses, not `multiprocessing` ones: a forked child would inherit the
caller's CUDA context and threads, and a spawned one re-imports the caller's main script,
which breaks every script without a ``__main__`` guard. Requests and answers are pickles over
a pipe of each child's own. What a child prints (its stdout and stderr, a planner's messages
included) goes to a temporary file of its own, so that it neither mixes with the answers nor
breaks the caller's progress display; a child that dies is reported with the last line it
printed (an import error, a traceback's last line). Each child leads a process group of its
own, so Ctrl-C at the terminal reaches the caller only, which ends its children by closing
their pipes. A child still planning at
close gets SIGTERM and ends its planner's processes (ENHSP's Java, Fast Downward: unified-planning
starts each in a session of its own) before it exits; that needs /proc (Linux), elsewhere the
planner process runs on to its own end.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import tempfile
import time
from collections import deque
from collections.abc import Sequence
from multiprocessing.connection import Connection, wait
from pathlib import Path
from typing import NoReturn

from batchlfd.errors import PlanningError


def child_path() -> list[str]:
    """The caller's import path for its children, less the working directory (and the
    empty entry that stands for it) unless the caller's PYTHONPATH names it: children
    import only what the caller installed or asked for."""
    cwd = os.path.realpath(os.getcwd())
    asked = {os.path.realpath(p) for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p}
    return [p for p in sys.path
            if p and os.path.isabs(p) and (os.path.realpath(p) != cwd or cwd in asked)]  # fmt: skip


class PlanWorkers:
    """Up to `count` worker processes planning with one domain (its PDDL text) and planner."""

    def __init__(self, count: int, domain_pddl: str, cube_names: Sequence[str], planner: str,
                 timeout_s: float) -> None:  # fmt: skip
        self.count = count
        self.planner = planner
        self._setup = (domain_pddl, tuple(cube_names), planner, timeout_s)
        self._children: list[tuple[subprocess.Popen, Connection, Connection]] = []
        self._output: dict[int, object] = {}  # child pid -> the file it prints to
        self._queue: deque = deque()  # (key, init, goal) not yet sent to a child
        self._working: dict[Connection, object] = {}  # a child's answer pipe -> its request's key
        self._answers: dict = {}  # key -> outcome, come in and not yet taken
        self._calls = 0

    def __len__(self) -> int:
        return len(self._children)

    def start(self, n: int) -> None:
        """Start children until there are `n` (at most `count`) without waiting for them: each
        imports its planner and reads the domain while the caller goes on."""
        env = dict(os.environ, PYTHONPATH=os.pathsep.join(child_path()))
        while len(self._children) < min(n, self.count):
            fds, output = [], None
            try:
                output = tempfile.TemporaryFile()  # noqa: SIM115  (closed by close())
                req_r, req_w = os.pipe()
                fds += [req_r, req_w]
                ans_r, ans_w = os.pipe()
                fds += [ans_r, ans_w]
                child = subprocess.Popen(
                    # -P: the working directory is not put first on the child's sys.path, so a
                    # module of the same name there (unified_planning/, ...) is never imported.
                    [sys.executable, "-P", "-m", "batchlfd.plan.workers", str(req_r), str(ans_w)],
                    pass_fds=(req_r, ans_w),
                    stdin=subprocess.DEVNULL,
                    stdout=output,
                    stderr=output,
                    env=env,
                    process_group=0,
                )
            except OSError as exc:
                for fd in fds:
                    os.close(fd)
                if output is not None:
                    output.close()
                self.close()
                raise PlanningError(f"cannot start a {self.planner} worker process ({exc})") from None
            os.close(req_r)
            os.close(ans_w)
            self._output[child.pid] = output
            send, recv = Connection(req_w, readable=False), Connection(ans_r, writable=False)
            self._children.append((child, send, recv))
            self._send(send, self._setup)

    def _send(self, send: Connection, message) -> None:
        try:
            send.send(message)
        except OSError:  # the child has gone
            self._died(next(c for c, s, _ in self._children if s is send))

    def _died(self, child: subprocess.Popen) -> NoReturn:
        """End the pool and raise: `child` has gone."""
        try:
            code = child.wait(timeout=1)
        except subprocess.TimeoutExpired:
            code = None
        last = self._last_line(child) if code is not None and code > 0 else ""
        self.close()
        how = f"killed by signal {-code}" if code is not None and code < 0 else f"exit code {code}"
        said = f": {last}" if last else ""
        raise PlanningError(f"a {self.planner} worker process died ({how}){said}")

    def _last_line(self, child: subprocess.Popen) -> str:
        """The last line `child` printed (from the last 4 KiB of its output), or ''."""
        output = self._output.get(child.pid)
        if output is None:
            return ""
        try:
            output.seek(max(0, os.fstat(output.fileno()).st_size - 4096))
            lines = output.read().decode("utf-8", "replace").splitlines()
        except OSError:
            return ""
        return next((line.strip() for line in reversed(lines) if line.strip()), "")

    def solve(self, inits: Sequence, goal: frozenset) -> list:
        """The outcome of each initial state, in order; the children plan in parallel.
        Requests submitted before and still open go on; their answers are kept for
        :meth:`receive`."""
        keys = [("solve", self._calls, i) for i in range(len(inits))]
        self._calls += 1
        for key, init in zip(keys, inits, strict=True):
            self.submit(key, init, goal)
        while not all(k in self._answers for k in keys):
            self._collect(None)
        return [self._answers.pop(k) for k in keys]

    def submit(self, key, init, goal: frozenset) -> None:
        """Ask for `init`'s outcome without waiting: the first free child takes it (children
        start as the open requests need them, up to `count`); :meth:`receive` gives it back
        under `key`."""
        self._queue.append((key, init, goal))
        self._dispatch()

    def receive(self, timeout_s: float | None = 0.0) -> dict:
        """The answers of submitted requests that have come in ({key: outcome}), waiting up
        to `timeout_s` (None: without limit) for the first when none has."""
        if not self._answers:
            self._collect(timeout_s)
        done, self._answers = self._answers, {}
        return done

    def _dispatch(self) -> None:
        self.start(len(self._working) + len(self._queue))
        for _, send, recv in self._children:
            if not self._queue:
                break
            if recv not in self._working:
                key, init, goal = self._queue.popleft()
                self._working[recv] = key
                self._send(send, (init, goal))

    def _collect(self, timeout_s: float | None) -> None:
        """Take in the answers ready within `timeout_s` and hand the queued requests on."""
        if not self._working:
            return
        for recv in wait(list(self._working), timeout_s):
            key = self._working.pop(recv)
            try:
                ok, out = recv.recv()
            except (EOFError, OSError):
                self._died(next(c for c, _, r in self._children if r is recv))
            if not ok:
                self.close()
                raise PlanningError(out)
            self._answers[key] = out
        self._dispatch()

    def terminate(self) -> None:
        """SIGTERM every child: each ends its planner processes, then itself. Safe while
        another thread waits in :meth:`solve` (the pipes stay open; that thread sees the child
        gone and raises); :meth:`close` is still due."""
        for child, _, _ in self._children:
            if child.poll() is None:
                child.terminate()

    def close(self, wait_s: float = 5.0) -> None:
        """End the children: each exits when its request pipe closes; those still planning after
        `wait_s` (all together) get SIGTERM, and are killed if still there 1 s later."""
        for _, send, recv in self._children:
            send.close()
            recv.close()
        deadline = time.monotonic() + wait_s
        busy = []
        for child, _, _ in self._children:
            try:
                child.wait(timeout=max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                child.terminate()  # it ends its planner process, then itself
                busy.append(child)
        deadline = time.monotonic() + 1.0
        for child in busy:
            try:
                child.wait(timeout=max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                child.kill()
                child.wait()
        self._children = []
        self._queue.clear()
        self._working.clear()
        self._answers.clear()
        for output in self._output.values():
            output.close()
        self._output = {}


def _end_planners(signum, frame) -> None:
    """SIGTERM in a child: kill the planner processes it started (each leads a session of its
    own; found through /proc), then the child's own process group, itself included, which
    also takes a planner caught between its fork and its new session."""
    me = str(os.getpid())
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            ppid = stat.read_text().rsplit(")", 1)[1].split()[1]
            if ppid == me:
                os.killpg(int(stat.parent.name), signal.SIGKILL)
        except (OSError, IndexError):  # gone meanwhile, or not ours to kill
            pass
    os.killpg(0, signal.SIGKILL)


def _serve(req_fd: int, ans_fd: int) -> None:
    signal.signal(signal.SIGTERM, _end_planners)
    recv, send = Connection(req_fd, writable=False), Connection(ans_fd, readable=False)
    try:
        domain_pddl, cube_names, planner, timeout_s = recv.recv()
    except (EOFError, OSError):
        return
    try:
        from unified_planning.io import PDDLReader

        from batchlfd.plan.solve import solve

        domain, broken = PDDLReader().parse_problem_string(domain_pddl), ""
        kinds: dict = {}  # the kinds of its problems, worked out once (see `solve`)
    except Exception as exc:  # answered to every request: the caller raises it as one line
        domain, broken = None, f"a {planner} worker process cannot read the domain ({exc})"
    while True:
        try:
            init, goal = recv.recv()
        except (EOFError, OSError):  # the caller closed the pipe, or has gone
            return
        if broken:
            answer = (False, broken.splitlines()[0])
        else:
            try:
                answer = (True, solve(domain, cube_names, init, goal, planner, timeout_s, kinds=kinds))
            except Exception as exc:  # PlanningError and what else a planner raises, as one line
                answer = (False, str(exc).splitlines()[0] if str(exc) else type(exc).__name__)
        try:
            send.send(answer)
        except OSError:  # the caller has gone (interrupted): nothing to answer
            return


if __name__ == "__main__":
    _serve(int(sys.argv[1]), int(sys.argv[2]))
