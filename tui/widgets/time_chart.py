"""Fig. 7 in the terminal: the time to plan against the number of actions in the domain, one
line per planner, drawn in braille dots (2 x 4 a cell) on a log time axis, with its tick
labels, axis names and a legend in the planners' colours."""

from __future__ import annotations

import math
from collections.abc import Sequence
from itertools import pairwise

from rich.text import Text
from textual.widget import Widget

from batchlfd.tui.planner_times import TimeRow

PLANNER_COLOURS = {"enhsp": "#5fafff", "fast-downward": "#ffaf5f", "pyperplan": "#5fd75f"}
OTHER_COLOURS = ("#d787ff", "#ff5f87", "#d7d75f")
X_NAME = "actions in the domain"
Y_NAME = "time to plan (s, log)"
# Braille dot bits of a cell, by (column 0-1, row 0-3 from the top).
DOTS = ((0x01, 0x02, 0x04, 0x40), (0x08, 0x10, 0x20, 0x80))
MIN_PLOT_ROWS = 3


def planner_colours(planners: Sequence[str]) -> dict[str, str]:
    others = iter(OTHER_COLOURS * (1 + len(planners)))
    return {p: PLANNER_COLOURS.get(p) or next(others) for p in planners}


def _seconds(value: float) -> str:
    if value >= 1:
        return f"{value:g}"
    return f"{value:.3f}".rstrip("0")


def y_ticks(lo: float, hi: float, room: int) -> list[float]:
    """Times (s) to label on a log axis from 10**lo to 10**hi: 1, 2 and 5 times the
    decades within it, or the decades alone where more than ``room`` would not fit."""
    decades = range(math.floor(lo), math.ceil(hi) + 1)
    fine = [m * 10.0**e for e in decades for m in (1, 2, 5)]
    fine = [t for t in fine if lo <= math.log10(t) <= hi]
    coarse = [t for t in fine if math.log10(t).is_integer()]
    return fine if len(fine) <= room or len(coarse) < 2 else coarse


class _Canvas:
    """A braille canvas of ``cols`` x ``rows`` cells: dots (and a colour) per cell."""

    def __init__(self, cols: int, rows: int) -> None:
        self.cols, self.rows = cols, rows
        self.bits = [[0] * cols for _ in range(rows)]
        self.style = [[""] * cols for _ in range(rows)]

    def dot(self, x: int, y: int, style: str) -> None:
        """Dot (x, y) in dot units, y from the top."""
        if 0 <= x < 2 * self.cols and 0 <= y < 4 * self.rows:
            c, r = x // 2, y // 4
            self.bits[r][c] |= DOTS[x % 2][y % 4]
            self.style[r][c] = style

    def line(self, x0: int, y0: int, x1: int, y1: int, style: str) -> None:
        steps = max(abs(x1 - x0), abs(y1 - y0), 1)
        for k in range(steps + 1):
            self.dot(round(x0 + (x1 - x0) * k / steps), round(y0 + (y1 - y0) * k / steps), style)

    def row_text(self, r: int) -> Text:
        out = Text()
        for c in range(self.cols):
            bits = self.bits[r][c]
            out.append(chr(0x2800 + bits) if bits else " ", self.style[r][c] if bits else "")
        return out


