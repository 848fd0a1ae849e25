"""Planner calls in parallel: worker processes that each hold the domain and plan on request.

A batch of worlds needs one planner call per distinct observed state, and pyperplan plans in
Python, so the calls of one round run one after another in the caller's process (an H200 run
of 16,384 worlds spent 18% of its wall time there, session 16). :class:`PlanWorkers` starts
`python -m batchlfd.plan_workers` children, sends each the domain's PDDL text once, and then
hands out (init, goal) requests one at a time to whichever child is free.

Children are plain subprocesses, not `multiprocessing` ones: a forked child would inherit the
caller's CUDA context and threads, and a spawned one re-imports the caller's main script,
which breaks every script without a ``__main__`` guard. Requests and answers are pickles over
a pipe of each child's own (its stdout goes to stderr, so what a planner prints cannot mix
with answers).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from collections.abc import Sequence
from multiprocessing.connection import Connection, wait

from batchlfd.errors import PlanningError


class PlanWorkers:
    """`count` worker processes planning with one domain (its PDDL text) and planner."""

    def __init__(self, count: int, domain_pddl: str, cube_names: Sequence[str], planner: str,
                 timeout_s: float) -> None:  # fmt: skip
        self.planner = planner
        env = dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in sys.path if p))
        self._children: list[tuple[subprocess.Popen, Connection, Connection]] = []
        try:
            for _ in range(count):
                req_r, req_w = os.pipe()
                ans_r, ans_w = os.pipe()
                child = subprocess.Popen(
                    [sys.executable, "-m", "batchlfd.plan_workers", str(req_r), str(ans_w)],
                    pass_fds=(req_r, ans_w),
                    stdin=subprocess.DEVNULL,
                    env=env,
                )
                os.close(req_r)
                os.close(ans_w)
                send, recv = Connection(req_w, readable=False), Connection(ans_r, writable=False)
                send.send((domain_pddl, tuple(cube_names), planner, timeout_s))
                self._children.append((child, send, recv))
        except OSError as exc:
            self.close()
            raise PlanningError(f"cannot start {planner} worker processes ({exc})") from None

    def __len__(self) -> int:
        return len(self._children)

    def solve(self, inits: Sequence, goal: frozenset) -> list:
        """The outcome of each initial state, in order; the children plan in parallel."""
        outs: list = [None] * len(inits)
        todo = list(range(len(inits)))[::-1]
        working: dict[Connection, int] = {}
        for _, send, recv in self._children:
            if todo:
                i = todo.pop()
                send.send((inits[i], goal))
                working[recv] = i
        while working:
            for recv in wait(list(working)):
                i = working.pop(recv)
                try:
                    ok, out = recv.recv()
                except (EOFError, OSError):
                    code = next(c.poll() for c, _, r in self._children if r is recv)
                    self.close()
                    raise PlanningError(
                        f"a {self.planner} worker process died (exit code {code})"
                    ) from None
                if not ok:
                    self.close()
                    raise PlanningError(out)
                outs[i] = out
                if todo:
                    j = todo.pop()
                    send = next(s for _, s, r in self._children if r is recv)
                    send.send((inits[j], goal))
                    working[recv] = j
        return outs

    def close(self) -> None:
        """End the children (each exits when its request pipe closes)."""
        for _, send, recv in self._children:
            send.close()
            recv.close()
        for child, _, _ in self._children:
            try:
                child.wait(timeout=5)
            except subprocess.TimeoutExpired:
                child.kill()
        self._children = []


def _serve(req_fd: int, ans_fd: int) -> None:
    from unified_planning.io import PDDLReader

    from batchlfd.planning import solve

    os.dup2(2, 1)  # what a planner prints goes to stderr, not into the answers
    # Ctrl-C reaches the whole process group: the caller decides, and ends its children by
    # closing their pipes (no traceback from each child).
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    recv, send = Connection(req_fd, writable=False), Connection(ans_fd, readable=False)
    domain_pddl, cube_names, planner, timeout_s = recv.recv()
    domain = PDDLReader().parse_problem_string(domain_pddl)
    while True:
        try:
            init, goal = recv.recv()
        except (EOFError, OSError):  # the caller closed the pipe, or has gone
            return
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
