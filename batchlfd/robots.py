"""Robot tables: the short TOML file that names a robot's description (URDF or MJCF) and
says what the skills need that a description does not (hand, TCP, fingers, the joints that
turn the base and the flange, the links that bound the reach, the drives' gains).

Shipped robots live under ``scenarios/robots/<name>/robot.toml``; ``docs/robots.md`` says how
to write one. Building the robot from its description is `batchlfd.execute.sim.robot`.
"""

import math
import os
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

from batchlfd.errors import RobotError
from batchlfd.files import read_toml_file

DEFAULT_ROBOT = "a0509"
DESCRIPTION_SUFFIXES = (".urdf", ".xml", ".mjcf")


@dataclass(frozen=True)
class RobotSpec:
    """A robot table, its paths resolved. Names are the description's link and joint names."""

    name: str
    model: str
    path: str  # the robot table
    description: str  # the URDF or MJCF file
    hand: str
    tcp_m: tuple[float, float, float]
    fingers: tuple[str, str]
    yaw_joint: str
    flange_joint: str
    shoulder: str
    elbow: str
    wrist: str
    home_seed_q: tuple[float, ...]
    stiffness: tuple[float, ...]
    damping: tuple[float, ...]
    finger_stiffness: float
    finger_damping: float
    armature: float | None
    finger_armature: float | None
    finger_friction: tuple[float, float] | None  # sliding, torsional; None: the description's
    carry_xy_m: tuple[float, float] | None  # where Pick leaves a cube; None: SimConfig's
    finger_solref: tuple[float, float] | None  # MuJoCo contact time constant, damping ratio


# --- the robot table ------------------------------------------------------------------------


def shipped_robots() -> list[str]:
    root = resources.files("batchlfd.scenarios").joinpath("robots")
    return sorted(p.name for p in root.iterdir() if p.joinpath("robot.toml").is_file())


def robot_table_path(name_or_path: str | Path) -> Path:
    """A robot table as given, or the shipped one of that name (``panda`` ->
    scenarios/robots/panda/robot.toml). A directory stands for its robot.toml."""
    p = Path(name_or_path)
    if p.suffix.lower() in DESCRIPTION_SUFFIXES:
        raise RobotError(
            f"{p}: a robot description alone does not say which links are the hand and "
            "fingers; write a robot table (robot.toml) that names it (docs/robots.md)"
        )
    if p.is_dir():
        return p / "robot.toml"
    if p.suffix == ".toml" or p.exists() or os.sep in str(name_or_path):
        return p
    shipped = resources.files("batchlfd.scenarios").joinpath("robots", str(name_or_path))
    return Path(str(shipped)) / "robot.toml"


class _Reader:
    """Typed access to the robot table; errors name the file and the key."""

    def __init__(self, path: Path, table: dict) -> None:
        self.path, self.t = path, table

    def fail(self, key: str, problem: str) -> RobotError:
        return RobotError(f"{self.path}: robot.{key}: {problem}")

    def string(self, key: str, default: str | None = None) -> str:
        v = self.t.get(key, default)
        if not isinstance(v, str) or not v:
            raise self.fail(key, "missing" if v is None else f"expected a name, got {v!r}")
        return v

    def numbers(self, key: str, n: int | None = None, default=None) -> tuple[float, ...] | None:
        v = self.t.get(key, default)
        if v is None:
            return None
        ok = isinstance(v, list) and (n is None or len(v) == n) and len(v) > 0
        ok = ok and all(isinstance(x, int | float) and not isinstance(x, bool) for x in v)
        if not ok or not all(math.isfinite(x) for x in v):
            want = f"{n} numbers" if n else "a list of numbers"
            raise self.fail(key, f"expected {want}, got {v!r}")
        return tuple(float(x) for x in v)

    def number(self, key: str, default: float | None = None) -> float | None:
        v = self.t.get(key, default)
        if v is None:
            return None
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or v < 0:
            raise self.fail(key, f"expected a non-negative number, got {v!r}")
        return float(v)


_KEYS = ("name", "model", "description", "hand", "tcp_m", "fingers", "yaw_joint",
         "flange_joint", "shoulder", "elbow", "wrist", "home_seed_q", "stiffness", "damping",
         "finger_stiffness", "finger_damping", "armature", "finger_armature",
         "finger_friction", "carry_xy_m", "finger_solref")  # fmt: skip


