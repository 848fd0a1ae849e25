"""ROS 2 bags in: tf, pose and gripper topics as a recording, read and written with
``rosbags`` (MCAP or sqlite3, no ROS install).

**Import.** A map (:class:`BagMap`, a TOML file, :data:`DEFAULT_MAP_TOML`) names, for the hand
and each cube, a tf child frame (``tf2_msgs/msg/TFMessage`` on ``/tf`` and ``/tf_static``,
chains of frames composed up to the world frame) or a ``geometry_msgs/msg/PoseStamped`` topic;
the hand's closure as a ``std_msgs/msg/Bool`` topic or a ``sensor_msgs/msg/JointState`` joint
with a position threshold; optionally the held cube as a ``std_msgs/msg/String`` topic (empty:
nothing held). Every series is sorted by time (messages may arrive out of order) and sampled
onto one clock at ``rate_hz``: positions linearly, orientations by slerp, the closure and the
held cube at the nearest frame (a change stamped at t shows from the first frame after
t - period/2). The clock runs from the first time every mapped series has a message to the
last time they all have (within 1% of a period), and the recording's times start at 0 there.
A body whose pose series has no message for longer than ``max_gap_periods`` frame periods is
interpolated across and reported as a :class:`Gap`, not hidden. Times are the messages'
header stamps (``stamps = "header"``; Bool and String have none and use the bag's log time)
or the log time of every message (``stamps = "log"``).

Errors are :class:`~batchlfd.demo.bag_map.BagError` (a RecordingError) naming the bag, the topic and
the message time, or :class:`~batchlfd.demo.bag_map.BagMapError` naming the map file and key.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from batchlfd.demo.bag_map import (
    BOOL,
    DEFAULT_MAP,
    END_SLACK_PERIODS,
    HEADER_TOPIC,
    JOINTS,
    POSE,
    STRING,
    TF,
    BagError,
    BagImport,
    BagMap,
    BodySource,
    Gap,
    map_for_header,
)
from batchlfd.demo.lines import Header, read_header
from batchlfd.demo.recording import Demonstration
from batchlfd.reference import HELD_NONE, HELD_UNKNOWN
from batchlfd.scene import quat_mul

# --- reading a bag -------------------------------------------------------------------------


def _typestore():
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_HUMBLE)


class _McapFile:
    """A bare .mcap file (no metadata.yaml) read with rosbags' MCAP storage reader."""

    def __init__(self, path: Path) -> None:
        from rosbags.rosbag2.storage_mcap import McapReader

        self.store = _typestore()
        self.reader = McapReader(path)
        self.reader.open()
        self.connections = self.reader.connections

    def messages(self, connections):
        return self.reader.messages(connections) if connections else iter(())

    def deserialize(self, raw, msgtype: str):
        return self.store.deserialize_cdr(raw, msgtype)

    def close(self) -> None:
        self.reader.close()


@contextmanager
def _open_bag(path: Path) -> Iterator[Any]:
    from rosbags.highlevel import AnyReader, AnyReaderError
    from rosbags.rosbag2 import ReaderError

    if not path.exists():
        raise BagError(f"{path}: no such bag")
    try:
        if path.is_file() and path.suffix == ".mcap":
            bag = _McapFile(path)
        elif path.is_dir():
            bag = AnyReader([path], default_typestore=_typestore())
            bag.open()
        else:
            raise BagError(f"{path}: not a ROS 2 bag (expected a bag directory or an .mcap file)")
    except (AnyReaderError, ReaderError, FileNotFoundError) as exc:
        raise BagError(f"{path}: cannot read the bag ({exc})") from None
    try:
        yield bag
    finally:
        bag.close()


def _stamp_ns(stamp) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


