"""``batchlfd stats``: batch statistics of goals over many simulated worlds, open loop and
with error handling, run in shards (here, or on Ray), resumable from ``--out``."""

from __future__ import annotations

import argparse
import os
import sys
from dataclasses import dataclass, field
from pathlib import Path

from rich.markup import escape

from batchlfd.arguments import nonneg_float, positive_float, whole
from batchlfd.commands.common import (
    checked_device,
    console,
    err_console,
    goal_names,
    load_schemas,
    output_dir,
    output_file,
    perturbation_spec,
    replay_arguments,
    replay_frames,
    scenario_with_goal,
    sim_config,
    world_arguments,
)
from batchlfd.commands.stats_report import report_stats, write_results
from batchlfd.errors import UsageError

# Measured on the CPU (BENCHMARKS.md, "Memory"): a simulated world of the thesis scene holds
# about 2.5 MiB of host memory on Warp's CPU device; a rollout's results (outcome, events)
# under 4 KiB.
WORLD_BYTES_CPU = int(2.5 * 2**20)
ROLLOUT_BYTES = 4096


def cmd_stats(args) -> int:
    from contextlib import ExitStack

    from batchlfd.interrupts import sigterm_interrupts
    from batchlfd.plan.planner import Planner
    from batchlfd.scenario import load_scenario

    _check_counts(args)
    keep = args.resume or args.force
    results_path, shard_dir = _stats_outputs(args.out, keep) if args.out else (None, None)
    if args.goal_from and args.resume:
        raise UsageError("--resume takes a scenario goal (--goal), not --goal-from")
    scenario = scenario_with_goal(args, load_scenario(args.scenario))
    # (deterministic, a rollout's timeline must not depend on how long its planner calls took)
    config = sim_config(
        args.dt_ms, deterministic=args.deterministic, robot=scenario.robot.description,
        plan_while_stepping=0 if args.deterministic else -1,
    )  # fmt: skip
    replay = _replay_settings(args, config, results_path)
    goals = goal_names(args.goal, scenario)
    from batchlfd.execute.sim.robot import check_robot

    check_robot(scenario, goals, config)  # per robot, before anything is planned
    spec = perturbation_spec(args.perturb, scenario)
    if args.ray is None:
        device = checked_device(args.device or "cpu")
    out_console = err_console if args.format == "json" else console
    with ExitStack() as stack:
        if args.ray is None:
            kind, actors = ("cuda" if device.startswith("cuda") else "cpu"), None
        else:
            from batchlfd.execute import ray_stats

            cluster = stack.enter_context(ray_stats.Cluster(args.ray or None))
            kind, actors = ray_stats.actor_plan(cluster, args.device, args.ray_actors)
            device = "cuda:0" if kind == "cuda" else "cpu"  # each actor's own
        if args.deterministic and kind != "cuda":
            print("batchlfd stats: --deterministic has no effect on the CPU (MuJoCo C repeats "
                  "exactly already)", file=sys.stderr)  # fmt: skip
        _check_batch_size(args.worlds, min(args.batch or args.worlds, args.worlds),
                          device if actors is None else "ray", len(goals))  # fmt: skip
        schemas, domain = load_schemas(args, scenario)
        planner = Planner(domain, scenario.cube_names, args.planner)
        batch = _open_batch(args, scenario, goals, spec, planner, device, config, kind, actors,
                            results_path, shard_dir)  # fmt: skip
        batch.replay = replay
        if results_path is not None:
            err_console.print(escape(f"writing the results to {results_path}, each shard into "
                                     f"{shard_dir}/ as it finishes"))  # fmt: skip
        try:
            with sigterm_interrupts():
                if actors is None:
                    _stats_here(args, scenario, spec, device, config, schemas, planner, batch,
                                out_console)  # fmt: skip
                else:
                    cache = _stats_on_ray(args, scenario, spec, device, config, schemas, actors,
                                          kind, batch, out_console)  # fmt: skip
                    batch.extra["ray"]["shared_plan_cache"] = cache
        except KeyboardInterrupt:
            return _interrupted(batch)
        per_goal = batch.results.per_goal()
        if results_path is not None:
            batch.write(per_goal)
    report_stats(args, scenario, batch.device, batch.slots, per_goal, results_path=results_path)
    return 0


