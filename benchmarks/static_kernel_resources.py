"""Registers and spills of the predicate kernels for sm_90 (H100/H200), without a GPU.

Warp compiles each kernel's module ahead of time to sm_90 PTX (`wp.compile_aot_module`, its
bundled NVRTC), and `ptxas -v` (a local CUDA toolkit) assembles it and reports registers,
spill stores/loads and stack per thread. This is the static figure for what the driver would
build from the same PTX; on a GPU, `bench predicates` rows carry the driver's own figures
(`kernel_resources`). The PTX version line is lowered to what the local ptxas accepts.

Usage: python benchmarks/static_kernel_resources.py [OUT.json]  (PTXAS=path/to/ptxas)
"""

import json
import os
import re
import subprocess
import sys
import tempfile
from pathlib import Path

import warp as wp

from batchlfd.kernels import predicates as k

PTXAS = os.environ.get("PTXAS", "ptxas")


def ptxas_version() -> str:
    out = subprocess.run([PTXAS, "--version"], capture_output=True, text=True).stdout
    line = [ln for ln in out.splitlines() if "release" in ln]
    return line[0].strip() if line else "unknown"


def resources(kernel, name: str, workdir: Path) -> dict:
    mod_dir = workdir / name
    wp.compile_aot_module(kernel.module, arch=90, use_ptx=True, module_dir=str(mod_dir))
    (ptx,) = mod_dir.glob("*.ptx")
    accepted = re.search(r"release (\d+)\.(\d+)", ptxas_version())
    text = ptx.read_bytes().replace(b"\x00", b"").decode()
    if accepted:
        text = re.sub(r"^\.version \d+\.\d+", f".version 9.{accepted.group(2)}", text, flags=re.M)
    fixed = mod_dir / "fixed.ptx"
    fixed.write_text(text)
    log = subprocess.run(
        [PTXAS, "-v", "-arch=sm_90", str(fixed), "-o", str(mod_dir / "out.cubin")],
        capture_output=True, text=True, check=True,
    ).stderr  # fmt: skip
    rows = {}
    for entry in re.split(r"Compiling entry function", log)[1:]:
        fn = re.search(r"'([^']+)'", entry).group(1)
        if not fn.endswith("_cuda_kernel_forward"):
            continue
        regs = int(re.search(r"Used (\d+) registers", entry).group(1))
        spill = re.search(r"(\d+) bytes spill stores, (\d+) bytes spill loads", entry)
        stack = re.search(r"(\d+) bytes stack frame", entry)
        rows[fn] = {
            "registers": regs,
            "spill_store_bytes": int(spill.group(1)) if spill else 0,
            "spill_load_bytes": int(spill.group(2)) if spill else 0,
            "stack_bytes": int(stack.group(1)) if stack else 0,
        }
    return rows


def main() -> None:
    kernels = {
        "per-config capacity 4": k.per_config_kernel(4),
        "per-config capacity 8": k.per_config_kernel(8),
        "per-config capacity 16": k.per_config_kernel(16),
        "per-cube packed": k.evaluate_predicates_packed,
        "per-cube bytes": k.evaluate_predicates,
        "tile (128 rows a block)": k.tiled_kernel(k.TILE_ROWS),
        "rows pass 1 (AABB)": k.aabb_half_extents,
        "rows pass 2": k.evaluate_predicates_rows,
    }
    with tempfile.TemporaryDirectory() as tmp:
        out = {
            "source": "wp.compile_aot_module(arch=90, use_ptx=True) + ptxas -v -arch=sm_90",
            "warp": wp.__version__,
            "ptxas": ptxas_version(),
            "kernels": {},
        }
        for i, (name, kernel) in enumerate(kernels.items()):
            rows = resources(kernel, name, Path(tmp) / f"m{i}")
            wanted = kernel.key.split(".")[-1]
            pattern = rf"(.*_)?{re.escape(wanted)}_[0-9a-f]+_cuda_kernel_forward"
            match = [v for fn, v in rows.items() if re.fullmatch(pattern, fn)]
            out["kernels"][name] = match[0] if len(match) == 1 else rows
    text = json.dumps(out, indent=1)
    if len(sys.argv) > 1:
        Path(sys.argv[1]).write_text(text + "\n")
    print(text)


if __name__ == "__main__":
    main()
