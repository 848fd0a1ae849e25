"""Rollouts: a statistics results JSON (``batchlfd stats`` output) as Fig. 6 (success per
goal and mode with its Wilson interval) and a table; the run's details; its worlds, filtered
and sorted by outcome, failure cause and replans; a world's event log, with why it failed
(the first failed check, else the stop) on its first line and failed checks in red.

``n`` starts a batch here, ``x`` cancels it (``batch_runner``). Larger batches: ``batchlfd
stats --out``, then open the JSON here.
"""

from __future__ import annotations

from typing import ClassVar

from rich.text import Text
from textual import events
from textual.app import ComposeResult
from textual.binding import Binding, BindingType
from textual.containers import Horizontal, Vertical, VerticalScroll
from textual.widgets import DataTable, Input, Static

from batchlfd.execute.charts import fig6_rows, run_details
from batchlfd.execute.results import ResultsError, load_results
from batchlfd.report import event_line
from batchlfd.tui.replays import ReplayError, world_replay_path
from batchlfd.tui.screens.batch_runner import BatchRunner
from batchlfd.tui.widgets.interval_chart import IntervalChart
from batchlfd.tui.worlds import (
    COLUMNS,
    MODE_SHORT,
    SORTS,
    WorldRow,
    filters,
    select,
    why,
    world_rows,
)

__all__ = ["ResultsError", "RolloutsPane", "event_text", "load_results", "world_summary"]

MODES = ("open-loop", "error-handling")
TALL_ROWS = 30  # from this pane height the table shows above Fig. 6; below it, c switches


def event_text(ev: dict) -> Text:
    kind = ev.get("kind", "?")
    line = event_line(ev)
    if kind == "check" and ev.get("ok") is False:
        out = Text()
        out.append(f"✗ check {ev.get('check', '')} {ev.get('action', '')}\n", "bold red")
        for f in ev.get("failed", []):
            out.append(f"    failed: {f}\n", "red")
        return out
    style = {"plan": "cyan", "check": "green", "perturbation": "yellow", "stop": "bold"}.get(kind, "")
    return Text(line + "\n", style)


def world_summary(row: WorldRow, wall_s: float | None) -> Text:
    """The top of a world's events: why it failed (the first failed check, else the stop)
    and its cause (`batchlfd.execute.explain`), or what it recovered from, then what it was."""
    out = Text()
    if row.failed:
        out.append(why(row) + "\n", "bold red")
        cause = row.cause
        culprit = cause.text.split(" -> ")[0]
        out.append(f"cause: {cause.kind}" + (f": {culprit}" if culprit != cause.kind else "") + "\n", "red")
    elif row.summary is not None:
        s = row.summary
        kept = (f"{_count(s.get('failed_checks'))} failed checks, {_count(s.get('plans'))} plans, "
                f"{_count(s.get('events'))} events")  # fmt: skip
        out.append(f"✓ success; its events were not kept (summary: {kept})\n", "bold green")
    elif row.failed_checks:
        out.append(f"{why(row)} (recovered)\n", "bold yellow")
    else:
        out.append("✓ success\n", "bold green")
    wall = f", mode wall {wall_s:.1f} s" if wall_s is not None else ""
    out.append(f"{row.goal} {row.mode} world {row.world}: ", "bold")
    out.append(row.outcome, "bold green" if not row.failed else "bold red")
    out.append(f", {row.actions} actions, {row.replans} replans{wall}")
    return out


def _count(value) -> int:
    return value if isinstance(value, int) and not isinstance(value, bool) else 0


def _number(value) -> float | None:
    return float(value) if isinstance(value, int | float) and not isinstance(value, bool) else None


