"""How often did each goal succeed, with and without error handling? The thesis's Fig. 6
(success rate per goal and mode, with its 95% Wilson interval) from a ``stats --out`` file,
as a PNG (``batchlfd chart RESULTS.json -o FIG6.png``, matplotlib) or as rows for a terminal.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from pathlib import Path

from batchlfd.errors import BatchLfdError, UsageError

MODE_ORDER = ("open-loop", "error-handling")
MODE_COLORS = {"open-loop": "#1f77b4", "error-handling": "#2ca02c"}
MATPLOTLIB_MISSING = "chart needs matplotlib: pip install 'batchlfd[bench]'"


@dataclass(frozen=True)
class RateRow:
    """One bar of Fig. 6: a goal's success rate in one mode, its interval (fractions in
    [0, 1]; None where the file gives neither ``wilson95`` nor counts) and its rollouts."""

    goal: str
    mode: str
    rate: float
    interval: tuple[float, float] | None
    worlds: int | None


def _interval(m: dict) -> tuple[float, float] | None:
    from batchlfd.execute.stats import wilson_interval

    ci = m.get("wilson95")
    if (
        isinstance(ci, list)
        and len(ci) == 2
        and all(isinstance(v, int | float) and not isinstance(v, bool) for v in ci)
    ):
        return float(ci[0]), float(ci[1])
    n, k = m.get("worlds"), m.get("successes")
    if isinstance(n, int) and isinstance(k, int) and 0 <= k <= n:
        return wilson_interval(k, n)
    return None


def fig6_rows(results: dict) -> list[RateRow]:
    """The bars of Fig. 6, goal by goal in the file's order, open-loop before error handling
    (other modes after them). ``results`` is what ``load_results`` returned (rates checked)."""
    rows = []
    for goal, modes in results["goals"].items():
        rank = {m: MODE_ORDER.index(m.split(",")[0]) if m.split(",")[0] in MODE_ORDER else 9
                for m in modes}  # fmt: skip
        order = sorted(modes, key=lambda m: rank[m])
        for mode in order:
            m = modes[mode]
            worlds = m.get("worlds")
            rows.append(RateRow(goal, mode, float(m["success_rate"]), _interval(m),
                                worlds if isinstance(worlds, int) else None))  # fmt: skip
    return rows


def beside(files: list[tuple[str, dict]]) -> dict:
    """Several results files as one for Fig. 6, each mode named after its file's domain
    (``"error-handling, refined"``): the ``domain`` the file records, else the label given
    with it (its file name). One file is returned as it is."""
    if len(files) == 1:
        return files[0][1]
    goals: dict[str, dict] = {}
    for label, data in files:
        name = data.get("domain") if isinstance(data.get("domain"), str) else label
        for goal, modes in data["goals"].items():
            for mode, m in modes.items():
                goals.setdefault(goal, {})[f"{mode}, {name}"] = m
    first = files[0][1]
    return {**{k: v for k, v in first.items() if k != "goals"}, "goals": goals}


def run_details(results: dict) -> str:
    """The run in one line: scenario, robot, perturbations, seed, device (the fields present)."""
    labels = {"scenario": "", "perturb": "perturbations ", "seed": "seed ", "device": "device "}
    parts = [f"{label}{results[k]}" for k, label in labels.items() if results.get(k) is not None]
    robot = results.get("robot")
    if isinstance(robot, dict) and robot.get("name"):
        parts.insert(1 if results.get("scenario") is not None else 0, f"robot {robot['name']}")
    return ", ".join(parts)


def plot_fig6(results: dict, path: str | Path) -> None:
    """Fig. 6 as a PNG: per goal a bar per mode (success rate, %) with its Wilson interval."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = fig6_rows(results)
    goals = list(dict.fromkeys(r.goal for r in rows))
    modes = list(dict.fromkeys(r.mode for r in rows))
    width = 0.8 / len(modes)
    fig, ax = plt.subplots(figsize=(max(5.0, 1.6 * len(goals) + 2.0), 4.2), dpi=110)
    for k, mode in enumerate(modes):
        mine = [r for r in rows if r.mode == mode]
        x = [goals.index(r.goal) + (k - (len(modes) - 1) / 2) * width for r in mine]
        rate = [100 * r.rate for r in mine]
        lo = [100 * (r.rate - r.interval[0]) if r.interval else 0.0 for r in mine]
        hi = [100 * (r.interval[1] - r.rate) if r.interval else 0.0 for r in mine]
        ax.bar(x, rate, width * 0.95, yerr=[lo, hi], capsize=4, label=mode,
               color=MODE_COLORS.get(mode) if len(modes) <= len(MODE_COLORS) else None,
               error_kw={"elinewidth": 1.2})  # fmt: skip
        for xi, r in zip(x, mine, strict=True):
            if r.worlds is not None:
                color = "white" if r.rate > 0.1 else "black"  # inside the bar, or above none
                ax.text(xi, 2, f"n={r.worlds}", ha="center", va="bottom", fontsize=7, color=color)
    ax.set_xticks(range(len(goals)), goals)
    ax.set_ylim(0, 118)  # room for the legend above the 100% bars
    ax.set_yticks(range(0, 101, 20))
    ax.set_ylabel("success rate (%), Wilson 95% interval")
    ax.grid(True, axis="y", alpha=0.3)
    ax.legend(loc="upper center", ncol=min(len(modes), 3), frameon=False, fontsize=8)
    details = run_details(results)
    ax.set_title("Success per goal, open-loop against error handling (thesis Fig. 6)"
                 + (f"\n{details}" if details else ""), fontsize=10)  # fmt: skip
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def cmd_chart(args) -> int:
    """Refuses (UsageError) before any work when matplotlib is missing or the output cannot
    be written; a bad results file raises its one-line ResultsError."""
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        raise UsageError(MATPLOTLIB_MISSING) from None
    from batchlfd.execute.results import load_results
    from batchlfd.files import check_output_file

    try:
        out = check_output_file(args.out, "-o", replace=args.force)
    except BatchLfdError as exc:
        raise UsageError(str(exc)) from None
    plot_fig6(beside([(Path(r).stem, load_results(r)) for r in args.results]), out)
    print(f"wrote {out}")
    return 0


def add_chart_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """``batchlfd chart RESULTS.json -o FIG6.png`` on the CLI's subparsers."""
    s = sub.add_parser("chart", help="Fig. 6 (success per goal and mode) from stats results files")
    s.add_argument("results", metavar="RESULTS.json", nargs="+",
                   help="stats --out files; several are shown side by side, each by its domain "
                   "(e.g. before and after refine)")  # fmt: skip
    s.add_argument("-o", "--out", required=True, metavar="FIG6.png", help="the PNG to write")
    s.add_argument("--force", action="store_true", help="replace the PNG if it exists")
    s.set_defaults(func=cmd_chart)
    return s
