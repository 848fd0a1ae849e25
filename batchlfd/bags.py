"""ROS 2 bags in and out: tf, pose and gripper topics as a recording, read and written with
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

**Export.** A recording becomes a bag with the same messages, in the recording's world
frame: one ``/tf`` TFMessage per frame (hand and cubes, parent ``world``), the closure as a
Bool, the held cube as a String when the recording names it, and the recording's header line
as a String on ``/batchlfd/recording``. Importing a bag that has that topic without a map
uses the map that matches what export writes, so export then import gives the recording back.

Errors are :class:`BagError` (a RecordingError) naming the bag, the topic and the message
time, or :class:`BagMapError` naming the map file and key.
"""

from __future__ import annotations

import json
import math
import tomllib
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from batchlfd.errors import RecordingError
from batchlfd.recording import Demonstration
from batchlfd.recording_lines import Header, header_of, read_header
from batchlfd.reference import HELD_NONE, HELD_UNKNOWN
from batchlfd.scenario import _Reader
from batchlfd.scene import SIDES, SideFrame, quat_mul

HEADER_TOPIC = "/batchlfd/recording"
TF = "tf2_msgs/msg/TFMessage"
POSE = "geometry_msgs/msg/PoseStamped"
BOOL = "std_msgs/msg/Bool"
STRING = "std_msgs/msg/String"
JOINTS = "sensor_msgs/msg/JointState"
STORAGES = ("mcap", "sqlite3")
STAMPS = ("header", "log")
# The clock may run this fraction of a period past the last message (recorded times are
# rounded, so a recording's own last frame can fall a hair before its grid time).
END_SLACK_PERIODS = 0.01

DEFAULT_MAP_TOML = """\
# How a ROS 2 bag maps onto a recording (this is what `batchlfd export` writes).
world_frame = "world"          # poses are composed up to this tf frame
tf_topic = "/tf"
tf_static_topic = "/tf_static"
# rate_hz = 90.0               # default: the bag's recording header, else the hand's rate
max_gap_periods = 2.0          # a body silent for longer than this many frames is reported
stamps = "header"              # "header": message header stamps; "log": the bag's log times

[side]                         # the side's workspace frame in the world (scenario sides.*)
name = "human"
origin_m = [2.0, 0.0, 0.75]
yaw_deg = 180.0

[hand]
frame = "hand"                 # a tf child frame, or: topic = "/hand/pose" (PoseStamped)
closed_topic = "/hand/closed"  # std_msgs/msg/Bool, or sensor_msgs/msg/JointState with
# closed_joint = "finger"      #   the joint's name and a threshold on its position:
# closed_below = 0.01          #   closed_below = X or closed_above = X
held_topic = "/hand/held"      # optional: std_msgs/msg/String naming the cube, "" = nothing

[cubes.red]                    # cube name (its colour): a tf frame or a topic, and its edge
frame = "red"
edge_m = 0.05

[cubes.green]
frame = "green"
edge_m = 0.05

[cubes.blue]
frame = "blue"
edge_m = 0.05

[cubes.yellow]
frame = "yellow"
edge_m = 0.05
"""


class BagError(RecordingError):
    """A bag cannot be read as a recording (names the bag, the topic and the message time)."""


class BagMapError(BagError):
    """A bag map file is malformed (names the file and the key)."""


@dataclass(frozen=True)
class BodySource:
    """Where a body's pose comes from: a tf child ``frame`` or a PoseStamped ``topic``."""

    frame: str | None = None
    topic: str | None = None

    def text(self) -> str:
        return f"tf frame {self.frame!r}" if self.frame else f"PoseStamped {self.topic}"


@dataclass(frozen=True)
class ClosureSource:
    """The hand's closure: a Bool ``topic``, or a JointState ``topic`` whose ``joint`` is
    closed when its position is below ``closed_below`` (or above ``closed_above``)."""

    topic: str
    joint: str | None = None
    closed_below: float | None = None
    closed_above: float | None = None

    def closed(self, position: float) -> bool:
        if self.closed_below is not None:
            return position < self.closed_below
        return position > self.closed_above  # type: ignore[operator]


@dataclass(frozen=True)
class BagMap:
    """What in a bag is what in a recording (see :data:`DEFAULT_MAP_TOML`)."""

    side: SideFrame
    hand: BodySource
    closure: ClosureSource
    cubes: tuple[tuple[str, float, BodySource], ...]  # (name, edge_m, source)
    held_topic: str | None = None
    world_frame: str = "world"
    tf_topic: str = "/tf"
    tf_static_topic: str = "/tf_static"
    rate_hz: float | None = None
    max_gap_periods: float = 2.0
    stamps: str = "header"
    label: str = "<default map>"

    @property
    def cube_names(self) -> tuple[str, ...]:
        return tuple(c[0] for c in self.cubes)

    def bodies(self) -> list[tuple[str, BodySource]]:
        return [("hand", self.hand), *((n, s) for n, _, s in self.cubes)]


