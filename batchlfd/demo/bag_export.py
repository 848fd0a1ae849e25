"""ROS 2 bags out: a recording as a bag with the messages the default map reads.

**Export.** A recording becomes a bag with the same messages, in the recording's world
frame: one ``/tf`` TFMessage per frame (hand and cubes, parent ``world``), the closure as a
Bool, the held cube as a String when the recording names it, and the recording's header line
as a String on ``/batchlfd/recording``. Importing a bag that has that topic without a map
uses the map that matches what export writes, so export then import gives the recording back.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from batchlfd.demo.bag_import import _typestore
from batchlfd.demo.bag_map import (
    BOOL,
    HEADER_TOPIC,
    POSE,
    STORAGES,
    STRING,
    TF,
    BagError,
    BagMap,
    BagMapError,
    map_for_header,
)
from batchlfd.demo.lines import Header, header_of
from batchlfd.demo.recording import Demonstration
from batchlfd.reference import HELD_UNKNOWN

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


def _remove_bag(path: Path) -> None:
    """Remove a bag directory written before; refuse anything else."""
    files = list(path.iterdir()) if path.is_dir() else []
    bag = {"metadata.yaml"} <= {f.name for f in files} and all(
        f.is_file() and (f.name == "metadata.yaml" or f.suffix in (".mcap", ".db3")) for f in files
    )
    if not bag:
        raise BagError(f"{path}: exists and is not a bag directory; not replacing it")
    for f in files:
        f.unlink()
    path.rmdir()


def export_bag(
    demo: Demonstration, path: str | Path, bag_map: BagMap | None = None, storage: str = "mcap",
    replace: bool = False,
) -> Path:
    """Write ``demo`` as a ROS 2 bag directory at ``path``; returns it. An existing ``path``
    is refused, or with `replace` removed first if it is a bag directory (a metadata.yaml
    and its storage files, nothing else).

    Poses go out in the recording's world frame (``demo.frame.to_world``) as the map names
    them (default: :func:`map_for_recording`); a message's stamp and log time are its frame's
    time in ns, counted from the recording's ``start_unix_s`` where it has one (else from
    1970: a synthetic recording has no date). The hand has no orientation in a recording: it goes out unrotated."""
    from rosbags.rosbag2 import StoragePlugin, Writer, WriterError

    path = Path(path)
    m = bag_map or map_for_recording(demo)
    _check_export(demo, m)
    if storage not in STORAGES:
        raise BagError(f"{path}: unknown storage {storage!r} (expected {', '.join(STORAGES)})")
    if path.exists() and not replace:
        raise BagError(f"{path}: exists already (pass --force to replace it)")
    if path.exists():
        _remove_bag(path)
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
            # A recording that knows when its time 0 was keeps that date in the bag's stamps.
            start_ns = round(float(demo.meta.get("start_unix_s", 0.0)) * 1e9)
            times_ns = [start_ns + round(float(t) * 1e9) for t in demo.t_s]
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
