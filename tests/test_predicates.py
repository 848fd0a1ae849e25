"""The predicate kernel against its NumPy reference, and the meaning of each predicate.

Exactness. The kernel must equal :func:`batchlfd.reference.evaluate_reference` *exactly*
(``np.array_equal`` on every table), boundaries included. Both compute in float32, but the
Warp compilers (LLVM on CPU, NVRTC on CUDA) may fuse a multiply and an add into one FMA,
which rounds once where NumPy rounds twice; a comparison such as ``gap <= tol`` could then
flip on a boundary. So the inputs are drawn on dyadic grids on which every intermediate
value is exactly representable in float32, and fused or not, every operation is exact:

* positions (cubes, hand, robot base) are multiples of ``U = 2**-10`` m, within about 1 m,
  so coordinate differences need at most 12 significant bits and squared distances
  (integers times ``2**-20``, below ``2**24`` of them) are exact;
* quaternion components are multiples of ``2**-6`` (not normalised: the AABB formulas do
  not need unit norm; drawn near the unit sphere), so rotation entries are multiples of
  ``2**-12`` below 8 in magnitude;
* edges are multiples of ``2**-10`` m in [0.02, 0.1], so AABB half extents are multiples
  of ``2**-23`` of at most 22 bits, and ``p +- h`` and the gaps stay below 2 m;
* the thresholds are dyadic too (:data:`THRESHOLDS`).

A 45 degree tilt is then the quantised quaternion ``(24, 0, 0, 59) / 64``. On these grids
the float64 Python loop (:func:`batchlfd.reference.evaluate_python_loop`) is exact as well,
so it is compared on them too, plus on realistic, well-separated scenes with the default
thresholds, where float32 and float64 cannot disagree.

The hand-written tests below do not consult the reference: they pin what each predicate
means (a tower, a bridge, touching faces, grasping, reach).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from batchlfd.bench.predicate_variants import RowsEvaluator
from batchlfd.config import DEFAULT_THRESHOLDS, Thresholds
from batchlfd.kernels import evaluator
from batchlfd.kernels.evaluator import PredicateEvaluator, evaluate
from batchlfd.reference import (
    HELD_NONE,
    HELD_UNKNOWN,
    aabb_half_extent,
    evaluate_python_loop,
    evaluate_reference,
)
from batchlfd.symbols import TABLE_FIELDS, PredicateTables

U = 2.0**-10  # position grid step (m)
QUAT_STEP = 64  # quaternion components are integers / 64
TOL_U = 4  # contact tolerance in grid units (2**-8 m)
OVERLAP_U = 8  # minimum xy overlap in grid units (2**-7 m)
GRASP_U = 64  # grasp radius in grid units (2**-4 m)
REACH_U = 896  # 0.875 m
MIN_REACH_U = 128  # 0.125 m

THRESHOLDS = Thresholds(
    contact_tol_m=TOL_U * U,
    overlap_min_m=OVERLAP_U * U,
    grasp_radius_m=GRASP_U * U,
    reach_m=REACH_U * U,
    min_reach_m=MIN_REACH_U * U,
)

IDENTITY = (0, 0, 0, 64)
TILT_X45 = (24, 0, 0, 59)  # 45 degrees about x, quantised: sin(22.5 deg) ~ 24/64
TILT_Y45 = (0, 24, 0, 59)
TILT_Z45 = (0, 0, 24, 59)
TILT_X90 = (45, 0, 0, 45)
TILTS = (TILT_X45, TILT_Y45, TILT_Z45, TILT_X90, (-24, 0, 0, 59), (12, 12, 0, 62))

EXAMPLES = settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@dataclass(frozen=True)
class Configs:
    """A batch of configurations in grid units: edges (n,), cube positions (B, n, 3),
    quaternions (B, n, 4) in 1/64, hand (B, 3), closed (B,), held (B,), base (3,)."""

    edges_u: np.ndarray
    pos_u: np.ndarray
    quat_q: np.ndarray
    hand_u: np.ndarray
    closed: np.ndarray
    held: np.ndarray
    base_u: tuple[int, int, int] = (0, 0, 0)

    def args(self) -> dict:
        return {
            "edges_m": self.edges_u.astype(np.float64) * U,
            "cube_pos_m": self.pos_u.astype(np.float64) * U,
            "cube_quat_xyzw": self.quat_q.astype(np.float64) / QUAT_STEP,
            "hand_pos_m": self.hand_u.astype(np.float64) * U,
            "hand_closed": self.closed.astype(np.int32),
            "held": self.held.astype(np.int32),
            "robot_base_m": tuple(float(v * U) for v in self.base_u),
            "thresholds": THRESHOLDS,
        }

    def describe(self, b: int) -> str:
        """Configuration ``b`` in grid units, for a failure message."""
        lines = [f"edges_u={self.edges_u.tolist()} base_u={list(self.base_u)}"]
        lines += [
            f"  cube {i}: pos_u={self.pos_u[b, i].tolist()} quat/64={self.quat_q[b, i].tolist()}"
            for i in range(len(self.edges_u))
        ]
        lines.append(
            f"  hand_u={self.hand_u[b].tolist()} closed={int(self.closed[b])} "
            f"held={int(self.held[b])}"
        )
        return "\n".join(lines)


def single(cubes, edges_u, hand_u=(0, 0, 0), closed=0, held=HELD_NONE, base_u=(0, 0, 0)):
    """One configuration from ``[(x_u, y_u, z_u), ...]`` or ``[(x_u, y_u, z_u, quat), ...]``."""
    pos = [c[:3] for c in cubes]
    quat = [c[3] if len(c) > 3 else IDENTITY for c in cubes]
    return Configs(
        edges_u=np.asarray(edges_u, np.int64),
        pos_u=np.asarray([pos], np.int64),
        quat_q=np.asarray([quat], np.int64),
        hand_u=np.asarray([hand_u], np.int64),
        closed=np.asarray([closed]),
        held=np.asarray([held]),
        base_u=tuple(base_u),
    )


def kernel(c: Configs, device: str, threads: str = "auto") -> PredicateTables:
    return evaluate(**c.args(), device=device, threads=threads)


def assert_tables_equal(actual: PredicateTables, expected: PredicateTables, c: Configs) -> None:
    """Exact equality of every table; on failure, name the first differing configuration."""
    for field in TABLE_FIELDS:
        a, e = getattr(actual, field), getattr(expected, field)
        assert a.shape == e.shape, f"{field}: shape {a.shape} != {e.shape}"
        if not np.array_equal(a, e):
            where = np.argwhere(a != e)
            b = int(where[0][0])
            diffs = [tuple(int(v) for v in w[1:]) for w in where if w[0] == b]
            raise AssertionError(
                f"{field} differs in configuration {b} at {diffs} "
                f"(kernel {a[b].astype(int).tolist()} vs expected {e[b].astype(int).tolist()})\n"
                + c.describe(b)
            )


def assert_matches_reference(c: Configs, device: str, threads: str = "auto") -> PredicateTables:
    tables = kernel(c, device, threads)
    assert_tables_equal(tables, evaluate_reference(**c.args()), c)
    return tables


def true_pairs(table: np.ndarray) -> set[tuple[int, int]]:
    return {(int(i), int(j)) for i, j in np.argwhere(table)}


# --- strategies ---------------------------------------------------------------------------


@st.composite
def quantised_quats(draw) -> tuple[int, int, int, int]:
    """A random rotation quantised to the 1/64 grid (|q| within about 2% of 1)."""
    v = np.array(draw(st.tuples(*[st.floats(-1.0, 1.0)] * 4)))
    norm = np.linalg.norm(v)
    if norm < 0.25:
        return IDENTITY
    return tuple(int(x) for x in np.rint(v / norm * QUAT_STEP))


QUATS = st.one_of(st.just(IDENTITY), st.sampled_from(TILTS), quantised_quats())


@st.composite
def grid_configs(draw, max_batch: int = 4, max_cubes: int = 16, min_cubes: int = 4) -> Configs:
    """Clutter drawn value by value (shrinks well): dense, so contacts and stacks are common."""
    n = draw(st.integers(min_cubes, max_cubes))
    batch = draw(st.integers(1, max_batch))
    edges = draw(st.lists(st.integers(21, 102), min_size=n, max_size=n))
    spread = draw(st.sampled_from([48, 96, 192, 1024]))
    xy = st.integers(-spread, spread)
    z = st.integers(-1024, 1024) if spread == 1024 else st.integers(-16, 6 * spread)
    pos, quat, hand, closed, held = [], [], [], [], []
    for _ in range(batch):
        p = [(draw(xy), draw(xy), draw(z)) for _ in range(n)]
        pos.append(p)
        quat.append([draw(QUATS) for _ in range(n)])
        k = draw(st.integers(0, n - 1))
        off = st.integers(-80, 80)
        hand.append(tuple(int(np.clip(p[k][a] + draw(off), -1024, 1024)) for a in range(3)))
        closed.append(draw(st.booleans()))
        held.append(
            draw(st.one_of(st.sampled_from([HELD_NONE, HELD_UNKNOWN]), st.integers(0, n - 1)))
        )
    base = draw(st.one_of(st.just((0, 0, 0)), st.tuples(*[st.integers(-256, 256)] * 3)))
    return Configs(
        edges_u=np.asarray(edges),
        pos_u=np.asarray(pos),
        quat_q=np.asarray(quat),
        hand_u=np.asarray(hand),
        closed=np.asarray(closed),
        held=np.asarray(held),
        base_u=base,
    )


def half_extent_u(quat_q: np.ndarray, edges_u: np.ndarray) -> np.ndarray:
    """AABB half extents in grid units, float64 (exact on the grids)."""
    return aabb_half_extent(quat_q.astype(np.float64) / QUAT_STEP, edges_u / 2.0)


def seeded_clutter(seed: int, batch: int, n: int) -> Configs:
    """Clutter of up to 64 configurations from a seed: cubes on a table, about 40% stacked on
    an earlier cube at the tolerance boundaries (gap -tol, 0, tol, tol + 1 grid step)."""
    rng = np.random.default_rng(seed)
    edges = rng.integers(21, 103, n)
    kind = rng.random((batch, n))
    quat = np.tile(np.asarray(IDENTITY), (batch, n, 1))
    tilts = np.asarray(TILTS)
    quat[kind > 0.6] = tilts[rng.integers(0, len(tilts), int((kind > 0.6).sum()))]
    rand = rng.normal(size=(batch, n, 4))
    rand = np.rint(rand / np.linalg.norm(rand, axis=-1, keepdims=True) * QUAT_STEP)
    quat[kind > 0.85] = rand[kind > 0.85]
    h = half_extent_u(quat, edges[None, :])  # (B, n, 3)
    spread = rng.choice([64, 128, 256], size=(batch, 1, 1))
    pos = np.zeros((batch, n, 3), np.int64)
    pos[..., :2] = rng.integers(-1000, 1001, (batch, n, 2)) * spread // 1000
    boundary = np.array([-TOL_U, 0, 0, TOL_U, TOL_U + 1, 1, -1])
    dz = boundary[rng.integers(0, len(boundary), (batch, n))]
    pos[..., 2] = np.rint(h[..., 2]).astype(np.int64) + dz  # resting on the table
    rows = np.arange(batch)
    for i in range(1, n):
        stack = rng.random(batch) < 0.4
        j = rng.integers(0, i, batch)
        below = pos[rows, j]
        jitter = rng.integers(-12, 13, (batch, 2))
        top_j = below[:, 2] + h[rows, j, 2]
        z = np.rint(top_j + h[:, i, 2]).astype(np.int64) + dz[:, i]
        pos[stack, i, :2] = below[stack, :2] + jitter[stack]
        pos[stack, i, 2] = z[stack]
    pos = np.clip(pos, -1024, 1024)
    k = rng.integers(0, n, batch)
    hand = np.clip(pos[rows, k] + rng.integers(-80, 81, (batch, 3)), -1024, 1024)
    held = np.where(rng.random(batch) < 0.5, HELD_UNKNOWN, rng.integers(-1, n, batch))
    return Configs(
        edges_u=edges,
        pos_u=pos,
        quat_q=quat,
        hand_u=hand,
        closed=rng.random(batch) < 0.7,
        held=held,
    )


# --- kernel == reference ------------------------------------------------------------------


def test_held_constants_agree():
    assert int(evaluator.HELD_NONE) == HELD_NONE
    assert int(evaluator.HELD_UNKNOWN) == HELD_UNKNOWN


# Both kernels: one thread per configuration (the default up to 16 cubes) and one thread per
# cube and configuration.
THREADS = pytest.mark.parametrize("threads", ["config", "cube"])


@THREADS
@EXAMPLES
@given(c=grid_configs())
def test_kernel_equals_reference_on_drawn_clutter(device, threads, c):
    assert_matches_reference(c, device, threads)


@THREADS
@settings(max_examples=100, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), batch=st.integers(1, 64), n=st.integers(4, 16))
def test_kernel_equals_reference_on_stacked_clutter(device, threads, seed, batch, n):
    assert_matches_reference(seeded_clutter(seed, batch, n), device, threads)


# The further packed kernels: PredicateEvaluator threads "tile" (AABBs in shared memory) and
# the benchmark's RowsEvaluator, "rows" (two passes, AABBs in a scratch array). "tile" as
# launched on the CPU runs one lane per block, which then takes every row itself; "tile-32" and
# "tile-128" run 32 or 128 lanes per block (wp.config.enable_cpu_blocks on the CPU), so a
# block's rows are split between lanes as on CUDA (128: one row per lane, the CUDA default;
# 32: four rows per lane).
VARIANTS = pytest.mark.parametrize("variant", ["tile", "tile-32", "tile-128", "rows"])
VARIANT_CUBES = pytest.mark.parametrize("n", [4, 8, 16])


def make_evaluator(edges_m, robot_base_m, thresholds, device: str, threads: str,
                   block_dim: int | None = None) -> PredicateEvaluator:  # fmt: skip
    """PredicateEvaluator with `threads`, or the benchmark's RowsEvaluator for "rows"."""
    if threads == "rows":
        return RowsEvaluator(edges_m, robot_base_m, thresholds, device)
    return PredicateEvaluator(edges_m, robot_base_m, thresholds, device, threads=threads,
                              block_dim=block_dim)  # fmt: skip


