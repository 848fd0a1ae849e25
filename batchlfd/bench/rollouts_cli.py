"""``python -m batchlfd.bench.rollouts``: its options, and `main`, which runs
`run_rollout_bench` (or `step_sweep` with ``--sweep``) and prints the rows: each as a JSON
line on stderr as it finishes, then all of them as one JSON object on stdout."""

from __future__ import annotations

import argparse
import json
import sys

from batchlfd.bench.rollout_setup import sim_overrides
from batchlfd.bench.rows import Rows
from batchlfd.bench.step_sweep import step_sweep
from batchlfd.interrupts import sigterm_interrupts
from batchlfd.streams import native_prints_to_stderr


def build_parser() -> argparse.ArgumentParser:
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
    ap.add_argument("--robot", help="a shipped robot (a0509, panda) or a robot table")
    ap.add_argument("--domain", help="actions to run: a directory, actions.json or domain.pddl "
                    "(e.g. refine's output; default: learned from the shipped demonstrations)")
    ap.add_argument("--hold-s", type=float, default=5.0,
                    help="after the rollouts, seconds the worlds stand (0: none) before the goal is checked again")
    return ap


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark `argv` asks for; the exit code: 0, 2 for an error (bad options
    exit 2 through argparse), 130 when interrupted (the rows so far still printed)."""
    from batchlfd.bench.predicates import machine_description
    from batchlfd.bench.rollouts import run_rollout_bench
    from batchlfd.kernels.evaluator import resolve_device

    ap = build_parser()
    args = ap.parse_args(argv)
    native_prints_to_stderr()  # mujoco-warp's device printf stays out of the JSON on stdout
    if args.start_jitter_m < 0:
        ap.error(f"--start-jitter-m must be >= 0, got {args.start_jitter_m}")
    if args.hold_s < 0:
        ap.error(f"--hold-s must be >= 0, got {args.hold_s}")
    dev = resolve_device(args.device)
    machine = machine_description(dev)
    print("machine:", machine, file=sys.stderr, flush=True)
    from batchlfd.errors import BatchLfdError
    from batchlfd.execute.sim.worlds import SimError

    rows = Rows()
    try:
        with sigterm_interrupts():
            if args.sweep:
                step_sweep(
                    dev, args.worlds, args.frames, graphs=(True,) if args.graph_only else (True, False),
                    dt_s=args.dt_ms / 1e3, overrides=sim_overrides(args.set), rows=rows,
                    robot=args.robot,
                )  # fmt: skip
            else:
                run_rollout_bench(
                    dev, args.worlds, args.goal, args.preset, planner_name=args.planner,
                    graph=not args.no_graph, modes=tuple(args.modes.split(",")),
                    rollouts_per_world=args.rollouts_per_world, dt_s=args.dt_ms / 1e3,
                    overrides=sim_overrides(args.set), jitter_m=args.start_jitter_m, seed=args.seed,
                    hold_s=args.hold_s, rows=rows, domain=args.domain, robot=args.robot,
                )  # fmt: skip
    except (ValueError, SimError, BatchLfdError) as exc:
        print(f"bench_rollouts: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(json.dumps({"machine": machine, "interrupted": True, "rows": rows.kept()}))
        print("bench_rollouts: interrupted; the rows so far and the latest progress row are on stdout",
              file=sys.stderr)  # fmt: skip
        return 130
    print(json.dumps({"machine": machine, "rows": rows}))
    return 0
