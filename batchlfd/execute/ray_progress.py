"""The driver's view of a run on Ray (:mod:`batchlfd.execute.ray_stats`): a Rich progress
bar per goal and mode, and rollouts per minute per actor and for the whole cluster."""

from __future__ import annotations

import time
from collections.abc import Sequence

from batchlfd.execute.shards import Shard, ShardResult


class ClusterProgress:
    """Rich progress of a run on Ray: one bar per goal and mode, and a line per actor and
    for the whole cluster with its rollouts per minute."""

    def __init__(self, console, shards: Sequence[Shard], worlds: int, resumed: Sequence[Shard] = ()) -> None:
        from rich.markup import escape
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            Progress,
            TextColumn,
            TimeElapsedColumn,
        )

        self.progress = Progress(
            TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
            TextColumn("{task.fields[rate]}"), TimeElapsedColumn(), console=console,
        )  # fmt: skip
        self.t0 = time.time()
        self.done_before: dict[tuple[str, str], int] = {}  # resumed and finished shards
        self.finished_now = 0  # rollouts of shards finished in this run
        self.live: dict[str, tuple[int, int, int]] = {}  # shard -> (actor, done, total)
        self.finished_names: set[str] = set()
        self.by_actor_done: dict[int, int] = {}
        self.actors: dict[int, dict] = {}
        self.tasks = {}
        for key in dict.fromkeys((s.goal, s.mode) for s in shards):
            self.done_before[key] = 0
            self.tasks[key] = self.progress.add_task(escape(f"{key[0]} {key[1]}"), total=worlds, rate="")
        for s in resumed:
            self.done_before[(s.goal, s.mode)] += s.rollouts
        self.shards = {s.name: s for s in shards}
        self.total = self.progress.add_task("all actors", total=None, rate="")
        self.actor_tasks: dict[int, int] = {}
        self._render()

    def __enter__(self) -> ClusterProgress:
        self.progress.__enter__()
        return self

    def __exit__(self, *exc) -> None:
        self.progress.__exit__(*exc)

    def finished(self, done: ShardResult) -> None:
        key = (done.shard.goal, done.shard.mode)
        self.done_before[key] += done.shard.rollouts
        self.finished_now += done.shard.rollouts
        self.finished_names.add(done.shard.name)
        actor = self.live.pop(done.shard.name, (None, 0, 0))[0]
        if actor is not None:
            self.by_actor_done[actor] = self.by_actor_done.get(actor, 0) + done.shard.rollouts
        self._render()

    def update(self, snapshot: dict) -> None:
        self.actors = snapshot["actors"]
        for name, (actor, done, total) in snapshot["shards"].items():
            if name in self.shards and name not in self.finished_names:
                self.live[name] = (actor, done, total)
        self._render()

    def _render(self) -> None:
        from rich.markup import escape

        now = time.time()
        in_flight: dict[tuple[str, str], int] = {}
        per_actor: dict[int, int] = dict(self.by_actor_done)
        for name, (actor, done, _total) in self.live.items():
            s = self.shards[name]
            in_flight[(s.goal, s.mode)] = in_flight.get((s.goal, s.mode), 0) + done
            per_actor[actor] = per_actor.get(actor, 0) + done
        for key, task in self.tasks.items():
            self.progress.update(task, completed=self.done_before[key] + in_flight.get(key, 0))
        for actor, info in sorted(self.actors.items()):
            if actor not in self.actor_tasks:
                self.actor_tasks[actor] = self.progress.add_task(
                    escape(f"actor {actor} {info['name']}"), total=None, rate=""
                )
            minutes = max(now - info["since"], 1e-9) / 60.0
            n = per_actor.get(actor, 0)
            self.progress.update(self.actor_tasks[actor], completed=n, rate=f"{n / minutes:,.1f}/min")
        total = sum(per_actor.values())
        minutes = max(now - self.t0, 1e-9) / 60.0
        self.progress.update(self.total, completed=total, rate=f"{total / minutes:,.1f}/min")
