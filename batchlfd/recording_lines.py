"""One line of a recording at a time: the checks of :func:`batchlfd.recording.load_demonstration`
for a recording that arrives line by line (a live stream, a bag's header topic).

A header line gives a :class:`Header`, each further line a :class:`FrameLine` (poses in the
recorder's world frame, as sent); :func:`demonstration_of` turns a header and the frames so
far into a :class:`~batchlfd.recording.Demonstration` in the side frame, as the file loader
does. Errors are the file loader's, word for word: ``LABEL:LINE: FIELD: problem``
(``tests/test_listen.py`` pins that the two agree line for line).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from batchlfd.errors import RecordingError
from batchlfd.recording import FORMAT, VERSION, Demonstration, _Line, _parse_json
from batchlfd.reference import HELD_NONE, HELD_UNKNOWN
from batchlfd.scene import SIDES, SideFrame


@dataclass(frozen=True)
class Header:
    """A recording's header line, checked. ``meta`` holds every key the file loader keeps."""

    rate_hz: float
    side: str
    frame: SideFrame
    cube_names: tuple[str, ...]
    edges_m: tuple[float, ...]
    held_known: bool
    meta: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class FrameLine:
    """One frame as sent, in the recorder's world frame: ``hand_pos_m`` (3,), ``held`` a cube
    index, HELD_NONE or HELD_UNKNOWN, ``cube_pos_m`` (cube_count, 3), ``cube_quat_xyzw``
    (cube_count, 4) normalised."""

    t_s: float
    hand_pos_m: np.ndarray
    closed: bool
    held: int
    cube_pos_m: np.ndarray
    cube_quat_xyzw: np.ndarray


def parse_header(label: str, lineno: int, text: str) -> Header:
    """Check a header line; raises RecordingError ``LABEL:LINE: FIELD: problem``."""
    header = _parse_json(label, lineno, text)
    h = _Line(label, lineno)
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
    return Header(
        rate_hz=rate,
        side=side,
        frame=frame,
        cube_names=tuple(names),
        edges_m=tuple(edges),
        held_known=bool(header.get("held_known", False)),
        meta={k: v for k, v in header.items() if k not in ("cubes", "frame", "units")},
    )


def parse_frame(
    header: Header, label: str, lineno: int, text: str, last_t_s: float = -math.inf
) -> FrameLine:
    """Check a frame line against its header and the previous frame's time."""
    names = header.cube_names
    index = {n: i for i, n in enumerate(names)}
    obj = _parse_json(label, lineno, text)
    ln = _Line(label, lineno)
    if not isinstance(obj, dict):
        raise ln.fail("frame", "expected a JSON object")
    tf = ln.number(obj, "t", "t")
    if tf <= last_t_s:
        raise ln.fail("t", f"time does not increase ({tf} after {last_t_s})")
    hobj = ln.get(obj, "hand", "hand")
    hand = ln.vector(hobj, "pos", "hand.pos", 3)
    cl = ln.get(hobj, "closed", "hand.closed")
    if not isinstance(cl, bool):
        raise ln.fail("hand.closed", f"expected true or false, got {cl!r}")
    holds = hobj.get("holds")
    if holds is None:
        held = HELD_NONE if header.held_known else HELD_UNKNOWN
    elif holds not in index:
        raise ln.fail("hand.holds", f"unknown cube {holds!r} (known: {', '.join(names)})")
    else:
        held = index[holds]
    cobj = ln.get(obj, "cubes", "cubes")
    if not isinstance(cobj, dict):
        raise ln.fail("cubes", "expected an object of cube poses")
    for cname in cobj:
        if cname not in index:
            raise ln.fail(f"cubes.{cname}", f"unknown cube (known: {', '.join(names)})")
    pos = np.empty((len(names), 3))
    quat = np.empty((len(names), 4))
    for cname, i in index.items():
        pose = ln.get(cobj, cname, f"cubes.{cname}")
        pos[i] = ln.vector(pose, "pos", f"cubes.{cname}.pos", 3)
        q = ln.vector(pose, "quat", f"cubes.{cname}.quat", 4)
        norm = math.sqrt(sum(v * v for v in q))
        if abs(norm - 1.0) > 1e-3:
            raise ln.fail(f"cubes.{cname}.quat", f"not a unit quaternion (norm {norm:.4f})")
        quat[i] = [v / norm for v in q]
    return FrameLine(tf, np.array(hand), cl, held, pos, quat)


def demonstration_of(header: Header, frames: Sequence[FrameLine], path: str) -> Demonstration:
    """The recording of ``header`` and ``frames`` (at least one), in the side frame."""
    if not frames:
        raise RecordingError(f"{path}: no frames after the header")
    frame = header.frame
    return Demonstration(
        path=path,
        rate_hz=header.rate_hz,
        side=header.side,
        frame=frame,
        cube_names=header.cube_names,
        edges_m=np.array(header.edges_m),
        t_s=np.array([f.t_s for f in frames]),
        hand_pos_m=frame.to_side(np.array([f.hand_pos_m for f in frames])),
        hand_closed=np.array([f.closed for f in frames], bool),
        held=np.array([f.held for f in frames], np.int32),
        cube_pos_m=frame.to_side(np.array([f.cube_pos_m for f in frames])),
        cube_quat_xyzw=frame.quat_to_side(np.array([f.cube_quat_xyzw for f in frames])),
        meta=dict(header.meta),
    )


def header_of(demo: Demonstration) -> dict[str, Any]:
    """The header line :func:`batchlfd.recording.save_demonstration` writes for ``demo``."""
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