class RolloutsPane(BatchRunner, Vertical, can_focus=True):
    BINDINGS: ClassVar[list[BindingType]] = [
        Binding("o", "open", "Open results"),
        Binding("n", "new_batch", "New batch"),
        Binding("x", "cancel_batch", "Cancel batch"),
        Binding("f", "filter(1)", "Filter"),
        Binding("r", "replay", "Replay"),
        Binding("F,shift+f", "filter(-1)", "Previous filter", key_display="shift+f", show=False),
        Binding("s", "sort(1)", "Sort", show=False),
        Binding("S,shift+s", "sort(-1)", "Previous sort", key_display="shift+s", show=False),
        Binding("c", "chart", "Fig. 6 / table", show=False),
        Binding("w", "worlds", "Worlds", show=False),
        Binding("escape", "leave_field", "Leave the path field", show=False),
    ]

    def __init__(self, results: str | None = None, session=None, **kwargs) -> None:
        super().__init__(**kwargs)
        self.results_path = results
        self.session = session
        self.rows: list[WorldRow] = []
        self.shown: list[WorldRow] = []
        self.filters = filters([])
        self.filter_name = "all"
        self.sort_name = "file order"
        self.wall_s: dict[tuple[str, str], float | None] = {}
        self.add_class("-chart")

    @property
    def worlds(self) -> list[dict]:
        """Every world of the file, as its JSON."""
        return [r.raw for r in self.rows]

    def compose(self) -> ComposeResult:
        yield Input(
            placeholder="results JSON path (o, then enter to open)",
            value=self.results_path or "",
            id="results-path",
        )
        yield Static("no results loaded", id="run-details")
        yield from self.compose_batch()
        with Horizontal(id="rollout-top"):
            yield DataTable(id="rates", cursor_type="none", zebra_stripes=True)
            yield IntervalChart(id="fig6")
        yield Static(id="world-filter")
        with Horizontal(id="rollout-bottom"):
            yield DataTable(id="worlds", cursor_type="row")
            with Vertical(id="world-view"):
                yield Static(id="world-summary")
                with VerticalScroll(id="events-box"):
                    yield Static("select a world", id="events")

    def on_mount(self) -> None:
        table = self.query_one("#rates", DataTable)
        table.add_columns("goal", "mode", "success", "95% CI", "replans", "failures", "wall s")
        self.query_one("#worlds", DataTable).add_columns(*COLUMNS)
        if self.results_path:
            self.open_results(self.results_path, announce=False)

    def on_resize(self, event: events.Resize) -> None:
        self.set_class(event.size.height >= TALL_ROWS, "-tall")

    def focus_default(self) -> None:
        """The world list (or the pane), never the path field: keys stay the app's."""
        worlds = self.query_one("#worlds", DataTable)
        if worlds.row_count:
            worlds.focus()
        else:
            self.focus()

    def action_leave_field(self) -> None:
        self.focus_default()

    def set_session(self, session) -> None:
        """A new session (recordings learned, a scene as a goal): the next batch uses it."""
        self.session = session

    def check_action(self, action: str, parameters: tuple[object, ...]) -> bool | None:
        if action == "cancel_batch":
            return self.batch_running
        if action == "new_batch":  # hidden while one runs: the footer keeps Quit and Help
            return not self.batch_running
        return True

    def action_open(self) -> None:
        self.query_one("#results-path", Input).focus()

    def action_worlds(self) -> None:
        self.query_one("#worlds", DataTable).focus()

    def action_replay(self) -> None:
        """The highlighted world's pose replay (its ``"replay"`` file) in the replay view."""
        worlds = self.query_one("#worlds", DataTable)
        if not worlds.row_count:
            self.notify("no world to replay", title="replay")
            return
        row = self.rows[int(worlds.coordinate_to_cell_key(worlds.cursor_coordinate).row_key.value)]
        try:
            path = world_replay_path(row.raw, self.results_path)
        except ReplayError as exc:
            self.notify(str(exc), severity="error", title="replay")
            return
        if path is None:
            self.notify(f"{COLUMNS['world'](row)}: no replay was kept for it", title="replay")
        else:
            self.app.open_replay(path)

    def action_chart(self) -> None:
        self.toggle_class("-chart")

    def action_filter(self, delta: int) -> None:
        names = list(self.filters)
        self.filter_name = names[(names.index(self.filter_name) + delta) % len(names)]
        self.show_worlds()

    def action_sort(self, delta: int) -> None:
        names = list(SORTS)
        self.sort_name = names[(names.index(self.sort_name) + delta) % len(names)]
        self.show_worlds()

    def on_input_submitted(self, event: Input.Submitted) -> None:
        event.stop()
        if event.value.strip():
            self.open_results(event.value.strip())

    def open_results(self, path: str, announce: bool = True) -> bool:
        try:
            data = load_results(path)
        except ResultsError as exc:
            self.notify(str(exc), severity="error", title="results")
            return False
        self.show_results(data)
        self.results_path = path
        self.query_one("#results-path", Input).value = path
        if announce:
            self.notify(f"opened {path}", title="results")
        return True

    def show_results(self, data: dict) -> None:
        """Results in the shape of a ``stats --out`` file (checked by ``load_results``, or
        made by ``run_batch``)."""
        goals = data["goals"]
        table = self.query_one("#rates", DataTable)
        table.clear()
        self.wall_s = {}
        bars = fig6_rows(data)  # the intervals the table and Fig. 6 both show
        intervals = {(r.goal, r.mode): r.interval for r in bars}
        for goal, modes in goals.items():
            for mode, m in modes.items():
                ci = intervals.get((goal, mode))
                failures = m.get("failures") if isinstance(m.get("failures"), dict) else {}
                fails = ", ".join(f"{k} {v}" for k, v in sorted(failures.items())) or "-"
                wall = self.wall_s[goal, mode] = _number(m.get("wall_s"))
                table.add_row(
                    Text(goal),
                    Text(MODE_SHORT.get(mode, mode)),
                    f"{m['success_rate']:.0%}",
                    f"{ci[0]:.0%}-{ci[1]:.0%}" if ci is not None else "-",
                    f"{_number(m.get('mean_replans')) or 0.0:.2f}",
                    Text(fails),
                    f"{wall:.1f}" if wall is not None else "-",
                )
        self.query_one("#fig6", IntervalChart).show(bars)
        self.query_one("#run-details", Static).update(self.details(data))
        self.rows = world_rows(data)
        self.filters = filters(self.rows)
        if self.filter_name not in self.filters:
            self.filter_name = "all"
        self.show_worlds()

    def details(self, data: dict) -> Text:
        """The run in one line: scenario, perturbations, seed, device, rollouts, wall time."""
        parts = [run_details(data)] if run_details(data) else []
        if isinstance(data.get("worlds"), int):
            parts.append(f"{data['worlds']} rollouts a goal and mode")
        walls = [w for w in self.wall_s.values() if w is not None]
        if walls:
            parts.append(f"wall {sum(walls):.1f} s in all")
        out = Text(", ".join(parts) or "(the file names no scenario, seed or device)")
        if data.get("interrupted"):
            unfinished = ", ".join(map(str, data.get("unfinished_goals", []))) or "-"
            out.append(f"; interrupted, unfinished: {unfinished}", "bold yellow")
        return out

    def show_worlds(self) -> None:
        """The world list under the current filter and sort; the first world's events."""
        self.shown = select(self.rows, self.filters[self.filter_name], SORTS[self.sort_name])
        worlds = self.query_one("#worlds", DataTable)
        worlds.clear()
        for r in self.shown:
            cells = [Text(f(r)) for f in COLUMNS.values()]
            cells[list(COLUMNS).index("outcome")].stylize("red" if r.failed else "green")
            worlds.add_row(*cells, key=str(r.order))
        self.query_one("#world-filter", Static).update(
            Text.assemble(
                (f"{len(self.shown)} of {len(self.rows)} worlds", "bold"),
                "  f filter: ", (self.filter_name, "bold cyan"),
                "  s sort: ", (self.sort_name, "bold cyan"),
            )
        )  # fmt: skip
        if self.shown:
            worlds.move_cursor(row=0)
            self.show_world(self.shown[0])
        else:
            self.query_one("#world-summary", Static).update(Text("no world matches", "dim"))
            self.query_one("#events", Static).update("")

    def show_world(self, row: WorldRow) -> None:
        self.query_one("#world-summary", Static).update(
            world_summary(row, self.wall_s.get((row.goal, row.mode)))
        )
        out = Text()
        for ev in row.events:
            out.append_text(event_text(ev))
        empty = "(events not kept: stats --events all keeps them)" if row.summary is not None else "(no events)"
        self.query_one("#events", Static).update(out or Text(empty, "dim"))
        self.query_one("#events-box", VerticalScroll).scroll_home(animate=False)

    def on_data_table_row_highlighted(self, event: DataTable.RowHighlighted) -> None:
        event.stop()
        if event.data_table.id == "worlds" and event.row_key.value is not None:
            self.show_world(self.rows[int(event.row_key.value)])