def _check_counts(args) -> None:
    """Refuse counts below 1 and options that need another, before any work."""
    for flag, value in (("--worlds", args.worlds), ("--batch", args.batch),
                        ("--shard-rollouts", args.shard_rollouts), ("--ray-actors", args.ray_actors)):  # fmt: skip
        if value is not None and value < 1:
            raise UsageError(f"{flag} must be at least 1, got {value}")
    if args.ray_actors is not None and args.ray is None:
        raise UsageError("--ray-actors needs --ray")
    if args.resume and not args.out:
        raise UsageError(
            "--resume needs --out: the run's directory, or the FILE.json beside its FILE.shards/"
        )


def _replay_settings(args, config, results_path):
    """(ReplayChoice, control frames between replay frames, the replays' folder) of
    --replay, or None."""
    from batchlfd.execute.replay import ReplayChoice

    if args.replay is None:
        return None
    if results_path is None:
        raise UsageError("--replay needs --out: the replays are written beside the results")
    folder = results_path.with_name(results_path.stem + ".replays")
    output_dir(folder, "--replay")
    choice = ReplayChoice.parse(args.replay, limit=args.replay_limit)
    return choice, replay_frames(args.replay_every_ms, config), folder


def available_memory_bytes() -> int | None:
    """MemAvailable of /proc/meminfo (Linux), else None."""
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        return None
    return None


def _check_batch_size(worlds: int, slots: int, device: str, goals: int) -> None:
    """Refuse, before any work, a batch whose results (and, on the CPU, whose simulated
    worlds) would not fit in memory, saying how much it would need."""
    need = 2 * goals * worlds * ROLLOUT_BYTES  # two modes per goal
    if device == "cpu":
        need += slots * WORLD_BYTES_CPU
    have = available_memory_bytes()
    if have is not None and need > have:
        raise UsageError(
            f"--worlds {worlds:,} (--batch {slots:,}) would need about {need / 2**30:,.1f} GiB "
            f"of memory; {have / 2**30:,.1f} GiB is available"
        )


def _stats_outputs(out: str, keep: bool = False) -> tuple[Path, Path]:
    """(the results file, the shard directory) of `--out`: a directory (one that exists, or
    a name ending in a slash) holds both, the results as results.json; a file FILE.json
    has its shards in FILE.shards/ beside it. Both are checked before any work: an earlier
    run's results or shards are replaced only when asked (`keep`: --resume continues them,
    --force replaces them)."""
    path = Path(out)
    if out.endswith(("/", os.sep)) or path.is_dir():
        directory = output_dir(path, "--out")
        results = output_file(directory / "results.json", "--out")
    else:
        results = output_file(path, "--out")
        directory = output_dir(
            results.with_suffix(".shards") if results.suffix else results.with_name(results.name + ".shards"),
            "--out",
        )  # fmt: skip
    earlier = [p for p in (results, directory / "run.json") if p.exists()]
    if not keep and earlier:
        raise UsageError(f"--out: {earlier[0]} holds an earlier run (pass --resume to continue "
                         "it, or --force to replace it)")  # fmt: skip
    return results, directory


