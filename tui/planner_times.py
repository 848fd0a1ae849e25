"""Is this a planner benchmark (``batchlfd bench planner``)? Its Fig. 7 rows, planning time
against domain size per planner, read and checked for the Plan screen. No widgets here.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from batchlfd.errors import BatchLfdError
from batchlfd.files import read_json_file


class PlannerTimesError(BatchLfdError, ValueError):
    """A file that cannot be read or holds no Fig. 7 rows."""


@dataclass(frozen=True)
class TimeRow:
    """One planner at one domain size: ``actions`` in the domain, mean and std of the time
    to plan (s) over ``runs`` runs, and the last run's status."""

    planner: str
    actions: int
    mean_s: float
    std_s: float
    status: str
    runs: int = 1

    @property
    def solved(self) -> bool:
        return self.status in ("solved", "already-satisfied")


def _number(row: dict, key: str, where: str, path: Path) -> float:
    value = row.get(key)
    if isinstance(value, bool) or not isinstance(value, int | float) or value != value:
        raise PlannerTimesError(f"{path}: {where}.{key}: missing or not a number")
    if value < 0:
        raise PlannerTimesError(f"{path}: {where}.{key}: {value} is negative")
    return float(value)


def planner_times(data, path: Path | str = "<data>") -> list[TimeRow]:
    """The Fig. 7 rows of a benchmark's JSON: ``{"fig7": [row, ...], ...}`` or the list of
    rows alone. Raises PlannerTimesError naming the first bad field."""
    path = Path(path)
    rows = data.get("fig7") if isinstance(data, dict) else data
    if not isinstance(rows, list) or not rows:
        raise PlannerTimesError(
            f'{path}: expected {{"fig7": [{{"planner", "actions", "mean_s", ...}}, ...]}} '
            "(batchlfd bench planner)"
        )
    out = []
    for i, row in enumerate(rows):
        where = f"fig7[{i}]"
        if not isinstance(row, dict):
            raise PlannerTimesError(f"{path}: {where}: expected an object")
        planner = row.get("planner")
        if not isinstance(planner, str) or not planner:
            raise PlannerTimesError(f"{path}: {where}.planner: missing or not a name")
        actions = row.get("actions")
        if isinstance(actions, bool) or not isinstance(actions, int) or actions < 1:
            raise PlannerTimesError(f"{path}: {where}.actions: missing or not a count")
        runs = row.get("runs", 1)
        out.append(TimeRow(
            planner, actions, _number(row, "mean_s", where, path),
            _number(row, "std_s", where, path) if "std_s" in row else 0.0,
            str(row.get("status", "solved")),
            runs if isinstance(runs, int) and not isinstance(runs, bool) else 1,
        ))  # fmt: skip
    return out


def load_planner_times(path: str | Path) -> list[TimeRow]:
    """Read a ``bench planner`` JSON file; raises PlannerTimesError naming the file."""
    path = Path(path)
    data = read_json_file(path, PlannerTimesError, "a bench planner file")
    return planner_times(data, path)
