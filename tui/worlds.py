"""Which rollouts failed, and why? The worlds of a results file as rows the Rollouts screen
filters, sorts and shows in columns. No widgets here.

A row keeps its world's JSON (``raw``): a new per-world field becomes a column by adding an
entry to ``COLUMNS`` (and, if wanted, to ``SORTS`` or ``filters``), nothing else.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cached_property

from batchlfd.execute.explain import Cause, explain
from batchlfd.report import event_line

MODE_SHORT = {"open-loop": "OL", "error-handling": "EH"}


@dataclass(frozen=True)
class WorldRow:
    """One rollout: its goal and mode, and the fields of its ``per_world`` entry."""

    goal: str
    mode: str
    order: int  # position in the file: the "file order" sort and a stable tie-break
    raw: dict = field(compare=False)

    @property
    def world(self):
        return self.raw.get("world")

    @property
    def outcome(self) -> str:
        return str(self.raw.get("outcome", "?"))

    @property
    def replans(self) -> int:
        return _count(self.raw.get("replans"))

    @property
    def actions(self) -> int:
        return _count(self.raw.get("actions"))

    @property
    def events(self) -> list[dict]:
        return self.raw.get("events", [])

    @property
    def failed(self) -> bool:
        return self.outcome != "success"

    @property
    def failed_checks(self) -> list[dict]:
        return [e for e in self.events if e.get("kind") == "check" and e.get("ok") is False]

    @property
    def summary(self) -> dict | None:
        """What the file keeps of a world whose events it did not keep (``--events failed``
        keeps only the failed worlds' events), or None."""
        s = self.raw.get("summary")
        return s if isinstance(s, dict) and "events" not in self.raw else None

    @property
    def failed_check_count(self) -> int:
        """Failed checks: counted from the events, or read from the summary."""
        if self.summary is not None:
            return _count(self.summary.get("failed_checks"))
        return len(self.failed_checks)

    @cached_property
    def cause(self) -> Cause:
        """Why it failed (the file's ``cause``, else read from its events)."""
        c = self.raw.get("cause")
        if isinstance(c, dict) and isinstance(c.get("kind"), str) and isinstance(c.get("text"), str):
            return Cause(c["kind"], c["text"])
        return explain(self.raw)

    @cached_property
    def perturbations(self) -> set[str]:
        """The kinds of perturbation that fired (from its events, else its summary)."""
        kinds = {str(e.get("perturbation")) for e in self.events if e.get("kind") == "perturbation"}
        summary = self.raw.get("summary")
        if isinstance(summary, dict) and isinstance(summary.get("perturbations"), dict):
            kinds |= {str(k) for k in summary["perturbations"]}
        return kinds

    @property
    def stop(self) -> dict | None:
        stops = [e for e in self.events if e.get("kind") == "stop"]
        return stops[-1] if stops else None


def _count(value) -> int:
    return value if isinstance(value, int) and not isinstance(value, bool) else 0


def world_rows(results: dict) -> list[WorldRow]:
    """Every world of every goal and mode, in the file's order."""
    rows = []
    for goal, modes in results["goals"].items():
        for mode, m in modes.items():
            for w in m.get("per_world", []):
                rows.append(WorldRow(goal, mode, len(rows), w))
    return rows


def why(row: WorldRow) -> str:
    """The first failed check, else the stop with its reason, in one line."""
    if row.failed_checks:
        ev = row.failed_checks[0]
        failed = "; ".join(ev.get("failed", [])) or "failed"
        return f"✗ {ev['check']}-check {ev['action']}: {failed}"
    stop = row.stop
    if stop is not None:
        return event_line(stop)
    return f"stop  {row.outcome} (no stop event)"


# Columns of the world list: header -> the cell of a row.
COLUMNS: dict[str, Callable[[WorldRow], str]] = {
    "world": lambda r: f"{r.goal} {MODE_SHORT.get(r.mode, r.mode)} {r.world}",
    "outcome": lambda r: r.outcome,
    "replans": lambda r: str(r.replans),
    "✗": lambda r: str(r.failed_check_count) if r.failed_check_count else "",
}

# Orders of the world list: name -> sort key (ascending; ties keep the file's order).
SORTS: dict[str, Callable[[WorldRow], object]] = {
    "file order": lambda r: r.order,
    "replans ↓": lambda r: -r.replans,
    "failed checks ↓": lambda r: -r.failed_check_count,
    "outcome": lambda r: (not r.failed, r.outcome),
    "actions ↓": lambda r: -r.actions,
    "cause": lambda r: (not r.failed, r.cause.kind),
}


def filters(rows: list[WorldRow]) -> dict[str, Callable[[WorldRow], bool]]:
    """The filters that fit these rows: name -> keep the row. One per failed outcome
    present, per failure cause (`batchlfd.execute.explain`), per perturbation kind that
    fired, then checks and replans."""
    out: dict[str, Callable[[WorldRow], bool]] = {
        "all": lambda r: True,
        "failed": lambda r: r.failed,
    }
    for outcome in sorted({r.outcome for r in rows if r.failed}):
        out[f"outcome {outcome}"] = lambda r, o=outcome: r.outcome == o
    for cause in sorted({r.cause.kind for r in rows if r.failed}):
        out[f"cause {cause}"] = lambda r, c=cause: r.failed and r.cause.kind == c
    for kind in sorted(set().union(*(r.perturbations for r in rows))):
        out[f"perturbation {kind}"] = lambda r, k=kind: k in r.perturbations
    out["failed checks"] = lambda r: r.failed_check_count > 0
    out["replanned"] = lambda r: r.replans > 0
    out["success"] = lambda r: not r.failed
    return out


def select(rows: list[WorldRow], keep: Callable[[WorldRow], bool],
           key: Callable[[WorldRow], object]) -> list[WorldRow]:  # fmt: skip
    return sorted((r for r in rows if keep(r)), key=lambda r: (key(r), r.order))
