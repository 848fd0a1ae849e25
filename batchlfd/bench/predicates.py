"""How fast are the predicates evaluated? The Warp kernel against NumPy and a Python loop.

For each (batch, cube_count) the benchmark times three evaluators of the same random,
realistic configurations (cubes on a 0.5 m x 0.8 m table area in front of the robot, about
a third stacked, a hand near a cube):

* ``warp``: :meth:`PredicateEvaluator.launch` on arrays already on the device; one warm-up
  launch (module load), then the median of ``repeat`` synchronised launches;
* ``numpy``: :func:`batchlfd.reference.evaluate_reference` on host arrays, median of
  ``repeat``. The reference builds ``(batch, n, n, n)`` boolean temporaries, so the bench
  feeds it chunks of configurations (:func:`numpy_chunk`, about 1 GiB of temporaries) and
  the time covers all chunks;
* ``python``: :func:`batchlfd.reference.evaluate_python_loop`, timed once on at most
  ``python_max_configs`` configurations and extrapolated to the batch (the row's note says
  on how many).

Effective bandwidth counts the bytes one launch must read and write (:func:`config_bytes`)
over its time: a figure to compare with the memory system, not a measurement of traffic.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import time
from collections.abc import Callable

import numpy as np

from batchlfd.reference import HELD_NONE, HELD_UNKNOWN, evaluate_python_loop, evaluate_reference

EDGE_M = 0.05
TABLE_X_M = (0.15, 0.65)  # 0.5 m deep, in front of the robot base at the origin
TABLE_Y_M = (-0.4, 0.4)  # 0.8 m wide
STACK_FRACTION = 0.3
NUMPY_TEMP_BYTES = 1 << 30
PYTHON_MAX_CONFIGS = 2000
# (layout, threads) of the Warp kernels timed: packed bit masks with one thread per
# configuration (the default up to 16 cubes on the CPU, 8 on CUDA) or per cube, and bytes
# with one per cube.
WARP_VARIANTS = (("packed", "config"), ("packed", "cube"), ("bytes", "cube"))
# Further packed kernels: "tile", one thread per row with the configuration's AABBs in shared
# memory (one launch; "auto" picks it on CUDA above 8 cubes), and "rows" (experimental, no
# default: batchlfd.bench.predicate_variants), one thread per row after a pass that writes
# every AABB to a scratch array.
NEW_WARP_VARIANTS = (("packed", "tile"), ("packed", "rows"))
ALL_WARP_VARIANTS = WARP_VARIANTS + NEW_WARP_VARIANTS


def config_bytes(cube_count: int, layout: str = "bytes") -> int:
    """Bytes one configuration reads and writes: pos 12 B + quat 16 B per cube, hand
    12 + 4 + 4 B; then for the "bytes" layout (and the NumPy/Python tables) 4 unary uint8
    tables, 2 pair tables of n x n uint8 and 1 gripper byte, for "packed" one unary byte and
    two uint32 row masks per cube and 1 gripper byte."""
    n = cube_count
    read = n * (12 + 16) + (12 + 4 + 4)
    if layout == "packed":
        return read + 9 * n + 1
    return read + 4 * n + 2 * n * n + 1


def numpy_chunk(cube_count: int, temp_bytes: int = NUMPY_TEMP_BYTES) -> int:
    """Configurations per call of the reference so its temporaries stay near ``temp_bytes``:
    a few (n, n, n) boolean and (n, n, 3) float32 arrays per configuration."""
    n = cube_count
    per_config = 4 * n**3 + 64 * n**2 + 256 * n
    return max(1, temp_bytes // per_config)


def random_configs(batch: int, cube_count: int, seed: int = 0) -> dict[str, np.ndarray]:
    """Realistic configurations as the evaluators' keyword arguments (float32 host arrays).

    Shapes: ``cube_pos_m`` (batch, cube_count, 3), ``cube_quat_xyzw`` (batch, cube_count, 4),
    ``hand_pos_m`` (batch, 3), ``hand_closed`` and ``held`` (batch,), ``edges_m`` (n,).
    """
    rng = np.random.default_rng(seed)
    n, f32 = cube_count, np.float32
    pos = np.empty((batch, n, 3), f32)
    pos[..., 0] = rng.uniform(*TABLE_X_M, (batch, n))
    pos[..., 1] = rng.uniform(*TABLE_Y_M, (batch, n))
    pos[..., 2] = EDGE_M / 2
    rows = np.arange(batch)
    for i in range(1, n):  # put about a third of the cubes on an earlier one
        stacked = np.flatnonzero(rng.random(batch) < STACK_FRACTION)
        below = pos[stacked, rng.integers(0, i, stacked.size)]
        pos[stacked, i, :2] = below[:, :2] + rng.uniform(-0.005, 0.005, (stacked.size, 2))
        pos[stacked, i, 2] = below[:, 2] + EDGE_M
    pos[..., 2] += rng.uniform(-0.001, 0.001, (batch, n))
    yaw = rng.uniform(-np.pi, np.pi, (batch, n)).astype(f32)
    quat = np.zeros((batch, n, 4), f32)
    quat[..., 2] = np.sin(yaw / 2)
    quat[..., 3] = np.cos(yaw / 2)
    hand = pos[rows, rng.integers(0, n, batch)] + rng.normal(0.0, 0.03, (batch, 3)).astype(f32)
    held = rng.choice([HELD_UNKNOWN, HELD_UNKNOWN, HELD_NONE, 0], batch).astype(np.int32)
    held[held == 0] = rng.integers(0, n, int((held == 0).sum()))
    return {
        "edges_m": np.full(n, EDGE_M),
        "cube_pos_m": pos,
        "cube_quat_xyzw": quat,
        "hand_pos_m": hand,
        "hand_closed": (rng.random(batch) < 0.5).astype(np.int32),
        "held": held,
    }


def _row(method, device, batch, cube_count, seconds, note="", layout="bytes"):
    return {
        "method": method,
        "device": device,
        "batch": batch,
        "cube_count": cube_count,
        "seconds": seconds,
        "configs_per_s": batch / seconds,
        "gb_per_s": batch * config_bytes(cube_count, layout) / seconds / 1e9,
        "note": note,
    }


def time_warp(
    configs: dict[str, np.ndarray], device: str, repeat: int, layout: str = "packed",
    threads: str = "auto", resources: dict | None = None,
) -> float:  # fmt: skip
    """Median seconds of one synchronised launch on device-resident arrays. With a dict
    for `resources`, also fills it with :func:`launch_resources` of the launched kernels.
    `threads` "rows" times :class:`~batchlfd.bench.predicate_variants.RowsEvaluator`."""
    from batchlfd.kernels.evaluator import PredicateEvaluator

    if threads == "rows":
        from batchlfd.bench.predicate_variants import RowsEvaluator

        ev = RowsEvaluator(configs["edges_m"], device=device, layout=layout)
    else:
        ev = PredicateEvaluator(configs["edges_m"], device=device, layout=layout, threads=threads)
    inputs = ev.upload(configs["cube_pos_m"], configs["cube_quat_xyzw"], configs["hand_pos_m"],
                       configs["hand_closed"], configs["held"])
    seconds = statistics.median(ev.time_launch(inputs, repeat))
    if resources is not None:
        resources.update(launch_resources(ev))
    return seconds


def kernel_resources_or_reason(kernel, device: str, block_dim: int | None = None) -> dict | str:
    """Registers per thread and local memory bytes per thread of a CUDA kernel, or why not.

    Source: ``wp.get_cuda_kernel_properties`` (Warp >= 1.19), which loads the kernel's
    module for ``device`` and ``block_dim`` (None: the module's default, what ``wp.launch``
    uses without a block_dim) and asks the CUDA driver, ``cuFuncGetAttribute`` with
    ``CU_FUNC_ATTRIBUTE_NUM_REGS`` and ``CU_FUNC_ATTRIBUTE_LOCAL_SIZE_BYTES``, about the
    loaded forward kernel. These are the figures of the code that runs (after the driver's
    JIT when Warp loaded PTX). ``local_bytes`` is the per-thread local memory: register
    spills plus any stack frame (arrays indexed at run time); 0 means no spilling. Returns a
    short reason string instead on the CPU, without the query function, or on any error.
    """
    try:
        import warp as wp

        dev = wp.get_device(device)
        if not dev.is_cuda:
            return f"{dev} is not a CUDA device"
        query = getattr(wp, "get_cuda_kernel_properties", None)
        if query is None:
            return f"Warp {getattr(wp, '__version__', '?')} has no get_cuda_kernel_properties"
        props = query(kernel, dev, block_dim)
        return {"registers": int(props["register_count"]),
                "local_bytes": int(props["local_memory_size"])}  # fmt: skip
    except Exception as exc:  # never let a diagnostic break the benchmark
        return f"query failed: {type(exc).__name__}: {exc}"


def kernel_resources(kernel, device: str, block_dim: int | None = None) -> dict | None:
    """``{"registers": int, "local_bytes": int}`` of a CUDA kernel, None on the CPU or when
    the query is unavailable (:func:`kernel_resources_or_reason` says why and where the
    figures come from)."""
    res = kernel_resources_or_reason(kernel, device, block_dim)
    return res if isinstance(res, dict) else None


def launch_resources(ev) -> dict:
    """Per launch of ``ev``: ``{"kernel_resources": {name: {"registers", "local_bytes"}}}``
    on CUDA, or ``{"kernel_resources": None, "kernel_resources_reason": str}``."""
    out, reasons = {}, []
    try:
        kernels = ev.kernels()
    except Exception as exc:
        kernels, reasons = [], [f"{type(exc).__name__}: {exc}"]
    for name, kernel, block_dim in kernels:
        res = kernel_resources_or_reason(kernel, ev.device, block_dim)
        if isinstance(res, dict):
            out[name] = res
        else:
            reasons.append(f"{name}: {res}")
    if reasons or not out:
        return {"kernel_resources": out or None, "kernel_resources_reason": "; ".join(reasons)}
    return {"kernel_resources": out}


def resources_note(resources: dict) -> str:
    """Registers and local bytes of each launch, joined with " + "; "" when unknown."""
    per = resources.get("kernel_resources") or {}
    return " + ".join(f"{v['registers']} regs, local {v['local_bytes']} B" for v in per.values())


def time_numpy(configs: dict[str, np.ndarray], repeat: int) -> float:
    """Median seconds of the reference over all configurations, chunk by chunk."""
    batch, n = configs["cube_pos_m"].shape[:2]
    chunk = numpy_chunk(n)
    per_config = {k: v for k, v in configs.items() if k != "edges_m"}
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        for lo in range(0, batch, chunk):
            part = {k: v[lo : lo + chunk] for k, v in per_config.items()}
            evaluate_reference(configs["edges_m"], **part)
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def time_python(configs: dict[str, np.ndarray]) -> float:
    """Seconds of the per-object Python loop over all the given configurations (once)."""
    start = time.perf_counter()
    evaluate_python_loop(**configs)
    return time.perf_counter() - start


def run_predicate_bench(
    device: str,
    batches: list[int],
    cube_counts: list[int],
    repeat: int,
    include_python: bool,
    *,
    python_max_configs: int = PYTHON_MAX_CONFIGS,
    numpy_max_batch: int | None = None,
    seed: int = 0,
    variants=WARP_VARIANTS,
    progress: Callable[[dict], None] | None = None,
) -> list[dict]:
    """Time the three evaluators; one row per (method, batch, cube_count).

    Rows: ``method`` (warp-LAYOUT-THREADS for each of ``variants``, numpy, python),
    ``device``, ``batch``, ``cube_count``, ``seconds`` (for the whole batch),
    ``configs_per_s``, ``gb_per_s`` (effective, see :func:`config_bytes`), ``note``; Warp
    rows also carry ``kernel_resources`` (registers and local bytes per launch on CUDA, see
    :func:`launch_resources`). ``variants`` defaults to WARP_VARIANTS; ALL_WARP_VARIANTS adds
    the tile and rows kernels. NumPy is left out for batches above ``numpy_max_batch``
    (None: never). ``progress`` hears of each row as it is measured. Raises DeviceError for
    an absent device.
    """
    from batchlfd.kernels.evaluator import CONFIG_CAPACITIES, resolve_device

    device = resolve_device(device)

    class _Rows(list):
        def append(self, row: dict) -> None:
            super().append(row)
            if progress is not None:
                progress(row)

    rows: list[dict] = _Rows()
    python_seconds: dict[tuple[int, int], float] = {}  # (cube_count, configs) -> seconds
    for n in cube_counts:
        for batch in batches:
            configs = random_configs(batch, n, seed)
            for layout, threads in variants:
                if threads == "config" and n > CONFIG_CAPACITIES[-1]:
                    continue
                if layout == "packed" and n > 32:
                    continue
                resources: dict = {}
                seconds = time_warp(configs, device, repeat, layout, threads, resources)
                note = resources_note(resources)
                if threads == "rows":
                    note = ("2 launches, AABB scratch not counted; " + note).rstrip("; ")
                row = _row(f"warp-{layout}-{threads}", device, batch, n, seconds, note, layout)
                rows.append(row | resources)
            if numpy_max_batch is None or batch <= numpy_max_batch:
                chunk = numpy_chunk(n)
                note = f"in chunks of {chunk} configs" if batch > chunk else ""
                rows.append(_row("numpy", "host", batch, n, time_numpy(configs, repeat), note))
            if include_python:
                measured = min(batch, python_max_configs)
                if (n, measured) not in python_seconds:
                    subset = {k: v if k == "edges_m" else v[:measured] for k, v in configs.items()}
                    python_seconds[n, measured] = time_python(subset)
                seconds = python_seconds[n, measured] * batch / measured
                note = "" if measured == batch else f"measured on {measured} configs"
                rows.append(_row("python", "host", batch, n, seconds, note))
            del configs
    return list(rows)


def machine_description(device: str) -> str:
    """CPU model and core count, plus the GPU's name when ``device`` is a CUDA device."""
    model = platform.processor() or "unknown CPU"
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            for line in f:
                if line.startswith("model name"):
                    model = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass  # not Linux: platform.processor() stands
    from importlib.metadata import version

    from batchlfd.kernels.evaluator import device_name
    from batchlfd.plan.planner import usable_cpus

    cores = usable_cpus()

    text = f"{model}, {cores} cores available"
    if device.startswith("cuda"):
        text += f"; GPU {device_name(device)}"
    return f"{text}; Warp {version('warp-lang')}, NumPy {np.__version__}"


