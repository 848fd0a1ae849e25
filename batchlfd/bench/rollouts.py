"""Rollout benchmark: full goal rollouts with perturbations and error handling, timed.

Two parts, each row naming the world count and whether the step loop is a CUDA graph:

* `run_rollout_bench`: full rollouts of one goal in every world (both modes, or those
  asked for): success rate, wall seconds, world-steps per second, full rollouts per
  minute, and where the wall time went (simulate / observe / plan / decide, from
  `BatchExecutor.timing`);
* `step_sweep`: step throughput alone, every world running a PICK: world-steps per second
  over `frames` frames, and the split of one frame into phase machine, IK and physics
  (`ArmWorlds.profile_frame`, each part synchronised on its own).

With mujoco-warp, both parts also report the solver's load (`SolverLoad`): its iterations per
world, the slowest world's, constraint rows and contacts, sampled after every `ArmWorlds.run`
call. On CUDA the solver iterates while any world is still solving, so the slowest world's
count is what a batched step pays.

Usage: ``python -m batchlfd.bench.rollouts --device cuda:0 --worlds 1024 16384 [--no-graph]
[--sweep]``; rows go to stderr as JSON lines as they finish, and all rows to stdout.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections import Counter
from importlib import resources
from pathlib import Path

from batchlfd.execute.stats import warm_up
from batchlfd.interrupts import sigterm_interrupts
from batchlfd.streams import native_prints_to_stderr


def _learned(planner_name: str):
    from batchlfd.learn.domain import build_domain
    from batchlfd.pipeline import learn_from_files
    from batchlfd.plan.planner import Planner
    from batchlfd.scenario import load_scenario

    scenario = load_scenario("thesis")
    demos = sorted(
        Path(str(resources.files("batchlfd.scenarios").joinpath("demos"))).glob("thesis-*.jsonl")
    )
    schemas = learn_from_files(demos)[0].schemas
    return scenario, schemas, Planner(build_domain(schemas), scenario.cube_names, planner_name)


def preset_spec(scenario, preset: str):
    """The `PerturbationSpec` of a scenario preset, or of none (`preset == "none"`)."""
    from batchlfd.execute.sim.perturbations import PerturbationSpec

    if preset == "none":
        return PerturbationSpec()
    if preset in scenario.perturbation_presets:
        return PerturbationSpec.parse(scenario.perturbation_presets[preset])
    known = ", ".join(dict.fromkeys(["none", *scenario.perturbation_presets]))
    raise ValueError(f"unknown perturbation preset {preset!r}; known: {known}")


class SolverLoad:
    """Samples of mujoco-warp's load, read after each `sim.run` call while installed (a
    `with` block), or whenever `sample()` is called: the main solver's iterations in the last
    physics step (`solver_niter`, per world), the constraint rows per world (`nefc`) and the
    contacts of all worlds (`nacon`). A no-op for solvers without mujoco-warp data (MuJoCo
    C). One sample costs three small device-to-host copies, once per executor round (every
    10 or more frames), and is folded into running totals at once."""

    def __init__(self, sim) -> None:
        self.sim = sim
        self.data = getattr(sim.solver, "mjw_data", None)
        self.samples = 0
        self.worlds = 0
        self.histogram: Counter = Counter()  # world-samples by main-solver iteration count
        self.slowest_sum = 0  # the slowest world's iterations, summed over samples
        self.rows_sum = self.rows_max = 0
        self.contacts_sum = self.contacts_max = 0

    def __enter__(self) -> SolverLoad:
        if self.data is not None:
            plain = self.sim.run

            def sampled_run(*args, **kwargs):
                status = plain(*args, **kwargs)
                self.sample()
                return status

            self.sim.run = sampled_run
        return self

    def __exit__(self, *exc) -> None:
        self.sim.__dict__.pop("run", None)  # back to the class's method

    def sample(self) -> None:
        import numpy as np

        iterations = self.data.solver_niter.numpy()
        rows = self.data.nefc.numpy()
        contacts = int(self.data.nacon.numpy()[0])
        values, counts = np.unique(iterations, return_counts=True)
        self.histogram.update(dict(zip(values.tolist(), counts.tolist(), strict=True)))
        self.samples += 1
        self.worlds = len(iterations)
        self.slowest_sum += int(iterations.max())
        self.rows_sum += int(rows.sum())
        self.rows_max = max(self.rows_max, int(rows.max()))
        self.contacts_sum += contacts
        self.contacts_max = max(self.contacts_max, contacts)

    def summary(self) -> dict:
        """{} without samples; else the means per world and sample, the slowest world's
        iterations (mean over samples), the maxima and how often each iteration count
        occurred."""
        if not self.samples:
            return {}
        world_samples = self.samples * self.worlds
        total = sum(k * c for k, c in self.histogram.items())
        return {
            "samples": self.samples,
            "iterations_mean": round(total / world_samples, 3),
            "slowest_world_iterations_mean": round(self.slowest_sum / self.samples, 3),
            "iterations_max": max(self.histogram),
            "iterations_histogram": dict(sorted(self.histogram.items())),
            "constraint_rows_mean": round(self.rows_sum / world_samples, 2),
            "constraint_rows_max": self.rows_max,
            "contacts_per_world_mean": round(self.contacts_sum / world_samples, 2),
            "contacts_per_world_max": round(self.contacts_max / self.worlds, 2),
        }


class Rows(list):
    """The rows a benchmark has finished, and its latest progress row: what a run that is
    interrupted (Ctrl-C, or the SIGTERM of `timeout`) still writes (`kept()`)."""

    def __init__(self) -> None:
        super().__init__()
        self.progress: dict | None = None

    def kept(self) -> list[dict]:
        """The finished rows, then the latest progress row if it came after them."""
        return [*self, self.progress] if self.progress is not None else list(self)


def _emit(row: dict, rows: Rows | None = None) -> dict:
    """Print `row` (a JSON line on stderr) and keep it in `rows`: a finished row is
    appended, a progress row replaces the previous one."""
    print(json.dumps(row), file=sys.stderr, flush=True)
    if rows is not None:
        if row["part"] == "progress":
            rows.progress = row
        else:
            rows.append(row)
            rows.progress = None
    return row


def run_rollout_bench(
    device: str,
    worlds_list: list[int],
    goal: str = "goal3",
    preset: str = "default",
    seed: int = 0,
    max_replans: int = 5,
    planner_name: str = "pyperplan",
    graph: bool = True,
    modes: tuple[str, ...] = ("open-loop", "error-handling"),
    hold_s: float = 5.0,
    rollouts_per_world: int = 1,
    dt_s: float = 0.002,
    overrides: dict | None = None,
    jitter_m: float = 0.0,
    progress_s: float = 15.0,
    rows: Rows | None = None,
) -> list[dict]:
    """Full rollouts per world count (`rollouts_per_world` rollouts per simulated world: a
    world that stops takes the next rollout); after the last mode, the worlds are stepped
    `hold_s` more seconds with the arms at rest, and a "hold" row says in how many of the
    successful rollouts still in a world the goal still holds (are finished towers stable?).
    Each mode's row is emitted (stderr, JSON line) as soon as it ends, and a "progress" row
    at most every `progress_s` while it runs, so a run cut short still leaves its rate. The
    kernels are compiled (and the graph captured) before any timing starts. Rows go into
    `rows` as they come (a new `Rows` if not given), which is returned."""
    from batchlfd.execute.sim.worlds import ArmWorlds, SimConfig
    from batchlfd.execute.stats import run_goal

    scenario, schemas, planner = _learned(planner_name)
    spec = preset_spec(scenario, preset)
    if rollouts_per_world < 1:
        raise ValueError(f"rollouts per world must be at least 1, got {rollouts_per_world}")
    config = SimConfig.with_step(dt_s, cuda_graph=graph, **(overrides or {}))
    rows = Rows() if rows is None else rows
    planner.start_workers(max(worlds_list))  # while the first model is built and warmed up
    for w in worlds_list:
        t0 = time.perf_counter()
        sim = ArmWorlds(scenario.edges_m, w, device=device, config=config)
        build_s = time.perf_counter() - t0
        t0 = time.perf_counter()
        warm_up(sim, scenario, monitor=True)  # compilation and graph capture, not timed
        warmup_s = time.perf_counter() - t0
        common = {
            "part": "rollouts", "slots": w, "graph": graph and sim.is_cuda, "goal": goal,
            "preset": preset, "dt_ms": 1e3 * config.dt_s, "overrides": overrides or {},
            **sim.solver_settings, "start_jitter_m": jitter_m, "seed": seed,
            "build_s": round(build_s, 2), "warmup_s": round(warmup_s, 2),
            "planner": planner.planner, "planner_workers": planner.workers,
        }  # fmt: skip
        for mode in modes:
            # One line at most every `progress_s`: what a run cut short still tells.
            with SolverLoad(sim) as load:
                report = _progress_reporter(common, mode, sim, progress_s, load, rows)
                res = run_goal(
                    scenario, goal, schemas, w * rollouts_per_world, spec, seed, device,
                    max_replans, planner, sim_worlds=sim, modes=(mode,), batch=w,
                    jitter_m=jitter_m, progress=report,
                )  # fmt: skip
            m = res[mode]
            _emit(common | _mode_row(m, w) | {"solver_load": load.summary()}, rows)
        if hold_s > 0:
            held, of = _goal_still_holds(sim, scenario, goal, m, hold_s)
            _emit(common | {"part": "hold", "mode": modes[-1], "hold_s": hold_s,
                            "goal_holds_after_hold": held, "hold_of": of}, rows)  # fmt: skip
        del sim
    return rows


def _mode_row(m, slots: int) -> dict:
    row = m.to_json(with_worlds=False)
    events = [e for log in m.logs for e in log.events]
    steps = [e["steps"] for e in events if e["kind"] == "action"]
    stops = Counter(f"{e['outcome']}: {e.get('reason', '')}" for e in events if e["kind"] == "stop")
    # What the unsolvable stops' observed states showed (`dead_end_situations` kinds).
    dead_ends = Counter(
        kind for e in events if e["kind"] == "stop" for kind in e.get("seen_kinds", [])
    )
    literals = Counter(
        f"{e['check']} {lit}" for e in events if e["kind"] == "check" and not e["ok"]
        for lit in e["failed"]
    )  # fmt: skip
    return row | {
        "physics_steps": m.batch_steps,
        "mean_steps_per_rollout": sum(steps) / m.worlds,
        "mean_actions": len(steps) / m.worlds,
        "mean_steps_per_action": sum(steps) / max(1, len(steps)),
        "max_steps_per_action": max(steps, default=0),
        "stops": dict(stops.most_common(8)),
        "failed_literals": dict(literals.most_common(8)),
        "unsolvable_seen": dict(dead_ends),
    }


def _progress_reporter(common: dict, mode: str, sim, every_s: float, load=None, rows=None):
    """A run_goal progress callback that emits a "progress" row at most every `every_s`
    (with `load`, a SolverLoad, its summary so far), kept as `rows.progress` if given."""
    t0 = time.perf_counter()
    steps0 = sim.step_count
    last = [t0]

    def report(goal, _mode, done, total, executor=None) -> None:
        now = time.perf_counter()
        if now - last[0] < every_s and done < total:
            return
        last[0] = now
        wall = now - t0
        live = {} if executor is None else {
            # Where the time went so far, and how the stopped rollouts ended: a run cut short
            # keeps its split (H100 run 5 lost it).
            "timing_s": {k: round(v, 3) for k, v in executor.timing.items()},
            "outcomes": dict(executor.outcomes),
            "planner_calls": executor.planner.calls,
            "unsolvable_seen": dict(executor.dead_ends),
        }  # fmt: skip
        if load is not None:
            live["solver_load"] = load.summary()
        _emit(common | {
            "part": "progress", "mode": mode, "done": done, "total": total,
            "elapsed_s": round(wall, 2), "physics_steps": sim.step_count - steps0,
            "rollouts_per_min": 60.0 * done / wall if wall > 0 else 0.0,
            "world_steps_per_s": (sim.step_count - steps0) * sim.world_count / wall if wall > 0 else 0.0,
        } | live, rows)  # fmt: skip

    return report


def _goal_still_holds(sim, scenario, goal: str, last, hold_s: float) -> tuple[int, int]:
    """(successful rollouts still in a world whose goal still holds, of how many)."""
    from batchlfd.execute.execution import Observer
    from batchlfd.kernels.evaluator import PredicateEvaluator
    from batchlfd.plan.problem import scenario_goal

    sim.run(max(1, round(hold_s / sim.config.dt_s)), until="steps")
    evaluator = PredicateEvaluator(scenario.edges_m, scenario.robot.base_m, device=sim.device)
    # The successful rollouts still in a world (with refills, each world's last one).
    ok = [w for w, r in enumerate(last.slot_rollout) if last.logs[r].success]
    states = Observer(evaluator, scenario.cube_names).states(sim.observe(), ok)
    atoms = scenario_goal(scenario, goal)
    return int(sum(atoms <= states[w] for w in ok)), len(ok)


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
    with ray_stats.Cluster(address) as cluster, ray_stats.ray_messages_to_stderr():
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


def with_ray(cmd_bench):
    """The `bench` command (`batchlfd.cli.cmd_bench`) with `bench rollouts --ray` sent to
    `ray_bench`."""

    def command(args) -> int:
        if args.what == "rollouts" and getattr(args, "ray", None) is not None:
            return ray_bench(args)
        return cmd_bench(args)

    return command


def ray_bench(args) -> int:
    """`batchlfd bench rollouts --ray [ADDRESS]`: `ray_scaling` printed as the other bench
    results are (tables, or JSON with --format json; Ctrl-C keeps the finished rows)."""
    from batchlfd import cli
    from batchlfd.bench.predicates import machine_description
    from batchlfd.errors import UsageError

    if args.ray_actors is not None and args.ray_actors < 1:
        raise UsageError(f"--ray-actors must be at least 1, got {args.ray_actors}")
    if args.rollouts_per_world < 1:
        raise UsageError(f"--rollouts-per-world must be at least 1, got {args.rollouts_per_world}")
    cli._sim_config(args.dt_ms)
    rows = Rows()
    driver = machine_description("cpu")
    try:
        with sigterm_interrupts():
            about, rows = ray_scaling(
                args.ray or None, args.worlds[0], args.rollouts_per_world, preset=args.preset,
                planner_name=args.planner, dt_s=args.dt_ms / 1e3, jitter_m=args.start_jitter_m,
                max_actors=args.ray_actors, rows=rows,
            )  # fmt: skip
    except ValueError as exc:
        raise UsageError(f"bench rollouts --ray: {exc}") from None
    except KeyboardInterrupt:
        cli._print_bench({"machine": f"driver {driver}", "interrupted": True, "rows": rows.kept()},
                         args, cli.console)  # fmt: skip
        print("batchlfd bench: interrupted; the rows above are what had finished", file=sys.stderr)
        return 130
    cli._print_bench({"machine": f"{about}; driver {driver}", "rows": rows}, args, cli.console)
    return 0


def env_overrides(name: str = "SETS") -> dict:
    """`sim_overrides` of the environment variable `name` ("name=value,..."), for the
    benchmark scripts."""
    import os

    return sim_overrides([kv for kv in os.environ.get(name, "").split(",") if kv])


def sim_overrides(items: list[str]) -> dict:
    """`SimConfig` field overrides from `name=value` items (e.g. noslip_iterations=0), each
    value converted to the field's type."""
    from dataclasses import fields

    from batchlfd.execute.sim.worlds import SimConfig

    types = {f.name: type(getattr(SimConfig(), f.name)) for f in fields(SimConfig)}
    out = {}
    for item in items:
        name, _, value = item.partition("=")
        settable = name in types and types[name] in (int, float, bool)
        if not settable or name in ("dt_s", "substeps", "cuda_graph") or not value:
            raise ValueError(f"--set {item!r}: expected name=value for a numeric SimConfig field "
                "(not dt_s, substeps or cuda_graph, which have their own options)")
        kind = types[name]
        try:
            if kind is bool:
                out[name] = {"1": True, "true": True, "0": False, "false": False}[value.lower()]
            else:
                out[name] = kind(value)
        except (KeyError, ValueError):
            raise ValueError(f"--set {item!r}: {value!r} is not a {kind.__name__}") from None
    return out


