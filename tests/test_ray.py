"""Statistics on Ray: a local cluster of 2 CPU actors gives the single-process answer, picks
up a directory a single process left unfinished, and survives a killed actor."""

import json
import logging
import os
import time

import pytest

ray = pytest.importorskip("ray")

from test_shards import REFERENCE, comparable, reference_result  # noqa: E402

from batchlfd.cli import main  # noqa: E402
from batchlfd.execute import ray_stats  # noqa: E402


@pytest.fixture(scope="module")
def local_ray():
    """A quiet local Ray instance of 2 CPUs for this module (the CLI joins it)."""
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, logging_level=logging.ERROR)
    yield
    ray.shutdown()


def test_ray_arguments_are_checked_with_one_line(local_ray, capsys):
    base = ["stats", "--goal", "goal1", "--worlds", "2", "--planner", "pyperplan"]
    assert main([*base, "--ray-actors", "2"]) == 2
    assert capsys.readouterr().err.strip() == "batchlfd stats: error: --ray-actors needs --ray"
    assert main([*base, "--ray", "--ray-actors", "5"]) == 2
    assert capsys.readouterr().err.strip() == "batchlfd stats: error: --ray-actors 5: the Ray cluster has 2 CPUs"
    assert main([*base, "--ray", "--device", "cuda"]) == 2
    assert capsys.readouterr().err.strip() == "batchlfd stats: error: --device cuda: the Ray cluster has no GPU"


@pytest.mark.slow
def test_ray_finishes_a_single_process_run_through_a_killed_actor_with_its_results(
    local_ray, tmp_path_factory, monkeypatch, capsys
):
    """A single process writes the first of 4 shards (2 rollouts each) and is stopped; the
    run is resumed on 2 CPU actors, one of which is killed in the middle of a shard (Ray
    restarts it and runs the shard again). Every rollout's outcome, replans and events and
    the merged statistics equal the reference run's (4 worlds in one process)."""
    import batchlfd.execute.stats as stats

    reference = reference_result(tmp_path_factory)
    out = tmp_path_factory.mktemp("ray") / "run"
    real = stats.run_goal
    calls = []

    def stop_after_one(*args, **kwargs):
        if calls:
            raise KeyboardInterrupt
        calls.append(kwargs["rollouts"])
        return real(*args, **kwargs)

    monkeypatch.setattr(stats, "run_goal", stop_after_one)
    assert main([*REFERENCE, "--shard-rollouts", "2", "--out", f"{out}/"]) == 130
    assert [p.name for p in out.glob("*.shard.json")] == ["goal1.open-loop.0000000-0000002.shard.json"]
    monkeypatch.setattr(stats, "run_goal", real)

    actors, seen, killed = [], {}, []
    start_actors = ray_stats.start_actors
    update = ray_stats.ClusterProgress.update

    def recorded(*args, **kwargs):
        actors.extend(start_actors(*args, **kwargs))
        return actors

    def kill_mid_shard(self, snapshot):
        now = time.monotonic()
        for shard, (actor, done, total) in snapshot["shards"].items():
            first = seen.setdefault(shard, now)
            if not killed and done < total and now - first > 2.0:  # a shard 2 s under way
                ray.kill(actors[actor], no_restart=False)
                killed.append(shard)
        update(self, snapshot)

    monkeypatch.setattr(ray_stats, "start_actors", recorded)
    monkeypatch.setattr(ray_stats.ClusterProgress, "update", kill_mid_shard)
    capsys.readouterr()
    assert main([*REFERENCE, "--ray", "--out", f"{out}/", "--resume"]) == 0
    printed = json.loads(capsys.readouterr().out)  # Ray's own messages (a retried task) went to stderr
    assert killed, "no shard was seen under way"
    result = json.loads((out / "results.json").read_text())
    assert result["ray"]["actors"] == 2 and result["device"] == "ray:cpu"
    assert comparable(result) == comparable(reference)
    for mode, m in reference["goals"]["goal1"].items():
        assert printed["goals"]["goal1"][mode]["wilson95"] == m["wilson95"]
    # The shard the single process wrote was kept; the other three ran on the actors.
    workers = {p.name: json.loads(p.read_text())["worker"] for p in out.glob("*.shard.json")}
    assert len(workers) == 4
    assert workers["goal1.open-loop.0000000-0000002.shard.json"].split(":")[1] == str(os.getpid())
    assert all(w.split(":")[1] != str(os.getpid()) for n, w in workers.items() if "0000002-0000004" in n or "error" in n)


def test_an_actor_given_a_gpu_warp_cannot_see_says_so_at_its_first_task(monkeypatch):
    """A node whose GPU Ray counts but whose driver Warp cannot load: the actor is not killed
    by its constructor (Ray would retry it and print each retry's traceback); its first task
    fails with one line naming the host."""
    import warp as wp

    from batchlfd.errors import DeviceError
    from batchlfd.execute.sim.worlds import SimConfig
    from batchlfd.scenario import load_scenario

    monkeypatch.setattr(wp, "is_cuda_available", lambda: False)
    monkeypatch.setenv("CUDA_VISIBLE_DEVICES", "3")
    setup = ray_stats.WorkerSetup(
        scenario=load_scenario("thesis"), schemas=(), planner="pyperplan", planner_timeout_s=10.0,
        planner_workers=0, spec=None, seed=0, max_replans=5, jitter_m=0.0, config=SimConfig(),
        slots=1, device="cuda", worlds=1,
    )  # fmt: skip
    worker = ray_stats.RolloutWorker(setup, 0)
    try:
        with pytest.raises(DeviceError) as err:
            worker.warm_up()
        assert "\n" not in str(err.value) and "(CUDA_VISIBLE_DEVICES=3), but Warp finds no CUDA device" in str(err.value)
        with pytest.raises(DeviceError):
            worker.run_shard(None)
        assert worker.where().endswith(":cuda")
    finally:
        worker.planner.close()
