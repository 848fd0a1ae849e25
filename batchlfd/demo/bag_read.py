"""Reading a ROS 2 bag (a bag directory, or a bare .mcap file) with ``rosbags``: the mapped
topics' messages, each checked, gathered into one time series per source, and the
recording header a bag ``export_bag`` wrote. See :mod:`batchlfd.demo.bag_import`."""

from __future__ import annotations

import logging
import math
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from batchlfd.demo.bag_map import (
    BOOL,
    HEADER_TOPIC,
    JOINTS,
    POSE,
    STRING,
    TF,
    BagError,
    BagMap,
)
from batchlfd.demo.lines import Header, read_header
from batchlfd.reference import HELD_NONE

log = logging.getLogger(__name__)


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


def _damaged(path: Path, exc: Exception) -> BagError:
    first = str(exc).strip().splitlines()[0][:160] if str(exc).strip() else ""
    return BagError(f"{path}: a damaged or cut-short bag ({type(exc).__name__}"
                    f"{': ' + first if first else ''})")  # fmt: skip


class _Guarded:
    """A bag reader whose every read turns what a damaged file makes the readers raise
    (rosbags' and the MCAP parser's errors, but also TypeError, struct.error, EOFError,
    KeyError, ... on a truncated file) into one BagError naming the file."""

    def __init__(self, path: Path, bag) -> None:
        self.path, self.bag = path, bag
        self.connections = self.bag.connections

    def messages(self, connections):
        it = iter(self.bag.messages(connections))
        while True:
            try:
                item = next(it)
            except StopIteration:
                return
            except BagError:
                raise
            except Exception as exc:  # the readers raise unrelated types on a damaged file
                raise _damaged(self.path, exc) from None
            yield item

    def deserialize(self, raw, msgtype: str):
        return self.bag.deserialize(raw, msgtype)  # decode errors: _collect names the topic

    def close(self) -> None:
        try:
            self.bag.close()
        except Exception:  # closing a damaged file can fail too; nothing is lost by it
            log.debug("closing %s failed", self.path, exc_info=True)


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
    except BagError:
        raise
    except (AnyReaderError, ReaderError, FileNotFoundError) as exc:
        raise BagError(f"{path}: cannot read the bag ({exc})") from None
    except (MemoryError, RecursionError):
        raise
    except Exception as exc:  # a file cut short: the readers raise unrelated types
        raise _damaged(path, exc) from None
    guarded = _Guarded(path, bag)
    try:
        yield guarded
    finally:
        guarded.close()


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


def _check_stamps(path: Path, series: list[_Series]) -> None:
    for s in series:
        if not s.t_ns:
            raise BagError(f"{path}: {s.topic}: no messages")
        if len(s.t_ns) > 1 and min(s.t_ns) == max(s.t_ns):
            raise BagError(f"{path}: {s.topic}: all {len(s.t_ns)} messages of {s.name} carry the "
                           f"stamp {s.t_ns[0] / 1e9:.6f} s (unset?); "
                           'use stamps = "log" in the map')  # fmt: skip