def step_sweep(
    device: str,
    worlds_list: list[int],
    frames: int = 50,
    graphs=(True, False),
    dt_s: float = 0.002,
    overrides: dict | None = None,
    rows: Rows | None = None,
) -> list[dict]:
    """Step throughput of every world running a PICK, per world count and graph setting;
    rows go into `rows` as they come (a new `Rows` if not given), which is returned."""
    from batchlfd.execute.sim.worlds import ArmWorlds, SimConfig
    from batchlfd.kernels.evaluator import resolve_device

    scenario, _, _ = _learned("pyperplan")

    if not resolve_device(device).startswith("cuda"):
        graphs = (False,)  # CUDA graphs exist on CUDA devices only
    rows = Rows() if rows is None else rows
    for w in worlds_list:
        for graph in graphs:
            t0 = time.perf_counter()
            config = SimConfig.with_step(dt_s, cuda_graph=graph, **(overrides or {}))
            sim = ArmWorlds(scenario.edges_m, w, device=device, config=config)
            build_s = time.perf_counter() - t0
            warm_up(sim, scenario)  # every world now runs a PICK (about 2,000 steps long)
            steps = frames * sim.config.substeps
            t0 = time.perf_counter()
            sim.run(steps, until="steps")
            wall = time.perf_counter() - t0
            split = sim.profile_frame(5)
            with SolverLoad(sim) as load:
                for _ in range(10):
                    sim.run(sim.config.substeps, until="steps")
            _emit({
                "part": "steps", "worlds": w, "graph": graph, "dt_ms": 1e3 * dt_s,
                "overrides": overrides or {}, **sim.solver_settings,
                "build_s": round(build_s, 2),
                "frames": frames, "ms_per_step": 1e3 * wall / steps,
                "world_steps_per_s": w * steps / wall,
                "frame_split_ms": {k: round(1e3 * v, 3) for k, v in split.items()},
                "solver_load": load.summary(),  # 10 frames after the timed ones
            }, rows)  # fmt: skip
            del sim
    return rows