@dataclass
class _Series:
    """Samples of one source, as read (``t_ns``, ``values``) and, after :meth:`settle`, sorted
    on the clock: ``t`` (n,) s from the clock's origin, ``v`` (n, k)."""

    name: str
    topic: str
    t_ns: list[int] = field(default_factory=list)
    values: list[Any] = field(default_factory=list)
    static: bool = False
    parent: str = ""
    t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    v: np.ndarray = field(default_factory=lambda: np.zeros(0))

    def settle(self, origin_ns: int) -> None:
        """Sort by time (a repeated time keeps its last sample); a static transform holds at
        every time, so it keeps its latest message only."""
        if self.static:
            self.t, self.v = np.zeros(1), np.asarray(self.values[-1:])
            return
        t = np.asarray(self.t_ns, dtype=np.int64)
        order = np.argsort(t, kind="stable")
        t = t[order]
        keep = np.append(t[1:] != t[:-1], True)
        self.t, self.v = (t[keep] - origin_ns) / 1e9, np.asarray(self.values)[order][keep]

    def gaps(self, limit_s: float, start_s: float, end_s: float) -> list[tuple[float, float]]:
        """Stretches in [start_s, end_s] longer than ``limit_s`` without a sample."""
        if self.static:
            return []
        out = []
        for i in np.nonzero(np.diff(self.t) > limit_s + 1e-9)[0]:
            a, b = max(self.t[i], start_s), min(self.t[i + 1], end_s)
            if b > a:
                out.append((float(a), float(b)))
        return out


class _Collector:
    """Reads the mapped topics of one bag into series, checking every message."""

    def __init__(self, bag: Path, m: BagMap) -> None:
        self.bag, self.map = bag, m
        self.edges: dict[str, _Series] = {}  # child frame -> its transform in the parent
        self.poses: dict[str, _Series] = {}  # PoseStamped topic -> its poses
        self.closure = _Series("closure", m.closure.topic)
        self.held = _Series("held", m.held_topic or "")
        self.index = {n: i for i, n in enumerate(m.cube_names)}

    def fail(self, topic: str, t_ns: int, problem: str) -> BagError:
        return BagError(f"{self.bag}: {topic} at {t_ns / 1e9:.6f} s: {problem}")

    def time(self, topic: str, log_ns: int, stamp) -> int:
        return log_ns if self.map.stamps == "log" else _stamp_ns(stamp)

    def pose(self, topic: str, t_ns: int, p, q) -> list[float]:
        v = [p.x, p.y, p.z, q.x, q.y, q.z, q.w]
        if not all(math.isfinite(x) for x in v):
            raise self.fail(topic, t_ns, f"pose not finite ({v})")
        norm = math.sqrt(sum(x * x for x in v[3:]))
        if norm < 1e-6:
            raise self.fail(topic, t_ns, "orientation is a zero quaternion")
        return v[:3] + [x / norm for x in v[3:]]

    def add(self, topic: str, msgtype: str, log_ns: int, msg) -> None:
        m = self.map
        if topic in (m.tf_topic, m.tf_static_topic):
            static = topic == m.tf_static_topic
            for tr in msg.transforms:
                parent, child = tr.header.frame_id.lstrip("/"), tr.child_frame_id.lstrip("/")
                t = log_ns if static else self.time(topic, log_ns, tr.header.stamp)
                s = self.edges.get(child)
                if s is None:
                    s = self.edges[child] = _Series(f"tf {parent}->{child}", topic,
                                                    static=static, parent=parent)  # fmt: skip
                elif s.parent != parent:
                    raise self.fail(topic, t, f"frame {child!r} has two parents, "
                                              f"{s.parent!r} and {parent!r}")  # fmt: skip
                if s.static != static:
                    raise self.fail(topic, t, f"frame {child!r} is on both {m.tf_topic} "
                                              f"and {m.tf_static_topic}")  # fmt: skip
                tf = tr.transform
                s.t_ns.append(t)
                s.values.append(self.pose(topic, t, tf.translation, tf.rotation))
            return
        if topic == m.closure.topic:
            if m.closure.joint is None:
                self.closure.t_ns.append(log_ns)
                self.closure.values.append(bool(msg.data))
                return
            t = self.time(topic, log_ns, msg.header.stamp)
            names = list(msg.name)
            if m.closure.joint not in names:
                raise self.fail(topic, t, f"no joint {m.closure.joint!r} (joints: "
                                          f"{', '.join(names) or 'none'})")  # fmt: skip
            k = names.index(m.closure.joint)
            if k >= len(msg.position) or not math.isfinite(msg.position[k]):
                raise self.fail(topic, t, f"joint {m.closure.joint!r} has no finite position")
            self.closure.t_ns.append(t)
            self.closure.values.append(m.closure.closed(float(msg.position[k])))
            return
        if topic == m.held_topic:
            name = msg.data.strip()
            if name and name not in self.index:
                raise self.fail(topic, log_ns, f"unknown cube {name!r} "
                                               f"(known: {', '.join(self.index)})")  # fmt: skip
            self.held.t_ns.append(log_ns)
            self.held.values.append(self.index[name] if name else HELD_NONE)
            return
        s = self.poses.setdefault(topic, _Series(f"PoseStamped {topic}", topic))
        t = self.time(topic, log_ns, msg.header.stamp)
        frame = msg.header.frame_id.lstrip("/")
        if s.t_ns and frame != s.parent:
            raise self.fail(topic, t, f"frame_id changed from {s.parent!r} to {frame!r}")
        s.parent = frame
        s.t_ns.append(t)
        s.values.append(self.pose(topic, t, msg.pose.position, msg.pose.orientation))