def print_table(rows: list[dict], machine: str, console=None) -> None:
    """A rich table of the rows, with each method's speed relative to NumPy's. Notes go
    under the table as numbered footnotes, so the table fits an 80-column terminal."""
    from rich.console import Console

    from batchlfd.bench.tables import compact_table, number_text

    numpy_rate = {
        (r["batch"], r["cube_count"]): r["configs_per_s"] for r in rows if r["method"] == "numpy"
    }
    notes: list[str] = []
    table = compact_table(f"Predicate evaluation: {machine}")
    for name in ("method", "device", "batch", "cubes", "time", "config/s", "GB/s", "vs NumPy"):
        justify = "left" if name in ("method", "device") else "right"
        table.add_column(name, justify=justify, no_wrap=True)
    table.add_column("note", no_wrap=True)
    for r in rows:
        base = numpy_rate.get((r["batch"], r["cube_count"]))
        if r["note"] and r["note"] not in notes:
            notes.append(r["note"])
        table.add_row(
            r["method"].removeprefix("warp-"),
            r["device"],
            f"{r['batch']:,}",
            str(r["cube_count"]),
            _seconds_text(r["seconds"]),
            _si_text(r["configs_per_s"]),
            number_text(r["gb_per_s"]),
            f"{r['configs_per_s'] / base:.2f}x" if base else "",
            f"[{notes.index(r['note']) + 1}]" if r["note"] else "",
        )
    console = console or Console()
    console.print(table)
    console.print(
        "method: output layout (packed bit masks or bytes) and Warp kernel (one thread per"
        " config, per cube, tile or rows); vs NumPy: speed relative to the NumPy reference",
        highlight=False,
    )
    for i, note in enumerate(notes, 1):
        console.print(f"[{i}] {note}", markup=False, highlight=False)