@dataclass(frozen=True)
class Gap:
    """A stretch (recording time, s) in which ``source`` sent nothing for ``body``."""

    body: str
    source: str
    start_s: float
    end_s: float

    def text(self) -> str:
        return (f"{self.body}: {self.source}: no message from {self.start_s:.3f} s to "
                f"{self.end_s:.3f} s ({self.end_s - self.start_s:.3f} s)")  # fmt: skip


@dataclass(frozen=True)
class BagImport:
    """A bag read as a recording, with the gaps found while resampling it."""

    demo: Demonstration
    gaps: tuple[Gap, ...]
    bag_map: BagMap


# --- the map file ------------------------------------------------------------------------


class _MapReader(_Reader):
    def fail(self, key: str, problem: str) -> BagMapError:  # type: ignore[override]
        return BagMapError(f"{self.label}: {key}: {problem}")

    def keys(self, data: dict, allowed: tuple[str, ...], where: str) -> None:
        extra = sorted(set(data) - set(allowed))
        if extra:
            key = f"{where}.{extra[0]}" if where else extra[0]
            raise self.fail(key, f"unknown key (expected {', '.join(allowed)})")

    def source(self, data: dict, where: str) -> BodySource:
        has_frame, has_topic = "frame" in data, "topic" in data
        if has_frame == has_topic:
            raise self.fail(where, "give either frame (a tf child frame) or topic (PoseStamped)")
        if has_frame:
            return BodySource(frame=self.name(data, "frame", f"{where}.frame").lstrip("/"))
        return BodySource(topic=self.name(data, "topic", f"{where}.topic"))

    def name(self, data: dict, key: str, full: str, default: str | None = None) -> str:
        value = self.string(data, key, full, default)
        if not value:
            raise self.fail(full, "must not be empty")
        return value


def load_map(path: str | Path) -> BagMap:
    """Read a map file; raises BagMapError ``FILE: KEY: problem``."""
    label = str(path)
    try:
        text = Path(path).read_text()
    except OSError as exc:
        raise BagMapError(f"{label}: cannot read ({exc.strerror})") from None
    except UnicodeDecodeError:
        raise BagMapError(f"{label}: not a text file") from None
    return parse_map_text(text, label)


def parse_map_text(text: str, label: str) -> BagMap:
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise BagMapError(f"{label}: not valid TOML: {exc}") from None
    return parse_map(data, label)


