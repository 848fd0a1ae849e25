"""Step throughput alone: every world running a PICK, per world count and graph setting."""

from __future__ import annotations

import time

from batchlfd.bench.rollout_setup import _learned
from batchlfd.bench.rows import Rows, _emit
from batchlfd.bench.solver_load import SolverLoad
from batchlfd.execute.stats import warm_up


def step_sweep(
    device: str,
    worlds_list: list[int],
    frames: int = 50,
    graphs=(True, False),
    dt_s: float = 0.002,
    overrides: dict | None = None,
    rows: Rows | None = None,
    robot: str | None = None,
) -> list[dict]:
    """Step throughput of every world running a PICK, per world count and graph setting,
    with `robot` (default: the scenario's); rows go into `rows` as they come (a new `Rows`
    if not given), which is returned."""
    from batchlfd.execute.sim.worlds import ArmWorlds, SimConfig
    from batchlfd.kernels.evaluator import resolve_device

    scenario, _, _ = _learned("pyperplan", robot=robot)

    if not resolve_device(device).startswith("cuda"):
        graphs = (False,)  # CUDA graphs exist on CUDA devices only
    rows = Rows() if rows is None else rows
    for w in worlds_list:
        for graph in graphs:
            t0 = time.perf_counter()
            config = SimConfig.with_step(
                dt_s, cuda_graph=graph, robot=scenario.robot.description, **(overrides or {})
            )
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
                "part": "steps", "robot": sim.robot.name, "worlds": w, "graph": graph,
                "dt_ms": 1e3 * dt_s,
                "overrides": overrides or {}, **sim.solver_settings,
                "build_s": round(build_s, 2),
                "frames": frames, "ms_per_step": 1e3 * wall / steps,
                "world_steps_per_s": w * steps / wall,
                "frame_split_ms": {k: round(1e3 * v, 3) for k, v in split.items()},
                "solver_load": load.summary(),  # 10 frames after the timed ones
            }, rows)  # fmt: skip
            del sim
    return rows
