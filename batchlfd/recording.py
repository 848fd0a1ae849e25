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
and every error can name its line.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from batchlfd.errors import RecordingError
from batchlfd.files import atomic_write_text
from batchlfd.reference import HELD_NONE, HELD_UNKNOWN
from batchlfd.scene import SIDES, SideFrame

FORMAT = "batchlfd-demo"
VERSION = 1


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

    @property
    def frame_count(self) -> int:
        return int(self.t_s.shape[0])

    @property
    def name(self) -> str:
        return Path(self.path).stem

    @property
    def duration_s(self) -> float:
        return float(self.t_s[-1] - self.t_s[0]) if self.frame_count else 0.0


class _Line:
    def __init__(self, path: str, line: int) -> None:
        self.path, self.line = path, line

    def fail(self, key: str, problem: str) -> RecordingError:
        return RecordingError(f"{self.path}:{self.line}: {key}: {problem}")

    def get(self, obj: dict, key: str, full: str) -> Any:
        if not isinstance(obj, dict):
            raise self.fail(full.rsplit(".", 1)[0] or full, "expected an object")
        if key not in obj:
            raise self.fail(full, "missing field")
        return obj[key]

    def number(self, obj: dict, key: str, full: str) -> float:
        v = self.get(obj, key, full)
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise self.fail(full, f"expected a number, got {v!r}")
        if not math.isfinite(v):
            raise self.fail(full, f"not finite ({v})")
        return float(v)

    def vector(self, obj: dict, key: str, full: str, n: int) -> list[float]:
        v = self.get(obj, key, full)
        if not isinstance(v, list) or len(v) != n:
            raise self.fail(full, f"expected {n} numbers, got {v!r}")
        for x in v:
            if isinstance(x, bool) or not isinstance(x, int | float):
                raise self.fail(full, f"expected {n} numbers, got {v!r}")
            if not math.isfinite(x):
                raise self.fail(full, f"not finite ({v})")
        return [float(x) for x in v]


def _parse_json(path: str, lineno: int, text: str) -> Any:
    try:
        # NaN/Infinity are accepted by the parser so the field check below can name them.
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise RecordingError(
            f"{path}:{lineno}: not valid JSON ({exc.msg} at column {exc.colno})"
        ) from None