def variant_evaluate(args: dict, device: str, variant: str) -> PredicateTables:
    """evaluate(**args) with the further kernel named by `variant`."""
    import warp as wp

    threads, _, lanes = variant.partition("-")
    block_dim = int(lanes) if lanes else None
    a = {"robot_base_m": (0.0, 0.0, 0.0), **args}
    ev = make_evaluator(a["edges_m"], a["robot_base_m"], a.get("thresholds", THRESHOLDS), device,
                        threads, block_dim)  # fmt: skip
    saved = wp.config.enable_cpu_blocks
    wp.config.enable_cpu_blocks = block_dim is not None
    try:
        return ev.evaluate(
            a["cube_pos_m"], a["cube_quat_xyzw"], a["hand_pos_m"], a["hand_closed"], a["held"]
        )
    finally:
        wp.config.enable_cpu_blocks = saved


def variant_kernel(c: Configs, device: str, variant: str) -> PredicateTables:
    return variant_evaluate(c.args(), device, variant)


@VARIANTS
@VARIANT_CUBES
@EXAMPLES
@given(data=st.data())
def test_variant_kernel_equals_reference_on_drawn_clutter(device, variant, n, data):
    c = data.draw(grid_configs(min_cubes=n, max_cubes=n))
    assert_tables_equal(variant_kernel(c, device, variant), evaluate_reference(**c.args()), c)


