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

Reading the messages is :mod:`batchlfd.demo.bag_read`, sampling them onto the clock
:mod:`batchlfd.demo.bag_resample`; :func:`import_bag` builds the recording from them.
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np

from batchlfd.demo.bag_map import (
    DEFAULT_MAP,
    END_SLACK_PERIODS,
    BagError,
    BagImport,
    BagMap,
    Gap,
    map_for_header,
)
from batchlfd.demo.bag_read import _check_stamps, _collect, _open_bag, _read_header, _typestore
from batchlfd.demo.bag_resample import (
    _chain,
    _estimated_rate_hz,
    _sample_chain,
    _sample_nearest,
    slerp,
)
from batchlfd.demo.recording import Demonstration
from batchlfd.reference import HELD_UNKNOWN

# Importable from here as before: bag_export's typestore, and slerp.
__all__ = ["_typestore", "import_bag", "slerp"]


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
    if origin_ns > 0:  # the bag's own time of the recording's first frame
        meta["start_unix_s"] = round(origin_ns / 1e9 + float(start), 9)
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
