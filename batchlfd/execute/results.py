"""Is this a statistics results file (``batchlfd stats --out``)? Read and checked once for
the Rollouts screen, ``batchlfd tui --results`` and ``batchlfd chart``. No widgets here.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from batchlfd.errors import BatchLfdError
from batchlfd.files import read_json_file


class ResultsError(BatchLfdError, ValueError):
    """A results file that cannot be read or is not a stats results JSON."""


# Field types of the results schema (docs/results.md). A type name: "str", "int" (a whole
# number, not a bool), "num" (int or float, finite), "bool", "dict", "list", "strs" (a list of
# strings), "nums" (a list of numbers), "counts" (an object of whole numbers), "times" (an
# object of numbers).
# The fields each event kind needs, and those it may have; all are checked for their type.
EVENT_FIELDS: dict[str, dict[str, str]] = {
    "plan": {"status": "str", "plan": "strs"},
    "check": {"check": "str", "action": "str", "ok": "bool"},
    "action": {"action": "str"},
    "perturbation": {"perturbation": "str", "cube": "str"},
    "stop": {"outcome": "str"},
}
EVENT_OPTIONAL: dict[str, dict[str, str]] = {
    "plan": {"cached": "bool", "reason": "str", "state": "strs"},
    "check": {"failed": "strs", "looks": "int", "first_look_failed": "strs"},
    "action": {"status": "str", "steps": "int"},
    "perturbation": {"action": "str", "magnitude_m": "num", "offset_m": "nums", "from": "nums",
                     "to": "nums", "wrong": "strs"},
    "stop": {"reason": "str", "goal_met": "int", "goal_held": "strs", "goal_unmet": "strs",
             "seen": "strs", "seen_kinds": "strs", "replans": "int", "poses": "dict",
             "held": "str"},
}  # fmt: skip
MODE_FIELDS = {
    "mode": "str", "worlds": "int", "successes": "int", "wilson95": "nums",
    "mean_replans": "num", "planner_calls": "int", "cache_hits": "int", "failures": "counts",
    "causes": "counts", "wall_s": "num", "slots": "int", "world_steps": "int", "busy_fraction": "num",
    "world_steps_per_s": "num", "rollouts_per_min": "num", "timing_s": "times", "tail_batches": "list",
    "events_kept": "str", "per_world": "list",
}  # fmt: skip
WORLD_FIELDS = {
    "world": "int", "outcome": "str", "replans": "int", "actions": "int", "steps": "int",
    "events": "list", "summary": "dict", "cause": "dict", "replay": "str",
}  # fmt: skip
SUMMARY_FIELDS = {"events": "int", "perturbations": "counts", "failed_checks": "int", "plans": "int"}
TOP_FIELDS = {
    "scenario": "str", "worlds": "int", "batch": "int", "perturb": "str", "seed": "int",
    "device": "str", "max_replans": "int", "replan_budget": "str", "start_jitter_m": "num", "dt_ms": "num",
    "interrupted": "bool", "unfinished_goals": "strs", "deterministic": "bool", "robot": "dict",
}  # fmt: skip
ROBOT_FIELDS = {"name": "str", "model": "str", "table": "str", "description": "str"}
TYPE_WORDS = {
    "str": "a string", "int": "a whole number", "num": "a number", "bool": "true or false",
    "dict": "an object", "list": "a list", "strs": "a list of strings", "nums": "a list of numbers",
    "counts": "an object of whole numbers", "times": "an object of numbers",
}  # fmt: skip


def _is(value, kind: str) -> bool:
    def num(v) -> bool:
        return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)

    def whole(v) -> bool:
        return isinstance(v, int) and not isinstance(v, bool)

    return {
        "str": lambda v: isinstance(v, str),
        "int": whole,
        "num": num,
        "bool": lambda v: isinstance(v, bool),
        "dict": lambda v: isinstance(v, dict),
        "list": lambda v: isinstance(v, list),
        "strs": lambda v: isinstance(v, list) and all(isinstance(x, str) for x in v),
        "nums": lambda v: isinstance(v, list) and all(num(x) for x in v),
        "counts": lambda v: isinstance(v, dict) and all(whole(x) for x in v.values()),
        "times": lambda v: isinstance(v, dict) and all(num(x) for x in v.values()),
    }[kind](value)


def _check_fields(path: Path, where: str, data: dict, fields: dict[str, str],
                  required: tuple[str, ...] = ()) -> None:  # fmt: skip
    """Each of `fields` that `data` has is of its type; those in `required` are there."""
    for name, kind in fields.items():
        if name not in data:
            if name in required:
                raise ResultsError(f"{path}: {where}.{name}: missing ({TYPE_WORDS[kind]})")
            continue
        if not _is(data[name], kind):
            raise ResultsError(f"{path}: {where}.{name}: expected {TYPE_WORDS[kind]}, "
                               f"got {_shown(data[name])}")  # fmt: skip


def _shown(value) -> str:
    text = json.dumps(value) if not isinstance(value, float) or math.isfinite(value) else str(value)
    return text if len(text) <= 40 else text[:37] + "..."


def load_results(path: str | Path) -> dict:
    """Read and check a ``stats --out`` file field by field against its schema
    (docs/results.md): every goal and mode with a success rate in [0, 1] and its interval and
    counts consistent, every per-world entry and event with its fields of their types, so
    that no screen meets a field it cannot show. Raises ResultsError naming the file and the
    first bad field."""
    path = Path(path)
    data = read_json_file(path, ResultsError, "a results file")
    goals = data.get("goals") if isinstance(data, dict) else None
    if not isinstance(goals, dict) or not goals:
        raise ResultsError(
            f'{path}: expected {{"goals": {{goal: {{"open-loop": ..., "error-handling": ...}}}}}}'
        )
    _check_fields(path, "results", data, TOP_FIELDS)
    if "robot" in data:
        _check_fields(path, "robot", data["robot"], ROBOT_FIELDS, required=("name",))
    for goal, modes in goals.items():
        if not isinstance(modes, dict) or not modes:
            raise ResultsError(f"{path}: goals.{goal}: expected an object of modes")
        for mode, m in modes.items():
            key = f"goals.{goal}.{mode}"
            rate = m.get("success_rate") if isinstance(m, dict) else None
            if isinstance(rate, bool) or not isinstance(rate, int | float):
                raise ResultsError(f"{path}: {key}: missing success_rate")
            if not 0.0 <= rate <= 1.0:
                raise ResultsError(f"{path}: {key}.success_rate: {rate} is not a fraction in [0, 1]")
            _check_mode(path, key, m)
            _check_worlds(path, key, m.get("per_world", []))
    return data


def _check_mode(path: Path, key: str, m: dict) -> None:
    _check_fields(path, key, m, MODE_FIELDS)
    ci = m.get("wilson95")
    if ci is not None and not (len(ci) == 2 and 0.0 <= ci[0] <= ci[1] <= 1.0):
        raise ResultsError(f"{path}: {key}.wilson95: expected [low, high] in [0, 1], got {_shown(ci)}")
    n, k = m.get("worlds"), m.get("successes")
    if n is not None and n < 0:
        raise ResultsError(f"{path}: {key}.worlds: {n} is negative")
    if k is not None and not (0 <= k <= (n if n is not None else k)):
        raise ResultsError(f"{path}: {key}.successes: {k} is not between 0 and the {n} worlds")
    for name in ("failures", "causes"):
        if any(v < 0 for v in m.get(name, {}).values()):
            raise ResultsError(f"{path}: {key}.{name}: counts must not be negative")


def _check_worlds(path: Path, key: str, worlds) -> None:
    if not isinstance(worlds, list):
        raise ResultsError(f"{path}: {key}.per_world: expected a list")
    for i, w in enumerate(worlds):
        at = f"{key}.per_world[{i}]"
        if not isinstance(w, dict):
            raise ResultsError(f"{path}: {at}: expected an object")
        _check_fields(path, at, w, WORLD_FIELDS, required=("outcome",))
        for name in ("replans", "actions", "steps"):
            if w.get(name, 0) < 0:
                raise ResultsError(f"{path}: {at}.{name}: {w[name]} is negative")
        if "summary" in w:
            _check_fields(path, f"{at}.summary", w["summary"], SUMMARY_FIELDS)
        if "cause" in w:
            _check_fields(path, f"{at}.cause", w["cause"], {"kind": "str", "text": "str"},
                          required=("kind", "text"))  # fmt: skip
        for j, ev in enumerate(w.get("events", [])):
            ev_at = f"{at}.events[{j}]"
            kind = ev.get("kind") if isinstance(ev, dict) else None
            if kind not in EVENT_FIELDS:
                raise ResultsError(f"{path}: {ev_at}.kind: expected one of {', '.join(EVENT_FIELDS)}")
            _check_fields(path, ev_at, ev, EVENT_FIELDS[kind], required=tuple(EVENT_FIELDS[kind]))
            _check_fields(path, ev_at, ev, {**EVENT_OPTIONAL[kind], "t_s": "num"})
            for cube, pose in ev.get("poses", {}).items() if kind == "stop" else ():
                if not (_is(pose, "nums") and len(pose) == 7):
                    raise ResultsError(f"{path}: {ev_at}.poses.{cube}: expected [x, y, z, qx, qy, "
                                       f"qz, qw] (7 numbers), got {_shown(pose)}")  # fmt: skip