def _expected_types(m: BagMap) -> dict[str, tuple[str, ...]]:
    """Mapped topic -> the message types it may carry."""
    want: dict[str, tuple[str, ...]] = {}
    if any(s.frame for _, s in m.bodies()):
        want[m.tf_topic] = want[m.tf_static_topic] = (TF,)
    for _, s in m.bodies():
        if s.topic:
            want[s.topic] = (POSE,)
    want[m.closure.topic] = (JOINTS,) if m.closure.joint else (BOOL,)
    if m.held_topic:
        want[m.held_topic] = (STRING,)
    return want


def _read_header(path: Path, bag) -> Header | None:
    conns = [c for c in bag.connections if c.topic == HEADER_TOPIC and c.msgtype == STRING]
    if not conns:  # (an empty list would mean every topic to rosbags)
        return None
    for _, _, raw in bag.messages(conns):
        return read_header(f"{path}:{HEADER_TOPIC}", 1, bag.deserialize(raw, STRING).data)
    return None


def _collect(path: Path, bag, m: BagMap) -> _Collector:
    from rosbags.highlevel import AnyReaderError
    from rosbags.serde import SerdeError

    want = _expected_types(m)
    present: dict[str, str] = {c.topic: c.msgtype for c in bag.connections}
    for topic in want:
        if topic not in present and topic not in (m.tf_topic, m.tf_static_topic):
            raise BagError(f"{path}: {topic}: no such topic in the bag "
                           f"(topics: {', '.join(sorted(present)) or 'none'})")  # fmt: skip
    if m.tf_topic in want and m.tf_topic not in present and m.tf_static_topic not in present:
        raise BagError(f"{path}: {m.tf_topic}: no such topic in the bag "
                       f"(topics: {', '.join(sorted(present)) or 'none'})")  # fmt: skip
    for c in bag.connections:
        if c.topic in want and c.msgtype not in want[c.topic]:
            raise BagError(f"{path}: {c.topic}: expected {' or '.join(want[c.topic])}, "
                           f"got {c.msgtype}")  # fmt: skip
    col = _Collector(path, m)
    conns = [c for c in bag.connections if c.topic in want]
    for conn, log_ns, raw in bag.messages(conns):
        try:
            msg = bag.deserialize(raw, conn.msgtype)
        except (AnyReaderError, SerdeError) as exc:
            raise col.fail(conn.topic, log_ns, f"cannot decode {conn.msgtype} ({exc})") from None
        col.add(conn.topic, conn.msgtype, log_ns, msg)
    return col


# --- resampling ----------------------------------------------------------------------------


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