def _seconds_text(seconds: float) -> str:
    if seconds < 1e-3:
        return f"{seconds * 1e6:.0f} us"
    if seconds < 1.0:
        return f"{seconds * 1e3:.1f} ms"
    return f"{seconds:.2f} s"


def _si_text(value: float) -> str:
    for factor, suffix in ((1e9, "G"), (1e6, "M"), (1e3, "k")):
        if value >= factor:
            return f"{value / factor:.3g}{suffix}"
    return f"{value:.3g}"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--device", default="cpu", help="Warp device: cpu, cuda:0 or auto")
    parser.add_argument("--batches", type=int, nargs="+", default=[10_000, 100_000])
    parser.add_argument("--cubes", type=int, nargs="+", default=[4, 8, 16])
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--no-python", action="store_true", help="leave out the Python loop")
    parser.add_argument("--numpy-max-batch", type=int, default=None)
    parser.add_argument("--format", choices=("human", "json"), default="human")
    names = [f"{layout}-{threads}" for layout, threads in ALL_WARP_VARIANTS]
    parser.add_argument(
        "--warp", nargs="+", choices=names, default=names,
        help="Warp kernels to time (default: all, tile and rows included)",
    )  # fmt: skip
    args = parser.parse_args(argv)
    rows = run_predicate_bench(
        args.device,
        args.batches,
        args.cubes,
        args.repeat,
        not args.no_python,
        numpy_max_batch=args.numpy_max_batch,
        variants=[v for v in ALL_WARP_VARIANTS if "-".join(v) in args.warp],
    )
    machine = machine_description(rows[0]["device"] if rows else args.device)
    if args.format == "json":
        print(json.dumps({"machine": machine, "rows": rows}, indent=2))
    else:
        print_table(rows, machine)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
