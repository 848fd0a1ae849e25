"""Do two `stats` results files give the same answer? Per goal and mode, how many rollouts
match in outcome, and in outcome, replans, actions, physics steps and events (an event's
`cached` flag left out: whether a state was planned already depends on what ran before it),
and whether the merged statistics (rates, Wilson interval, replans, failures, causes,
world-steps) are equal. Both files must keep every world's events (`stats --events all`).
For the first 10 rollouts that differ it shows where they part: both outcomes, and the first
event that differs in each file (or the count that differs when the events are equal).

    python benchmarks/compare_results.py single.json ray.json

Prints JSON; exits 1 if a rollout or a statistic differs, 2 if the files cannot be compared.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

STATISTICS = ("worlds", "successes", "success_rate", "wilson95", "mean_replans", "failures", "causes", "world_steps")


def rollout(world: dict) -> tuple:
    events = [{k: v for k, v in e.items() if k != "cached"} for e in world["events"]]
    return (world["outcome"], world["replans"], world["actions"], world["steps"], events)


def parting(x: tuple, y: tuple) -> dict:
    """Where two rollouts (as `rollout` gives them) part: their outcomes, and the index and
    the two versions of their first differing event, or the first differing count."""
    out = {"outcome": [x[0], y[0]]}
    ex, ey = x[4], y[4]
    k = next((i for i, (e, f) in enumerate(zip(ex, ey, strict=False)) if e != f), min(len(ex), len(ey)))
    if k < max(len(ex), len(ey)):
        out["event"] = k
        out["events"] = [ex[k] if k < len(ex) else None, ey[k] if k < len(ey) else None]
        return out
    for i, field in enumerate(("replans", "actions", "steps"), start=1):
        if x[i] != y[i]:
            out[field] = [x[i], y[i]]
            break
    return out


def compare(a: dict, b: dict) -> dict:
    runs = [{(g, m) for g, modes in f["goals"].items() for m in modes} for f in (a, b)]
    if runs[0] != runs[1]:
        only = sorted(runs[0] ^ runs[1])
        raise ValueError(f"the files hold different goals and modes ({' '.join(map(' '.join, only))} in one only)")
    if not runs[0]:
        raise ValueError("no goal in either file")
    report = {}
    for goal, modes in a["goals"].items():
        for mode, ra in modes.items():
            rb = b["goals"][goal][mode]
            wa = {w["world"]: w for w in ra["per_world"]}
            wb = {w["world"]: w for w in rb["per_world"]}
            if wa.keys() != wb.keys():
                raise ValueError(f"{goal} {mode}: the files hold different rollouts")
            if any("events" not in w for w in (*wa.values(), *wb.values())):
                raise ValueError(f"{goal} {mode}: a world without its events (run stats with --events all)")
            pairs = [(rollout(wa[n]), rollout(wb[n])) for n in sorted(wa)]
            differ = [(n, x, y) for n, (x, y) in zip(sorted(wa), pairs, strict=True) if x != y]
            report[f"{goal} {mode}"] = {
                "rollouts": len(pairs),
                "same_outcome": sum(x[0] == y[0] for x, y in pairs),
                "same_everything": len(pairs) - len(differ),
                "first_differing": [n for n, _, _ in differ[:10]],
                "parting": {str(n): parting(x, y) for n, x, y in differ[:10]},
                "statistics_equal": {k: ra.get(k) == rb.get(k) for k in STATISTICS},
                "success_rate": [ra["success_rate"], rb["success_rate"]],
            }
    return report


def main(argv: list[str]) -> int:
    if len(argv) != 2:
        print("usage: compare_results.py A.json B.json", file=sys.stderr)
        return 2
    try:
        a, b = (json.loads(Path(p).read_text()) for p in argv)
        report = compare(a, b)
    except (OSError, ValueError, KeyError) as exc:
        print(f"compare_results: {exc}", file=sys.stderr)
        return 2
    print(json.dumps({"a": {"file": argv[0], "device": a.get("device")},
                      "b": {"file": argv[1], "device": b.get("device")}, "goals": report}, indent=1))  # fmt: skip
    same = all(r["same_everything"] == r["rollouts"] and all(r["statistics_equal"].values()) for r in report.values())
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
