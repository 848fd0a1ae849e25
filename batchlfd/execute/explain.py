"""Why did a rollout fail? Its cause, read from its event log alone (no rerun).

The anchor is where the failure shows: the first failed check with error handling, else the
stop. The cause is the perturbation before the anchor that touched what the anchor is about.
For a failed check: the latest observation noise whose wrong atoms include a failed literal
(the check failed on a misperception), else the latest physical perturbation (grasp failure,
drop, placement error, displacement, out of reach) of the checked action, else of a cube the
check names. At the stop (open-loop): the earliest perturbation of an action meant to make
an unmet goal atom, else of a cube the unmet atoms name. Failing those, the latest physical
perturbation, else the latest observation noise. With no perturbation before the anchor, a skill that ended
other than done is the cause, and failing that the stop itself (planner, physics, ...).
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from batchlfd.report import NOISE, perturbation_text

PHYSICAL = ("grasp_failure", "drop", "placement_error", "displace", "out_of_reach")
_ARGS = re.compile(r"\(([^)]*)\)")


@dataclass(frozen=True)
class Cause:
    """``kind``: a perturbation kind, ``skill``, or the outcome when nothing else explains
    it; ``text``: one line from cause to stop."""

    kind: str
    text: str

    def to_json(self) -> dict:
        return {"kind": self.kind, "text": self.text}


def _texts(value) -> list[str]:
    """A list field of an event as texts (a file may hold anything there)."""
    return [str(v) for v in value] if isinstance(value, list) else []


def _names(texts) -> set[str]:
    out: set[str] = set()
    for t in texts:
        for group in _ARGS.findall(str(t)):
            out.update(a.strip() for a in group.split(",") if a.strip())
    return out


def _atom(text: str) -> str:
    """``is_above(a, b)`` of ``is_above(a, b) expected true`` or ``+is_above(a, b)``."""
    return text.split(" expected")[0].lstrip("+-")


def _anchor(events: list[dict]) -> int:
    for i, ev in enumerate(events):
        if ev.get("kind") == "check" and ev.get("ok") is False:
            return i
    stops = [i for i, ev in enumerate(events) if ev.get("kind") == "stop"]
    return stops[-1] if stops else len(events)


def _anchor_text(ev: dict | None) -> str:
    if ev is None:
        return "no stop logged"
    if ev.get("kind") == "check":
        failed = "; ".join(_texts(ev.get("failed"))) or "failed"
        return f"{ev.get('check', '')}-check {ev.get('action', '')} failed: {failed}"
    unmet = _texts(ev.get("goal_unmet"))
    left = f", goal not met: {', '.join(unmet)}" if unmet else ""
    reason = f" ({ev['reason']})" if ev.get("reason") else ""
    return f"stop {ev.get('outcome', '?')}{reason}{left}"


def _args(text: str) -> tuple[str, ...]:
    found = _ARGS.findall(str(text))
    return tuple(a.strip() for a in found[0].split(",") if a.strip()) if found else ()


def _culprit(before: list[dict], anchor: dict | None) -> dict | None:
    perturbations = [e for e in before if e.get("kind") == "perturbation"]
    if not perturbations:
        return None
    physical = [e for e in perturbations if e.get("perturbation") != NOISE]
    if anchor is not None and anchor.get("kind") == "check":
        # The check failed on a misperceived literal, or after its own action went wrong,
        # or after a cube it names was moved: the latest such perturbation.
        atoms = {_atom(t) for t in _texts(anchor.get("failed"))}
        for ev in reversed(perturbations):
            if ev.get("perturbation") == NOISE and atoms & {_atom(t) for t in _texts(ev.get("wrong"))}:
                return ev
        for ev in reversed(physical):
            if ev.get("action") == anchor.get("action"):
                return ev
        cubes = _names(_texts(anchor.get("failed")))
    else:
        # At the stop, the earliest perturbation of an action meant to make an unmet goal
        # atom (stack(a, b) for is_above(a, b)), else of a cube the unmet atoms name.
        unmet = _texts(anchor.get("goal_unmet")) if anchor else []
        wanted = {_args(t) for t in unmet}
        for ev in physical:
            if isinstance(ev.get("action"), str) and _args(ev["action"]) in wanted:
                return ev
        cubes = _names(unmet) | _names(_texts(anchor.get("seen")) if anchor else [])
        for ev in physical:
            if ev.get("cube") in cubes:
                return ev
    for ev in reversed(physical):
        if ev.get("cube") in cubes:
            return ev
    return physical[-1] if physical else perturbations[-1]


def explain(world: dict) -> Cause:
    """The cause of one per-world entry of a results file (see module)."""
    outcome = str(world.get("outcome", "?"))
    events = world.get("events")
    if outcome == "success":
        return Cause("success", "success")
    if not isinstance(events, list) or not events:
        return Cause(outcome, f"stop {outcome} (no events kept)")
    i = _anchor(events)
    anchor = events[i] if i < len(events) else None
    stop = next((e for e in reversed(events) if e.get("kind") == "stop"), None)
    tail = _anchor_text(anchor)
    if anchor is not stop and stop is not None:
        tail += f" -> stop {stop.get('outcome', '?')}"
    culprit = _culprit(events[:i], anchor)
    if culprit is not None:
        kind = str(culprit.get("perturbation", "perturbation"))
        return Cause(kind, f"{perturbation_text(culprit)} -> {tail}")
    for ev in events[:i]:
        if ev.get("kind") == "action" and ev.get("status") not in (None, "done"):
            return Cause(
                "skill", f"{ev['action']} ended {ev['status']} (no perturbation) -> {tail}"
            )
    return Cause(outcome, f"no perturbation logged -> {tail}")


def cause_counts(worlds: list[dict]) -> dict[str, int]:
    """Failed worlds by cause kind."""
    out: dict[str, int] = {}
    for w in worlds:
        if w.get("outcome") != "success":
            kind = explain(w).kind
            out[kind] = out.get(kind, 0) + 1
    return dict(sorted(out.items(), key=lambda kv: (-kv[1], kv[0])))