def render_fig7(rows: Sequence[TimeRow], width: int, height: int) -> Text:
    """Fig. 7 fitted to ``width`` x ``height`` cells: a title and legend, the plot with its
    time axis (log) on the left and the domain sizes below, and the axes' names."""
    solved = [r for r in rows if r.solved and r.mean_s > 0]
    if not solved:
        return Text("no planner times loaded" if not rows else "no solved run to plot", "dim")
    planners = list(dict.fromkeys(r.planner for r in rows))
    colours = planner_colours(planners)
    out = Text(no_wrap=True, overflow="crop")
    out.append("Fig. 7 planning time against domain size", "bold")
    legend = Text()
    for p in planners:
        legend.append("  ━ ", f"bold {colours[p]}")
        legend.append(p)
    unsolved = [r for r in rows if not r.solved]
    header_lines = 1
    if len(out) + len(legend) <= width:
        out.append_text(legend)
    else:
        out.append("\n")
        out.append_text(legend[2:])
        header_lines += 1
    if unsolved:
        out.append("\n")
        out.append(
            "not solved: " + ", ".join(f"{r.planner} {r.actions} ({r.status})" for r in unsolved),
            "yellow",
        )
        header_lines += 1
    out.append("\n")

    plot_rows = max(MIN_PLOT_ROWS, height - header_lines - 3)  # x axis, its ticks, its name
    lo_exp = math.log10(min(r.mean_s for r in solved))
    hi_exp = math.log10(max(r.mean_s for r in solved))
    margin = max(0.05 * (hi_exp - lo_exp), 0.15)
    lo_exp, hi_exp = lo_exp - margin, hi_exp + margin
    ticks = y_ticks(lo_exp, hi_exp, 2 * plot_rows // 3)
    label_w = max(len(_seconds(t)) for t in ticks) + 1
    cols = max(10, width - label_w - 2)
    sizes = sorted({r.actions for r in solved})
    x_lo, x_hi = sizes[0], sizes[-1] if sizes[-1] > sizes[0] else sizes[0] + 1

    def x_dot(actions: float) -> int:
        return round((actions - x_lo) / (x_hi - x_lo) * (2 * cols - 1))

    def y_dot(seconds: float) -> int:
        f = (math.log10(seconds) - lo_exp) / (hi_exp - lo_exp)
        return round((1.0 - f) * (4 * plot_rows - 1))

    canvas = _Canvas(cols, plot_rows)
    for p in planners:
        mine = sorted((r for r in solved if r.planner == p), key=lambda r: r.actions)
        style = f"bold {colours[p]}"
        points = [(x_dot(r.actions), y_dot(r.mean_s)) for r in mine]
        for (x0, y0), (x1, y1) in pairwise(points):
            canvas.line(x0, y0, x1, y1, style)
        for x, y in points:  # a 2 x 2 mark at each measured size
            for dx, dy in ((0, 0), (1, 0), (0, 1), (1, 1)):
                canvas.dot(x + dx - (x % 2), y + dy - (y % 2), style)

    labels: dict[int, str] = {}  # plot row -> tick label
    for t in ticks:
        r = y_dot(t) // 4
        labels.setdefault(r, _seconds(t))
    for r in range(plot_rows):
        label = labels.get(r)
        out.append(f"{label or '':>{label_w}}", "dim")
        out.append("┤" if label else "│", "dim")
        out.append_text(canvas.row_text(r))
        out.append("\n")

    axis = ["─"] * cols
    tick_line = [" "] * (cols + label_w + 1)
    free_from = 0
    for s in sizes:
        c = x_dot(s) // 2
        axis[c] = "┬"
        text = str(s)
        start = min(max(label_w + 1 + c - len(text) // 2, free_from), len(tick_line) - len(text))
        if start >= free_from:
            tick_line[start : start + len(text)] = text
            free_from = start + len(text) + 1
    out.append(" " * label_w + "└" + "".join(axis) + "\n", "dim")
    out.append("".join(tick_line).rstrip() + "\n", "dim")
    names = f"x: {X_NAME}   y: {Y_NAME}"
    out.append(f"{names:^{label_w + 1 + cols}}".rstrip(), "italic")
    return out


class PlannerTimesChart(Widget):
    """Draws the rows passed to ``show`` to the widget's size; redraws on resize."""

    DEFAULT_CSS = "PlannerTimesChart { height: 1fr; }"

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self.rows: tuple[TimeRow, ...] = ()

    def show(self, rows: Sequence[TimeRow]) -> None:
        self.rows = tuple(rows)
        self.refresh(layout=True)

    def render(self) -> Text:
        return render_fig7(self.rows, self.size.width, self.size.height)