@VARIANTS
@VARIANT_CUBES
@settings(max_examples=100, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), batch=st.integers(1, 64))
def test_variant_kernel_equals_reference_on_stacked_clutter(device, variant, n, seed, batch):
    c = seeded_clutter(seed, batch, n)
    assert_tables_equal(variant_kernel(c, device, variant), evaluate_reference(**c.args()), c)


@VARIANTS
@pytest.mark.parametrize("n", [5, 13, 16])
def test_variant_kernel_equals_per_config_kernel_on_realistic_scenes(device, variant, n):
    """The bench's configurations (not on the grids; 5 and 13 cubes leave lanes of a block
    idle, 300 configurations a partly filled last block): same tables as the default kernel."""
    from batchlfd.bench.predicates import random_configs

    cfg = random_configs(300, n, seed=n)
    expected = evaluate(**cfg, device=device, threads="config")
    actual = variant_evaluate(cfg | {"thresholds": DEFAULT_THRESHOLDS}, device, variant)
    assert actual.above.any() and actual.in_touch.any() and not actual.interactable.all()
    for field in TABLE_FIELDS:
        assert np.array_equal(getattr(actual, field), getattr(expected, field)), field


def test_kernel_resources(device):
    """Registers and local bytes on CUDA (from the driver), None on the CPU."""
    from batchlfd.bench.predicates import kernel_resources, kernel_resources_or_reason
    from batchlfd.kernels.predicates_config import per_config_kernel

    kernel = per_config_kernel(16)
    res = kernel_resources(kernel, device)
    if device == "cpu":
        assert res is None
        assert "not a CUDA device" in kernel_resources_or_reason(kernel, device)
    else:
        assert set(res) == {"registers", "local_bytes"}
        assert res["registers"] > 0 and res["local_bytes"] >= 0


