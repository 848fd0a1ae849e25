"""Host side of the predicate kernel: buffers, one launch per batch, results as NumPy tables."""

from __future__ import annotations

import numpy as np
import warp as wp

from batchlfd.config import DEFAULT_THRESHOLDS, Thresholds
from batchlfd.kernels.predicates import (
    HELD_NONE,
    HELD_UNKNOWN,
    evaluate_predicates,
    evaluate_predicates_packed,
)
from batchlfd.kernels.predicates_config import CONFIG_CAPACITIES, per_config_kernel
from batchlfd.kernels.predicates_tile import TILE_ROWS, launch_tiled_packed, tiled_kernel
from batchlfd.symbols import TABLE_FIELDS, PredicateTables

LAYOUTS = ("packed", "bytes")
THREADS = ("config", "cube", "tile")

__all__ = [
    "CONFIG_CAPACITIES",
    "HELD_NONE",
    "HELD_UNKNOWN",
    "PredicateEvaluator",
    "auto_threads",
    "evaluate",
    "resolve_device",
]


def device_name(device: str) -> str:
    """The Warp device's name (the GPU model for CUDA devices)."""
    return str(wp.get_device(device).name)


def resolve_device(device: str | None) -> str:
    """``None``/"auto" -> cuda:0 when present, else cpu; raises DeviceError when absent."""
    from batchlfd.errors import DeviceError

    wp.init()
    if device in (None, "auto"):
        return "cuda:0" if wp.is_cuda_available() else "cpu"
    try:
        return str(wp.get_device(device))
    except (RuntimeError, ValueError) as exc:
        available = ", ".join(str(d) for d in wp.get_devices())
        raise DeviceError(
            f"device {device!r} is not available ({exc}); available: {available}"
        ) from None


# Threads a block of the per-configuration kernel on CUDA: at 4M configurations and 4 cubes
# on an H200, 128 took 0.306 ms a launch back to back against 0.357 ms for Warp's default 256
# (64: 0.307, 512: 0.425); capping its 86 registers did not help
# (benchmarks/predicate_launch_sweep.py).
CONFIG_BLOCK = 128


def auto_threads(cube_count: int, layout: str, on_gpu: bool, tile_rows: int = TILE_ROWS) -> str:
    """The kernel that "auto" picks. Measured (BENCHMARKS.md): one thread per configuration
    is 2.8-4.4x faster than one per cube on the CPU up to 16 cubes; on CUDA it is the fastest
    up to 8 cubes (at 8 on an H100: 1.74 ms for 4M configurations, the tile kernel 1.82 ms),
    and at 16 the tile kernel is the fastest, 2.9x the per-cube and 3.5x the per-config
    kernel (5.1 ms against 15.1 and 18.2 ms for 4M on an H100)."""
    if layout != "packed":
        return "cube"
    if on_gpu:
        if cube_count <= 8:
            return "config"
        return "tile" if cube_count <= tile_rows else "cube"
    return "config" if cube_count <= CONFIG_CAPACITIES[-1] else "cube"


