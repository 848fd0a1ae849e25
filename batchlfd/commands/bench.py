"""``batchlfd bench WHAT``: the benchmarks (predicates, rollouts, planner, learn,
recognition), each printed with the machine it ran on, as tables or JSON."""

from __future__ import annotations

import json
import sys

from batchlfd.arguments import nonneg_float, positive_float, positive_int, whole
from batchlfd.commands.common import checked_device, console, output_file, sim_config
from batchlfd.errors import UsageError


def cmd_bench(args) -> int:
    from batchlfd.bench import predicates as bench_predicates

    if args.what == "rollouts" and args.ray is not None:
        if args.domain:
            raise UsageError("bench rollouts --ray runs the demonstrated domain; --domain is for one process")
        return _bench_rollouts_on_ray(args)

    if args.what == "planner" and args.chart:
        output_file(args.chart, "--chart")
        try:
            import matplotlib  # noqa: F401
        except ImportError:
            raise UsageError("--chart needs matplotlib: pip install 'batchlfd[bench]'") from None
    device = checked_device(args.device)
    machine = bench_predicates.machine_description(device)
    if args.what == "predicates":
        def row_done(row: dict) -> None:  # a line per row: a large batch takes minutes
            print(f"  {row['method']} on {row['device']}: {row['batch']:,} configurations x "
                  f"{row['cube_count']} cubes in {row['seconds'] * 1e3:,.2f} ms", file=sys.stderr,
                  flush=True)  # fmt: skip

        print(f"NumPy reference up to {args.numpy_max_batch:,} configurations "
              "(--numpy-max-batch)", file=sys.stderr, flush=True)  # fmt: skip
        rows = bench_predicates.run_predicate_bench(
            device, args.batches, args.cubes, args.repeat, include_python=not args.no_python,
            variants=bench_predicates.ALL_WARP_VARIANTS, numpy_max_batch=args.numpy_max_batch,
            progress=row_done,
        )  # fmt: skip
        if args.format == "json":
            print(json.dumps({"machine": machine, "rows": rows}))
        else:
            bench_predicates.print_table(rows, machine)
        return 0
    if args.what == "rollouts":
        return _bench_rollouts(args, device, machine)
    if args.what == "planner":
        from batchlfd.bench import planner as bench_planner

        planners = tuple(args.planners)
        if args.domain:
            from batchlfd.commands.refine import actions_path
            from batchlfd.learn.domain import load_actions

            domains = {"demonstrated": bench_planner.learned_schemas()}
            domains |= {d: load_actions(actions_path(d)) for d in args.domain}
            result = {"machine": machine,
                      "domains": bench_planner.domain_times(domains, planners, runs=args.runs)}  # fmt: skip
            _print_bench(result, args, console)
            return 0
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


def _bench_rollouts(args, device: str, machine) -> int:
    """`bench rollouts` in this process (`--ray`: `_bench_rollouts_on_ray`)."""
    from batchlfd.bench.rollouts import Rows, run_rollout_bench, step_sweep
    from batchlfd.interrupts import sigterm_interrupts

    sim_config(args.dt_ms)  # a step that does not divide the frame: one-line error
    if args.domain and len(args.domain) > 1:
        raise UsageError("bench rollouts --domain: one domain at a time")
    if args.domain:
        from batchlfd.commands.refine import actions_path

        args.domain = [str(actions_path(args.domain[0]))]  # a missing file: one line, before any work
    rows = Rows()
    try:
        with sigterm_interrupts():
            if args.sweep:
                step_sweep(device, args.worlds, dt_s=args.dt_ms / 1e3, rows=rows, robot=args.robot)
            else:
                run_rollout_bench(
                    device, args.worlds, preset=args.preset, planner_name=args.planner,
                    graph=not args.no_graph, rollouts_per_world=args.rollouts_per_world,
                    dt_s=args.dt_ms / 1e3, jitter_m=args.start_jitter_m, rows=rows,
                    domain=args.domain[0] if args.domain else None, robot=args.robot,
                )  # fmt: skip
    except ValueError as exc:
        raise UsageError(f"bench rollouts: {exc}") from None
    except KeyboardInterrupt:
        # What ran is still reported: the finished rows and the latest progress row.
        _print_bench({"machine": machine, "interrupted": True, "rows": rows.kept()}, args, console)
        print("batchlfd bench: interrupted; the rows above are what had finished", file=sys.stderr)
        return 130
    _print_bench({"machine": machine, "rows": rows}, args, console)
    return 0


