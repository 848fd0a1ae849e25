"""What happened in one rollout: its events (JSON-ready dicts) and its outcome."""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field

OUTCOMES = (
    "success",
    "unsolvable",
    "replan-budget",
    "physics",
    "planner",
    "goal-not-reached",
    "action-limit",
)


@dataclass
class WorldLog:
    """What happened in one rollout: events (dicts, JSON-ready) and the outcome.

    `clock`, set by the executor while the rollout runs, gives its simulated time (s); each
    event gets it as ``t_s``."""

    world: int
    events: list[dict] = field(default_factory=list)
    outcome: str = ""
    replans: int = 0
    actions: int = 0
    steps: int = 0  # physics steps from the rollout's start to its stop (its world-steps)
    listener: Callable[[int, dict], None] | None = field(default=None, repr=False, compare=False)
    clock: Callable[[], float] | None = field(default=None, repr=False, compare=False)
    replay: str | None = None  # its pose replay's path, relative to the results file

    @property
    def success(self) -> bool:
        return self.outcome == "success"

    def add(self, kind: str, **data) -> dict:
        event = {"kind": kind, **data}
        if self.clock is not None:
            event["t_s"] = round(self.clock(), 3)
        self.events.append(event)
        if self.listener is not None:
            self.listener(self.world, event)
        return event

    def to_json(self, events: bool = True) -> dict:
        """Its entry in a results file: with its events, or (``events=False``) a summary
        of them (counts of perturbations by kind, failed checks, plans)."""
        out = {
            "world": self.world,
            "outcome": self.outcome,
            "replans": self.replans,
            "actions": self.actions,
            "steps": self.steps,
        }
        if self.replay is not None:
            out["replay"] = self.replay
        if events:
            out["events"] = self.events
        else:
            out["summary"] = self.summary()
        return out

    def summary(self) -> dict:
        kinds = Counter(e.get("perturbation") for e in self.events if e["kind"] == "perturbation")
        return {
            "events": len(self.events),
            "perturbations": dict(sorted(kinds.items())),
            "failed_checks": sum(e["kind"] == "check" and not e["ok"] for e in self.events),
            "plans": sum(e["kind"] == "plan" for e in self.events),
        }
