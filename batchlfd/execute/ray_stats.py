"""Statistics across GPUs and hosts on Ray: rollout actors, a shared plan cache, progress.

`run_on_ray` hands the shards of a run (`batchlfd.execute.shards`) to a pool of `RolloutWorker`
actors (Ray's `ActorPool`: each shard goes to the next free actor). An actor holds its
simulated worlds (`ArmWorlds`, with their compiled kernels), its planner and its evaluator
across shards: one per GPU (``num_gpus=1``), or CPU actors where there is no GPU. A shard's
results depend on its rollouts alone (see `batchlfd.execute.shards`), so it does not matter which
actor runs it. Actors plan through one `SharedPlanCache` actor: a state planned by one actor
is a cache hit for the others. An actor that dies is restarted and its shard run again
(`max_restarts`, `max_task_retries`); the driver writes each shard's file as it comes back,
so a run stopped altogether loses only the shards under way (``--resume``). The driver's
progress display, `ClusterProgress`, is in `batchlfd.execute.ray_progress`.

Ray is an optional extra (``pip install 'batchlfd[ray]'``); nothing here imports it at
module level.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from batchlfd.errors import BatchLfdError, UsageError
from batchlfd.execute.ray_progress import ClusterProgress
from batchlfd.execute.shards import Shard, ShardResult, worker_name

# How often an actor reports its shard's progress (s), and restarts of a dead actor (each
# retrying the shard it had).
REPORT_S = 1.0
RESTARTS = 3


def import_ray():
    try:
        import ray
    except ImportError:
        raise UsageError("--ray needs Ray: pip install 'batchlfd[ray]'") from None
    return ray


def _driver_messages_to_stderr(on: bool) -> None:
    """Ray's driver prints its messages (task retries, worker errors) from a thread of its own,
    through `ray._private.worker.print_to_stdstream`, to `sys.stdout`, at any time until
    shutdown. While `on`, they go to stderr, so stdout carries only the command's output, and
    those about the actors this process killed at its end are left out."""
    try:
        from ray._private import worker
    except ImportError:  # another Ray layout: its messages stay where Ray puts them
        return
    plain = getattr(worker.print_to_stdstream, "plain", worker.print_to_stdstream)
    if not on:
        worker.print_to_stdstream = plain
        return

    def to_stderr(data, ignore_prefix):
        lines = [line for line in data.get("lines", []) if "killed by `ray.kill`" not in str(line)]
        if lines:
            plain({**data, "lines": lines, "is_err": True}, ignore_prefix)

    to_stderr.plain = plain
    worker.print_to_stdstream = to_stderr


class Cluster:
    """A connection to a Ray cluster for a `with` block: the one this process already has,
    the cluster at `address`, or a local Ray instance started here (and shut down at the end),
    with Ray's own logging kept quiet."""

    def __init__(self, address: str | None = None) -> None:
        self.address = address or None
        self.started = False

    def __enter__(self) -> Cluster:
        ray = import_ray()
        self.ray = ray
        if not ray.is_initialized():
            quiet = {"logging_level": logging.ERROR, "log_to_driver": False}
            try:
                if self.address:
                    ray.init(address=self.address, **quiet)
                else:
                    ray.init(include_dashboard=False, **quiet)
            except (ConnectionError, ValueError, RuntimeError) as exc:
                where = self.address or "a local instance"
                first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
                raise UsageError(f"--ray: cannot start or join {where} ({first})") from None
            self.started = True
        _driver_messages_to_stderr(True)
        return self

    def __exit__(self, *exc) -> None:
        try:
            if self.started:
                self.ray.shutdown()
        finally:
            # A connection this process had before keeps the messages on stderr: late ones
            # about the actors killed at the end still come.
            if self.started:
                _driver_messages_to_stderr(False)

    def resources(self) -> tuple[int, int]:
        """(GPUs, CPUs) of the whole cluster."""
        res = self.ray.cluster_resources()
        return int(res.get("GPU", 0)), int(res.get("CPU", 0))


def actor_plan(cluster: Cluster, device: str | None, actors: int | None) -> tuple[str, int]:
    """(the actors' device, "cuda" or "cpu"; how many actors): one per GPU by default, or
    2 CPU actors on a cluster without GPUs or with ``--device cpu``. Refuses more actors
    than the cluster can place (Ray would wait for them for ever)."""
    gpus, cpus = cluster.resources()
    if device is None:
        kind = "cuda" if gpus else "cpu"
    elif device == "cpu":
        kind = "cpu"
    elif device.startswith("cuda"):
        kind = "cuda"
        if not gpus:
            raise UsageError(f"--device {device}: the Ray cluster has no GPU")
    else:
        raise UsageError(f"--device: expected cpu or cuda[:N], got {device!r}")
    have = gpus if kind == "cuda" else cpus
    count = actors if actors is not None else (gpus if kind == "cuda" else min(2, max(1, cpus)))
    if count < 1:
        raise UsageError(f"--ray-actors must be at least 1, got {count}")
    if count > have:
        what = "GPUs" if kind == "cuda" else "CPUs"
        raise UsageError(f"--ray-actors {count}: the Ray cluster has {have} {what}")
    return kind, count


