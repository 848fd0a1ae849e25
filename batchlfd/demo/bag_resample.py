"""Resampling a bag's series onto one clock: a body's tf chain up to the world frame, its
poses interpolated (positions linearly, orientations by slerp), discrete signals at the
nearest frame, and a source's frame rate. See :mod:`batchlfd.demo.bag_import`."""

from __future__ import annotations

import numpy as np

from batchlfd.demo.bag_map import BagError, BodySource
from batchlfd.demo.bag_read import _Collector, _Series
from batchlfd.scene import quat_mul


def _rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate vectors (n, 3) by unit quaternions (n, 4) (x, y, z, w)."""
    u, w = q[:, :3], q[:, 3:4]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def slerp(q0: np.ndarray, q1: np.ndarray, a: np.ndarray) -> np.ndarray:
    """Spherical interpolation of unit quaternions (n, 4) at fractions ``a`` (n,), the short
    way round (q and -q are one orientation)."""
    dot = np.sum(q0 * q1, axis=1)
    q1 = np.where(dot[:, None] < 0, -q1, q1)
    dot = np.abs(dot)
    theta = np.arccos(np.clip(dot, -1.0, 1.0))
    sin = np.sin(theta)
    near = sin < 1e-6
    safe = np.where(near, 1.0, sin)
    w0 = np.where(near, 1.0 - a, np.sin((1.0 - a) * theta) / safe)
    w1 = np.where(near, a, np.sin(a * theta) / safe)
    q = w0[:, None] * q0 + w1[:, None] * q1
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def _sample_pose(t: np.ndarray, v: np.ndarray, at: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Positions (len(at), 3) and orientations (len(at), 4) of samples ``v`` (n, 7) at times
    ``t`` (n,), interpolated at ``at`` and clamped at the ends."""
    if len(t) == 1:
        return np.repeat(v[:, :3], len(at), 0), np.repeat(v[:, 3:], len(at), 0)
    i = np.clip(np.searchsorted(t, at, side="right") - 1, 0, len(t) - 2)
    a = np.clip((at - t[i]) / (t[i + 1] - t[i]), 0.0, 1.0)
    pos = v[i, :3] + a[:, None] * (v[i + 1, :3] - v[i, :3])
    return pos, slerp(v[i, 3:], v[i + 1, 3:], a)


def _chain(col: _Collector, name: str, source: BodySource) -> list[_Series]:
    """The series that carry ``source`` up to the world frame, the body's own first."""
    m = col.map
    if source.frame:
        if source.frame not in col.edges:
            seen = ", ".join(sorted(col.edges)) or "none"
            raise BagError(f"{col.bag}: {m.tf_topic}: no transform to frame {source.frame!r} "
                           f"for {name} (child frames: {seen})")  # fmt: skip
        chain, frame = [], source.frame
    else:
        s = col.poses.get(source.topic)  # type: ignore[arg-type]
        if s is None or not s.t_ns:
            raise BagError(f"{col.bag}: {source.topic}: no messages for {name}")
        chain, frame = [s], s.parent
    seen_frames = [frame]
    while frame != m.world_frame:
        edge = col.edges.get(frame)
        if edge is None:
            raise BagError(f"{col.bag}: {m.tf_topic}: frame {seen_frames[0]!r} of {name} does "
                           f"not lead to world frame {m.world_frame!r} "
                           f"(it ends at {frame!r})")  # fmt: skip
        chain.append(edge)
        frame = edge.parent
        if frame in seen_frames:
            raise BagError(f"{col.bag}: {edge.topic}: tf frames form a cycle "
                           f"({' -> '.join([*seen_frames, frame])})")  # fmt: skip
        seen_frames.append(frame)
    if not chain:
        raise BagError(f"{col.bag}: {m.tf_topic}: {name} is mapped to the world frame itself")
    return chain


def _sample_chain(chain: list[_Series], at: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A body's world positions (n, 3) and orientations (n, 4) at times ``at`` (n,)."""
    pos, quat = _sample_pose(chain[0].t, chain[0].v, at)
    for s in chain[1:]:
        tp, tq = _sample_pose(s.t, s.v, at)
        pos, quat = _rotate(tq, pos) + tp, quat_mul(tq, quat)
    return pos, quat


def _sample_nearest(s: _Series, at: np.ndarray, period_s: float) -> np.ndarray:
    """A discrete signal at the nearest frame: the latest sample stamped before t + period/2."""
    i = np.searchsorted(s.t, at + period_s / 2, side="right") - 1
    return s.v[np.clip(i, 0, len(s.t) - 1)]


def _estimated_rate_hz(t: np.ndarray) -> float:
    """A source's frame rate: the median interval gives the rate roughly, the whole span
    counted in those intervals (dropped frames included) gives it exactly; kept to 0.001 Hz."""
    rough = 1.0 / float(np.median(np.diff(t)))
    span = float(t[-1] - t[0])
    return round(max(round(span * rough), 1) / span, 3)