def test_bench_times_the_variant_kernels():
    from batchlfd.bench.predicates import NEW_WARP_VARIANTS, config_bytes, run_predicate_bench

    rows = run_predicate_bench("cpu", [100], [8], 1, False, variants=NEW_WARP_VARIANTS)
    assert [r["method"] for r in rows] == ["warp-packed-tile", "warp-packed-rows", "numpy"]
    for r in rows[:2]:
        assert r["gb_per_s"] == pytest.approx(100 * config_bytes(8, "packed") / r["seconds"] / 1e9)
        assert r["kernel_resources"] is None  # CPU


@EXAMPLES
@given(c=grid_configs())
def test_pair_tables_are_consistent(device, c):
    """in_touch is symmetric and irreflexive; above is irreflexive and antisymmetric."""
    t = kernel(c, device)
    assert np.array_equal(t.in_touch, t.in_touch.transpose(0, 2, 1))
    diag = np.eye(len(c.edges_u), dtype=bool)[None]
    assert not (t.in_touch & diag).any()
    assert not (t.above & diag).any()
    assert not (t.above & t.above.transpose(0, 2, 1)).any()
    assert np.array_equal(t.gripper_empty, ~t.grasped.any(axis=1))  # held is < cube_count


# --- touching faces -----------------------------------------------------------------------


@st.composite
def face_pairs(draw):
    """Two upright cubes with faces ``gap`` apart along ``axis``, overlapping on the others."""
    axis = draw(st.integers(0, 2))
    e1 = draw(st.integers(21, 102))
    e2 = 2 * draw(st.integers(11, 51)) - (e1 % 2)  # same parity: (e1 + e2) / 2 is on the grid
    gap = draw(st.sampled_from([TOL_U, TOL_U + 1, 0, -TOL_U, TOL_U - 1, TOL_U + 2]))
    a = [draw(st.integers(-512, 512)) for _ in range(3)]
    b = list(a)
    b[axis] += (e1 + e2) // 2 + gap
    limit = min(e1, e2) // 2 - OVERLAP_U
    for other in {0, 1, 2} - {axis}:
        b[other] += draw(st.integers(-limit, limit))
    flip = draw(st.booleans())  # which cube carries the lower index
    cubes, edges = ([b, a], [e2, e1]) if flip else ([a, b], [e1, e2])
    return axis, gap, single([tuple(p) for p in cubes], edges)


