"""Learning benchmark: frames per second of predicate evaluation + recognition + learning for
long recordings (1 to 60 minutes).

Long recordings are built from the shipped goal1 demonstration played forward and then
backward in time (the reverse of an Unstack is a Stack, so the pair returns the cubes to where
they started), repeated to the wanted length; optional extra cubes stand still far from the hand.
"""

from __future__ import annotations

import json
import sys
import time
from dataclasses import replace
from importlib import resources
from pathlib import Path

import numpy as np

from batchlfd.demo.recording import Demonstration, load_demonstration


def long_recording(minutes: float, extra_cubes: int = 0) -> Demonstration:
    path = Path(str(resources.files("batchlfd.scenarios").joinpath("demos"))) / "thesis-goal1.jsonl"
    d = load_demonstration(path)
    idx = np.concatenate([np.arange(d.frame_count), np.arange(d.frame_count)[::-1]])
    frames = int(minutes * 60 * d.rate_hz)
    idx = np.resize(idx, frames)
    pos, quat = d.cube_pos_m[idx], d.cube_quat_xyzw[idx]
    names, edges = d.cube_names, d.edges_m
    if extra_cubes:
        far = np.array([[0.6 + 0.08 * (k % 2), -0.35 + 0.1 * k, 0.025] for k in range(extra_cubes)])
        pos = np.concatenate([pos, np.broadcast_to(far, (frames, extra_cubes, 3))], axis=1)
        quat = np.concatenate([quat, np.broadcast_to([0, 0, 0, 1.0], (frames, extra_cubes, 4))], axis=1)
        names = names + tuple(f"extra{k}" for k in range(extra_cubes))
        edges = np.concatenate([edges, np.full(extra_cubes, 0.05)])
    return replace(d, path=f"{d.name}-x{minutes:g}min", cube_names=names, edges_m=edges,
                   t_s=np.arange(frames) / d.rate_hz, hand_pos_m=d.hand_pos_m[idx], hand_closed=d.hand_closed[idx],
                   held=d.held[idx], cube_pos_m=pos, cube_quat_xyzw=quat)


def run_learn_bench(minutes_list=(1, 10, 60), extra_cubes: int = 4, device: str = "cpu") -> list[dict]:
    """The stages of :func:`batchlfd.pipeline.analyse` and learning, timed one by one: the
    filter, the two predicate launches (Algorithm 1's and the recogniser's tolerances), the
    recogniser and Algorithm 1 with the merge."""
    from batchlfd.config import DEFAULT_THRESHOLDS as th
    from batchlfd.demo.analysis import demo_tables
    from batchlfd.demo.filtering import filter_demonstration
    from batchlfd.demo.recognition import recognise
    from batchlfd.learn.learning import learn

    demo_tables(long_recording(0.1, extra_cubes), device=device)  # compile/load the kernel
    rows = []
    for minutes in minutes_list:
        demo = long_recording(minutes, extra_cubes)
        t0 = time.perf_counter()
        filtered = filter_demonstration(demo, th)
        seen = filtered.demo
        t1 = time.perf_counter()
        tables = demo_tables(seen, th.tracked(), device=device)
        conditions = demo_tables(seen, th.recognition(), device=device)
        t2 = time.perf_counter()
        rec = recognise(seen, tables, th, conditions, filtered.grasps)
        t3 = time.perf_counter()
        learned = learn([(seen, tables, rec.episodes)])
        t4 = time.perf_counter()
        rows.append({"minutes": minutes, "frames": demo.frame_count, "cubes": len(demo.cube_names),
                     "episodes": len(rec.episodes), "actions": len(learned.schemas),
                     "filter_s": t1 - t0, "predicates_s": t2 - t1, "recognition_s": t3 - t2,
                     "learning_s": t4 - t3, "total_s": t4 - t0,
                     "frames_per_s": demo.frame_count / (t4 - t0)})  # fmt: skip
        print(json.dumps(rows[-1]), file=sys.stderr, flush=True)
    return rows


if __name__ == "__main__":
    run_learn_bench()