def load_demonstration(path: str | Path) -> Demonstration:
    """Read and validate a recording; raises RecordingError naming file, line and field."""
    path = str(path)
    try:
        text = Path(path).read_text()
    except OSError as exc:
        raise RecordingError(f"{path}: cannot read ({exc.strerror})") from None
    lines = [(i + 1, ln) for i, ln in enumerate(text.splitlines()) if ln.strip()]
    if not lines:
        raise RecordingError(f"{path}: empty file (expected a header line and frames)")
    hl, htext = lines[0]
    header = _parse_json(path, hl, htext)
    h = _Line(path, hl)
    if not isinstance(header, dict):
        raise h.fail("header", "expected a JSON object")
    if header.get("format") != FORMAT:
        raise h.fail("format", f"expected {FORMAT!r}, got {header.get('format')!r}")
    if header.get("version") != VERSION:
        raise h.fail(
            "version", f"unsupported version {header.get('version')!r} (expected {VERSION})"
        )
    units = h.get(header, "units", "units")
    if not isinstance(units, dict) or units.get("length") != "m" or units.get("time") != "s":
        raise h.fail("units", f'expected {{"length": "m", "time": "s"}}, got {units!r}')
    rate = h.number(header, "rate_hz", "rate_hz")
    if rate <= 0:
        raise h.fail("rate_hz", f"must be positive, got {rate}")
    side = h.get(header, "side", "side")
    if side not in SIDES:
        raise h.fail("side", f"expected one of {', '.join(SIDES)}, got {side!r}")
    frame_t = h.get(header, "frame", "frame")
    frame = SideFrame(
        name=side,
        origin_m=tuple(h.vector(frame_t, "origin_m", "frame.origin_m", 3)),  # type: ignore[arg-type]
        yaw_rad=math.radians(h.number(frame_t, "yaw_deg", "frame.yaw_deg")),
    )
    cubes = h.get(header, "cubes", "cubes")
    if not isinstance(cubes, list) or not cubes:
        raise h.fail("cubes", "expected a non-empty list of {name, edge_m}")
    names: list[str] = []
    edges: list[float] = []
    for k, c in enumerate(cubes):
        name = h.get(c, "name", f"cubes[{k}].name")
        if not isinstance(name, str) or not name or name in names:
            raise h.fail(f"cubes[{k}].name", f"expected a unique cube name, got {name!r}")
        edge = h.number(c, "edge_m", f"cubes[{k}].edge_m")
        if edge <= 0:
            raise h.fail(f"cubes[{k}].edge_m", f"must be positive, got {edge}")
        names.append(name)
        edges.append(edge)
    held_known = bool(header.get("held_known", False))
    index = {n: i for i, n in enumerate(names)}
    n = len(names)
    frames = lines[1:]
    if not frames:
        raise RecordingError(f"{path}: no frames after the header")
    count = len(frames)
    t = np.empty(count)
    hand = np.empty((count, 3))
    closed = np.empty(count, bool)
    held = np.empty(count, np.int32)
    pos = np.empty((count, n, 3))
    quat = np.empty((count, n, 4))
    last_t = -math.inf
    for f, (lineno, ftext) in enumerate(frames):
        obj = _parse_json(path, lineno, ftext)
        ln = _Line(path, lineno)
        if not isinstance(obj, dict):
            raise ln.fail("frame", "expected a JSON object")
        tf = ln.number(obj, "t", "t")
        if tf <= last_t:
            raise ln.fail("t", f"time does not increase ({tf} after {last_t})")
        last_t = tf
        t[f] = tf
        hobj = ln.get(obj, "hand", "hand")
        hand[f] = ln.vector(hobj, "pos", "hand.pos", 3)
        cl = ln.get(hobj, "closed", "hand.closed")
        if not isinstance(cl, bool):
            raise ln.fail("hand.closed", f"expected true or false, got {cl!r}")
        closed[f] = cl
        holds = hobj.get("holds")
        if holds is None:
            held[f] = HELD_NONE if held_known else HELD_UNKNOWN
        elif holds not in index:
            raise ln.fail("hand.holds", f"unknown cube {holds!r} (known: {', '.join(names)})")
        else:
            held[f] = index[holds]
        cobj = ln.get(obj, "cubes", "cubes")
        if not isinstance(cobj, dict):
            raise ln.fail("cubes", "expected an object of cube poses")
        for cname in cobj:
            if cname not in index:
                raise ln.fail(f"cubes.{cname}", f"unknown cube (known: {', '.join(names)})")
        for cname, i in index.items():
            pose = ln.get(cobj, cname, f"cubes.{cname}")
            pos[f, i] = ln.vector(pose, "pos", f"cubes.{cname}.pos", 3)
            q = ln.vector(pose, "quat", f"cubes.{cname}.quat", 4)
            norm = math.sqrt(sum(v * v for v in q))
            if abs(norm - 1.0) > 1e-3:
                raise ln.fail(f"cubes.{cname}.quat", f"not a unit quaternion (norm {norm:.4f})")
            quat[f, i] = [v / norm for v in q]
    return Demonstration(
        path=path,
        rate_hz=rate,
        side=side,
        frame=frame,
        cube_names=tuple(names),
        edges_m=np.array(edges),
        t_s=t,
        hand_pos_m=frame.to_side(hand),
        hand_closed=closed,
        held=held,
        cube_pos_m=frame.to_side(pos),
        cube_quat_xyzw=frame.quat_to_side(quat),
        meta={k: v for k, v in header.items() if k not in ("cubes", "frame", "units")},
    )


def save_demonstration(demo: Demonstration, path: str | Path, digits: int = 5) -> None:
    """Write a recording (poses converted from the side frame back to the world frame)."""
    world_hand = demo.frame.to_world(demo.hand_pos_m)
    world_pos = demo.frame.to_world(demo.cube_pos_m)
    world_quat = demo.frame.quat_to_world(demo.cube_quat_xyzw)
    header = {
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