@EXAMPLES
@given(case=face_pairs())
def test_faces_touch_up_to_the_tolerance(device, case):
    axis, gap, c = case
    t = assert_matches_reference(c, device)
    touching = gap <= TOL_U
    assert t.in_touch[0, 0, 1] == t.in_touch[0, 1, 0] == touching
    if axis == 2:
        # Stacked: the upper one is above whatever the gap (bottom >= top - tol holds for
        # gap >= -tol), but it blocks the lower one only while touching.
        upper = int(np.argmax(c.pos_u[0, :, 2]))
        lower = 1 - upper
        assert t.above[0, upper, lower]
        assert not t.above[0, lower, upper]
        assert t.interactable[0, lower] == (not touching)
    else:
        assert not t.above.any()
        assert t.interactable[0].all()


def test_touching_boundary_explicit(device):
    """Edge 0.0625 m side by side: a face gap of exactly tol touches, tol + 2**-10 does not."""
    for gap, touching in [(0, True), (TOL_U, True), (TOL_U + 1, False)]:
        c = single([(0, 0, 32), (64 + gap, 0, 32)], [64, 64])
        t = assert_matches_reference(c, device)
        assert t.in_touch[0].tolist() == [[False, touching], [touching, False]]
        assert t.on_table[0].all()
        assert t.interactable[0].all()
        assert not t.above.any()


# --- towers and bridges -------------------------------------------------------------------


