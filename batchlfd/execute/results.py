"""Is this a statistics results file (``batchlfd stats --out``)? Read and checked once for
the Rollouts screen, ``batchlfd tui --results`` and ``batchlfd chart``. No widgets here.
"""

from __future__ import annotations

from pathlib import Path

from batchlfd.errors import BatchLfdError
from batchlfd.files import read_json_file


class ResultsError(BatchLfdError, ValueError):
    """A results file that cannot be read or is not a stats results JSON."""


# The fields each event kind needs (README, "Statistics results"), and their JSON types.
EVENT_FIELDS: dict[str, dict[str, type | tuple[type, ...]]] = {
    "plan": {"status": str, "plan": list},
    "check": {"check": str, "action": str, "ok": bool},
    "action": {"action": str},
    "perturbation": {"perturbation": str, "cube": str},
    "stop": {"outcome": str},
}


def load_results(path: str | Path) -> dict:
    """Read and check a ``stats --out`` file: every goal and mode with a success rate in
    [0, 1], every per-world log with the fields the Rollouts tab shows. Raises ResultsError
    naming the file and the first bad field."""
    path = Path(path)
    data = read_json_file(path, ResultsError, "a results file")
    goals = data.get("goals") if isinstance(data, dict) else None
    if not isinstance(goals, dict) or not goals:
        raise ResultsError(
            f'{path}: expected {{"goals": {{goal: {{"open-loop": ..., "error-handling": ...}}}}}}'
        )
    for goal, modes in goals.items():
        if not isinstance(modes, dict):
            raise ResultsError(f"{path}: goals.{goal}: expected an object of modes")
        for mode, m in modes.items():
            key = f"goals.{goal}.{mode}"
            rate = m.get("success_rate") if isinstance(m, dict) else None
            if isinstance(rate, bool) or not isinstance(rate, int | float):
                raise ResultsError(f"{path}: {key}: missing success_rate")
            if not 0.0 <= rate <= 1.0:
                raise ResultsError(f"{path}: {key}.success_rate: {rate} is not a fraction in [0, 1]")
            _check_worlds(path, key, m.get("per_world", []))
    return data


def _check_worlds(path: Path, key: str, worlds) -> None:
    if not isinstance(worlds, list):
        raise ResultsError(f"{path}: {key}.per_world: expected a list")
    for i, w in enumerate(worlds):
        if not isinstance(w, dict):
            raise ResultsError(f"{path}: {key}.per_world[{i}]: expected an object")
        events = w.get("events", [])
        if not isinstance(events, list):
            raise ResultsError(f"{path}: {key}.per_world[{i}].events: expected a list")
        for j, ev in enumerate(events):
            at = f"{key}.per_world[{i}].events[{j}]"
            kind = ev.get("kind") if isinstance(ev, dict) else None
            if kind not in EVENT_FIELDS:
                raise ResultsError(f"{path}: {at}.kind: expected one of {', '.join(EVENT_FIELDS)}")
            for name, want in EVENT_FIELDS[kind].items():
                if not isinstance(ev.get(name), want):
                    raise ResultsError(f"{path}: {at}.{name}: missing or not a {_type_name(want)}")


def _type_name(want) -> str:
    return {str: "string", list: "list", bool: "boolean"}.get(want, "value")
