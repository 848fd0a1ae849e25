"""Fig. 6 in the terminal: per goal and mode the success rate as a bar (0-100% across) with
its 95% Wilson interval as whiskers, ``├──●──┤``, and the numbers."""

from __future__ import annotations

from collections.abc import Sequence

from rich.text import Text
from textual.widget import Widget

from batchlfd.execute.charts import RateRow
from batchlfd.tui.worlds import MODE_SHORT

# (bar background, whisker and marker colour) per mode.
MODE_STYLES = {"open-loop": ("#1f4e79", "#5fafff"), "error-handling": ("#1e5c2e", "#5fd75f")}
OTHER_STYLE = ("#4e4e4e", "#d0d0d0")
NUMBERS_W = 14  # " 100% 34-100%" after the axis


def _cells(row: RateRow, n: int) -> list[tuple[str, str]]:
    """The axis cells of a bar: (character, style); the bar is a background up to the rate."""
    bg, fg = MODE_STYLES.get(row.mode, OTHER_STYLE)

    def col(v: float) -> int:
        return min(n - 1, max(0, round(v * (n - 1))))

    filled = round(row.rate * n)
    chars = [" "] * n
    fgs = [""] * n
    mid = col(0.5)
    if mid >= filled:
        chars[mid], fgs[mid] = "┊", "dim"
    if row.interval is not None:
        lo, hi = col(row.interval[0]), col(row.interval[1])
        for c in range(lo, hi + 1):
            chars[c], fgs[c] = "─", f"bold {fg}"
        if hi > lo:
            chars[lo], chars[hi] = "├", "┤"
    rate = col(row.rate)
    chars[rate], fgs[rate] = "●", f"bold {fg}"
    return [
        (ch, f"{style} on {bg}".strip() if c < filled else style)
        for c, (ch, style) in enumerate(zip(chars, fgs, strict=True))
    ]


def render_fig6(rows: Sequence[RateRow], width: int) -> Text:
    """Fig. 6 fitted to ``width`` cells: a title with the legend, an axis, a row per bar."""
    out = Text(no_wrap=True, overflow="crop")
    if not rows:
        return Text("no results loaded", "dim")
    goal_w = max(len(r.goal) for r in rows)
    modes = list(dict.fromkeys(r.mode for r in rows))
    mode_w = max(len(MODE_SHORT.get(m, m)) for m in modes)
    label_w = goal_w + 1 + mode_w + 1
    n = max(10, width - label_w - 2 - NUMBERS_W)
    title = "Fig. 6 success, Wilson 95%"
    legend = [(MODE_SHORT.get(m, m), m) for m in modes]
    out.append(title, "bold")
    if len(title) + sum(len(a) + len(b) + 3 for a, b in legend) <= width:
        for short, m in legend:
            out.append(f"  {short}", f"bold {MODE_STYLES.get(m, OTHER_STYLE)[1]}")
            out.append(f" {m}")
    out.append("\n")
    axis = [" "] * n
    mid = min(n - 1, round(0.5 * (n - 1)))
    for text, start in (("0%", 0), ("50%", mid - 1), ("100%", n - 4)):
        axis[start : start + len(text)] = text
    out.append(" " * (label_w + 1) + "".join(axis) + "\n", "dim")
    last_goal = None
    for r in rows:
        goal = r.goal if r.goal != last_goal else ""
        last_goal = r.goal
        out.append(f"{goal:<{goal_w}} ", "bold")
        out.append(f"{MODE_SHORT.get(r.mode, r.mode):<{mode_w}} ")
        out.append("▕", "dim")
        for ch, style in _cells(r, n):
            out.append(ch, style)
        out.append("▏", "dim")
        ci = f"{r.interval[0]:.0%}-{r.interval[1]:.0%}" if r.interval else "no CI"
        out.append(f"{r.rate:5.0%} {ci}\n")
    out.rstrip()
    return out


class IntervalChart(Widget):
    """Draws the rows passed to ``show``; redraws on resize."""

    DEFAULT_CSS = "IntervalChart { height: auto; }"

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self.rows: tuple[RateRow, ...] = ()

    def show(self, rows: Sequence[RateRow]) -> None:
        self.rows = tuple(rows)
        self.refresh(layout=True)

    def render(self) -> Text:
        return render_fig6(self.rows, self.size.width)
