"""A learned domain bound to a planner: the plan cache and planning a round of worlds in
parallel worker processes (:class:`Planner`)."""

from __future__ import annotations

import os
import weakref
from collections.abc import Callable, Iterable, Sequence
from dataclasses import replace

from unified_planning.shortcuts import (
    Problem,
)

from batchlfd.errors import PlanningError
from batchlfd.learn.domain import domain_digest, domain_text
from batchlfd.plan.solve import (
    DEFAULT_PLANNER,
    PLANNERS,
    PlanCache,
    PlanOutcome,
    ensure_java,
    solve,
)
from batchlfd.symbols import Atom, State


def usable_cpus() -> int:
    """The CPUs this process may run on (its affinity mask where the OS has one)."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


def default_workers() -> int:
    """Planner worker processes for :meth:`Planner.plan_many`: the CPUs this process may
    use, at most 16."""
    return min(16, usable_cpus())


class Planner:
    """A learned domain bound to a planner, with its digest computed once and a plan cache:
    a repeated (init, goal) costs a dictionary look-up.

    :meth:`plan_many` spreads a round's planner calls over `workers` processes (default
    :func:`default_workers`; 1 plans in this process)."""

    def __init__(
        self,
        domain: Problem,
        cube_names: Sequence[str],
        planner: str = DEFAULT_PLANNER,
        timeout_s: float = 60.0,
        cache: PlanCache | None = None,
        workers: int | None = None,
    ) -> None:
        if planner not in PLANNERS:
            raise PlanningError(f"unknown planner {planner!r} (choose from {', '.join(PLANNERS)})")
        self.domain = domain
        self.cube_names = tuple(cube_names)
        self.planner = planner
        self.timeout_s = timeout_s
        self.cache = cache if cache is not None else PlanCache()
        self.digest = domain_digest(domain)
        self.workers = default_workers() if workers is None else max(1, workers)
        self.calls = 0
        self.kinds: dict = {}  # the kinds of this domain's problems (see `solve`)
        self._pool = None  # PlanWorkers, started by the first round that needs two calls
        self._asked: set[tuple[State, frozenset[Atom]]] = set()  # `request`'s open calls
        self._timeouts: dict = {}  # (init, goal) -> (its call's timeout, taken by a request)
        self._fresh: set = set()  # answers `collect` took in that no request has taken yet

    def plan(self, init: State, goal: Iterable[Atom]) -> PlanOutcome:
        misses = self.cache.misses
        out = solve(
            self.domain,
            self.cube_names,
            init,
            goal,
            self.planner,
            self.timeout_s,
            self.cache,
            self.digest,
            self.kinds,
        )
        self.calls += self.cache.misses - misses
        return out

    def plan_many(self, inits: Sequence[State], goal: Iterable[Atom]) -> list[PlanOutcome]:
        """One outcome per initial state, as `plan` on each in turn gives (the first
        occurrence of a new state is a planner call, its repeats are cache hits), with the
        calls for the distinct new states made at once in the worker processes. Two
        differences: the repeats of a state whose call timed out share that timeout instead
        of calling again, and the timeout is wall-clock, so calls that share the CPUs can time
        out where calls one after another would not."""
        goal = frozenset(goal)
        inits = [frozenset(i) for i in inits]
        new: dict[State, list[int]] = {}  # a state without a cached plan -> where it occurs
        for i, init in enumerate(inits):
            if not goal <= init and (self.digest, init, goal, self.planner) not in self.cache.entries:
                new.setdefault(init, []).append(i)
        shared = self.cache.shared
        if shared is not None and new:
            # States another process has planned: cache hits here, not planner calls.
            found = shared.get_many([(self.digest, init, goal, self.planner) for init in new])
            self.cache.entries.update(found)
            new = {i: w for i, w in new.items() if (self.digest, i, goal, self.planner) not in found}
        if self.workers < 2 or len(new) < 2:
            outs = [self.plan(init, goal) for init in inits]
            self._publish(new, goal)
            return outs
        try:
            solved = self._workers_pool().solve(list(new), goal)
        except PlanningError:
            self.close()  # the pool has ended its children; a later round starts new ones
            raise
        outs: dict[int, PlanOutcome] = {}
        for (init, where), out in zip(new.items(), solved, strict=True):
            self.calls += 1
            self.cache.misses += 1
            if out.status != "timeout":
                self.cache.entries[(self.digest, init, goal, self.planner)] = out
            outs[where[0]] = out
            for i in where[1:]:  # repeats: cache hits, or the same timeout (never cached)
                if out.status != "timeout":
                    self.cache.hits += 1
                outs[i] = replace(out, cached=True) if out.status != "timeout" else out
        self._publish(new, goal)
        return [outs[i] if i in outs else self.plan(init, goal) for i, init in enumerate(inits)]

    def request(self, inits: Sequence[State], goal: Iterable[Atom]) -> list[PlanOutcome | None]:
        """Like :meth:`plan_many` without waiting: the outcome of each initial state the cache
        (or the shared cache) holds, and None for the others, whose calls go to the worker
        processes (a state already asked for is not asked again); :meth:`collect` takes
        their answers into the cache. With fewer than two workers it plans as `plan_many`."""
        if self.workers < 2:
            return self.plan_many(inits, goal)
        goal = frozenset(goal)
        inits = [frozenset(i) for i in inits]
        new = dict.fromkeys(i for i in inits if not goal <= i and (self.digest, i, goal, self.planner)
                            not in self.cache.entries and (i, goal) not in self._asked
                            and (i, goal) not in self._timeouts)  # fmt: skip
        shared = self.cache.shared
        if shared is not None and new:
            found = shared.get_many([(self.digest, i, goal, self.planner) for i in new])
            self.cache.entries.update(found)
            new = dict.fromkeys(i for i in new if (self.digest, i, goal, self.planner) not in found)
        if new:
            pool = self._workers_pool()
            try:
                for init in new:
                    pool.submit((init, goal), init, goal)
                    self._asked.add((init, goal))
                    self.calls += 1  # counted when asked, in the run that asked
                    self.cache.misses += 1
            except PlanningError:
                self.close()
                raise
        outs: list[PlanOutcome | None] = []
        for init in inits:
            key = (self.digest, init, goal, self.planner)
            if (init, goal) in self._fresh and key in self.cache.entries:
                # the first to take a call's answer: its call, counted when it was asked
                self._fresh.discard((init, goal))
                outs.append(self.cache.entries[key])
            elif goal <= init or key in self.cache.entries:
                outs.append(self.plan(init, goal))  # already satisfied, or a cache hit
            elif (init, goal) in self._timeouts:
                out, _ = self._timeouts[(init, goal)]
                self._timeouts[(init, goal)] = (out, True)
                outs.append(out)
            else:
                outs.append(None)
        return outs

    @property
    def asked(self) -> int:
        """Calls :meth:`request` sent whose answers :meth:`collect` has not taken in."""
        return len(self._asked)

    def collect(self, until: Callable[[], bool] | None = None, poll_s: float = 0.002) -> None:
        """Take the answers of :meth:`request`'s calls into the cache: those that have come
        in, then, while calls are open and `until()` is false, those that come meanwhile
        (`until` None: no waiting). A call that timed out is not cached: it is the answer of
        the requests of its state until the collect after the first of them took it, and
        asked again after."""
        self._timeouts = {k: v for k, v in self._timeouts.items() if not v[1]}
        self._fresh.clear()  # answers taken in before and not asked for since: hits now
        if self._pool is None or not self._asked:
            return
        try:
            done = self._pool.receive(0.0)
            while True:
                for (init, goal), out in done.items():
                    self._asked.discard((init, goal))
                    if out.status == "timeout":
                        self._timeouts[(init, goal)] = (out, False)
                    else:
                        self.cache.entries[(self.digest, init, goal, self.planner)] = out
                        self._fresh.add((init, goal))
                        self._publish([init], goal)
                if not self._asked or until is None or until():
                    return
                done = self._pool.receive(poll_s)
        except PlanningError:
            self.close()
            raise

    def _publish(self, inits, goal: frozenset[Atom]) -> None:
        """Give the shared cache (if any) the outcomes planned here for `inits`."""
        if self.cache.shared is None:
            return
        keys = [(self.digest, init, goal, self.planner) for init in inits]
        items = {k: self.cache.entries[k] for k in keys if k in self.cache.entries}
        if items:
            self.cache.shared.put_many(items)

    def _workers_pool(self):
        if self._pool is None:
            if self.planner == "enhsp":
                ensure_java()  # the children inherit PATH
            from batchlfd.plan.workers import PlanWorkers

            self._pool = PlanWorkers(
                self.workers, domain_text(self.domain), self.cube_names, self.planner, self.timeout_s
            )
            weakref.finalize(self, self._pool.close)
        return self._pool

    # Batches smaller than this rarely plan two new states in one round (`make run`'s 2 worlds
    # a goal never did), so their workers stay lazy.
    PRESTART_WORLDS = 64

    def start_workers(self, worlds: int) -> None:
        """For a batch of `worlds` (at least PRESTART_WORLDS), start all the worker processes
        now, without waiting: they import the planner and read the domain while the caller
        builds its simulation. Otherwise the first rounds start them as they need more, and
        each such round waits for its new children (run 12's first rounds on the H100 host:
        5.4-5.5 s of plan for 4-8 calls)."""
        if self.workers >= 2 and worlds >= self.PRESTART_WORLDS:
            self._workers_pool().start(self.workers)

    def close(self) -> None:
        """Stop the worker processes (a later round starts new ones)."""
        if self._pool is not None:
            self._pool.close()
            self._pool = None
        self._asked.clear()
        self._timeouts.clear()
        self._fresh.clear()
