"""What each line of a recording must hold (:mod:`batchlfd.demo.recording`): the header and
the frames, each checked, with errors ``PATH:LINE: FIELD: problem``."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from batchlfd.errors import RecordingError
from batchlfd.files import refuse_special
from batchlfd.reference import HELD_NONE, HELD_UNKNOWN
from batchlfd.scene import SIDES, SideFrame
from batchlfd.symbols import cube_name_problem
from batchlfd.values import finite as _finite
from batchlfd.values import shown as _shown

if TYPE_CHECKING:
    from batchlfd.demo.recording import Demonstration

FORMAT = "batchlfd-demo"
VERSION = 1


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
            raise self.fail(full, f"expected a number, got {_shown(v)}")
        if not _finite(v):
            raise self.fail(full, f"not a finite number ({_shown(v)})")
        return float(v)

    def vector(self, obj: dict, key: str, full: str, n: int) -> list[float]:
        v = self.get(obj, key, full)
        if not isinstance(v, list) or len(v) != n:
            raise self.fail(full, f"expected {n} numbers, got {_shown(v)}")
        for x in v:
            if isinstance(x, bool) or not isinstance(x, int | float):
                raise self.fail(full, f"expected {n} numbers, got {_shown(v)}")
            if not _finite(x):
                raise self.fail(full, f"not finite numbers ({_shown(v)})")
        return [float(x) for x in v]

    def boolean(self, obj: dict, key: str, full: str, default: bool | None = None) -> bool:
        if default is not None and key not in obj:
            return default
        v = self.get(obj, key, full)
        if not isinstance(v, bool):
            raise self.fail(full, f"expected true or false, got {_shown(v)}")
        return v


def _parse_json(path: str, lineno: int, text: str) -> Any:
    try:
        # NaN/Infinity are accepted by the parser so the field check below can name them.
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise RecordingError(
            f"{path}:{lineno}: not valid JSON ({exc.msg} at column {exc.colno})"
        ) from None
    except RecursionError:
        raise RecordingError(f"{path}:{lineno}: nested too deeply to be a frame") from None
    except ValueError as exc:  # an integer of more than 4,300 digits
        raise RecordingError(f"{path}:{lineno}: not valid JSON ({str(exc).split('(')[0].strip()})") from None


def read_lines(path: str) -> list[tuple[int, str]]:
    """The non-empty lines of a recording with their numbers, split on newlines only (a
    U+2028 inside a JSON string is not a line break). Raises RecordingError for a file that
    cannot be read, is not a regular file (a FIFO would block until something writes to
    it, a device would never end) or is not UTF-8 text."""
    refuse_special(path, RecordingError)
    try:
        data = Path(path).read_bytes()
    except IsADirectoryError:
        raise RecordingError(f"{path}: is a directory, not a recording") from None
    except OSError as exc:
        raise RecordingError(f"{path}: cannot read ({exc.strerror})") from None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise RecordingError(f"{path}: not UTF-8 text (byte {exc.start}; a recording is "
                             "UTF-8 JSON Lines)") from None  # fmt: skip
    if "\x00" in text:
        raise RecordingError(f"{path}: binary data (a NUL byte), not JSON Lines")
    return [(i + 1, ln.rstrip("\r")) for i, ln in enumerate(text.split("\n")) if ln.strip()]


def _known(names) -> str:
    shown = ", ".join(names[:8])
    return shown + (f" and {len(names) - 8} more" if len(names) > 8 else "")


@dataclass(frozen=True)
class Header:
    """A checked header line. ``meta`` holds the keys kept in ``Demonstration.meta``."""

    rate_hz: float
    side: str
    frame: SideFrame
    cube_names: tuple[str, ...]
    edges_m: tuple[float, ...]
    held_known: bool
    meta: dict[str, Any] = field(default_factory=dict)

    @property
    def index(self) -> dict[str, int]:
        return {n: i for i, n in enumerate(self.cube_names)}

    @classmethod
    def of(cls, demo: Demonstration) -> Header:
        return cls(demo.rate_hz, demo.side, demo.frame, demo.cube_names,
                   tuple(float(e) for e in demo.edges_m),
                   bool((demo.held != HELD_UNKNOWN).all()), dict(demo.meta))  # fmt: skip


@dataclass(frozen=True)
class RawFrame:
    """A checked frame line, in the recorder's world frame as sent: ``hand_pos_m`` (3,),
    ``held`` a cube index, HELD_NONE or HELD_UNKNOWN, ``cube_pos_m`` (cube_count, 3),
    ``cube_quat_xyzw`` (cube_count, 4) normalised."""

    t_s: float
    hand_pos_m: np.ndarray
    closed: bool
    held: int
    cube_pos_m: np.ndarray
    cube_quat_xyzw: np.ndarray


def parse_header(path: str, lineno: int, text: str) -> Header:
    """Check a header line; raises RecordingError ``PATH:LINE: FIELD: problem``."""
    header = _parse_json(path, lineno, text)
    h = _Line(path, lineno)
    if not isinstance(header, dict):
        raise h.fail("header", "expected a JSON object")
    if header.get("format") != FORMAT:
        raise h.fail("format", f"expected {FORMAT!r}, got {_shown(header.get('format'))}")
    version = header.get("version")
    if isinstance(version, bool) or version != VERSION:
        raise h.fail("version", f"unsupported version {_shown(version)} (expected {VERSION})")
    units = h.get(header, "units", "units")
    if not isinstance(units, dict) or units.get("length") != "m" or units.get("time") != "s":
        raise h.fail("units", f'expected {{"length": "m", "time": "s"}}, got {_shown(units)}')
    rate = h.number(header, "rate_hz", "rate_hz")
    if rate <= 0:
        raise h.fail("rate_hz", f"must be positive, got {rate}")
    side = h.get(header, "side", "side")
    if not isinstance(side, str) or side not in SIDES:
        raise h.fail("side", f"expected one of {', '.join(SIDES)}, got {_shown(side)}")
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
    seen: set[str] = set()
    for k, c in enumerate(cubes):
        name = h.get(c, "name", f"cubes[{k}].name")
        problem = cube_name_problem(name)
        if problem:
            raise h.fail(f"cubes[{k}].name", problem)
        if name.lower() in seen:
            raise h.fail(f"cubes[{k}].name", f"duplicate cube {name!r} (names ignore case in PDDL)")
        seen.add(name.lower())
        edge = h.number(c, "edge_m", f"cubes[{k}].edge_m")
        if edge <= 0:
            raise h.fail(f"cubes[{k}].edge_m", f"must be positive, got {edge}")
        names.append(name)
        edges.append(edge)
    if "start_unix_s" in header:  # when the recording's time 0 was, if the recorder knew it
        start = h.number(header, "start_unix_s", "start_unix_s")
        if start < 0:
            raise h.fail("start_unix_s", f"must not be negative, got {start}")
    return Header(
        rate_hz=rate,
        side=side,
        frame=frame,
        cube_names=tuple(names),
        edges_m=tuple(edges),
        held_known=h.boolean(header, "held_known", "held_known", default=False),
        meta={k: v for k, v in header.items() if k not in ("cubes", "frame", "units")},
    )


def parse_frame(
    header: Header,
    path: str,
    lineno: int,
    text: str,
    last_t_s: float = -math.inf,
    index: dict[str, int] | None = None,
) -> RawFrame:
    """Check a frame line after ``header`` and a frame at ``last_t_s``; ``index`` (cube name
    -> column) may be passed to save rebuilding it for every line."""
    index = header.index if index is None else index
    names = header.cube_names
    obj = _parse_json(path, lineno, text)
    ln = _Line(path, lineno)
    if not isinstance(obj, dict):
        raise ln.fail("frame", "expected a JSON object")
    t = ln.number(obj, "t", "t")
    if t <= last_t_s:
        raise ln.fail("t", f"time does not increase ({t} after {last_t_s})")
    hobj = ln.get(obj, "hand", "hand")
    hand = ln.vector(hobj, "pos", "hand.pos", 3)
    closed = ln.get(hobj, "closed", "hand.closed")
    if not isinstance(closed, bool):
        raise ln.fail("hand.closed", f"expected true or false, got {_shown(closed)}")
    holds = hobj.get("holds")
    if holds is None:
        held = HELD_NONE if header.held_known else HELD_UNKNOWN
    elif not isinstance(holds, str) or holds not in index:
        raise ln.fail("hand.holds", f"unknown cube {_shown(holds)} (known: {_known(names)})")
    else:
        held = index[holds]
    cobj = ln.get(obj, "cubes", "cubes")
    if not isinstance(cobj, dict):
        raise ln.fail("cubes", "expected an object of cube poses")
    for cname in cobj:
        if cname not in index:
            raise ln.fail(f"cubes.{cname}", f"unknown cube (known: {_known(names)})")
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
    return RawFrame(t, np.array(hand), closed, held, pos, quat)