@st.composite
def towers(draw):
    height = draw(st.integers(2, 5))
    edges = [2 * draw(st.integers(11, 51)) for _ in range(height)]
    x0, y0 = draw(st.integers(-400, 400)), draw(st.integers(-400, 400))
    cubes, z = [], 0
    for e in edges:
        dz = draw(st.integers(0, TOL_U))  # each level rests within the tolerance
        z += dz
        dx, dy = draw(st.integers(-4, 4)), draw(st.integers(-4, 4))
        cubes.append((x0 + dx, y0 + dy, z + e // 2))
        z += e
    order = draw(st.permutations(range(height)))  # cube indices need not follow the levels
    placed = [None] * height
    placed_edges = [0] * height
    for level, index in enumerate(order):
        placed[index], placed_edges[index] = cubes[level], edges[level]
    return list(order), single(placed, placed_edges)


@EXAMPLES
@given(case=towers())
def test_tower_above_is_direct_only(device, case):
    order, c = case  # order[level] = cube index
    t = assert_matches_reference(c, device)
    directly = {(order[k + 1], order[k]) for k in range(len(order) - 1)}
    assert true_pairs(t.above[0]) == directly
    adjacent = directly | {(j, i) for i, j in directly}
    assert true_pairs(t.in_touch[0]) == adjacent
    assert [i for i in range(len(order)) if t.interactable[0, i]] == [order[-1]]
    assert [i for i in range(len(order)) if t.on_table[0, i]] == [order[0]]


def test_three_tower_semantics(device):
    """bottom (0) on the table, mid (1) on it, top (2) on mid; edge 0.0625 m, exactly stacked."""
    c = single([(100, 50, 32), (100, 50, 96), (100, 50, 160)], [64, 64, 64])
    t = kernel(c, device)
    bottom, mid, top = 0, 1, 2
    assert t.above[0, top, mid]
    assert t.above[0, mid, bottom]
    assert not t.above[0, top, bottom]  # not transitive: mid lies between
    assert not t.above[0, mid, top]
    assert t.interactable[0].tolist() == [False, False, True]
    assert t.on_table[0].tolist() == [True, False, False]
    assert t.in_touch[0, top, mid]
    assert t.in_touch[0, mid, top]
    assert t.in_touch[0, mid, bottom]
    assert t.in_touch[0, bottom, mid]
    assert not t.in_touch[0, top, bottom]
    assert t.gripper_empty[0]
    assert not t.grasped.any()
    assert_tables_equal(t, evaluate_reference(**c.args()), c)


@st.composite
def bridges(draw):
    """A cube of edge e on two cubes A, B of edge e whose footprints do not overlap."""
    e = 2 * draw(st.integers(12, 51))
    s = draw(st.integers(e // 2, e - OVERLAP_U))  # half the A-B spacing: A and B apart
    x0, y0 = draw(st.integers(-400, 400)), draw(st.integers(-400, 400))
    dx = draw(st.integers(-(e - OVERLAP_U - s), e - OVERLAP_U - s))
    dy = draw(st.integers(-4, 4))
    dz = draw(st.integers(0, TOL_U))
    a = (x0 - s, y0, e // 2)
    b = (x0 + s, y0, e // 2)
    top = (x0 + dx, y0 + dy, e + e // 2 + dz)
    return single([a, b, top], [e, e, e])


@EXAMPLES
@given(c=bridges())
def test_bridge_is_above_both_supports(device, c):
    a, b, top = 0, 1, 2
    t = assert_matches_reference(c, device)
    assert true_pairs(t.above[0]) == {(top, a), (top, b)}
    assert t.interactable[0].tolist() == [False, False, True]
    assert t.on_table[0].tolist() == [True, True, False]
    assert {(top, a), (a, top), (top, b), (b, top)} <= true_pairs(t.in_touch[0])


# --- tilted cubes -------------------------------------------------------------------------


def test_quantised_tilt_half_extent():
    """The quantised 45 degree tilt about x widens the AABB in y and z by 1.41015625."""
    h = aabb_half_extent(np.asarray(TILT_X45, np.float32) / 64, np.float32(0.5))
    assert h.tolist() == [0.5, 0.5 * 1.41015625, 0.5 * 1.41015625]
    h = aabb_half_extent(np.asarray(IDENTITY, np.float32) / 64, np.float32(0.5))
    assert h.tolist() == [0.5, 0.5, 0.5]


@st.composite
def tilted_on_upright(draw):
    """A tilted cube resting (AABB bottom within [0, tol) of the top) on an upright one."""
    e_below, e_top = 2 * draw(st.integers(16, 51)), draw(st.integers(21, 102))
    q = draw(st.one_of(st.sampled_from(TILTS), quantised_quats()))
    hz = float(half_extent_u(np.asarray(q), np.asarray(e_top))[2])
    x0, y0 = draw(st.integers(-400, 400)), draw(st.integers(-400, 400))
    z_top = int(np.ceil(e_below + hz)) + draw(st.integers(0, TOL_U - 1))
    return single([(x0, y0, e_below // 2), (x0 + 2, y0 - 3, z_top, q)], [e_below, e_top])


@EXAMPLES
@given(c=tilted_on_upright())
def test_tilted_cube_resting_on_upright(device, c):
    t = assert_matches_reference(c, device)
    assert t.above[0].tolist() == [[False, False], [True, False]]
    assert t.interactable[0].tolist() == [False, True]
    assert t.on_table[0].tolist() == [True, False]
    assert t.in_touch[0, 0, 1]
    assert t.in_touch[0, 1, 0]


# --- grasping -----------------------------------------------------------------------------


def test_grasp_modes_explicit(device):
    cubes = [(0, 0, 32), (200, 0, 32), (0, 200, 32)]
    hand = (200, 0, 40)  # 8 grid units above cube 1's centre
    cases = [
        (1, 2, [False, False, True]),  # the recorder names cube 2, wherever the hand is
        (1, HELD_UNKNOWN, [False, True, False]),  # nearest within the radius
        (1, HELD_NONE, [False, False, False]),
        (0, 2, [False, False, False]),  # an open hand holds nothing, whatever held says
        (0, HELD_UNKNOWN, [False, False, False]),
    ]
    for closed, held, grasped in cases:
        c = single(cubes, [64, 64, 64], hand_u=hand, closed=closed, held=held)
        t = assert_matches_reference(c, device)
        assert t.grasped[0].tolist() == grasped, (closed, held)
        assert bool(t.gripper_empty[0]) == (not any(grasped))


def test_grasp_unknown_outside_radius(device):
    for offset, held in [(GRASP_U, True), (GRASP_U + 1, False)]:
        c = single([(0, 0, 32), (300, 0, 32)], [64, 64], (offset, 0, 32), 1, HELD_UNKNOWN)
        t = assert_matches_reference(c, device)
        assert t.grasped[0].tolist() == [held, False]
        assert bool(t.gripper_empty[0]) == (not held)


@st.composite
def unknown_grasps(draw):
    """A closed hand with HELD_UNKNOWN among cubes, some at exactly equal distances."""
    n = draw(st.integers(2, 8))
    hand = [draw(st.integers(-500, 500)) for _ in range(3)]
    base_off = [draw(st.integers(-70, 70)) for _ in range(3)]
    cubes = []
    for _ in range(n):
        if draw(st.booleans()):  # same distance as base_off: a tie
            perm = draw(st.permutations(base_off))
            off = [v * draw(st.sampled_from([-1, 1])) for v in perm]
        else:
            off = [draw(st.integers(-90, 90)) for _ in range(3)]
        cubes.append(tuple(h + o for h, o in zip(hand, off, strict=True)))
    return single(cubes, [40] * n, hand, 1, HELD_UNKNOWN)


@EXAMPLES
@given(c=unknown_grasps())
def test_grasp_unknown_is_nearest_lowest_index(device, c):
    t = assert_matches_reference(c, device)
    dsq = ((c.pos_u[0] - c.hand_u[0]) ** 2).sum(axis=1)  # exact integers
    within = [i for i in range(len(dsq)) if dsq[i] <= GRASP_U**2]
    expected = min(within, key=lambda i: (dsq[i], i)) if within else -1
    assert t.grasped[0].tolist() == [i == expected for i in range(len(dsq))]
    assert bool(t.gripper_empty[0]) == (expected < 0)


# --- reachability -------------------------------------------------------------------------


@EXAMPLES
@given(
    base=st.tuples(*[st.integers(-128, 128)] * 3),
    offsets=st.lists(
        st.one_of(
            st.tuples(*[st.integers(-900, 900)] * 3),
            st.sampled_from(
                [
                    (REACH_U, 0, 0),
                    (0, -REACH_U - 1, 0),
                    (0, 0, MIN_REACH_U),
                    (MIN_REACH_U - 1, 0, 0),
                ]
            ),
        ),
        min_size=1,
        max_size=8,
    ),
)
def test_reachable_is_a_closed_shell(device, base, offsets):
    cubes = [tuple(b + o for b, o in zip(base, off, strict=True)) for off in offsets]
    c = single(cubes, [40] * len(cubes), base_u=base)
    t = assert_matches_reference(c, device)
    rsq = [sum(o * o for o in off) for off in offsets]
    assert t.reachable[0].tolist() == [MIN_REACH_U**2 <= r <= REACH_U**2 for r in rsq]


def test_reach_boundary_explicit(device):
    c = single(
        [(REACH_U, 0, 0), (REACH_U + 1, 0, 0), (0, MIN_REACH_U, 0), (0, MIN_REACH_U - 1, 0)],
        [40] * 4,
    )
    t = assert_matches_reference(c, device)
    assert t.reachable[0].tolist() == [True, False, True, False]


# --- the Python-loop baseline -------------------------------------------------------------


@settings(max_examples=40, deadline=None)
@given(c=grid_configs(max_batch=3, max_cubes=10))
def test_python_loop_equals_kernel_on_grid(device, c):
    """On the grids the float64 loop is exact too, so it agrees even on boundaries."""
    assert_tables_equal(evaluate_python_loop(**c.args()), kernel(c, device), c)


def test_python_loop_equals_kernel_on_separated_scenes(device):
    """Realistic 5 cm cubes, default thresholds, every margin at least 3 mm from a threshold."""
    e = 0.05
    scenes = [
        # tower of three, a neighbour 1 mm away (tol 4 mm), a far cube
        [
            (0.4, 0.0, 0.025),
            (0.4, 0.0, 0.075),
            (0.401, 0.001, 0.125),
            (0.451, 0.0, 0.025),
            (0.3, -0.3, 0.025),
        ],
        # bridge, a cube held in the air, a cube beyond reach
        [
            (0.35, 0.1, 0.025),
            (0.41, 0.1, 0.025),
            (0.38, 0.1, 0.075),
            (0.5, 0.2, 0.3),
            (1.2, 0.0, 0.025),
        ],
    ]
    pos = np.asarray(scenes)
    quat = np.tile([0.0, 0.0, 0.0, 1.0], (2, 5, 1))
    quat[1, 3] = [0.0, 0.0, np.sin(0.3), np.cos(0.3)]  # yaw only: the AABB stays clear
    hand = np.asarray([[0.3, -0.3, 0.06], [0.5, 0.2, 0.31]])
    args = {
        "edges_m": np.full(5, e),
        "cube_pos_m": pos,
        "cube_quat_xyzw": quat,
        "hand_pos_m": hand,
        "hand_closed": np.asarray([1, 1]),
        "held": np.asarray([HELD_UNKNOWN, HELD_UNKNOWN]),
    }
    loop = evaluate_python_loop(**args)
    fast = evaluate(**args, device=device)
    for field in TABLE_FIELDS:
        assert np.array_equal(getattr(loop, field), getattr(fast, field)), field
    assert fast.grasped.tolist() == [[False] * 4 + [True], [False] * 3 + [True, False]]
    assert true_pairs(fast.above[0]) == {(1, 0), (2, 1)}
    assert true_pairs(fast.above[1]) == {(2, 0), (2, 1)}
    assert fast.in_touch[0, 0, 3]
    assert not fast.in_touch[0, 3, 4]
    assert fast.reachable[1].tolist() == [True, True, True, True, False]


def test_tile_and_rows_need_the_packed_layout():
    with pytest.raises(ValueError, match="threads 'tile' is not available for layout 'bytes'"):
        PredicateEvaluator(np.full(4, 0.05), layout="bytes", threads="tile")
    with pytest.raises(ValueError, match="threads 'rows' is not available for layout 'bytes'"):
        RowsEvaluator(np.full(4, 0.05), layout="bytes")
    with pytest.raises(ValueError, match="layout 'packed' is not available for 33 cubes"):
        RowsEvaluator(np.full(33, 0.05))


def test_the_kernels_offer_only_their_own_threads():
    """The kernels' evaluator does not offer "rows"; the benchmark's RowsEvaluator does."""
    with pytest.raises(ValueError, match="threads 'rows' is not available"):
        PredicateEvaluator(np.full(4, 0.05), threads="rows")
    assert RowsEvaluator(np.full(4, 0.05)).threads == "rows"


@pytest.mark.parametrize(
    ("cubes", "layout", "on_gpu", "expected"),
    [
        (4, "packed", False, "config"),
        (16, "packed", False, "config"),
        (17, "packed", False, "cube"),
        (8, "packed", True, "config"),
        (9, "packed", True, "tile"),
        (16, "packed", True, "tile"),
        (32, "packed", True, "tile"),
        (16, "bytes", True, "cube"),
        (40, "bytes", False, "cube"),
    ],
)
def test_auto_threads_follows_the_measured_choice(cubes, layout, on_gpu, expected):
    assert evaluator.auto_threads(cubes, layout, on_gpu) == expected


def test_auto_threads_leaves_the_tile_kernel_when_a_block_cannot_hold_a_configuration():
    assert evaluator.auto_threads(16, "packed", True, tile_rows=8) == "cube"


def test_auto_on_the_cpu_keeps_one_thread_per_configuration_up_to_16_cubes():
    assert PredicateEvaluator(np.full(16, 0.05), device="cpu").threads == "config"
    assert PredicateEvaluator(np.full(17, 0.05), device="cpu").threads == "cube"


@pytest.mark.parametrize("n", [24, 32])
def test_tile_kernel_equals_reference_above_16_cubes(device, n):
    """On CUDA, "auto" picks the tile kernel up to 32 cubes, past the 16 of the grids above."""
    for seed in range(3):
        c = seeded_clutter(seed, 16, n)
        assert_tables_equal(variant_kernel(c, device, "tile"), evaluate_reference(**c.args()), c)


@pytest.mark.parametrize("threads", ["config", "cube", "tile", "rows"])
def test_recorded_launches_follow_the_arrays_they_are_given(device, threads):
    """`launch` replays its recorded launches while the same arrays come: new arrays of the
    same batch, new contents of the same arrays and a new batch size each give their own
    tables, never the recorded ones."""
    a = seeded_clutter(1, 6, 8)
    b = replace(seeded_clutter(2, 6, 8), edges_u=a.edges_u)  # one evaluator: one set of edges
    args = a.args()
    ev = make_evaluator(args["edges_m"], args["robot_base_m"], args["thresholds"], device, threads)

    def upload(c: Configs) -> tuple:
        x = c.args()
        return ev.upload(x["cube_pos_m"], x["cube_quat_xyzw"], x["hand_pos_m"], x["hand_closed"], x["held"])

    def check(c: Configs, inputs: tuple) -> None:
        ev.launch(*inputs)
        assert_tables_equal(ev.tables(), evaluate_reference(**c.args()), c)

    first, second = upload(a), upload(b)
    assert not np.array_equal(evaluate_reference(**a.args()).in_touch, evaluate_reference(**b.args()).in_touch)
    check(a, first)
    recorded = ev._recorded[1]
    check(a, first)
    assert ev._recorded[1] is recorded  # replayed, not recorded again
    check(b, second)  # other arrays, the same batch
    check(a, first)
    for mine, theirs in zip(first, second, strict=True):
        mine.assign(theirs)  # the recorded arrays, new contents
    check(b, first)
    small = replace(seeded_clutter(3, 2, 8), edges_u=a.edges_u)
    check(small, upload(small))  # another batch size: new outputs
    # evaluate() copies into buffers of its own, so its launches replay as well.
    for c in (a, b, a):
        x = c.args()
        tables = ev.evaluate(x["cube_pos_m"], x["cube_quat_xyzw"], x["hand_pos_m"], x["hand_closed"], x["held"])
        assert_tables_equal(tables, evaluate_reference(**x), c)
        if c is b:
            recorded = ev._recorded[1]
    assert ev._recorded[1] is recorded
    # An empty batch launches nothing and gives empty tables.
    empty = ev.evaluate(np.zeros((0, 8, 3)), np.zeros((0, 8, 4)))
    assert empty.in_touch.shape == (0, 8, 8) and empty.interactable.shape == (0, 8)


def test_observer_evaluates_only_the_worlds_asked_for(device):
    """`Observer.states` asked for some worlds evaluates a batch of those alone (padded to a
    power of two, one evaluator a size) and gives each the State that evaluating every world
    gives, for subsets of every size up to all."""
    from types import SimpleNamespace

    from batchlfd.execute.monitor import Observer
    from batchlfd.symbols import state_of

    c = seeded_clutter(7, 200, 4)
    c = replace(c, held=np.where(c.held >= 0, c.held, HELD_NONE))  # a simulation knows its hand
    x = c.args()
    obs = SimpleNamespace(cube_pos_m=x["cube_pos_m"], cube_quat_xyzw=x["cube_quat_xyzw"],
                          hand_pos_m=x["hand_pos_m"], hand_closed=x["hand_closed"].astype(bool),
                          held=x["held"])  # fmt: skip
    names = ("a", "b", "c", "d")
    want = [state_of(evaluate_reference(**x), b, names) for b in range(200)]
    ev = make_evaluator(x["edges_m"], x["robot_base_m"], x["thresholds"], device, "auto")
    assert Observer(ev, names).states(obs) == want
    rng = np.random.default_rng(0)
    # A fresh observer each time (its memo of States would hide a wrong row); 199 and 200
    # worlds are the whole batch, evaluated in place.
    sizes = {0: [], 1: [64], 5: [64], 63: [64], 64: [64], 65: [128], 127: [128], 128: [128],
             199: [], 200: []}  # fmt: skip
    for k, size in sizes.items():
        observer = Observer(ev, names)
        which = np.sort(rng.choice(200, k, replace=False))
        got = observer.states(obs, which)
        assert [got[w] for w in which] == [want[w] for w in which], k
        assert all(got[w] is None for w in set(range(200)) - set(which.tolist()))
        assert sorted(observer._sized) == size
        assert all(e._batch == b for b, e in observer._sized.items())