def _shard_size(args, actors: int | None) -> tuple[int, bool]:
    """(rollouts per shard, whether --shard-rollouts gave it): by default one shard per goal
    and mode in one process, and on Ray one per actor (at least --batch)."""
    if args.shard_rollouts is not None:
        return args.shard_rollouts, True
    if actors is None:
        return args.worlds, False
    return max(args.batch or 1, -(-args.worlds // actors)), False


@dataclass
class _Batch:
    """A stats run's shards, those done, and where its results go."""

    args: argparse.Namespace
    scenario: object
    goals: list[str]
    plan: list  # the shards (batchlfd.execute.shards.plan_shards)
    slots: int  # worlds simulated at once
    results: object  # batchlfd.execute.shards.RunResults
    store: object | None  # batchlfd.execute.shards.ShardStore of --out
    results_path: Path | None
    device: str  # as reported: the device, or ray:KIND
    extra: dict  # the results' shards and ray sections
    written: set[str] = field(default_factory=set)  # goals whose results were written
    replay: tuple | None = None  # (ReplayChoice, frames between replay frames, folder)

    def finished(self, done) -> None:
        """A shard is in: write its replays and keep its file; once a goal is whole, rewrite
        the results."""
        if self.replay is not None and done.result.replays:
            from batchlfd.execute.replay import write_replays

            write_replays(done.result, self.replay[2], self.results_path.parent, done.shard.goal,
                          done.shard.mode, self.scenario, {"seed": self.args.seed})  # fmt: skip
        if self.store is not None:
            self.store.write(done)
        self.results.add(done)
        goal = done.shard.goal
        if (
            self.results_path is not None
            and self.results.goal_done(goal)
            and goal not in self.written
        ):
            self.written.add(goal)
            self.write(self.results.per_goal())

    def write(self, per_goal, unfinished=()) -> None:
        write_results(self.args, self.scenario, self.device, per_goal, unfinished,
                      path=self.results_path, slots=self.slots, extra=self.extra)  # fmt: skip


# Worlds at once on a GPU when --batch is not given: refilled, 16,384 worlds finished goal3
# faster than 65,536 in one batch, whose slowest rollouts kept every world stepping
# (BENCHMARKS.md, "Rollouts", H100: 13,656 against 8,508 rollouts/min).
CUDA_BATCH = 16384


def default_batch(kind: str, rollouts: int) -> int:
    """--batch when not given: CUDA_BATCH on a GPU; on the CPU every rollout at once (no
    split has been measured faster there)."""
    return min(CUDA_BATCH, rollouts) if kind == "cuda" else rollouts


def _open_batch(args, scenario, goals, spec, planner, device, config, kind, actors,
                results_path, shard_dir) -> _Batch:  # fmt: skip
    """The run's shards, with those --resume finds in the shard directory already done."""
    from batchlfd.execute import shards as sh

    shard_rollouts, explicit = _shard_size(args, actors)
    params = sh.run_parameters(
        scenario=scenario, domain_digest=planner.digest, planner=args.planner,
        perturbations=spec.as_dict(), seed=args.seed, worlds=args.worlds,
        max_replans=args.max_replans, start_jitter_m=args.start_jitter_m, dt_ms=args.dt_ms,
        solver="mujoco_warp" if kind == "cuda" else "mujoco_cpu",
        deterministic=args.deterministic and kind == "cuda",
        status_read_frames=config.status_read_frames(kind == "cuda"),
        decide_while_stepping=config.decides_while_stepping(kind == "cuda"),
        plan_while_stepping=config.plans_while_stepping(kind == "cuda"),
    )  # fmt: skip
    store = None
    if shard_dir is not None:
        store = sh.ShardStore(shard_dir, params)
        shard_rollouts = store.open(args.resume, shard_rollouts, explicit)
    plan = sh.plan_shards(goals, args.worlds, shard_rollouts)
    smallest = sh.smallest_shard(args.worlds, shard_rollouts)
    slots = min(args.batch or default_batch(kind, smallest), smallest)
    results = sh.RunResults(goals, plan)
    for shard in plan:
        done = store.get(shard) if store is not None else None
        if done is not None:
            results.add(done)
    extra = {"shards": {"rollouts_per_shard": shard_rollouts, "count": len(plan),
                        **({"dir": str(shard_dir)} if shard_dir is not None else {})}}  # fmt: skip
    if actors is not None:
        extra["ray"] = {"address": args.ray or "local", "actors": actors, "device": kind}
    if params.get("deterministic"):
        extra["deterministic"] = True
    shown_device = device if actors is None else f"ray:{kind}"
    return _Batch(
        args, scenario, goals, plan, slots, results, store, results_path, shown_device, extra
    )


def _interrupted(batch: _Batch) -> int:
    """Ctrl-C, or the SIGTERM of `timeout`: the goals that finished are still reported
    (and, with --out, were written as each finished, as was every finished shard)."""
    per_goal = batch.results.per_goal()
    unfinished = [g for g in batch.goals if g not in per_goal]
    if batch.results_path is not None and per_goal:
        batch.write(per_goal, unfinished)
    report_stats(batch.args, batch.scenario, batch.device, batch.slots, per_goal, unfinished,
                  batch.results_path)  # fmt: skip
    during = f" during {unfinished[0]}" if unfinished else ""
    done = ", ".join(per_goal) or "none"
    print(f"batchlfd stats: interrupted{during}; goals finished: {done}", file=sys.stderr)
    return 130


def _stats_here(args, scenario, spec, device, config, schemas, planner, batch: _Batch,
                out_console) -> None:  # fmt: skip
    """Every shard not yet done, one after another in this process, on one set of worlds."""
    import time

    from rich.markup import escape
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    from batchlfd.execute import stats
    from batchlfd.execute.shards import ShardResult, worker_name

    plan, slots, results = batch.plan, batch.slots, batch.results
    todo = [s for s in plan if s not in results.done]
    if todo:
        planner.start_workers(slots)  # while the simulation is built
    progress = Progress(
        TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
        console=out_console,
    )  # fmt: skip
    base: dict = {}  # (goal, mode) -> rollouts of its finished shards
    for s in plan:
        base.setdefault((s.goal, s.mode), 0)
        if s in results.done:
            base[(s.goal, s.mode)] += s.rollouts
    tasks = {}

    def report(goal, mode, done, total, _executor=None):
        key = (goal, mode)
        if key not in tasks:
            tasks[key] = progress.add_task(escape(f"{goal} {mode}"), total=args.worlds)
        progress.update(tasks[key], completed=base.get(key, 0) + done)

    sim = None
    with progress:
        for shard in todo:
            if sim is None:
                sim = _built_worlds(scenario, slots, device, config, progress.console)
            started = time.time()
            res = stats.run_goal(
                scenario, shard.goal, schemas, args.worlds, spec, args.seed, device,
                args.max_replans, planner, sim_worlds=sim, progress=report,
                jitter_m=args.start_jitter_m, batch=slots, modes=(shard.mode,),
                rollouts=(shard.start, shard.stop),
                **({"replay": batch.replay[0], "replay_every": batch.replay[1]} if batch.replay else {}),
            )  # fmt: skip
            base[(shard.goal, shard.mode)] += shard.rollouts
            batch.finished(
                ShardResult(shard, res[shard.mode], started, time.time(), worker_name(device))
            )


def _built_worlds(scenario, slots: int, device: str, config, console):
    """The simulated worlds, built and their kernels compiled (warm_up), each step said as
    it happens: on a fresh GPU machine the first run spends minutes compiling."""
    import time

    import warp as wp

    from batchlfd.execute.sim.worlds import ArmWorlds
    from batchlfd.execute.stats import warm_up

    wp.init()
    cache = wp.config.kernel_cache_dir or "Warp's kernel cache"
    console.print(escape(f"building {slots:,} worlds on {device}; a first run on a machine "
                         f"compiles the kernels (minutes on a GPU), later runs load them from "
                         f"{cache}"), style="dim")  # fmt: skip
    t0 = time.perf_counter()
    sim = ArmWorlds(scenario.edges_m, slots, device=device, config=config)
    t1 = time.perf_counter()
    warm_up(sim, scenario, monitor=True)
    console.print(f"built in {t1 - t0:.1f} s, kernels compiled or loaded in "
                  f"{time.perf_counter() - t1:.1f} s", style="dim")  # fmt: skip
    return sim


def _stats_on_ray(args, scenario, spec, device, config, schemas, actors, kind, batch: _Batch,
                  out_console) -> dict:  # fmt: skip
    """Every shard not yet done on `actors` Ray actors, with their progress; returns the
    shared plan cache's counts."""
    from batchlfd.execute import ray_stats
    from batchlfd.plan.planner import default_workers

    plan, results = batch.plan, batch.results
    todo = [s for s in plan if s not in results.done]
    if not todo:
        return {}
    setup = ray_stats.WorkerSetup(
        scenario=scenario, schemas=tuple(schemas), planner=args.planner, planner_timeout_s=60.0,
        planner_workers=max(1, default_workers() // actors), spec=spec, seed=args.seed,
        max_replans=args.max_replans, jitter_m=args.start_jitter_m, config=config, slots=batch.slots,
        device=device, worlds=args.worlds,
        replay=batch.replay[0] if batch.replay else None, replay_every=batch.replay[1] if batch.replay else 1,
    )  # fmt: skip
    resumed = [s for s in plan if s in results.done]
    with ray_stats.ClusterProgress(out_console, plan, args.worlds, resumed) as progress:
        return ray_stats.run_on_ray(setup, todo, actors, kind, batch.finished, progress)


def add_parsers(sub) -> None:
    """Add ``stats`` to an argparse subparsers object: the world arguments it shares with
    ``run`` (:func:`~batchlfd.commands.common.world_arguments`), then its own."""
    s = sub.add_parser("stats", help="batch statistics: success with and without error handling")
    world_arguments(s, several_goals=True, device_default=None,
                    device_help="cpu or cuda[:N] (default cpu; with --ray, GPUs where the cluster has them)")  # fmt: skip
    s.add_argument("--worlds", type=whole, required=True, help="rollouts per goal and mode")
    s.add_argument(
        "--batch",
        type=whole,
        help="simulate at most this many worlds at once; a world that stops takes the "
        "next rollout (default: 16,384 on a GPU, all at once on the CPU)",
    )
    s.add_argument("--format", choices=("human", "json"), default="human")
    s.add_argument(
        "--out",
        help="write results (per-world outcomes included) as JSON, and each finished "
        "shard at once: FILE.json with its shards in FILE.shards/, or DIR/ (results.json)",
    )
    s.add_argument(
        "--events",
        choices=("failed", "all"),
        default="failed",
        help="per-world events kept in the results: of failed worlds, successful ones "
        "summarised (default), or of all",
    )
    replay_arguments(s, into="results")
    s.add_argument(
        "--resume",
        action="store_true",
        help="skip the shards --out already holds (refused if written with other parameters)",
    )
    s.add_argument("--force", action="store_true",
                   help="replace an earlier run's results and shards in --out")  # fmt: skip
    s.add_argument(
        "--shard-rollouts",
        type=whole,
        help="rollouts per shard (default: all of a goal and mode; on Ray, one shard per actor)",
    )
    s.add_argument(
        "--ray",
        nargs="?",
        const="",
        metavar="ADDRESS",
        help="run the shards on Ray: the cluster at ADDRESS, or a local Ray instance",
    )
    s.add_argument(
        "--ray-actors",
        type=whole,
        help="Ray actors (default: one per GPU, or 2 CPU actors without GPUs)",
    )
    s.add_argument(
        "--dt-ms",
        type=positive_float,
        default=2.0,
        help="physics step (ms); must divide the 20 ms control frame",
    )
    s.add_argument(
        "--deterministic",
        action="store_true",
        help="on CUDA, mujoco-warp's deterministic mode (in mujoco-warp 4.0: order-invariant "
        "float reductions only; on an H200 one rollout in 256 still differed between two "
        "processes, and it was 3.2-4.7x slower: docs/ray.md); every round then waits for "
        "its planner calls, so that no timeline depends on how long they took",
    )
    s.add_argument(
        "--start-jitter-m",
        type=nonneg_float,
        default=0.0,
        help="per-world random xy shift of each start tower, up to this (m)",
    )
    s.set_defaults(func=cmd_stats)