class PredicateEvaluator:
    """Evaluates predicates for batches of ``cube_count`` cubes on one Warp device.

    Args:
        edges_m: (cube_count,) cube edge lengths.
        robot_base_m: (3,) robot base in the side frame.
        thresholds: the tolerances of :class:`batchlfd.config.Thresholds`.
        device: a Warp device name.
        layout: "packed" (bit masks) or "bytes" (one uint8 per atom); "auto": packed up to
            32 cubes.
        threads: "config" (one thread per configuration; packed layout, up to 16 cubes),
            "cube" (one thread per cube and configuration), "tile" (packed layout, up to
            32 cubes: one thread per cube and configuration, `tile_rows // n` whole
            configurations per block, their AABBs in shared memory; `block_dim` defaults to
            `tile_rows`, and the CPU runs one lane per block unless
            ``wp.config.enable_cpu_blocks`` is set); "auto": see :func:`auto_threads`. The
            benchmark's experimental two-pass kernel is
            :class:`batchlfd.bench.predicate_variants.RowsEvaluator`.
    """

    def __init__(
        self,
        edges_m: np.ndarray,
        robot_base_m=(0.0, 0.0, 0.0),
        thresholds: Thresholds = DEFAULT_THRESHOLDS,
        device: str | None = "cpu",
        layout: str = "auto",
        threads: str = "auto",
        tile_rows: int = TILE_ROWS,
        block_dim: int | None = None,
    ) -> None:
        self.device = resolve_device(device)
        self.robot_base_m = tuple(float(v) for v in robot_base_m)
        self.cube_count = len(edges_m)
        self.edges_m = np.asarray(edges_m, np.float64)  # each cube's edge [m]
        if layout == "auto":
            layout = "packed" if self.cube_count <= 32 else "bytes"
        if layout not in LAYOUTS or (layout == "packed" and self.cube_count > 32):
            raise ValueError(f"layout {layout!r} is not available for {self.cube_count} cubes")
        fits = layout == "packed" and self.cube_count <= CONFIG_CAPACITIES[-1]
        if threads == "auto":
            on_gpu = wp.get_device(self.device).is_cuda
            threads = auto_threads(self.cube_count, layout, on_gpu, tile_rows)
        packed_only = threads == "tile" and layout != "packed"
        if threads not in THREADS or (threads == "config" and not fits) or packed_only:
            raise ValueError(
                f"threads {threads!r} is not available for layout {layout!r} and "
                f"{self.cube_count} cubes"
            )
        self.threads = threads
        self.tile_rows = tile_rows
        self.block_dim = block_dim
        # "packed": bit masks, 9 bytes written per cube; "bytes": one uint8 per atom.
        self.layout = layout
        self.thresholds = thresholds
        t = thresholds
        self._half = wp.array(np.asarray(edges_m, np.float32) / 2, dtype=float, device=self.device)
        self._params = (
            wp.vec3(*(float(v) for v in robot_base_m)),
            float(np.float32(t.reach_m) ** 2),
            float(np.float32(t.min_reach_m) ** 2),
            float(t.contact_tol_m),
            float(t.overlap_min_m),
            float(np.float32(t.grasp_radius_m) ** 2),
        )
        self._batch = -1
        self._recorded: tuple | None = None  # (inputs, recorded launches) of the last launch
        self._inputs: tuple | None = None  # evaluate()'s device copies of its inputs

    def _allocate(self, batch: int) -> None:
        n, dev = self.cube_count, self.device
        self._batch = batch
        self._recorded = None  # recorded launches write to the old outputs
        if self.layout == "packed":
            self.out_packed = (
                wp.zeros((batch, n), dtype=wp.uint8, device=dev),
                wp.zeros((batch, n), dtype=wp.uint32, device=dev),
                wp.zeros((batch, n), dtype=wp.uint32, device=dev),
                wp.zeros(batch, dtype=wp.uint8, device=dev),
            )
            return
        self.out_unary = {
            f: wp.zeros((batch, n), dtype=wp.uint8, device=dev)
            for f in ("interactable", "grasped", "reachable", "on_table")
        }
        self.out_pair = {
            f: wp.zeros((batch, n, n), dtype=wp.uint8, device=dev) for f in ("above", "in_touch")
        }
        self.out_empty = wp.zeros(batch, dtype=wp.uint8, device=dev)
        self._batch = batch

    def launch(self, cube_pos, cube_quat, hand_pos, hand_closed, held) -> None:
        """Launch on Warp arrays already on the device (no copies): shapes (batch, cube_count)
        of vec3/quat, and (batch,) of vec3/int32/int32. Results stay in ``out_*``.

        The launches are recorded (``wp.Launch``) and replayed while the same five arrays come
        again, which skips Warp's argument packing: a small batch's launch is mostly that host
        work (`BENCHMARKS.md`). :meth:`evaluate` passes its own buffers, so it replays too. The
        last inputs are held until other ones come; recording costs a little more than a plain
        launch, so a caller that passes new arrays every time pays that. A replay keeps the
        module build and block size of its recording and skips Warp's launch hooks
        (``wp.config.verify_cuda``, ``print_launches``, tapes): after changing such settings
        (``enable_cpu_blocks``, say), make a new evaluator."""
        batch = cube_pos.shape[0]
        if batch != self._batch:
            self._allocate(batch)
        if batch == 0:
            return  # nothing to launch (Warp records no launch of size 0)
        inputs = (cube_pos, cube_quat, hand_pos, hand_closed, held)
        if self._recorded is None or any(a is not b for a, b in zip(self._recorded[0], inputs, strict=True)):
            self._recorded = (inputs, self._record(inputs))
        for cmd in self._recorded[1]:
            cmd.launch()

    def _record(self, inputs: tuple) -> list:
        """The launches for `inputs`, recorded, not run."""
        if self.threads == "tile":
            return [launch_tiled_packed((self._half, *self._params), inputs, self.out_packed,
                                        self.device, self.tile_rows, self.block_dim,
                                        record_cmd=True)]  # fmt: skip
        block = None
        if self.threads == "config":
            kernel, outputs = per_config_kernel(self.cube_count), list(self.out_packed)
            dim = inputs[0].shape[0]
            block = self.block_dim or CONFIG_BLOCK
        elif self.layout == "packed":
            kernel, outputs = evaluate_predicates_packed, list(self.out_packed)
            dim = (inputs[0].shape[0], self.cube_count)
        else:
            kernel, dim = evaluate_predicates, (inputs[0].shape[0], self.cube_count)
            outputs = [*(self.out_unary[f] for f in ("interactable", "grasped", "reachable", "on_table")),
                       self.out_pair["above"], self.out_pair["in_touch"], self.out_empty]  # fmt: skip
        return [wp.launch(kernel, dim=dim, inputs=[self._half, *self._params, *inputs],
                          outputs=outputs, device=self.device, block_dim=block or 0, record_cmd=True)]  # fmt: skip

    def sibling(self) -> PredicateEvaluator:
        """An evaluator of the same cubes, robot, thresholds and kernel with buffers of its
        own: one per batch size keeps each size's buffers and recorded launches."""
        return PredicateEvaluator(self.edges_m, self.robot_base_m, self.thresholds, self.device,
                                  self.layout, self.threads, self.tile_rows, self.block_dim)  # fmt: skip

    def kernels(self) -> list[tuple[str, object, int | None]]:
        """(name, Warp kernel, block_dim or None for the module default) of each launch
        that :meth:`launch` makes, in order."""
        if self.threads == "tile":
            block = self.tile_rows if self.block_dim is None else self.block_dim
            return [("tile", tiled_kernel(self.tile_rows), block)]
        if self.threads == "config":
            return [("config", per_config_kernel(self.cube_count), self.block_dim or CONFIG_BLOCK)]
        if self.layout == "packed":
            return [("cube", evaluate_predicates_packed, None)]
        return [("cube", evaluate_predicates, None)]

    def evaluate(
        self,
        cube_pos_m: np.ndarray,
        cube_quat_xyzw: np.ndarray,
        hand_pos_m: np.ndarray | None = None,
        hand_closed: np.ndarray | None = None,
        held: np.ndarray | None = None,
    ) -> PredicateTables:
        """NumPy in, NumPy out: (batch, cube_count, 3/4) poses, (batch, 3) hand, (batch,) flags.

        ``held`` is the index of the held cube, ``HELD_NONE`` or ``HELD_UNKNOWN``; without a
        hand the gripper is taken as open.
        """
        pos = np.ascontiguousarray(cube_pos_m, dtype=np.float32)
        batch = pos.shape[0]
        if pos.ndim != 3 or pos.shape[1:] != (self.cube_count, 3):
            raise ValueError(f"cube_pos_m must be (batch, {self.cube_count}, 3), got {pos.shape}")
        quat = np.ascontiguousarray(cube_quat_xyzw, dtype=np.float32)
        if hand_pos_m is None:
            hand_pos_m = np.zeros((batch, 3), np.float32)
        if hand_closed is None:
            hand_closed = np.zeros(batch, np.int32)
        if held is None:
            held = np.full(batch, HELD_NONE, np.int32)
        host = (pos, quat, np.ascontiguousarray(hand_pos_m, np.float32),
                np.ascontiguousarray(hand_closed, np.int32), np.ascontiguousarray(held, np.int32))  # fmt: skip
        # The evaluator's own input buffers, kept while the batch size stays: the same arrays
        # each time, so the recorded launches replay.
        if self._inputs is None or self._inputs[0].shape[0] != batch:
            self._inputs = self.upload(*host)
        else:
            for buffer, values in zip(self._inputs, host, strict=True):
                buffer.assign(values)
        self.launch(*self._inputs)
        return self.tables()

    def upload(self, cube_pos_m, cube_quat_xyzw, hand_pos_m, hand_closed, held) -> tuple:
        """NumPy inputs -> device arrays in the order :meth:`launch` takes them."""
        dev = self.device
        return (
            wp.array(np.asarray(cube_pos_m, np.float32), dtype=wp.vec3, device=dev),
            wp.array(np.asarray(cube_quat_xyzw, np.float32), dtype=wp.quat, device=dev),
            wp.array(np.asarray(hand_pos_m, np.float32), dtype=wp.vec3, device=dev),
            wp.array(np.asarray(hand_closed, np.int32), dtype=wp.int32, device=dev),
            wp.array(np.asarray(held, np.int32), dtype=wp.int32, device=dev),
        )

    def time_launch(self, inputs: tuple, repeat: int) -> list[float]:
        """Seconds of ``repeat`` synchronised launches on device-resident ``inputs`` (after
        one warm-up launch that loads the module and allocates the outputs)."""
        import time

        self.launch(*inputs)
        wp.synchronize_device(self.device)
        times = []
        for _ in range(repeat):
            start = time.perf_counter()
            self.launch(*inputs)
            wp.synchronize_device(self.device)
            times.append(time.perf_counter() - start)
        return times

    def tables(self) -> PredicateTables:
        if self.layout == "packed":
            unary, above, touch, empty = (a.numpy() for a in self.out_packed)
            bits = np.uint32(1) << np.arange(self.cube_count, dtype=np.uint32)
            return PredicateTables(
                interactable=(unary & 1) != 0,
                grasped=(unary & 2) != 0,
                reachable=(unary & 4) != 0,
                on_table=(unary & 8) != 0,
                above=(above[..., None] & bits) != 0,
                in_touch=(touch[..., None] & bits) != 0,
                gripper_empty=empty.astype(bool),
            )
        arrays = {**self.out_unary, **self.out_pair, "gripper_empty": self.out_empty}
        return PredicateTables(**{f: arrays[f].numpy().astype(bool) for f in TABLE_FIELDS})


def evaluate(
    edges_m,
    cube_pos_m,
    cube_quat_xyzw,
    hand_pos_m=None,
    hand_closed=None,
    held=None,
    robot_base_m=(0.0, 0.0, 0.0),
    thresholds: Thresholds = DEFAULT_THRESHOLDS,
    device: str | None = "cpu",
    layout: str = "auto",
    threads: str = "auto",
) -> PredicateTables:
    """One-shot convenience wrapper around :class:`PredicateEvaluator`."""
    ev = PredicateEvaluator(edges_m, robot_base_m, thresholds, device, layout, threads)
    return ev.evaluate(cube_pos_m, cube_quat_xyzw, hand_pos_m, hand_closed, held)