if __name__ == "__main__":
    from batchlfd.bench.predicates import machine_description
    from batchlfd.kernels.evaluator import resolve_device

    ap = argparse.ArgumentParser()
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--worlds", type=int, nargs="+", default=[4])
    ap.add_argument("--goal", default="goal3")
    ap.add_argument("--preset", default="default", help="a scenario preset, or none")
    ap.add_argument("--planner", default="pyperplan")
    ap.add_argument("--no-graph", action="store_true")
    ap.add_argument("--rollouts-per-world", type=int, default=1)
    ap.add_argument("--dt-ms", type=float, default=2.0, help="physics step (ms)")
    ap.add_argument("--set", action="append", default=[], help="SimConfig override name=value")
    ap.add_argument("--graph-only", action="store_true", help="sweep: CUDA graph rows only")
    ap.add_argument("--start-jitter-m", type=float, default=0.0, help="per-world tower xy shift")
    ap.add_argument("--seed", type=int, default=0, help="perturbation and start-jitter seed")
    ap.add_argument("--modes", default="open-loop,error-handling")
    ap.add_argument("--sweep", action="store_true", help="step throughput only, with and without graph")
    ap.add_argument("--frames", type=int, default=50)
    ap.add_argument("--hold-s", type=float, default=5.0,
                    help="after the rollouts, seconds the worlds stand (0: none) before the goal is checked again")
    args = ap.parse_args()
    native_prints_to_stderr()  # mujoco-warp's device printf stays out of the JSON on stdout
    if args.start_jitter_m < 0:
        ap.error(f"--start-jitter-m must be >= 0, got {args.start_jitter_m}")
    if args.hold_s < 0:
        ap.error(f"--hold-s must be >= 0, got {args.hold_s}")
    dev = resolve_device(args.device)
    machine = machine_description(dev)
    print("machine:", machine, file=sys.stderr, flush=True)
    from batchlfd.execute.sim.worlds import SimError

    rows = Rows()
    try:
        with sigterm_interrupts():
            if args.sweep:
                step_sweep(
                    dev, args.worlds, args.frames, graphs=(True,) if args.graph_only else (True, False),
                    dt_s=args.dt_ms / 1e3, overrides=sim_overrides(args.set), rows=rows,
                )  # fmt: skip
            else:
                run_rollout_bench(
                    dev, args.worlds, args.goal, args.preset, planner_name=args.planner,
                    graph=not args.no_graph, modes=tuple(args.modes.split(",")),
                    rollouts_per_world=args.rollouts_per_world, dt_s=args.dt_ms / 1e3,
                    overrides=sim_overrides(args.set), jitter_m=args.start_jitter_m, seed=args.seed,
                    hold_s=args.hold_s, rows=rows,
                )  # fmt: skip
    except (ValueError, SimError) as exc:
        print(f"bench_rollouts: error: {exc}", file=sys.stderr)
        sys.exit(2)
    except KeyboardInterrupt:
        print(json.dumps({"machine": machine, "interrupted": True, "rows": rows.kept()}))
        print("bench_rollouts: interrupted; the rows so far and the latest progress row are on stdout",
              file=sys.stderr)  # fmt: skip
        sys.exit(130)
    print(json.dumps({"machine": machine, "rows": rows}))
