"""Demonstration recordings: a JSON Lines format a VR or motion-capture recorder can export.

Line 1 is the header, every further line one frame (see README, "Recording format")::

    {"format": "batchlfd-demo", "version": 1, "units": {"length": "m", "time": "s"},
     "rate_hz": 90.0, "side": "human", "frame": {"origin_m": [2.0, 0.0, 0.75], "yaw_deg": 180},
     "cubes": [{"name": "red", "edge_m": 0.05}, ...], "held_known": true}
    {"t": 0.0, "hand": {"pos": [x, y, z], "closed": false, "holds": null},
     "cubes": {"red": {"pos": [x, y, z], "quat": [qx, qy, qz, qw]}, ...}}

Poses are in the recorder's world frame; ``frame`` says where the side's workspace frame is,
and the loader converts everything into it. ``holds`` names the cube in the hand when the
recorder knows it (``held_known``); otherwise the predicates infer it from geometry.
JSON Lines because a recorder can stream it frame by frame, a crash loses only the last line,
and every error can name its line. Checking each line is :mod:`batchlfd.demo.recording_lines`;
its names are importable from here too.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from batchlfd.demo.recording_lines import (
    FORMAT,
    VERSION,
    Header,
    RawFrame,
    parse_frame,
    parse_header,
    read_lines,
)
from batchlfd.errors import RecordingError
from batchlfd.files import atomic_write_text
from batchlfd.reference import HELD_UNKNOWN
from batchlfd.scene import SideFrame


@dataclass(frozen=True)
class Demonstration:
    """A loaded recording, in the side's workspace frame.

    Shapes: ``t_s`` (frame_count,), ``hand_pos_m`` (frame_count, 3), ``hand_closed``
    (frame_count,) bool, ``held`` (frame_count,) int32 (cube index, HELD_NONE or
    HELD_UNKNOWN), ``cube_pos_m`` (frame_count, cube_count, 3), ``cube_quat_xyzw``
    (frame_count, cube_count, 4).
    """

    path: str
    rate_hz: float
    side: str
    frame: SideFrame
    cube_names: tuple[str, ...]
    edges_m: np.ndarray
    t_s: np.ndarray
    hand_pos_m: np.ndarray
    hand_closed: np.ndarray
    held: np.ndarray
    cube_pos_m: np.ndarray
    cube_quat_xyzw: np.ndarray
    meta: dict[str, Any] = field(default_factory=dict)
    warnings: tuple[str, ...] = ()  # what loading let pass (a cut-off last line)

    @property
    def frame_count(self) -> int:
        return int(self.t_s.shape[0])

    @property
    def name(self) -> str:
        return Path(self.path).stem

    @property
    def duration_s(self) -> float:
        return float(self.t_s[-1] - self.t_s[0]) if self.frame_count else 0.0



def demonstration(
    header: Header, frames: list[RawFrame], path: str, warnings: tuple[str, ...] = ()
) -> Demonstration:
    """The recording of checked frames, converted into the side's frame."""
    n = len(header.cube_names)
    frame = header.frame
    hand = np.array([f.hand_pos_m for f in frames]).reshape(-1, 3)
    pos = np.array([f.cube_pos_m for f in frames]).reshape(-1, n, 3)
    quat = np.array([f.cube_quat_xyzw for f in frames]).reshape(-1, n, 4)
    return Demonstration(
        path=path,
        rate_hz=header.rate_hz,
        side=header.side,
        frame=frame,
        cube_names=header.cube_names,
        edges_m=np.array(header.edges_m),
        t_s=np.array([f.t_s for f in frames], dtype=float),
        hand_pos_m=frame.to_side(hand),
        hand_closed=np.array([f.closed for f in frames], bool),
        held=np.array([f.held for f in frames], np.int32),
        cube_pos_m=frame.to_side(pos),
        cube_quat_xyzw=frame.quat_to_side(quat),
        meta=dict(header.meta),
        warnings=warnings,
    )


def load_demonstration(path: str | Path) -> Demonstration:
    """Read and validate a recording; raises RecordingError naming file, line and field.

    A last line cut off by a crash (no final newline, not valid JSON) is dropped with a
    warning in ``Demonstration.warnings``; any other bad line is an error."""
    path = str(path)
    lines = read_lines(path)
    warnings: list[str] = []
    if lines and not _ends_with_newline(path):
        lineno, last = lines[-1]
        try:
            json.loads(last)
        except (ValueError, RecursionError):
            lines = lines[:-1]
            warnings.append(f"{path}:{lineno}: the last line is cut off; dropped")
    if not lines:
        raise RecordingError(f"{path}: empty file (expected a header line and frames)")
    header = parse_header(path, *lines[0])
    if len(lines) < 2:
        raise RecordingError(f"{path}: no frames after the header")
    index = header.index
    frames: list[RawFrame] = []
    last_t = -math.inf
    for lineno, text in lines[1:]:
        frames.append(parse_frame(header, path, lineno, text, last_t, index))
        last_t = frames[-1].t_s
    return demonstration(header, frames, path, tuple(warnings))


def _ends_with_newline(path: str) -> bool:
    with open(path, "rb") as fh:
        fh.seek(0, 2)
        if fh.tell() == 0:
            return True
        fh.seek(-1, 2)
        return fh.read(1) == b"\n"


def header_json(demo: Demonstration) -> dict[str, Any]:
    """The header line :func:`save_demonstration` writes for ``demo``."""
    return {
        "format": FORMAT,
        "version": VERSION,
        "units": {"length": "m", "time": "s"},
        "rate_hz": demo.rate_hz,
        "side": demo.side,
        "frame": {
            "origin_m": list(demo.frame.origin_m),
            "yaw_deg": math.degrees(demo.frame.yaw_rad),
        },
        "cubes": [
            {"name": n, "edge_m": float(e)}
            for n, e in zip(demo.cube_names, demo.edges_m, strict=True)
        ],
        "held_known": bool((demo.held != HELD_UNKNOWN).all()),
        **{
            k: v
            for k, v in demo.meta.items()
            if k not in ("format", "version", "rate_hz", "side", "held_known")
        },
    }


def save_demonstration(demo: Demonstration, path: str | Path, digits: int = 5) -> None:
    """Write a recording (poses converted from the side frame back to the world frame)."""
    world_hand = demo.frame.to_world(demo.hand_pos_m)
    world_pos = demo.frame.to_world(demo.cube_pos_m)
    world_quat = demo.frame.quat_to_world(demo.cube_quat_xyzw)
    header = header_json(demo)

    def r(v) -> list[float]:
        return [round(float(x), digits) for x in v]

    lines = [json.dumps(header)]
    for f in range(demo.frame_count):
        h = int(demo.held[f])
        frame = {
            "t": round(float(demo.t_s[f]), 6),
            "hand": {
                "pos": r(world_hand[f]),
                "closed": bool(demo.hand_closed[f]),
                "holds": demo.cube_names[h] if h >= 0 else None,
            },
            "cubes": {
                n: {"pos": r(world_pos[f, i]), "quat": r(world_quat[f, i])}
                for i, n in enumerate(demo.cube_names)
            },
        }
        lines.append(json.dumps(frame, separators=(",", ":")))
    atomic_write_text(path, "\n".join(lines) + "\n")
