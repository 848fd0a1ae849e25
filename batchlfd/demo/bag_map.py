"""ROS 2 bags: the map that says which topic or tf frame is the hand and each cube (a TOML
file, :data:`DEFAULT_MAP_TOML`), the errors of bag import and export, and what an import
returns. See :mod:`batchlfd.demo.bag_import` and :mod:`batchlfd.demo.bag_export`."""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from batchlfd.demo.lines import Header
from batchlfd.demo.recording import Demonstration
from batchlfd.errors import RecordingError
from batchlfd.scenario import TomlReader
from batchlfd.scene import SIDES, SideFrame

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


class _MapReader(TomlReader):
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


