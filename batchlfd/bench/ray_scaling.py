"""Rollouts per minute on 1, 2, 4 and 8 Ray actors (weak scaling), and the
``batchlfd bench rollouts --ray`` command that prints them."""

from __future__ import annotations

import time

from batchlfd.bench.rollout_setup import _learned, preset_spec
from batchlfd.bench.rows import Rows, _emit


def ray_scaling(
    address: str | None,
    worlds_per_actor: int,
    rollouts_per_world: int = 1,
    goal: str = "goal3",
    preset: str = "default",
    seed: int = 0,
    max_replans: int = 5,
    planner_name: str = "pyperplan",
    dt_s: float = 0.002,
    jitter_m: float = 0.0,
    max_actors: int | None = None,
    rows: Rows | None = None,
) -> tuple[str, Rows]:
    """Rollouts per minute on 1, 2, 4 and 8 Ray actors (as many of those as the cluster
    has GPUs, or CPUs without GPUs, and at most `max_actors`): each actor runs one shard of
    `worlds_per_actor * rollouts_per_world` error-handling rollouts of `goal` on
    `worlds_per_actor` worlds, built and compiled before the clock starts (weak scaling);
    `efficiency` is the rate over the actors times the rate of one. Returns (a line on the
    cluster, the rows)."""
    from batchlfd.execute import ray_stats
    from batchlfd.execute.shards import Shard
    from batchlfd.execute.sim.worlds import SimConfig
    from batchlfd.plan.planner import default_workers

    if worlds_per_actor < 1 or rollouts_per_world < 1:
        raise ValueError("worlds and rollouts per world must be at least 1")
    scenario, schemas, planner = _learned(planner_name)
    spec = preset_spec(scenario, preset)
    config = SimConfig.with_step(dt_s)
    rows = Rows() if rows is None else rows
    per_actor = worlds_per_actor * rollouts_per_world
    with ray_stats.Cluster(address) as cluster:
        gpus, cpus = cluster.resources()
        kind = "cuda" if gpus else "cpu"
        have = gpus or cpus
        limit = have if max_actors is None else max_actors
        if limit > have:
            raise ValueError(f"--ray-actors {limit}: the Ray cluster has {have} {'GPUs' if gpus else 'CPUs'}")
        about = f"Ray cluster of {gpus} GPUs and {cpus} CPUs, actors on {kind}"
        import ray

        one = None
        for n in [k for k in (1, 2, 4, 8) if k <= limit]:
            setup = ray_stats.WorkerSetup(
                scenario=scenario, schemas=tuple(schemas), planner=planner.planner,
                planner_timeout_s=60.0, planner_workers=max(1, default_workers() // n), spec=spec,
                seed=seed, max_replans=max_replans, jitter_m=jitter_m, config=config,
                slots=worlds_per_actor, device="cuda:0" if kind == "cuda" else "cpu",
                worlds=n * per_actor,
            )  # fmt: skip
            names, (cache, board) = ray_stats.start_helpers()
            actors = ray_stats.start_actors(setup, n, kind, names)
            try:
                t0 = time.perf_counter()
                warm_s = ray.get([a.warm_up.remote() for a in actors])
                build_s = time.perf_counter() - t0
                shards = [Shard(goal, "error-handling", i * per_actor, (i + 1) * per_actor) for i in range(n)]
                t0 = time.perf_counter()
                try:
                    done = ray.get([a.run_shard.remote(s) for a, s in zip(actors, shards, strict=True)])
                except ray.exceptions.RayError as exc:
                    raise ray_stats.shard_error(exc) from None
                wall = time.perf_counter() - t0
            finally:
                for a in [*actors, cache, board]:
                    ray.kill(a)
            rate = 60.0 * n * per_actor / wall
            one = rate if one is None else one
            _emit({
                "part": "ray", "actors": n, "device": kind, "goal": goal, "preset": preset,
                "mode": "error-handling", "dt_ms": 1e3 * dt_s, "slots_per_actor": worlds_per_actor,
                "rollouts": n * per_actor, "successes": sum(d.result.successes for d in done),
                "build_and_warmup_s": round(build_s, 2), "warmup_s_max": round(max(warm_s), 2),
                "wall_s": round(wall, 2), "rollouts_per_min": rate,
                "actor_rollouts_per_min": [60.0 * d.result.worlds / (d.ended_at - d.started_at) for d in done],
                "efficiency": rate / (n * one),
            }, rows)  # fmt: skip
    return about, rows