def parse_map(data: dict[str, Any], label: str) -> BagMap:
    r = _MapReader(label)
    r.keys(data, ("world_frame", "tf_topic", "tf_static_topic", "rate_hz", "max_gap_periods",
                  "stamps", "side", "hand", "cubes"), "")  # fmt: skip
    rate = r.number(data, "rate_hz", "rate_hz", default=0.0) or None
    if rate is not None and rate <= 0:
        raise r.fail("rate_hz", f"must be positive, got {rate}")
    gap = r.number(data, "max_gap_periods", "max_gap_periods", default=2.0)
    if gap < 1:
        raise r.fail("max_gap_periods", f"must be at least 1 (a frame period), got {gap}")
    stamps = r.string(data, "stamps", "stamps", default="header")
    if stamps not in STAMPS:
        raise r.fail("stamps", f"expected one of {', '.join(STAMPS)}, got {stamps!r}")

    s = r.table(data, "side", "side")
    r.keys(s, ("name", "origin_m", "yaw_deg"), "side")
    side_name = r.string(s, "name", "side.name", default="human")
    if side_name not in SIDES:
        raise r.fail("side.name", f"expected one of {', '.join(SIDES)}, got {side_name!r}")
    side = SideFrame(
        name=side_name,
        origin_m=r.vector(s, "origin_m", "side.origin_m", 3),  # type: ignore[arg-type]
        yaw_rad=math.radians(r.number(s, "yaw_deg", "side.yaw_deg", default=0.0)),
    )

    h = r.table(data, "hand", "hand")
    r.keys(h, ("frame", "topic", "closed_topic", "closed_joint", "closed_below",
               "closed_above", "held_topic"), "hand")  # fmt: skip
    hand = r.source(h, "hand")
    closure = ClosureSource(topic=r.name(h, "closed_topic", "hand.closed_topic"))
    if "closed_joint" in h:
        below, above = "closed_below" in h, "closed_above" in h
        if below == above:
            raise r.fail("hand.closed_joint", "give one threshold: closed_below or closed_above")
        key = "closed_below" if below else "closed_above"
        value = r.number(h, key, f"hand.{key}")
        closure = replace(closure, joint=r.name(h, "closed_joint", "hand.closed_joint"),
                          **{key: value})  # fmt: skip
    else:
        for key in ("closed_below", "closed_above"):
            if key in h:
                raise r.fail(f"hand.{key}", "a threshold needs closed_joint (a JointState joint)")
    held = r.name(h, "held_topic", "hand.held_topic") if "held_topic" in h else None

    cubes_t = r.table(data, "cubes", "cubes")
    if not cubes_t:
        raise r.fail("cubes", "no cubes mapped (expected [cubes.NAME] tables)")
    cubes = []
    for name, spec in cubes_t.items():
        where = f"cubes.{name}"
        if not isinstance(spec, dict):
            raise r.fail(where, 'expected a table such as {frame = "red", edge_m = 0.05}')
        if name in ("hand", "table", "gripper"):
            raise r.fail(where, f"{name!r} is not a usable cube name")
        r.keys(spec, ("frame", "topic", "edge_m"), where)
        edge = r.number(spec, "edge_m", f"{where}.edge_m")
        if edge <= 0:
            raise r.fail(f"{where}.edge_m", f"must be positive, got {edge}")
        cubes.append((name, edge, r.source(spec, where)))
    return BagMap(
        side=side,
        hand=hand,
        closure=closure,
        cubes=tuple(cubes),
        held_topic=held,
        world_frame=r.name(data, "world_frame", "world_frame", default="world").lstrip("/"),
        tf_topic=r.name(data, "tf_topic", "tf_topic", default="/tf"),
        tf_static_topic=r.name(data, "tf_static_topic", "tf_static_topic", default="/tf_static"),
        rate_hz=rate,
        max_gap_periods=gap,
        stamps=stamps,
        label=label,
    )


DEFAULT_MAP = parse_map_text(DEFAULT_MAP_TOML, "<default map>")


def map_for_header(header: Header) -> BagMap:
    """The map of what :func:`export_bag` writes for a recording with this header."""
    return replace(
        DEFAULT_MAP,
        side=header.frame,
        cubes=tuple((n, e, BodySource(frame=n))
                    for n, e in zip(header.cube_names, header.edges_m, strict=True)),
        held_topic=DEFAULT_MAP.held_topic if header.held_known else None,
        rate_hz=header.rate_hz,
        label="<the bag's recording header>",
    )  # fmt: skip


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


# --- writing a bag -------------------------------------------------------------------------


def map_for_recording(demo: Demonstration) -> BagMap:
    """The map :func:`export_bag` writes a recording with by default."""
    return map_for_header(Header.of(demo))