class SharedPlanCache:
    """The plan cache of all actors (a Ray actor): (domain digest, state, goal, planner) ->
    outcome. The first outcome for a key is kept."""

    def __init__(self) -> None:
        self.entries: dict = {}
        self.asked = 0
        self.found = 0

    def get_many(self, keys: Sequence) -> dict:
        self.asked += len(keys)
        out = {k: self.entries[k] for k in keys if k in self.entries}
        self.found += len(out)
        return out

    def put_many(self, items: dict) -> None:
        for k, v in items.items():
            self.entries.setdefault(k, v)

    def stats(self) -> dict:
        return {"entries": len(self.entries), "asked": self.asked, "found": self.found}


class SharedCacheClient:
    """`PlanCache.shared` for an actor: look-ups wait for the answer, publishing does not."""

    def __init__(self, actor) -> None:
        self.actor = actor

    def get_many(self, keys: Sequence) -> dict:
        import ray

        return ray.get(self.actor.get_many.remote(list(keys)))

    def put_many(self, items: dict) -> None:
        self.actor.put_many.remote(items)


class ProgressBoard:
    """What every actor last said about its shard (a Ray actor the driver reads)."""

    def __init__(self) -> None:
        self.shards: dict[str, tuple[int, int, int]] = {}  # shard -> (actor, done, total)
        self.actors: dict[int, dict] = {}  # actor -> {"name", "since"}

    def report(self, actor: int, name: str, shard: str, done: int, total: int) -> None:
        self.actors.setdefault(actor, {"name": name, "since": time.time()})["name"] = name
        self.shards[shard] = (actor, done, total)

    def snapshot(self) -> dict:
        return {"shards": dict(self.shards), "actors": {k: dict(v) for k, v in self.actors.items()},
                "now": time.time()}  # fmt: skip


@dataclass(frozen=True)
class WorkerSetup:
    """What every rollout actor needs to run any shard of the run."""

    scenario: object
    schemas: tuple
    planner: str
    planner_timeout_s: float
    planner_workers: int
    spec: object
    seed: int
    max_replans: int
    jitter_m: float
    config: object  # SimConfig
    slots: int  # worlds each actor simulates at once
    device: str  # the actor's Warp device
    worlds: int  # rollouts per goal and mode in the whole run
    replay: object = None  # batchlfd.execute.replay.ReplayChoice, or None
    replay_every: int = 1  # control frames between replay frames


