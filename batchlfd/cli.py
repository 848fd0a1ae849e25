"""The ``batchlfd`` command: thin subcommands over library calls.

Library errors (:class:`batchlfd.errors.BatchLfdError`) become one-line messages and exit
code 1; ``plan`` exits with the code of its status (see ``EXIT_CODES``); bad arguments exit 2.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import warnings
from pathlib import Path

from rich.console import Console
from rich.markup import escape

from batchlfd import streams
from batchlfd.arguments import nonneg_float as _nonneg_float
from batchlfd.arguments import nonneg_int as _nonneg_int
from batchlfd.arguments import positive_float as _positive_float
from batchlfd.arguments import positive_int as _positive_int
from batchlfd.arguments import whole as _whole
from batchlfd.errors import BatchLfdError, UsageError

console = Console(highlight=False)
err_console = Console(stderr=True, highlight=False)


# --- synth -------------------------------------------------------------------------------


def cmd_synth(args) -> int:
    from batchlfd.demo.recording import save_demonstration
    from batchlfd.demo.synth import synthesise
    from batchlfd.scenario import load_scenario

    out = _out_file(args.output, "-o")
    if args.rate > MAX_RATE_HZ:
        raise UsageError(f"--rate: at most {MAX_RATE_HZ:g} Hz (a tracker's rate), got {args.rate:g}")
    scenario = load_scenario(args.scenario)
    if args.goal not in scenario.goals:
        raise UsageError(f"--goal: {scenario.source or scenario.name}: unknown goal {args.goal!r} "
                         f"(known: {', '.join(scenario.goals)})")  # fmt: skip
    demo = synthesise(
        scenario, args.goal, seed=args.seed, rate_hz=args.rate, noise_mm=args.noise_mm
    )
    save_demonstration(demo, out)
    skills = ", ".join(demo.meta.get("skills", []))
    console.print(escape(
        f"wrote {out}: {demo.frame_count} frames, {demo.duration_s:.1f} s at {demo.rate_hz:g} Hz ({skills})"
    ))
    return 0


# --- learn -------------------------------------------------------------------------------


def print_learning(learned, analyses) -> None:
    from rich.table import Table

    from batchlfd.report import literal_compact

    for a in analyses:
        rec = a.recognition
        if not rec.episodes:
            console.print(f"[yellow]{escape(a.demo.name)}: no skill recognised, skipped[/]")
            for s in rec.unrecognised:
                console.print(f"  [yellow]frames {s.start_frame}-{s.end_frame}: {escape(s.reason)}[/]")
            continue
        t = Table(title=escape(f"{a.demo.name}: {len(rec.episodes)} episodes"), title_justify="left")
        for col in ("#", "skill", "objects", "frames", "time (s)"):
            t.add_column(col)
        for ep in rec.episodes:
            t0, t1 = a.demo.t_s[ep.start_frame], a.demo.t_s[ep.end_frame]
            t.add_row(
                str(ep.index),
                ep.name,
                escape(", ".join(o for _, o in ep.objects)),
                f"{ep.start_frame}-{ep.end_frame}",
                f"{t0:.2f}-{t1:.2f}",
            )
        console.print(t)
        for s in rec.unrecognised:
            console.print(
                f"  [yellow]unrecognised frames {s.start_frame}-{s.end_frame}: {escape(s.reason)}[/]"
            )
        for note in rec.notes:
            console.print(f"  {escape(note)}")
        for d in rec.close_decisions():
            console.print(f"  [yellow]close call at frame {d.frame} (margin {d.margin:.2f}): "
                          f"{escape(d.text)}[/]")  # fmt: skip
        if a.filtered is not None and a.filtered.outliers:
            console.print(f"  {a.filtered.outliers} single-frame tracking glitches replaced")
        pt = rec.programming_time_s(a.demo)
        if pt is not None:
            console.print(
                f"  programming time (first interaction to end of last skill): {pt:.1f} s"
            )
    t = Table(title=f"learned actions ({learned.mode} mode)", title_justify="left", show_lines=True)
    for col in ("action", "parameters", "preconditions", "effects", "support"):
        t.add_column(col)
    for sc in learned.schemas:
        t.add_row(
            sc.name,
            ", ".join(f"{p.lstrip('?')}: {ty}" for p, ty in sc.parameters),
            "\n".join(literal_compact(lit) for lit in sorted(sc.preconditions)),
            "\n".join(literal_compact(lit) for lit in sorted(sc.effects, key=lambda x: (x[2], x[0]))),
            str(sc.support),
        )
    console.print(t)
    for w in learned.warnings:
        console.print(f"[yellow]warning: {escape(w)}[/]")


def recognition_report(a) -> dict:
    """What was recognised in one recording, what was not and why, and the close calls."""
    rec = a.recognition
    return {
        "path": a.demo.path,
        "frames": a.demo.frame_count,
        "episodes": [
            {"skill": ep.name, "objects": [o for _, o in ep.objects], "frames": [ep.start_frame, ep.end_frame]}
            for ep in rec.episodes
        ],
        "unrecognised": [
            {"frames": [s.start_frame, s.end_frame], "reason": s.reason} for s in rec.unrecognised
        ],
        "notes": list(rec.notes),
        "close_decisions": [
            {"frame": d.frame, "decision": d.text, "margin": round(d.margin, 3)}
            for d in rec.close_decisions()
        ],
        "glitches_replaced": a.filtered.outliers if a.filtered is not None else 0,
    }


def cmd_learn(args) -> int:
    from batchlfd.learn.domain import write_domain
    from batchlfd.pipeline import learn_from_files

    _out_dir(args.output, "-o")
    learned, analyses = learn_from_files(args.demos, mode=args.mode, device=_device(args.device))
    domain_path, actions_path = write_domain(learned.schemas, args.output)
    if args.format == "json":
        from batchlfd.learn.domain import schema_to_json

        print(
            json.dumps(
                {
                    "domain": str(domain_path),
                    "actions": [schema_to_json(s) for s in learned.schemas],
                    "warnings": list(learned.warnings),
                    "programming_time_s": {
                        a.demo.name: a.recognition.programming_time_s(a.demo) for a in analyses
                    },
                    "recordings": [recognition_report(a) for a in analyses],
                }
            )
        )
    else:
        print_learning(learned, analyses)
        console.print(escape(f"wrote {domain_path} and {actions_path} ({len(learned.schemas)} actions)"))
    return 0


# --- plan --------------------------------------------------------------------------------


def cmd_plan(args) -> int:
    """Problem file and plan; ``--timeout`` bounds the whole call (what is left of it after
    reading and evaluating the scene goes to the planner)."""
    import time

    from unified_planning.io import PDDLWriter

    from batchlfd.files import atomic_write_text
    from batchlfd.learn.domain import read_domain
    from batchlfd.pipeline import robot_init_state
    from batchlfd.plan.problem import build_problem, problem_name, scenario_goal
    from batchlfd.plan.solve import EXIT_CODES, PlanOutcome, solve
    from batchlfd.scenario import load_scenario

    start = time.perf_counter()
    out_dir = _out_dir(args.output if args.output else Path(args.domain).parent, "-o")
    domain = read_domain(args.domain)
    scenario = scenario_with_goal(args, load_scenario(args.scenario))
    goal = _scenario_goal(scenario, args.goal, scenario_goal)
    init = robot_init_state(scenario)
    name = problem_name(domain)
    problem = build_problem(domain, scenario.cube_names, init, goal, name=name)
    problem_path = out_dir / "problem.pddl"
    atomic_write_text(problem_path, PDDLWriter(problem).get_problem())
    written = [problem_path]
    if domain.name != f"{name}-domain":
        # The problem names its domain "<name>-domain" (PDDLWriter's rule): write the domain
        # under that name beside it, so that the pair loads in any planner.
        pair = out_dir / "problem-domain.pddl"
        atomic_write_text(pair, PDDLWriter(problem).get_domain())
        written.append(pair)
    left = args.timeout - (time.perf_counter() - start)
    if left > 0:
        outcome = solve(domain, scenario.cube_names, init, goal, planner=args.planner, timeout_s=left)
    else:
        outcome = PlanOutcome("timeout", (), args.planner, 0.0,
                              f"no time left for {args.planner} within --timeout {args.timeout:g} s")  # fmt: skip
    if args.format == "json":
        print(json.dumps(outcome.to_json()))
    else:
        print_plan(outcome, f"{scenario.name} {args.goal}")
        console.print(f"wrote {', '.join(escape(str(p)) for p in written)}")
    return EXIT_CODES[outcome.status]


def _scenario_goal(scenario, goal: str, scenario_goal):
    if goal not in scenario.goals:
        raise UsageError(f"--goal: {scenario.source or scenario.name}: goals.{goal}: unknown goal "
                         f"(known: {', '.join(scenario.goals)})")  # fmt: skip
    return scenario_goal(scenario, goal)


def _out_file(path, flag: str) -> Path:
    from batchlfd.files import check_output_file

    try:
        return check_output_file(path, flag)
    except BatchLfdError as exc:
        raise UsageError(str(exc)) from None


def _out_dir(path, flag: str) -> Path:
    from batchlfd.files import check_output_dir

    try:
        return check_output_dir(path, flag)
    except BatchLfdError as exc:
        raise UsageError(str(exc)) from None


def print_plan(outcome, title: str) -> None:
    colour = "green" if outcome.ok else "red"
    console.print(
        f"[bold]{escape(title)}[/]: [{colour}]{outcome.status}[/] by {outcome.planner} in {outcome.time_s:.3f} s"
    )
    for k, step in enumerate(outcome.plan, 1):
        console.print(f"  {k}. {escape(step.text())}")
    if outcome.reason and not outcome.ok:
        console.print(f"  reason: {escape(outcome.reason)}")


# --- pipeline (make run) -----------------------------------------------------------------


def cmd_pipeline(args) -> int:
    from importlib import resources

    from batchlfd.learn.domain import build_domain, write_domain
    from batchlfd.pipeline import learn_from_files, robot_init_state
    from batchlfd.plan.planner import Planner
    from batchlfd.plan.problem import scenario_goal
    from batchlfd.scenario import load_scenario

    out = _out_dir(args.output, "-o")
    device = _device(args.device)
    scenario = load_scenario(args.scenario)
    demos_dir = Path(str(resources.files("batchlfd.scenarios").joinpath("demos")))
    demos = sorted(demos_dir.glob(f"{scenario.name}-*.jsonl"))
    if not demos:
        raise BatchLfdError(f"{demos_dir}: no recorded demonstrations for scenario {scenario.name}")
    console.rule(f"learning from {len(demos)} demonstrations")
    learned, analyses = learn_from_files(demos, mode=args.mode, device=device)
    print_learning(learned, analyses)
    domain_path, _ = write_domain(learned.schemas, out)
    console.print(escape(f"wrote {domain_path}"))
    domain = build_domain(learned.schemas)
    planner = Planner(domain, scenario.cube_names, args.planner, args.timeout)
    init = robot_init_state(scenario)
    console.rule("planning the goals from the robot-side scene")
    for goal in scenario.goals:
        outcome = planner.plan(init, scenario_goal(scenario, goal))
        print_plan(outcome, goal)
    return 0


# --- run / stats ------------------------------------------------------------------------


def _schemas(args, scenario):
    """Schemas from --domain (PDDL or actions.json) or learned from the shipped demos."""
    from importlib import resources

    from batchlfd.learn.domain import build_domain, load_actions, read_domain, schemas_from_domain
    from batchlfd.pipeline import learn_from_files

    if args.domain:
        path = Path(args.domain)
        if path.suffix == ".json":
            schemas = load_actions(path)
        else:
            schemas = schemas_from_domain(read_domain(path))
    else:
        demos_dir = Path(str(resources.files("batchlfd.scenarios").joinpath("demos")))
        demos = sorted(demos_dir.glob(f"{scenario.name}-*.jsonl"))
        if not demos:
            raise BatchLfdError(
                f"no --domain given and no shipped demonstrations for scenario {scenario.name}"
            )
        schemas = learn_from_files(demos)[0].schemas
    return schemas, build_domain(schemas)


def _perturbations(text: str, scenario):
    from batchlfd.execute.sim.perturbations import PerturbationSpec

    preset = scenario.perturbation_presets.get(text)
    spec_text = preset if preset is not None else text
    if preset is None and "=" not in text:
        known = ", ".join(scenario.perturbation_presets) or "none"
        raise UsageError(
            f"--perturb: {text!r} is neither a preset of {scenario.name} ({known}) nor name=rate[:magnitude],..."
        )
    try:
        return PerturbationSpec.parse(spec_text)
    except ValueError as exc:
        raise UsageError(f"--perturb: {exc}") from None


def _device(name: str) -> str:
    from batchlfd.errors import DeviceError
    from batchlfd.kernels.evaluator import resolve_device

    try:
        return resolve_device(name)
    except DeviceError as exc:
        raise UsageError(f"--device: {exc}") from None


def _goals(text: str, scenario) -> list[str]:
    goals = [g.strip() for g in text.split(",") if g.strip()]
    for g in goals:
        if g not in scenario.goals:
            raise UsageError(
                f"--goal: unknown goal {g!r} in {scenario.source or scenario.name} "
                f"(known: {', '.join(scenario.goals)})"
            )
    if not goals:
        raise UsageError("--goal: no goal given")
    return goals


def cmd_run(args) -> int:
    from batchlfd.execute.stats import run_goal
    from batchlfd.plan.planner import Planner
    from batchlfd.report import event_line
    from batchlfd.scenario import load_scenario

    scenario = scenario_with_goal(args, load_scenario(args.scenario))
    goal = _goals(args.goal, scenario)[0]
    spec = _perturbations(args.perturb, scenario)
    device = _device(args.device)
    schemas, domain = _schemas(args, scenario)
    planner = Planner(domain, scenario.cube_names, args.planner)
    shown: list[str] = []

    def show(mode: str, world: int, ev: dict) -> None:
        if not shown or shown[-1] != mode:
            shown.append(mode)
            console.rule(escape(f"{goal}: {mode}"))
        console.print("  " + event_line(ev), markup=False)

    console.print("building the simulation (the first run compiles kernels)...")
    result = run_goal(
        scenario, goal, schemas, 1, spec, args.seed, device, args.max_replans, planner,
        on_event=show,
    )  # fmt: skip
    for mode, m in result.items():
        log = m.logs[0]
        console.print(
            f"{mode}: {log.outcome} after {log.actions} actions, {log.replans} replans", markup=False
        )
    return 0 if result["error-handling"].logs[0].success else 5


# Measured on the CPU (BENCHMARKS.md, "Memory"): a simulated world of the thesis scene holds
# about 2.5 MiB of host memory on Warp's CPU device; a rollout's results (outcome, events)
# under 4 KiB.
WORLD_BYTES_CPU = int(2.5 * 2**20)
ROLLOUT_BYTES = 4096
MAX_RATE_HZ = 1000.0  # beyond any tracker: a faster rate only multiplies the frames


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


def _sim_config(dt_ms: float):
    from batchlfd.execute.sim.worlds import SimConfig, SimError

    try:
        return SimConfig.with_step(dt_ms / 1e3)
    except SimError as exc:
        raise UsageError(f"--dt-ms: {exc}") from None


def _stats_outputs(out: str) -> tuple[Path, Path]:
    """(the results file, the shard directory) of `--out`: a directory (one that exists, or
    a name ending in a slash) holds both, the results as results.json; a file FILE.json
    has its shards in FILE.shards/ beside it. Both are checked before any work."""
    path = Path(out)
    if out.endswith(("/", os.sep)) or path.is_dir():
        directory = _out_dir(path, "--out")
        return _out_file(directory / "results.json", "--out"), directory
    results = _out_file(path, "--out")
    shards = results.with_suffix(".shards") if results.suffix else results.with_name(results.name + ".shards")
    return results, _out_dir(shards, "--out")


def _shard_size(args, actors: int | None) -> tuple[int, bool]:
    """(rollouts per shard, whether --shard-rollouts gave it): by default one shard per goal
    and mode in one process, and on Ray one per actor (at least --batch)."""
    if args.shard_rollouts is not None:
        return args.shard_rollouts, True
    if actors is None:
        return args.worlds, False
    return max(args.batch or 1, -(-args.worlds // actors)), False


def cmd_stats(args) -> int:
    from contextlib import ExitStack

    from batchlfd.execute import shards as sh
    from batchlfd.interrupts import sigterm_interrupts
    from batchlfd.plan.planner import Planner
    from batchlfd.scenario import load_scenario

    for flag, value in (("--worlds", args.worlds), ("--batch", args.batch),
                        ("--shard-rollouts", args.shard_rollouts), ("--ray-actors", args.ray_actors)):  # fmt: skip
        if value is not None and value < 1:
            raise UsageError(f"{flag} must be at least 1, got {value}")
    if args.ray_actors is not None and args.ray is None:
        raise UsageError("--ray-actors needs --ray")
    if args.resume and not args.out:
        raise UsageError("--resume needs --out: the run's directory, or the FILE.json beside its FILE.shards/")
    results_path, shard_dir = _stats_outputs(args.out) if args.out else (None, None)
    config = _sim_config(args.dt_ms)
    if args.goal_from and args.resume:
        raise UsageError("--resume takes a scenario goal (--goal), not --goal-from")
    scenario = scenario_with_goal(args, load_scenario(args.scenario))
    goals = _goals(args.goal, scenario)
    spec = _perturbations(args.perturb, scenario)
    if args.ray is None:
        device = _device(args.device or "cpu")
    quiet = args.format == "json"
    out_console = err_console if quiet else console
    with ExitStack() as stack:
        if args.ray is None:
            kind, actors = ("cuda" if device.startswith("cuda") else "cpu"), None
        else:
            from batchlfd.execute import ray_stats

            cluster = stack.enter_context(ray_stats.Cluster(args.ray or None))
            kind, actors = ray_stats.actor_plan(cluster, args.device, args.ray_actors)
            device = "cuda:0" if kind == "cuda" else "cpu"  # each actor's own
        shard_rollouts, explicit = _shard_size(args, actors)
        _check_batch_size(args.worlds, min(args.batch or args.worlds, args.worlds),
                          device if actors is None else "ray", len(goals))  # fmt: skip
        schemas, domain = _schemas(args, scenario)
        planner = Planner(domain, scenario.cube_names, args.planner)
        params = sh.run_parameters(
            scenario=scenario, domain_digest=planner.digest, planner=args.planner,
            perturbations=spec.as_dict(), seed=args.seed, worlds=args.worlds,
            max_replans=args.max_replans, start_jitter_m=args.start_jitter_m, dt_ms=args.dt_ms,
            solver="mujoco_warp" if kind == "cuda" else "mujoco_cpu",
        )  # fmt: skip
        store = None
        if shard_dir is not None:
            store = sh.ShardStore(shard_dir, params)
            shard_rollouts = store.open(args.resume, shard_rollouts, explicit)
        plan = sh.plan_shards(goals, args.worlds, shard_rollouts)
        smallest = sh.smallest_shard(args.worlds, shard_rollouts)
        slots = min(args.batch or smallest, smallest)
        results = sh.RunResults(goals, plan)
        for shard in plan:
            done = store.get(shard) if store is not None else None
            if done is not None:
                results.add(done)
        extra = {"shards": {"rollouts_per_shard": shard_rollouts, "count": len(plan),
                            **({"dir": str(shard_dir)} if shard_dir is not None else {})}}  # fmt: skip
        if actors is not None:
            extra["ray"] = {"address": args.ray or "local", "actors": actors, "device": kind}
        shown_device = device if actors is None else f"ray:{kind}"
        written: set[str] = set()

        def finished(done) -> None:
            """A shard is in: keep its file; once a goal is whole, rewrite the results."""
            if store is not None:
                store.write(done)
            results.add(done)
            if results_path is not None and results.goal_done(done.shard.goal) and done.shard.goal not in written:
                written.add(done.shard.goal)
                write_results(args, scenario, shown_device, results.per_goal(), path=results_path,
                              slots=slots, extra=extra)  # fmt: skip

        try:
            with sigterm_interrupts():
                if actors is None:
                    _stats_here(args, scenario, goals, spec, device, config, schemas, planner,
                                plan, slots, results, finished, out_console)  # fmt: skip
                else:
                    cache = _stats_on_ray(args, scenario, spec, device, config, schemas, plan,
                                          slots, actors, kind, results, finished, out_console)  # fmt: skip
                    extra["ray"]["shared_plan_cache"] = cache
        except KeyboardInterrupt:
            # Ctrl-C, or the SIGTERM of `timeout`: the goals that finished are still reported
            # (and, with --out, were written as each finished, as was every finished shard).
            per_goal = results.per_goal()
            unfinished = [g for g in goals if g not in per_goal]
            if results_path is not None and per_goal:
                write_results(args, scenario, shown_device, per_goal, unfinished, path=results_path,
                              slots=slots, extra=extra)  # fmt: skip
            _report_stats(args, scenario, shown_device, slots, per_goal, unfinished, results_path)
            during = f" during {unfinished[0]}" if unfinished else ""
            done = ", ".join(per_goal) or "none"
            print(f"batchlfd stats: interrupted{during}; goals finished: {done}", file=sys.stderr)
            return 130
        per_goal = results.per_goal()
        if results_path is not None:
            write_results(args, scenario, shown_device, per_goal, path=results_path, slots=slots, extra=extra)
    _report_stats(args, scenario, shown_device, slots, per_goal, results_path=results_path)
    return 0


def _stats_here(args, scenario, goals, spec, device, config, schemas, planner, plan, slots,
                results, finished, out_console) -> None:  # fmt: skip
    """Every shard not yet done, one after another in this process, on one set of worlds."""
    import time

    from rich.markup import escape
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    from batchlfd.execute import stats
    from batchlfd.execute.shards import ShardResult, worker_name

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
                from batchlfd.execute.sim.worlds import ArmWorlds

                sim = ArmWorlds(scenario.edges_m, slots, device=device, config=config)
            started = time.time()
            res = stats.run_goal(
                scenario, shard.goal, schemas, args.worlds, spec, args.seed, device,
                args.max_replans, planner, sim_worlds=sim, progress=report,
                jitter_m=args.start_jitter_m, batch=slots, modes=(shard.mode,),
                rollouts=(shard.start, shard.stop),
            )  # fmt: skip
            base[(shard.goal, shard.mode)] += shard.rollouts
            finished(ShardResult(shard, res[shard.mode], started, time.time(), worker_name(device)))


def _stats_on_ray(args, scenario, spec, device, config, schemas, plan, slots, actors, kind,
                  results, finished, out_console) -> dict:  # fmt: skip
    """Every shard not yet done on `actors` Ray actors, with their progress; returns the
    shared plan cache's counts."""
    from batchlfd.execute import ray_stats
    from batchlfd.plan.planner import default_workers

    todo = [s for s in plan if s not in results.done]
    if not todo:
        return {}
    setup = ray_stats.WorkerSetup(
        scenario=scenario, schemas=tuple(schemas), planner=args.planner, planner_timeout_s=60.0,
        planner_workers=max(1, default_workers() // actors), spec=spec, seed=args.seed,
        max_replans=args.max_replans, jitter_m=args.start_jitter_m, config=config, slots=slots,
        device=device, worlds=args.worlds,
    )  # fmt: skip
    resumed = [s for s in plan if s in results.done]
    with ray_stats.ClusterProgress(out_console, plan, args.worlds, resumed) as progress:
        return ray_stats.run_on_ray(setup, todo, actors, kind, finished, progress)


def _report_stats(args, scenario, device, slots, per_goal, unfinished=(), results_path=None) -> None:
    """The statistics of the goals in `per_goal`: a table and chart, or JSON; `unfinished`
    names the goals an interrupt left out."""
    from batchlfd.execute.stats import print_stats

    if args.format == "json":
        print(json.dumps(results_json(args, scenario, device, per_goal, False, unfinished, slots)))
        return
    at_once = f" ({slots} at once)" if slots < args.worlds else ""
    header = (
        f"{scenario.name}: {args.worlds} worlds per goal{at_once}, perturbations {args.perturb!r}, "
        f"seed {args.seed}, device {device}"
    )
    if unfinished:
        header += f"; interrupted, not run: {', '.join(unfinished)}"
    if per_goal:
        print_stats(console, per_goal, header)
    else:
        console.print(header, markup=False)
    if results_path is not None and per_goal:
        console.print(f"wrote {results_path}", markup=False)


def results_json(args, scenario, device, per_goal, with_worlds=True, unfinished=(), slots=None,
                 extra=None) -> dict:  # fmt: skip
    """The statistics as JSON; `unfinished` names the goals an interrupt left out."""
    interrupted = {"interrupted": True, "unfinished_goals": list(unfinished)} if unfinished else {}
    return {
        "scenario": scenario.name,
        "worlds": args.worlds,
        "batch": slots if slots is not None else min(args.batch or args.worlds, args.worlds),
        "perturb": args.perturb,
        "seed": args.seed,
        "device": device,
        "max_replans": args.max_replans,
        "start_jitter_m": args.start_jitter_m,
        "dt_ms": args.dt_ms,
        "goals": {
            g: {m: r.to_json(with_worlds) for m, r in modes.items()}
            for g, modes in per_goal.items()
        },
        **(extra or {}),
        **interrupted,
    }


def write_results(args, scenario, device, per_goal, unfinished=(), path=None, slots=None,
                  extra=None) -> None:  # fmt: skip
    """Written after every goal (to a temporary file, then renamed): an interrupted batch
    keeps every goal already finished, and says which it left out (`unfinished_goals`)."""
    from batchlfd.files import atomic_write_text

    result = results_json(args, scenario, device, per_goal, unfinished=unfinished, slots=slots, extra=extra)
    atomic_write_text(path or args.out, json.dumps(result) + "\n")


def cmd_tui(args) -> int:
    from batchlfd.execute.results import load_results
    from batchlfd.tui.app import make_app
    from batchlfd.tui.session import demo_paths

    if args.only and not args.demo:
        raise UsageError("--only needs --demo FILE...: the recordings shown instead of the shipped ones")
    record_dir = Path(args.record_dir) if args.record_dir is not None else None
    if record_dir is not None and record_dir.exists() and not record_dir.is_dir():
        raise UsageError(f"--record-dir: {record_dir} exists and is not a directory")
    if args.results:
        load_results(args.results)  # a missing or malformed file: one line, exit 1
    app = make_app(
        scenario=args.scenario, demos=demo_paths(args.demo or (), only=args.only),
        domain=args.domain, results=args.results, record_dir=record_dir,
    )  # fmt: skip
    app.run()
    return app.return_code or 0  # Textual sets 1 when the app ended on an error


def cmd_bench(args) -> int:
    from batchlfd.bench import predicates as bench_predicates

    if args.what == "planner" and args.chart:
        _out_file(args.chart, "--chart")
        try:
            import matplotlib  # noqa: F401
        except ImportError:
            raise UsageError("--chart needs matplotlib: pip install 'batchlfd[bench]'") from None
    device = _device(args.device)
    machine = bench_predicates.machine_description(device)
    if args.what == "predicates":
        rows = bench_predicates.run_predicate_bench(
            device, args.batches, args.cubes, args.repeat, include_python=not args.no_python,
            variants=bench_predicates.ALL_WARP_VARIANTS,
        )  # fmt: skip
        if args.format == "json":
            print(json.dumps({"machine": machine, "rows": rows}))
        else:
            bench_predicates.print_table(rows, machine)
        return 0
    if args.what == "rollouts":
        from batchlfd.bench.rollouts import Rows, run_rollout_bench, step_sweep
        from batchlfd.interrupts import sigterm_interrupts

        _sim_config(args.dt_ms)  # a step that does not divide the frame: one-line error
        rows = Rows()
        try:
            with sigterm_interrupts():
                if args.sweep:
                    step_sweep(device, args.worlds, dt_s=args.dt_ms / 1e3, rows=rows)
                else:
                    run_rollout_bench(
                        device, args.worlds, preset=args.preset, planner_name=args.planner,
                        graph=not args.no_graph, rollouts_per_world=args.rollouts_per_world,
                        dt_s=args.dt_ms / 1e3, jitter_m=args.start_jitter_m, rows=rows,
                    )  # fmt: skip
        except ValueError as exc:
            raise UsageError(f"bench rollouts: {exc}") from None
        except KeyboardInterrupt:
            # What ran is still reported: the finished rows and the latest progress row.
            _print_bench({"machine": machine, "interrupted": True, "rows": rows.kept()}, args, console)
            print("batchlfd bench: interrupted; the rows above are what had finished", file=sys.stderr)
            return 130
        result = {"machine": machine, "rows": rows}
    elif args.what == "planner":
        from batchlfd.bench import planner as bench_planner

        planners = tuple(args.planners)
        result = {
            "machine": machine,
            "fig7": bench_planner.fig7(planners, runs=args.runs),
            "goal_sizes": bench_planner.goal_sizes(planners),
            "cache": bench_planner.cache_effect(),
        }
        if args.chart:
            bench_planner.chart(result["fig7"], args.chart)
    elif args.what == "recognition":
        from batchlfd.bench.recognition import run_recognition_bench

        result = {"machine": machine, **run_recognition_bench(
            args.jitter_mm, args.rates_hz, args.demos, device=device)}  # fmt: skip
    else:
        from batchlfd.bench.learn import run_learn_bench

        result = {"machine": machine, "rows": run_learn_bench(args.minutes, device=device)}
    _print_bench(result, args, console)
    return 0


def _print_bench(result: dict, args, console) -> None:
    if args.format == "json":
        print(json.dumps(result))
    else:
        from batchlfd.bench.tables import print_result

        print_result(result, console)


class _Parser(argparse.ArgumentParser):
    """argparse with its errors on one line (exit code 2), like every other error."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    from batchlfd.learn.learning import MODES
    from batchlfd.plan.solve import DEFAULT_PLANNER, PLANNERS

    p = _Parser(prog="batchlfd", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    s = sub.add_parser("synth", help="synthesise a demonstration of a goal on the human side")
    s.add_argument("scenario", help="scenario name (shipped) or .toml path")
    s.add_argument("--goal", required=True)
    s.add_argument("-o", "--output", required=True, help="recording to write (.jsonl)")
    s.add_argument("--seed", type=_nonneg_int, default=0)
    s.add_argument("--rate", type=_positive_float, default=90.0, help="frame rate (Hz)")
    s.add_argument("--noise-mm", type=_nonneg_float, default=1.0, help="tracking noise std (mm)")
    s.set_defaults(func=cmd_synth)

    s = sub.add_parser("learn", help="learn a PDDL domain from demonstrations")
    s.add_argument("demos", nargs="+", help="recordings (.jsonl)")
    s.add_argument(
        "-o", "--output", required=True, help="directory for domain.pddl and actions.json"
    )
    s.add_argument("--mode", choices=MODES, default="default")
    s.add_argument("--device", default="cpu")
    s.add_argument("--format", choices=("human", "json"), default="human")
    s.set_defaults(func=cmd_learn)

    s = sub.add_parser("plan", help="build the planning problem of a goal and plan it")
    s.add_argument("--domain", required=True, help="domain.pddl written by learn")
    s.add_argument("--scenario", default="thesis")
    goal_arguments(s)
    s.add_argument("--planner", choices=list(PLANNERS), default=DEFAULT_PLANNER)
    s.add_argument("--timeout", type=_positive_float, default=60.0, help="planner timeout (s)")
    s.add_argument("--format", choices=("human", "json"), default="human")
    s.add_argument(
        "-o", "--output", help="directory for the problem file (default: beside the domain)"
    )
    s.set_defaults(func=cmd_plan)

    s = sub.add_parser("pipeline", help="learn from the shipped demonstrations and plan every goal")
    s.add_argument("--scenario", default="thesis")
    s.add_argument("--mode", choices=MODES, default="default")
    s.add_argument("--planner", choices=list(PLANNERS), default=DEFAULT_PLANNER)
    s.add_argument("--timeout", type=_positive_float, default=60.0)
    s.add_argument("--device", default="cpu")
    s.add_argument("-o", "--output", default="out", help="directory for the learned domain")
    s.set_defaults(func=cmd_pipeline)

    for name, helptext in (
        ("run", "execute one world with error handling, printing its event log"),
        ("stats", "batch statistics: success with and without error handling"),
    ):
        s = sub.add_parser(name, help=helptext)
        s.add_argument("--scenario", default="thesis")
        goal_arguments(s, several=name == "stats")
        s.add_argument(
            "--domain", help="domain.pddl or actions.json (default: learn from the shipped demos)"
        )
        s.add_argument(
            "--perturb", default="default", help="a scenario preset or name=rate[:magnitude],..."
        )
        s.add_argument("--seed", type=_nonneg_int, default=0)
        s.add_argument(
            "--device",
            default=None if name == "stats" else "cpu",
            help="cpu or cuda[:N]" + (" (default cpu; with --ray, GPUs where the cluster has them)"
                                      if name == "stats" else ""),
        )  # fmt: skip
        s.add_argument("--max-replans", type=_nonneg_int, default=5)
        s.add_argument("--planner", choices=list(PLANNERS), default=DEFAULT_PLANNER)
        if name == "stats":
            s.add_argument("--worlds", type=_whole, required=True, help="rollouts per goal and mode")
            s.add_argument(
                "--batch",
                type=_whole,
                help="simulate at most this many worlds at once; a world that stops takes the "
                "next rollout (default: all at once)",
            )
            s.add_argument("--format", choices=("human", "json"), default="human")
            s.add_argument(
                "--out",
                help="write results (per-world outcomes included) as JSON, and each finished "
                "shard at once: FILE.json with its shards in FILE.shards/, or DIR/ (results.json)",
            )
            s.add_argument(
                "--resume",
                action="store_true",
                help="skip the shards --out already holds (refused if written with other parameters)",
            )
            s.add_argument(
                "--shard-rollouts",
                type=_whole,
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
                type=_whole,
                help="Ray actors (default: one per GPU, or 2 CPU actors without GPUs)",
            )
            s.add_argument(
                "--dt-ms",
                type=_positive_float,
                default=2.0,
                help="physics step (ms); must divide the 20 ms control frame",
            )
            s.add_argument(
                "--start-jitter-m",
                type=_nonneg_float,
                default=0.0,
                help="per-world random xy shift of each start tower, up to this (m)",
            )
            s.set_defaults(func=cmd_stats)
        else:
            s.set_defaults(func=cmd_run)

    s = sub.add_parser("tui", help="the terminal UI")
    s.add_argument("--scenario", default="thesis")
    s.add_argument("--demo", nargs="*", help="recordings to show besides the shipped ones")
    s.add_argument("--only", action="store_true", help="show the --demo recordings alone")
    s.add_argument("--domain")
    s.add_argument("--results", help="a stats --out JSON file")
    s.add_argument("--record-dir", metavar="DIR",
                   help="where the Record screen saves (default: recordings/, made at the first save)")  # fmt: skip
    s.set_defaults(func=cmd_tui)

    s = sub.add_parser("bench", help="benchmarks (print the machine they ran on)")
    s.add_argument("what", choices=("predicates", "rollouts", "planner", "learn", "recognition"))
    s.add_argument("--device", default="cpu")
    s.add_argument(
        "--batches", type=_positive_int, nargs="+", default=[10_000, 100_000, 1_000_000],
        help="predicates",
    )
    s.add_argument("--cubes", type=_positive_int, nargs="+", default=[4, 8, 16], help="predicates")
    s.add_argument("--repeat", type=_positive_int, default=5, help="predicates")
    s.add_argument(
        "--no-python", action="store_true", help="predicates: skip the plain Python loop"
    )
    s.add_argument("--worlds", type=_positive_int, nargs="+", default=[2], help="rollouts")
    s.add_argument("--planner", choices=list(PLANNERS), default="pyperplan", help="rollouts")
    s.add_argument("--preset", default="default", help="rollouts: a scenario preset, or none")
    s.add_argument("--no-graph", action="store_true", help="rollouts: no CUDA graph")
    s.add_argument(
        "--dt-ms", type=_positive_float, default=2.0, help="rollouts: physics step (ms)"
    )
    s.add_argument(
        "--start-jitter-m",
        type=_nonneg_float,
        default=0.0,
        help="rollouts: per-world random xy shift of each start tower, up to this (m)",
    )
    s.add_argument(
        "--rollouts-per-world",
        type=_whole,
        default=1,
        help="rollouts: rollouts per simulated world (> 1: a world that stops takes the next)",
    )
    s.add_argument(
        "--sweep", action="store_true", help="rollouts: step throughput only, graph and none"
    )
    s.add_argument(
        "--ray", nargs="?", const="", metavar="ADDRESS",
        help="rollouts: rollouts/min on 1, 2, 4, 8 Ray actors (GPUs, or CPUs without) of the "
        "cluster at ADDRESS or a local one; --worlds is per actor",
    )  # fmt: skip
    s.add_argument("--ray-actors", type=_whole, help="rollouts --ray: at most this many actors")
    s.add_argument(
        "--planners", nargs="+", choices=list(PLANNERS), default=list(PLANNERS), help="planner"
    )
    s.add_argument("--runs", type=_positive_int, default=5, help="planner: runs per domain size")
    s.add_argument("--chart", help="planner: write the Fig. 7 chart (PNG) here")
    s.add_argument("--minutes", type=_positive_float, nargs="+", default=[1, 10, 60], help="learn")
    s.add_argument("--jitter-mm", type=_nonneg_float, nargs="+", default=[0.0, 2.0, 4.0, 8.0, 12.0],
                   help="recognition: tracker jitter (std per axis, mm)")  # fmt: skip
    s.add_argument("--rates-hz", type=_positive_float, nargs="+", default=[30.0, 60.0, 90.0, 120.0],
                   help="recognition: frame rates")  # fmt: skip
    s.add_argument("--demos", type=_positive_int, default=100,
                   help="recognition: demonstrations per cell")  # fmt: skip
    s.add_argument("--format", choices=("human", "json"), default="human")
    from batchlfd.bench.rollouts import with_ray

    s.set_defaults(func=with_ray(cmd_bench))  # bench rollouts --ray: batchlfd.bench.rollouts
    from batchlfd.cli_ingest import add_parsers as add_ingest_parsers
    from batchlfd.execute.charts import add_chart_parser

    add_chart_parser(sub)
    add_ingest_parsers(sub)
    return p


def goal_arguments(s: argparse.ArgumentParser, several: bool = False) -> None:
    """--goal NAME (a goal of the scenario) or --goal-from RECORDING [--goal-at S] (the
    human's arrangement at the end of a recording or bag, or at a time, as in the thesis)."""
    g = s.add_mutually_exclusive_group(required=True)
    g.add_argument("--goal", help="goal name" + ("s, comma-separated" if several else ""))
    g.add_argument("--goal-from", metavar="RECORDING",
                   help="the goal is the human's scene at the end of this recording or bag")  # fmt: skip
    s.add_argument("--goal-at", type=_nonneg_float, metavar="S",
                   help="with --goal-from: the scene at this time (s) instead of the end")  # fmt: skip


def scenario_with_goal(args, scenario):
    """The scenario, with the --goal-from scene added as goal ``scene`` (args.goal set)."""
    if args.goal_from:
        from batchlfd.plan.goal_scene import goal_from_file, with_goal

        args.goal = "scene"
        return with_goal(scenario, args.goal, goal_from_file(args.goal_from, args.goal_at, scenario))
    if args.goal_at is not None:
        raise UsageError("--goal-at needs --goal-from")
    return scenario


def main(argv: list[str] | None = None, *, native_prints_to_stderr: bool = False) -> int:
    """Run one command. `native_prints_to_stderr` (the console entry point sets it) keeps
    native code's prints, mujoco-warp's solver warnings among them, off stdout; not for the
    TUI, which draws on the terminal itself."""
    warnings.filterwarnings("ignore", category=UserWarning, module=r"unified_planning|up_pyperplan")
    # Newton 1.8 declares mujoco ~=3.17; the 4.0 wheels this project pins are what it was tested with.
    warnings.filterwarnings("ignore", message="MuJoCo dependency version mismatch")
    parser = build_parser()
    args = parser.parse_args(argv)
    if native_prints_to_stderr and args.command != "tui":
        streams.native_prints_to_stderr()
    try:
        return args.func(args)
    except UsageError as exc:
        error_line(args.command, exc)
        return 2
    except BatchLfdError as exc:
        error_line(args.command, exc)
        return 1
    except RecursionError:
        error_line(args.command, "the input is nested too deeply to read")
        return 1
    except MemoryError:
        error_line(args.command, "out of memory (try fewer worlds, frames or configurations)")
        return 1
    except KeyboardInterrupt:
        print("batchlfd: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # a bug: still one line and a documented code; BATCHLFD_DEBUG=1 shows it
        if os.environ.get("BATCHLFD_DEBUG"):
            raise
        error_line(args.command, f"internal error ({type(exc).__name__}: {exc}); "
                   "rerun with BATCHLFD_DEBUG=1 for the traceback")  # fmt: skip
        return 70


def error_line(command: str, message) -> None:
    """One line on stderr whatever the message holds: newlines folded, characters the
    terminal cannot take (a lone surrogate in a file name) escaped."""
    text = " ".join(str(message).split("\n"))
    line = f"batchlfd {command}: error: {text}\n"
    encoding = getattr(sys.stderr, "encoding", None) or "utf-8"
    sys.stderr.write(line.encode(encoding, "backslashreplace").decode(encoding))
    sys.stderr.flush()


def entry() -> int:
    """The `batchlfd` console script."""
    return main(native_prints_to_stderr=True)


if __name__ == "__main__":
    sys.exit(entry())
