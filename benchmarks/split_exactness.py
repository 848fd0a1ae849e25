"""Does a rollout's result depend on how a run is split? One goal and mode run four ways on
one device: all rollouts at once, the same again, in two shards of half the worlds each,
and all rollouts on half the worlds (a world that stops takes the next rollout). Prints, as JSON, how many rollouts have the same outcome, and the same outcome,
replans, actions, world-steps and events (the `cached` flag left out), against the first
run, and each run's success rate.

On the CPU (MuJoCo C, one solver per world) every rollout must match. On CUDA (mujoco-warp,
one batched solver) the repeat measures run-to-run determinism and the shards the effect of
the batch a rollout runs in. `--solver mujoco_warp` on the CPU runs that batched solver on
Warp's CPU device: a test of the batch effect without a GPU's nondeterminism.

    python benchmarks/split_exactness.py --device cuda:0 --worlds 256
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from importlib import resources
from pathlib import Path


def machine(device: str) -> str:
    if device.startswith("cuda"):
        import warp as wp

        return f"{wp.get_device(device).name} ({device})"
    for line in Path("/proc/cpuinfo").read_text().splitlines():
        if line.startswith("model name"):
            return line.split(":", 1)[1].strip()
    return platform.processor() or "cpu"


def rollouts(logs) -> list[tuple]:
    strip = lambda events: [{k: v for k, v in e.items() if k != "cached"} for e in events]  # noqa: E731
    return [(g.world, g.outcome, g.replans, g.actions, g.steps, strip(g.events)) for g in logs]


def main() -> None:
    from batchlfd.execute.sim.perturbations import PerturbationSpec
    from batchlfd.execute.sim.worlds import ArmWorlds, SimConfig
    from batchlfd.execute.stats import run_goal
    from batchlfd.learn.domain import build_domain
    from batchlfd.pipeline import learn_from_files
    from batchlfd.plan.planner import Planner
    from batchlfd.scenario import load_scenario

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--worlds", type=int, default=4)
    ap.add_argument("--goal", default="goal1")
    ap.add_argument("--mode", default="error-handling", choices=("open-loop", "error-handling"))
    ap.add_argument("--perturb", default="default")
    ap.add_argument("--dt-ms", type=float, default=4.0)
    ap.add_argument("--planner", default="pyperplan")
    ap.add_argument("--solver", default="auto", choices=("auto", "mujoco_cpu", "mujoco_warp"),
                    help="auto: MuJoCo C on the CPU, mujoco-warp on CUDA; mujoco_warp on the CPU "
                         "runs the batched solver there (single-threaded, slow)")  # fmt: skip
    ap.add_argument("--deterministic", action="store_true", help="mujoco-warp's deterministic mode")
    ap.add_argument("--status-check-frames", type=int, default=None,
                    help="frames between skill status reads (default: 1 on the CPU, 10 on CUDA)")  # fmt: skip
    ap.add_argument("--decide-while-stepping", type=int, default=-1, choices=(-1, 0, 1),
                    help="the worlds step on while the host decides (default: on CUDA only)")  # fmt: skip
    args = ap.parse_args()
    from batchlfd.streams import native_prints_to_stderr

    native_prints_to_stderr()  # mujoco-warp's device printf stays out of the JSON on stdout

    scenario = load_scenario("thesis")
    demos = sorted(Path(str(resources.files("batchlfd.scenarios").joinpath("demos"))).glob("thesis-goal*.jsonl"))
    schemas = learn_from_files(demos)[0].schemas
    planner = Planner(build_domain(schemas), scenario.cube_names, args.planner)
    spec = PerturbationSpec.parse(scenario.perturbation_presets.get(args.perturb, args.perturb))
    config = SimConfig.with_step(args.dt_ms / 1e3)
    from dataclasses import replace

    if args.status_check_frames is not None:
        config = replace(config, status_check_frames=args.status_check_frames)
    # (rounds wait for their planner calls: a timeline that depends on how long they took
    # would make the splits differ for that reason alone)
    config = replace(config, deterministic=args.deterministic,
                     decide_while_stepping=args.decide_while_stepping, plan_while_stepping=0)  # fmt: skip
    n, half = args.worlds, args.worlds // 2

    def run(worlds: int, span: tuple[int, int], sim) -> tuple[list, float]:
        t0 = time.perf_counter()
        res = run_goal(scenario, args.goal, schemas, n, spec, 0, args.device, 5, planner,
                       sim_worlds=sim, modes=(args.mode,), rollouts=span, batch=worlds)  # fmt: skip
        return res[args.mode].logs, time.perf_counter() - t0

    whole = ArmWorlds(scenario.edges_m, n, device=args.device, config=config, solver=args.solver)
    first, t_first = run(n, (0, n), whole)
    again, t_again = run(n, (0, n), whole)
    part = ArmWorlds(scenario.edges_m, half, device=args.device, config=config, solver=args.solver)
    a, t_a = run(half, (0, half), part)
    rest = part if n - half == half else ArmWorlds(scenario.edges_m, n - half, device=args.device,
                                                   config=config, solver=args.solver)  # fmt: skip
    b, t_b = run(n - half, (half, n), rest)
    refilled, t_refilled = run(half, (0, n), part)  # half the worlds, each taking the next rollout
    reference = rollouts(first)

    def compare(logs) -> dict:
        got = rollouts(logs)
        return {
            "same_outcome": sum(x[1] == y[1] for x, y in zip(reference, got, strict=True)),
            "same_everything": sum(x == y for x, y in zip(reference, got, strict=True)),
            "success_rate": sum(g.success for g in logs) / len(logs),
        }

    print(json.dumps({
        "machine": machine(args.device), "device": args.device, "worlds": n, "goal": args.goal,
        "mode": args.mode, "perturb": args.perturb, "dt_ms": args.dt_ms,
        "solver": whole.solver_name, "deterministic": config.deterministic,
        "status_read_frames": config.status_read_frames(whole.is_cuda),
        "decide_while_stepping": whole.decides_while_stepping,
        "first": {"success_rate": sum(g.success for g in first) / n, "wall_s": round(t_first, 1)},
        "again": {**compare(again), "wall_s": round(t_again, 1)},
        "two_shards": {**compare(a + b), "wall_s": round(t_a + t_b, 1)},
        "refilled": {**compare(refilled), "wall_s": round(t_refilled, 1)},
    }))  # fmt: skip


if __name__ == "__main__":
    main()