def _check_stamps(path: Path, series: list[_Series]) -> None:
    for s in series:
        if not s.t_ns:
            raise BagError(f"{path}: {s.topic}: no messages")
        if len(s.t_ns) > 1 and min(s.t_ns) == max(s.t_ns):
            raise BagError(f"{path}: {s.topic}: all {len(s.t_ns)} messages of {s.name} carry the "
                           f"stamp {s.t_ns[0] / 1e9:.6f} s (unset?); "
                           'use stamps = "log" in the map')  # fmt: skip


def import_bag(
    path: str | Path,
    bag_map: BagMap | None = None,
    rate_hz: float | None = None,
    max_gap_periods: float | None = None,
) -> BagImport:
    """Read a bag as a recording in the map's side frame. Without ``bag_map``: the map that
    matches the bag's recording header (a bag ``export_bag`` wrote), else
    :data:`DEFAULT_MAP`. ``rate_hz`` overrides the map's rate (default: the recording
    header's, else the hand's message rate)."""
    path = Path(path)
    with _open_bag(path) as bag:
        header = _read_header(path, bag)
        m = bag_map or (map_for_header(header) if header else DEFAULT_MAP)
        if max_gap_periods is not None:
            m = replace(m, max_gap_periods=max_gap_periods)
        col = _collect(path, bag, m)
    chains = {name: _chain(col, name, src) for name, src in m.bodies()}
    signals = [col.closure] + ([col.held] if m.held_topic else [])
    used = {id(s): s for c in chains.values() for s in c}
    timed = [s for s in used.values() if not s.static] + signals
    _check_stamps(path, timed)
    origin_ns = min(min(s.t_ns) for s in timed)
    for s in [*used.values(), *signals]:
        s.settle(origin_ns)
    start, end = max(s.t[0] for s in timed), min(s.t[-1] for s in timed)
    if end <= start:
        spans = "; ".join(f"{s.name} {s.t[0]:.3f}-{s.t[-1]:.3f} s" for s in timed)
        raise BagError(f"{path}: the mapped topics are never all present at once ({spans} "
                       f"after {origin_ns / 1e9:.6f} s)")  # fmt: skip

    rate = rate_hz or m.rate_hz or (header.rate_hz if header else None)
    if rate is None:
        own = next((s for s in chains["hand"] if not s.static), col.closure)
        if len(own.t) < 2:
            raise BagError(f"{path}: {own.topic}: one message only; give a rate (--rate)")
        rate = _estimated_rate_hz(own.t)
    period = 1.0 / rate
    count = math.floor((end - start) / period + END_SLACK_PERIODS) + 1
    at = start + np.arange(count) * period
    poses = {name: _sample_chain(chain, at) for name, chain in chains.items()}
    gaps = sorted(
        (Gap(name, s.name, a - start, b - start)
         for name, chain in chains.items() for s in chain
         for a, b in s.gaps(m.max_gap_periods * period, start, float(at[-1]))),
        key=lambda g: (g.start_s, g.body),
    )  # fmt: skip

    side, names = m.side, m.cube_names
    meta = dict(header.meta) if header else {}
    meta.update(rate_hz=rate, side=side.name, held_known=m.held_topic is not None, bag=str(path))
    held = (_sample_nearest(col.held, at, period) if m.held_topic
            else np.full(count, HELD_UNKNOWN))  # fmt: skip
    demo = Demonstration(
        path=str(path),
        rate_hz=rate,
        side=side.name,
        frame=side,
        cube_names=names,
        edges_m=np.array([e for _, e, _ in m.cubes]),
        t_s=at - start,
        hand_pos_m=side.to_side(poses["hand"][0]),
        hand_closed=_sample_nearest(col.closure, at, period).astype(bool),
        held=held.astype(np.int32),
        cube_pos_m=side.to_side(np.stack([poses[n][0] for n in names], axis=1)),
        cube_quat_xyzw=side.quat_to_side(np.stack([poses[n][1] for n in names], axis=1)),
        meta=meta,
    )
    return BagImport(demo, tuple(gaps), m)