class RolloutWorker:
    """Runs shards (a Ray actor): its worlds, planner and evaluator are built once."""

    def __init__(self, setup: WorkerSetup, index: int, cache: str = "", board: str = "") -> None:
        import ray
        import warp as wp

        wp.config.quiet = True
        from batchlfd.execute.sim.worlds import ArmWorlds
        from batchlfd.learn.domain import build_domain
        from batchlfd.plan.planner import Planner

        self.setup = setup
        self.index = index
        # The helpers by name: a restarted actor finds them again (a handle passed as an
        # argument would keep the creation task's arguments in the object store).
        self.board = ray.get_actor(board) if board else None
        cache = ray.get_actor(cache) if cache else None
        self.planner = Planner(build_domain(list(setup.schemas)), setup.scenario.cube_names,
                               setup.planner, setup.planner_timeout_s, workers=setup.planner_workers)  # fmt: skip
        if cache is not None:
            self.planner.cache.shared = SharedCacheClient(cache)
        self.planner.start_workers(setup.slots)
        # An actor that cannot simulate says so at its first task, as that task's error (a
        # failing constructor would kill the actor, and Ray would retry it and print each
        # retry's traceback).
        self.unusable = ""
        if setup.device.startswith("cuda") and not wp.is_cuda_available():
            import os
            import socket

            visible = os.environ.get("CUDA_VISIBLE_DEVICES", "unset")
            self.unusable = (f"Ray gave an actor on {socket.gethostname()} a GPU (CUDA_VISIBLE_DEVICES="
                             f"{visible}), but Warp finds no CUDA device there; check its driver")  # fmt: skip
            self.sim, self.name = None, worker_name(setup.device)
            return
        self.sim = ArmWorlds(setup.scenario.edges_m, setup.slots, device=setup.device, config=setup.config)
        self.name = worker_name(self.sim.device)

    def _check_usable(self) -> None:
        if self.unusable:
            from batchlfd.errors import DeviceError

            raise DeviceError(self.unusable)

    def where(self) -> str:
        return self.name

    def pid(self) -> int:
        import os

        return os.getpid()

    def warm_up(self) -> float:
        """Compile the kernels (and capture the graph) before anything is timed; seconds."""
        from batchlfd.execute.stats import warm_up

        self._check_usable()
        t0 = time.perf_counter()
        warm_up(self.sim, self.setup.scenario, monitor=True)
        return time.perf_counter() - t0

    def run_shard(self, shard: Shard) -> ShardResult:
        from batchlfd.execute import stats

        self._check_usable()
        s = self.setup
        last = [0.0]

        def progress(goal, mode, done, total, executor=None) -> None:
            now = time.monotonic()
            if self.board is not None and (done >= total or now - last[0] >= REPORT_S):
                last[0] = now
                self.board.report.remote(self.index, self.name, shard.name, done, total)

        progress(shard.goal, shard.mode, 0, shard.rollouts)
        started = time.time()
        res = stats.run_goal(
            s.scenario, shard.goal, list(s.schemas), s.worlds, s.spec, s.seed, self.sim.device,
            s.max_replans, self.planner, sim_worlds=self.sim, progress=progress, jitter_m=s.jitter_m,
            modes=(shard.mode,), batch=s.slots, rollouts=(shard.start, shard.stop),
            replay=s.replay, replay_every=s.replay_every,
        )  # fmt: skip
        return ShardResult(shard, res[shard.mode], started, time.time(), self.name)


def start_actors(setup: WorkerSetup, count: int, kind: str, helpers: tuple[str, str] = ("", "")) -> list:
    """`count` RolloutWorker actors: one GPU each (kind "cuda") or one CPU each, restarted
    (and their shard retried) up to RESTARTS times if they die; `helpers` names the shared
    plan cache and progress board actors (`start_helpers`)."""
    ray = import_ray()
    res = {"num_gpus": 1, "num_cpus": 1} if kind == "cuda" else {"num_cpus": 1}
    worker = ray.remote(RolloutWorker).options(**res, max_restarts=RESTARTS, max_task_retries=RESTARTS)
    return [worker.remote(setup, i, *helpers) for i in range(count)]


def start_helpers() -> tuple[tuple[str, str], list]:
    """The shared plan cache and the progress board: two named Ray actors that take no CPU.
    Returns (their names, their handles)."""
    import uuid

    ray = import_ray()
    run = uuid.uuid4().hex[:12]
    names = (f"batchlfd-plan-cache-{run}", f"batchlfd-progress-{run}")
    handles = [ray.remote(cls).options(num_cpus=0, name=name).remote()
               for cls, name in zip((SharedPlanCache, ProgressBoard), names, strict=True)]  # fmt: skip
    return names, handles


def shard_error(exc) -> BatchLfdError:
    """A one-line error for a shard that failed on an actor (after its retries)."""
    cause = getattr(exc, "cause", None)
    if isinstance(cause, BatchLfdError):
        return cause
    text = str(cause if cause is not None else exc).strip().splitlines()
    return BatchLfdError(f"a shard failed on Ray ({type(cause or exc).__name__}: {text[-1] if text else ''})")


def run_on_ray(
    setup: WorkerSetup,
    shards: Sequence[Shard],
    actors: int,
    kind: str,
    on_done: Callable[[ShardResult], None],
    progress: ClusterProgress | None = None,
    poll_s: float = 0.5,
) -> dict:
    """Run `shards` on `actors` rollout actors; `on_done` gets each finished shard as it comes
    back (in any order). Returns the shared plan cache's counts."""
    ray = import_ray()
    from ray.exceptions import RayError
    from ray.util.actor_pool import ActorPool

    names, (cache, board) = start_helpers()
    workers = start_actors(setup, actors, kind, names)
    try:
        pool = ActorPool(workers)
        for shard in shards:
            pool.submit(lambda actor, s: actor.run_shard.remote(s), shard)
        while pool.has_next():
            try:
                done = pool.get_next_unordered(timeout=poll_s)
            except TimeoutError:
                if progress is not None:
                    progress.update(ray.get(board.snapshot.remote()))
                continue
            except RayError as exc:
                raise shard_error(exc) from None
            on_done(done)
            if progress is not None:
                progress.finished(done)
        return ray.get(cache.stats.remote())
    finally:
        for w in [*workers, cache, board]:
            ray.kill(w)
