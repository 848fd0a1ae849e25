"""Planner calls in parallel: worker processes that each hold the domain and plan on request.

A batch of worlds needs one planner call per distinct observed state, and pyperplan plans in
Python, so the calls of one round run one after another in the caller's process (an H200 run
of 16,384 worlds spent 18% of its wall time there). :class:`PlanWorkers` starts
`python -m batchlfd.plan.workers` children as a round needs them (up to its count), sends each
the domain's PDDL text once, and then hands out (init, goal) requests one at a time to
whichever child is free.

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
        # Requests (init, goal): asked for and not yet taken by solve(), waiting to be sent,
        # sent to each child (its answers come back in that order), and answered.
        self._asked: set = set()
        self._backlog: deque = deque()
        self._in_hand: dict[Connection, deque] = {}
        self._answers: dict = {}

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

    def submit(self, inits: Sequence, goal: frozenset, depth: int = 1) -> None:
        """Queue a request for each initial state not already asked for; each child is given
        up to `depth` at a time (the rest wait here and go out as answers come back), so a
        caller that goes on with other work meanwhile keeps the children planning."""
        self.start(self.count if depth > 1 else len(inits))
        for init in inits:
            key = (init, goal)
            if key not in self._asked:
                self._asked.add(key)
                self._backlog.append(key)
        self._receive(block=False)
        self._pump(depth)

    def solve(self, inits: Sequence, goal: frozenset) -> list:
        """The outcome of each initial state, in order; the children plan in parallel (with
        what :meth:`submit` queued earlier: an answer already in is not asked again)."""
        self.submit(inits, goal)
        keys = [(init, goal) for init in inits]
        while any(k not in self._answers for k in keys):
            if not self._receive(block=True) and not self._backlog:
                # Asked for and neither queued nor in a child's hands (an interrupt cut
                # the bookkeeping short): ask again rather than wait for nothing.
                self._backlog.extend(k for k in keys if k not in self._answers)
            self._pump(1)
        outs = [self._answers[k] for k in keys]
        for k in keys:
            self._answers.pop(k, None)
            self._asked.discard(k)
        return outs

    def _pump(self, depth: int) -> None:
        """Send queued requests to the children with fewer than `depth` in hand."""
        for _, _, recv in self._children:
            self._in_hand.setdefault(recv, deque())
        senders = {recv: send for _, send, recv in self._children}
        while self._backlog:
            recv = min(self._in_hand, key=lambda r: len(self._in_hand[r]))
            if len(self._in_hand[recv]) >= depth:
                return
            key = self._backlog.popleft()
            self._send(senders[recv], key)
            self._in_hand[recv].append(key)

    def asked(self, init, goal: frozenset) -> bool:
        """Whether a request for (init, goal) is queued, being planned or answered."""
        return (init, goal) in self._asked

    def poll(self, depth: int) -> None:
        """Take every answer that is in and hand the children queued requests, up to `depth`
        each, without waiting: between a caller's requests the children keep planning."""
        self._receive(block=False)
        self._pump(depth)

    def _receive(self, block: bool) -> bool:
        """Take every answer that is in (with `block`, wait for at least one); False when no
        child has a request in hand."""
        timeout = None if block else 0
        while True:
            busy = [recv for recv, queue in self._in_hand.items() if queue]
            if not busy:
                return False
            ready = wait(busy, timeout=timeout)
            if not ready:
                return True
            for recv in ready:
                try:
                    ok, out = recv.recv()
                except (EOFError, OSError):
                    self._died(next(c for c, _, r in self._children if r is recv))
                if not ok:
                    self.close()
                    raise PlanningError(out)
                self._answers[self._in_hand[recv].popleft()] = out
            timeout = 0  # then take whatever else is in, without waiting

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
        self._asked, self._backlog, self._in_hand, self._answers = set(), deque(), {}, {}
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
                answer = (True, solve(domain, cube_names, init, goal, planner, timeout_s))
            except Exception as exc:  # PlanningError and what else a planner raises, as one line
                answer = (False, str(exc).splitlines()[0] if str(exc) else type(exc).__name__)
        try:
            send.send(answer)
        except OSError:  # the caller has gone (interrupted): nothing to answer
            return


if __name__ == "__main__":
    _serve(int(sys.argv[1]), int(sys.argv[2]))
