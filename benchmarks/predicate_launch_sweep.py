"""The per-configuration predicate kernel's launch settings: block size and register cap.

At 4M configurations and 4 cubes (the `bench predicates` configurations), times the packed
one-thread-per-configuration kernel (`batchlfd.kernels.predicates_config`) for each register
cap (None: the compiler's choice) and block size, two ways: the median of synchronised
single launches (as `bench predicates` times) and back-to-back launches over their count
(as the naive probe in the baselines times). Every setting's outputs must equal those of the
evaluator's default launch, or the row says they differ.

Usage (repo root, a CUDA device): python benchmarks/predicate_launch_sweep.py [DEVICE] [BATCH]
Prints one JSON line per setting (the first: the machine) with the registers and local bytes
the driver reports, ms a launch both ways, G configurations/s and effective TB/s
(`config_bytes`, packed) of the back-to-back time.
"""
import json
import statistics
import sys
import time

import numpy as np
import warp as wp

from batchlfd.bench.predicates import (
    config_bytes,
    kernel_resources,
    machine_description,
    random_configs,
)
from batchlfd.kernels.evaluator import PredicateEvaluator
from batchlfd.kernels.predicates_config import _config_kernel

CUBES = 4
CAPS = (None, 96, 64, 48, 40, 32)
BLOCKS = (64, 128, 256, 512, 1024)
REPEAT = 20


def main(argv) -> None:
    device = argv[0] if argv else "cuda:0"
    batch = int(argv[1]) if len(argv) > 1 else 4_000_000
    configs = random_configs(batch, CUBES, seed=0)
    ev = PredicateEvaluator(configs["edges_m"], device=device, threads="config")
    inputs = ev.upload(configs["cube_pos_m"], configs["cube_quat_xyzw"], configs["hand_pos_m"],
                       configs["hand_closed"], configs["held"])  # fmt: skip
    ev.launch(*inputs)
    wp.synchronize_device(device)
    want = [a.numpy() for a in ev.out_packed]
    print(json.dumps({"machine": machine_description(device), "batch": batch, "cubes": CUBES}), flush=True)
    outputs = [wp.empty_like(a) for a in ev.out_packed]
    for cap in CAPS:
        kernel = _config_kernel(4, cap)
        for block in BLOCKS:
            cmd = wp.launch(kernel, dim=batch, inputs=[ev._half, *ev._params, *inputs], outputs=outputs,
                            device=device, block_dim=block, record_cmd=True)  # fmt: skip
            for a in outputs:
                a.zero_()
            try:
                cmd.launch()
                wp.synchronize_device(device)
            except RuntimeError as exc:  # e.g. more registers than a block of this size may have
                print(json.dumps({"max_registers": cap, "block_dim": block, "error": str(exc)[:200]}), flush=True)
                continue
            same = all(np.array_equal(a.numpy(), w) for a, w in zip(outputs, want, strict=True))
            single = []
            for _ in range(REPEAT):
                t0 = time.perf_counter()
                cmd.launch()
                wp.synchronize_device(device)
                single.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            for _ in range(REPEAT):
                cmd.launch()
            wp.synchronize_device(device)
            back = (time.perf_counter() - t0) / REPEAT
            print(json.dumps({
                "max_registers": cap, "block_dim": block, "same_outputs": same,
                "resources": kernel_resources(kernel, device, block),
                "single_ms": statistics.median(single) * 1e3, "back_to_back_ms": back * 1e3,
                "g_configs_per_s": batch / back / 1e9,
                "tb_per_s": batch * config_bytes(CUBES, "packed") / back / 1e12,
            }), flush=True)  # fmt: skip


if __name__ == "__main__":
    main(sys.argv[1:])