def _bench_rollouts_on_ray(args) -> int:
    """`batchlfd bench rollouts --ray [ADDRESS]`: `ray_scaling` printed as the other bench
    results are (tables, or JSON with --format json; Ctrl-C keeps the finished rows)."""
    from batchlfd.bench.predicates import machine_description
    from batchlfd.bench.ray_scaling import ray_scaling
    from batchlfd.bench.rows import Rows
    from batchlfd.interrupts import sigterm_interrupts

    if args.robot:
        raise UsageError("bench rollouts --ray runs the scenario's robot; --robot is for a run here")
    if args.ray_actors is not None and args.ray_actors < 1:
        raise UsageError(f"--ray-actors must be at least 1, got {args.ray_actors}")
    if args.rollouts_per_world < 1:
        raise UsageError(f"--rollouts-per-world must be at least 1, got {args.rollouts_per_world}")
    sim_config(args.dt_ms)  # a step that does not divide the frame: one-line error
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
        _print_bench({"machine": f"driver {driver}", "interrupted": True, "rows": rows.kept()},
                     args, console)  # fmt: skip
        print("batchlfd bench: interrupted; the rows above are what had finished", file=sys.stderr)
        return 130
    _print_bench({"machine": f"{about}; driver {driver}", "rows": rows}, args, console)
    return 0


def _print_bench(result: dict, args, console) -> None:
    if args.format == "json":
        print(json.dumps(result))
    else:
        from batchlfd.bench.tables import print_result

        print_result(result, console)


def add_parsers(sub) -> None:
    """Add ``bench`` to an argparse subparsers object; each option's help names the
    benchmarks it applies to."""
    from batchlfd.plan.solve import PLANNERS

    s = sub.add_parser("bench", help="benchmarks (print the machine they ran on)")
    s.add_argument("what", choices=("predicates", "rollouts", "planner", "learn", "recognition"))
    s.add_argument("--device", default="cpu")
    s.add_argument(
        "--batches", type=positive_int, nargs="+", default=[10_000, 100_000, 1_000_000],
        help="predicates",
    )
    s.add_argument("--cubes", type=positive_int, nargs="+", default=[4, 8, 16], help="predicates")
    s.add_argument("--repeat", type=positive_int, default=5, help="predicates")
    s.add_argument("--numpy-max-batch", type=whole, default=1_000_000,
                   help="predicates: time the NumPy reference up to this many configurations "
                   "(default 1,000,000: at 4M and 16 cubes one repeat takes minutes)")  # fmt: skip
    s.add_argument(
        "--no-python", action="store_true", help="predicates: skip the plain Python loop"
    )
    s.add_argument("--worlds", type=positive_int, nargs="+", default=[2], help="rollouts")
    s.add_argument("--planner", choices=list(PLANNERS), default="pyperplan", help="rollouts")
    s.add_argument("--preset", default="default", help="rollouts: a scenario preset, or none")
    s.add_argument("--no-graph", action="store_true", help="rollouts: no CUDA graph")
    s.add_argument("--robot", help="rollouts: a shipped robot (a0509, panda) or a robot table")
    s.add_argument(
        "--dt-ms", type=positive_float, default=2.0, help="rollouts: physics step (ms)"
    )
    s.add_argument(
        "--start-jitter-m",
        type=nonneg_float,
        default=0.0,
        help="rollouts: per-world random xy shift of each start tower, up to this (m)",
    )
    s.add_argument(
        "--rollouts-per-world",
        type=whole,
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
    s.add_argument("--ray-actors", type=whole, help="rollouts --ray: at most this many actors")
    s.add_argument(
        "--planners", nargs="+", choices=list(PLANNERS), default=list(PLANNERS), help="planner"
    )
    s.add_argument("--runs", type=positive_int, default=5, help="planner: runs per domain size")
    s.add_argument("--chart", help="planner: write the Fig. 7 chart (PNG) here")
    s.add_argument("--domain", nargs="+", metavar="DIR",
                   help="planner: instead of Fig. 7, the thesis goals' planning time with these "
                   "domains (e.g. refine's output) beside the demonstrated one; rollouts: the "
                   "domain to run (one)")  # fmt: skip
    s.add_argument("--minutes", type=positive_float, nargs="+", default=[1, 10, 60], help="learn")
    s.add_argument("--jitter-mm", type=nonneg_float, nargs="+", default=[0.0, 2.0, 4.0, 8.0, 12.0],
                   help="recognition: tracker jitter (std per axis, mm)")  # fmt: skip
    s.add_argument("--rates-hz", type=positive_float, nargs="+", default=[30.0, 60.0, 90.0, 120.0],
                   help="recognition: frame rates")  # fmt: skip
    s.add_argument("--demos", type=positive_int, default=100,
                   help="recognition: demonstrations per cell")  # fmt: skip
    s.add_argument("--format", choices=("human", "json"), default="human")
    s.set_defaults(func=cmd_bench)