def load_robot(name_or_path: str | Path = DEFAULT_ROBOT) -> RobotSpec:
    """The robot table of a shipped robot's name or of a file; RobotError (one line naming the
    file and key) when it is missing or malformed or its description cannot be found."""
    path = robot_table_path(name_or_path)
    if not path.exists():
        raise RobotError(
            f"{name_or_path}: no such robot (shipped: {', '.join(shipped_robots())}; "
            "or the path of a robot.toml)"
        )
    data = read_toml_file(path, RobotError, "a robot table")
    table = data.get("robot")
    if not isinstance(table, dict):
        raise RobotError(f"{path}: robot: missing (the robot table is a [robot] table)")
    extra = sorted(set(table) - set(_KEYS))
    if extra:
        raise RobotError(f"{path}: robot.{extra[0]}: unknown key (expected {', '.join(_KEYS)})")
    r = _Reader(path, table)
    fingers = table.get("fingers")
    if not (isinstance(fingers, list) and len(fingers) == 2 and all(
            isinstance(f, str) and f for f in fingers)):  # fmt: skip
        raise r.fail(
            "fingers", f"expected the names of the gripper's two finger joints, got {fingers!r}"
        )
    stiffness = r.numbers("stiffness")
    damping = r.numbers("damping", len(stiffness) if stiffness else None)
    if stiffness is None or damping is None:
        raise r.fail("stiffness" if stiffness is None else "damping", "missing")
    seed = r.numbers("home_seed_q", len(stiffness), default=[0.0] * len(stiffness))
    friction = r.numbers("finger_friction", 2)
    spec = RobotSpec(
        name=r.string("name"),
        model=r.string("model", default=r.string("name")),
        path=str(path),
        description=resolve_asset(r.string("description"), path.parent, path, "robot.description"),
        hand=r.string("hand"),
        tcp_m=r.numbers("tcp_m", 3),  # type: ignore[arg-type]
        fingers=(fingers[0], fingers[1]),
        yaw_joint=r.string("yaw_joint"),
        flange_joint=r.string("flange_joint"),
        shoulder=r.string("shoulder"),
        elbow=r.string("elbow"),
        wrist=r.string("wrist"),
        home_seed_q=seed,  # type: ignore[arg-type]
        stiffness=stiffness,
        damping=damping,
        finger_stiffness=r.number("finger_stiffness"),  # type: ignore[arg-type]
        finger_damping=r.number("finger_damping"),  # type: ignore[arg-type]
        armature=r.number("armature"),
        finger_armature=r.number("finger_armature"),
        finger_friction=friction,  # type: ignore[arg-type]
        carry_xy_m=r.numbers("carry_xy_m", 2),  # type: ignore[arg-type]
        finger_solref=r.numbers("finger_solref", 2),  # type: ignore[arg-type]
    )
    if spec.tcp_m is None:
        raise r.fail("tcp_m", "missing")
    if spec.finger_stiffness is None or spec.finger_damping is None:
        raise r.fail("finger_stiffness" if spec.finger_stiffness is None else "finger_damping",
                     "missing")  # fmt: skip
    if math.hypot(*spec.tcp_m) < 1e-3:
        raise r.fail("tcp_m", "the TCP must lie away from the hand link's origin (it sets tool z)")
    return spec


def _package_roots() -> list[Path]:
    """Where ``package://NAME/...`` is looked up: ROS_PACKAGE_PATH, then the share folders of
    installed description packages (example-robot-data installs under cmeel.prefix/share)."""
    roots = [Path(p) for p in os.environ.get("ROS_PACKAGE_PATH", "").split(os.pathsep) if p]
    try:
        import importlib.util

        import cmeel  # noqa: F401  (example-robot-data's installer)

        spec = importlib.util.find_spec("cmeel")
        if spec and spec.origin:
            roots.append(Path(spec.origin).parent.parent / "cmeel.prefix" / "share")
    except ImportError:
        pass
    return roots


def resolve_asset(uri: str, base: Path, file: Path, key: str) -> str:
    """An absolute path for a description or mesh reference: ``package://``, ``file://``,
    absolute, or relative to `base`. RobotError naming `file` and `key` if it is not there."""
    if uri.startswith("package://"):
        rel = uri[len("package://") :]
        for root in _package_roots():
            if (root / rel).exists():
                return str((root / rel).resolve())
        pkg = rel.split("/", 1)[0]
        hint = " (pip install example-robot-data)" if pkg == "example-robot-data" else ""
        raise RobotError(f"{file}: {key}: package '{pkg}' of {uri} is not installed{hint}")
    p = Path(uri[len("file://") :] if uri.startswith("file://") else uri)
    p = p if p.is_absolute() else base / p
    if not p.is_file():
        raise RobotError(f"{file}: {key}: {p} does not exist")
    return str(p.resolve())
