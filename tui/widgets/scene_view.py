"""A drawing of one side's table: top view (x down the rows, y across) and side view
(y across, z up), cubes in the scenario's colours, the hand as an open or closed glyph."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from rich.text import Text
from textual.widget import Widget

HAND_OPEN = "○"
HAND_CLOSED = "●"
# The drawn part of a side frame (m): rows cover x, columns y, side-view rows z.
X_RANGE_M = (0.15, 0.85)
Y_RANGE_M = (-0.5, 0.5)
Z_TOP_M = 0.35


def _canvas(rows: int, cols: int, fill: str = " ") -> list[list[tuple[str, str]]]:
    return [[(fill, "") for _ in range(cols)] for _ in range(rows)]


def _to_text(canvas: list[list[tuple[str, str]]]) -> Text:
    out = Text()
    for r, row in enumerate(canvas):
        for ch, style in row:
            out.append(ch, style)
        if r < len(canvas) - 1:
            out.append("\n")
    return out


def render_scene(
    width: int,
    height: int,
    names: Sequence[str],
    colors: Sequence[str],
    cube_pos_m: np.ndarray,
    edges_m: np.ndarray,
    hand_pos_m: np.ndarray,
    hand_closed: bool,
    area_m: tuple[float, float, float, float] | None = None,
    robot: str = "",
) -> Text:
    """Top view above side view, fitted to ``width`` x ``height`` cells.

    ``cube_pos_m`` (cube_count, 3) cube centres and ``hand_pos_m`` (3,) in the side frame.
    """
    cols = max(12, width)
    body = max(6, height - 3)
    top_rows = max(3, body * 3 // 5)
    side_rows = max(3, body - top_rows)
    y0, y1 = Y_RANGE_M
    x0, x1 = X_RANGE_M

    def col(y: float) -> int:
        return round((y - y0) / (y1 - y0) * (cols - 1))

    def row_x(x: float) -> int:
        return round((x - x0) / (x1 - x0) * (top_rows - 1))

    # A side-view row is never taller than the smallest cube: each cube of a tower gets a row
    # of its own (two cubes in one row merged at 60x20), and its rows span its height with
    # no row left out between it and the one below (a gap showed inside towers at 120x40).
    row_h = min(Z_TOP_M / side_rows, float(np.min(edges_m)))

    def row_z(z: float) -> int:
        return side_rows - 1 - int(np.floor(z / row_h))

    def rows_of(z: float, edge: float) -> range:
        """The side-view rows (top-down indices) a cube centred at height z covers."""
        lo = max(0, round((z - edge / 2) / row_h))
        hi = max(lo, round((z + edge / 2) / row_h) - 1)
        return range(side_rows - 1 - min(hi, side_rows - 1), side_rows - lo)

    top = _canvas(top_rows, cols, "·")
    if area_m is not None:
        ax0, ax1, ay0, ay1 = area_m
        for r in range(max(0, row_x(ax0)), min(top_rows, row_x(ax1) + 1)):
            for c in range(max(0, col(ay0)), min(cols, col(ay1) + 1)):
                top[r][c] = ("·", "#5f875f")
    side = _canvas(side_rows, cols)
    side.append([("▔", "#87875f")] * cols)
    cube_w = max(1, round(float(edges_m.mean()) / (y1 - y0) * cols))
    # Lowest cubes first so a cube on top hides the one below in the top view.
    for i in np.argsort(cube_pos_m[:, 2]):
        x, y, z = cube_pos_m[i]
        style = f"bold {colors[i]}"
        c0 = col(y) - cube_w // 2
        r = row_x(x)
        label = names[i][0].upper()
        for k in range(cube_w):
            c = c0 + k
            if 0 <= r < top_rows and 0 <= c < cols:
                top[r][c] = (
                    label if k == cube_w // 2 else "█",
                    f"black on {colors[i]}" if k == cube_w // 2 else style,
                )
        for rz in rows_of(z, float(edges_m[i])):
            for k in range(cube_w):
                c = c0 + k
                if 0 <= rz < side_rows and 0 <= c < cols:
                    side[rz][c] = ("█", style)
    glyph = HAND_CLOSED if hand_closed else HAND_OPEN
    hand_style = "bold reverse white" if hand_closed else "bold white"
    hx, hy, hz = hand_pos_m
    r, c = row_x(hx), col(hy)
    if 0 <= r < top_rows and 0 <= c < cols:
        top[r][c] = (glyph, hand_style)
    rz = row_z(hz)
    if 0 <= c < cols:
        side[min(max(rz, 0), side_rows - 1)][c] = (glyph, hand_style)
    out = Text()
    out.append("top view (x down, y across)" + (f", robot {robot}" if robot else "") + "\n", "dim")
    out.append_text(_to_text(top))
    out.append("\nside view (z up)\n", style="dim")
    out.append_text(_to_text(side))
    return out


class SceneView(Widget):
    """Draws the cubes and hand passed to ``show``; redraws on resize."""

    DEFAULT_CSS = "SceneView { height: 1fr; }"

    @classmethod
    def for_scenario(cls, scenario, **kwargs) -> SceneView:
        """A view of the scenario's cubes (names, colours, edges) over its human-side area."""
        return cls(
            scenario.cube_names,
            [c.color for c in scenario.cubes],
            scenario.edges_m,
            scenario.sides["human"].area_m,
            **kwargs,
        )

    def __init__(
        self,
        names: Sequence[str],
        colors: Sequence[str],
        edges_m: np.ndarray,
        area_m=None,
        robot: str = "",
        **kwargs,
    ) -> None:
        super().__init__(**kwargs)
        self.robot = robot  # the robot that ran, named in the caption (a replay's)
        self.names, self.cube_colors, self.edges_m, self.area_m = (
            tuple(names),
            tuple(colors),
            edges_m,
            area_m,
        )
        self.cube_pos_m = np.zeros((len(names), 3))
        self.hand_pos_m = np.zeros(3)
        self.hand_closed = False

    def show(self, cube_pos_m: np.ndarray, hand_pos_m: np.ndarray, hand_closed: bool) -> None:
        self.cube_pos_m, self.hand_pos_m, self.hand_closed = (
            cube_pos_m,
            hand_pos_m,
            bool(hand_closed),
        )
        self.refresh()

    def render(self) -> Text:
        return render_scene(
            self.size.width,
            self.size.height,
            self.names,
            self.cube_colors,
            self.cube_pos_m,
            self.edges_m,
            self.hand_pos_m,
            self.hand_closed,
            self.area_m,
            self.robot,
        )