class _Messages:
    """Builds the ROS 2 messages export writes, from poses in the world frame."""

    IDENTITY = (0.0, 0.0, 0.0, 1.0)

    def __init__(self, typestore) -> None:
        self.ts, self.T = typestore, typestore.types

    def cdr(self, msg) -> bytes:
        return self.ts.serialize_cdr(msg, msg.__msgtype__)

    def header(self, t_ns: int, frame_id: str):
        stamp = self.T["builtin_interfaces/msg/Time"](sec=t_ns // 10**9, nanosec=t_ns % 10**9)
        return self.T["std_msgs/msg/Header"](stamp=stamp, frame_id=frame_id)

    def _xyz(self, kind: str, p):
        return self.T[kind](x=float(p[0]), y=float(p[1]), z=float(p[2]))

    def _quat(self, q):
        return self.T["geometry_msgs/msg/Quaternion"](x=float(q[0]), y=float(q[1]),
                                                      z=float(q[2]), w=float(q[3]))  # fmt: skip

    def transform(self, head, child: str, p, q):
        tf = self.T["geometry_msgs/msg/Transform"](
            translation=self._xyz("geometry_msgs/msg/Vector3", p), rotation=self._quat(q))
        return self.T["geometry_msgs/msg/TransformStamped"](header=head, child_frame_id=child,
                                                            transform=tf)  # fmt: skip

    def pose(self, head, p, q):
        pose = self.T["geometry_msgs/msg/Pose"](
            position=self._xyz("geometry_msgs/msg/Point", p), orientation=self._quat(q))
        return self.T[POSE](header=head, pose=pose)


def _check_export(demo: Demonstration, m: BagMap) -> None:
    where = m.label
    if set(m.cube_names) != set(demo.cube_names):
        raise BagMapError(f"{where}: cubes: the map has {', '.join(m.cube_names)}, the recording "
                          f"{', '.join(demo.cube_names)}")  # fmt: skip
    if m.closure.joint:
        raise BagMapError(f"{where}: hand.closed_joint: export writes the closure as {BOOL}; "
                          "a JointState map is for import only")  # fmt: skip
    if m.held_topic and (demo.held == HELD_UNKNOWN).any():
        raise BagMapError(f"{where}: hand.held_topic: {demo.path} does not name the held cube")
    turn = math.remainder(m.side.yaw_rad - demo.frame.yaw_rad, math.tau)
    if not (np.allclose(m.side.origin_m, demo.frame.origin_m) and abs(turn) < 1e-9):
        raise BagMapError(f"{where}: side: the map's side frame differs from {demo.path}'s "
                          f"(origin {list(demo.frame.origin_m)}, "
                          f"yaw {math.degrees(demo.frame.yaw_rad):g} deg)")  # fmt: skip
    if demo.frame_count and demo.t_s[0] < 0:
        raise BagError(f"{demo.path}: times start at {demo.t_s[0]} s; bag stamps cannot be negative")


def export_bag(
    demo: Demonstration, path: str | Path, bag_map: BagMap | None = None, storage: str = "mcap"
) -> Path:
    """Write ``demo`` as a ROS 2 bag directory at ``path`` (which must not exist); returns it.

    Poses go out in the recording's world frame (``demo.frame.to_world``) as the map names
    them (default: :func:`map_for_recording`); a message's stamp and log time are its frame's
    time in ns. The hand has no orientation in a recording: it goes out unrotated."""
    from rosbags.rosbag2 import StoragePlugin, Writer, WriterError

    path = Path(path)
    m = bag_map or map_for_recording(demo)
    _check_export(demo, m)
    if storage not in STORAGES:
        raise BagError(f"{path}: unknown storage {storage!r} (expected {', '.join(STORAGES)})")
    if path.exists():
        raise BagError(f"{path}: exists already, not overwriting")
    msgs = _Messages(_typestore())
    T = msgs.T
    world_pos = demo.frame.to_world(demo.cube_pos_m)
    world_quat = demo.frame.quat_to_world(demo.cube_quat_xyzw)
    hand = demo.frame.to_world(demo.hand_pos_m)
    index = {n: i for i, n in enumerate(demo.cube_names)}
    # (name, source, positions (frame_count, 3), orientations (frame_count, 4))
    bodies = [("hand", m.hand, hand, np.tile(_Messages.IDENTITY, (demo.frame_count, 1)))]
    bodies += [(n, src, world_pos[:, index[n]], world_quat[:, index[n]]) for n, _, src in m.cubes]
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    try:
        with Writer(path, version=8, storage_plugin=plugin) as w:
            conn = {"header": w.add_connection(HEADER_TOPIC, STRING, typestore=msgs.ts),
                    "closed": w.add_connection(m.closure.topic, BOOL, typestore=msgs.ts)}  # fmt: skip
            if any(src.frame for _, src, _, _ in bodies):
                conn["tf"] = w.add_connection(m.tf_topic, TF, typestore=msgs.ts)
            for name, src, _, _ in bodies:
                if src.topic:
                    conn[name] = w.add_connection(src.topic, POSE, typestore=msgs.ts)
            if m.held_topic:
                conn["held"] = w.add_connection(m.held_topic, STRING, typestore=msgs.ts)
            times_ns = [round(float(t) * 1e9) for t in demo.t_s]
            w.write(conn["header"], times_ns[0] if times_ns else 0,
                    msgs.cdr(T[STRING](data=json.dumps(header_of(demo)))))  # fmt: skip
            for f, t_ns in enumerate(times_ns):
                head = msgs.header(t_ns, m.world_frame)
                tfs = [msgs.transform(head, src.frame, p[f], q[f])
                       for _, src, p, q in bodies if src.frame]  # fmt: skip
                if tfs:
                    w.write(conn["tf"], t_ns, msgs.cdr(T[TF](transforms=tfs)))
                for name, src, p, q in bodies:
                    if src.topic:
                        w.write(conn[name], t_ns, msgs.cdr(msgs.pose(head, p[f], q[f])))
                w.write(conn["closed"], t_ns, msgs.cdr(T[BOOL](data=bool(demo.hand_closed[f]))))
                if m.held_topic:
                    h = int(demo.held[f])
                    held = T[STRING](data=demo.cube_names[h] if h >= 0 else "")
                    w.write(conn["held"], t_ns, msgs.cdr(held))
    except WriterError as exc:
        raise BagError(f"{path}: cannot write the bag ({exc})") from None
    return path
