"""Rollouts: a statistics results JSON (``batchlfd stats`` output) as Fig. 6 (success per
goal and mode with its Wilson interval) and a table; the run's details; its worlds, filtered
and sorted by outcome, failure cause and replans; a world's event log, with why it failed
(the first failed check, else the stop) on its first line and failed checks in red.

``n`` starts a batch here (``batchlfd.execute.batch.run_batch`` in a worker thread, which
reports only by messages): a progress bar per goal and mode, each finished (goal, mode)'s
rate as it comes, ``x`` to cancel (the finished runs are kept), and the results shown here
when it ends, saved first where the form names a file. Larger batches: ``batchlfd stats
--out``, then open the JSON here.
"""

from __future__ import annotations

import json
import threading
import time
from typing import ClassVar

from rich.text import Text
from textual import events, work
from textual.app import ComposeResult
from textual.binding import Binding, BindingType
from textual.containers import Horizontal, Vertical, VerticalScroll
from textual.message import Message
from textual.widgets import DataTable, Input, ProgressBar, Static

from batchlfd.errors import BatchLfdError
from batchlfd.execute.batch import BatchCancelled, available_devices, run_batch
from batchlfd.execute.charts import fig6_rows, run_details
from batchlfd.execute.results import ResultsError, load_results
from batchlfd.execute.stats import wilson_interval
from batchlfd.files import atomic_write_text
from batchlfd.report import event_line
from batchlfd.tui.replays import ReplayError, world_replay_path
from batchlfd.tui.screens.batch import BatchFormScreen, BatchRequest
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
    elif row.failed_checks:
        out.append(f"{why(row)} (recovered)\n", "bold yellow")
    else:
        out.append("✓ success\n", "bold green")
    wall = f", mode wall {wall_s:.1f} s" if wall_s is not None else ""
    out.append(f"{row.goal} {row.mode} world {row.world}: ", "bold")
    out.append(row.outcome, "bold green" if not row.failed else "bold red")
    out.append(f", {row.actions} actions, {row.replans} replans{wall}")
    return out


def _number(value) -> float | None:
    return float(value) if isinstance(value, int | float) and not isinstance(value, bool) else None


class RolloutsPane(Vertical, can_focus=True):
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

    class BatchProgress(Message):
        """``done`` of ``total`` rollouts of (goal, mode) have stopped."""

        def __init__(self, goal: str, mode: str, done: int, total: int) -> None:
            super().__init__()
            self.goal, self.mode, self.done, self.total = goal, mode, done, total

    class BatchModeDone(Message):
        """A (goal, mode) of the batch finished: ``successes`` of ``worlds``."""

        def __init__(self, goal: str, mode: str, successes: int, worlds: int) -> None:
            super().__init__()
            self.goal, self.mode, self.successes, self.worlds = goal, mode, successes, worlds

    class BatchEnded(Message):
        """The batch ended: its results (None on an error, which ``error`` says), the file
        they were saved to (None: not saved) and whether it was cancelled."""

        def __init__(self, results: dict | None, saved: str | None, error: str = "") -> None:
            super().__init__()
            self.results, self.saved, self.error = results, saved, error

    def __init__(self, results: str | None = None, session=None, **kwargs) -> None:
        super().__init__(**kwargs)
        self.results_path = results
        self.session = session
        self.batch_cancel: threading.Event | None = None  # set while a batch runs
        self.batch_started_s = 0.0
        self.batch_rates: list[Text] = []  # each finished (goal, mode)'s rate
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
        with Vertical(id="batch-run"):
            yield Static(id="batch-status")
            yield ProgressBar(id="batch-bar", show_eta=False)
            yield Static(id="batch-rates")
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

    # --- a batch started here ---------------------------------------------------------

    @property
    def batch_running(self) -> bool:
        return self.batch_cancel is not None

    def check_action(self, action: str, parameters: tuple[object, ...]) -> bool | None:
        if action == "cancel_batch":
            return self.batch_running
        if action == "new_batch":  # hidden while one runs: the footer keeps Quit and Help
            return not self.batch_running
        return True

    def action_new_batch(self) -> None:
        if self.batch_running or self.session is None:
            return
        goal = self.rows[0].goal if self.rows else None
        form = BatchFormScreen(
            self.session.scenario, available_devices(), self.session.planner, goal
        )
        self.app.push_screen(form, self.start_batch)

    def start_batch(self, request: BatchRequest | None) -> None:
        if request is None:
            return
        schemas = self.session.schemas
        if not schemas:  # a --domain without its actions.json: the schemas of the domain
            from batchlfd.learn.domain import schemas_from_domain

            schemas = tuple(schemas_from_domain(self.session.domain))
        self.batch_cancel = threading.Event()
        self.batch_started_s = time.monotonic()
        p = request.params
        self.query_one("#batch-status", Static).update(
            Text(f"batch: {len(p.goals)} goals x 2 modes x {p.worlds} rollouts on {p.device}, "
                 "building the worlds …  (x: cancel)")
        )  # fmt: skip
        self.batch_rates = []
        self.query_one("#batch-rates", Static).update("")
        self.query_one("#batch-bar", ProgressBar).update(total=None, progress=0)
        self.add_class("-batch")
        self.refresh_bindings()
        self.batch_worker(request, self.session.scenario, schemas, self.batch_cancel)

    def action_cancel_batch(self) -> None:
        if self.batch_cancel is not None and not self.batch_cancel.is_set():
            self.batch_cancel.set()
            self.query_one("#batch-status", Static).update(
                Text("batch: cancelling at the next action's end …", "bold yellow")
            )

    @work(thread=True, exclusive=True, group="batch")
    def batch_worker(
        self, request: BatchRequest, scenario, schemas, cancel: threading.Event
    ) -> None:
        """Runs the batch; reports only through messages. ``cancel`` set: the progress
        callback raises BatchCancelled, and run_batch returns what finished."""
        shown: dict[tuple[str, str], int] = {}

        def progress(goal: str, mode: str, done: int, total: int) -> None:
            if cancel.is_set():
                raise BatchCancelled
            if shown.get((goal, mode)) != done:
                shown[goal, mode] = done
                self.post_message(self.BatchProgress(goal, mode, done, total))

        def finished(goal: str, mode: str, result) -> None:
            self.post_message(self.BatchModeDone(goal, mode, result.successes, result.worlds))
            if cancel.is_set():
                raise BatchCancelled

        try:
            results = run_batch(request.params, scenario, schemas, progress, finished)
        except BatchLfdError as exc:
            self.post_message(self.BatchEnded(None, None, str(exc)))
            return
        saved = None
        if request.save_path and results["goals"]:
            try:
                atomic_write_text(request.save_path, json.dumps(results) + "\n")
                saved = request.save_path
            except OSError as exc:
                self.post_message(self.BatchEnded(results, None, f"{request.save_path}: {exc}"))
                return
        self.post_message(self.BatchEnded(results, saved))

    def on_rollouts_pane_batch_progress(self, event: BatchProgress) -> None:
        self.query_one("#batch-status", Static).update(
            Text.assemble(
                "batch: ", (f"{event.goal} {event.mode}", "bold"),
                f" {event.done}/{event.total} rollouts", "  (x: cancel)",
            )
        )  # fmt: skip
        self.query_one("#batch-bar", ProgressBar).update(total=event.total, progress=event.done)

    def on_rollouts_pane_batch_mode_done(self, event: BatchModeDone) -> None:
        lo, hi = wilson_interval(event.successes, event.worlds)
        rate = event.successes / event.worlds if event.worlds else 0.0
        line = Text.assemble(
            (f"{event.goal} {MODE_SHORT.get(event.mode, event.mode)} ", "bold"),
            f"{event.successes}/{event.worlds} {rate:.0%} ({lo:.0%}-{hi:.0%})",
        )
        self.batch_rates.append(line)
        self.query_one("#batch-rates", Static).update(Text("   ").join(self.batch_rates))

    def on_rollouts_pane_batch_ended(self, event: BatchEnded) -> None:
        self.batch_cancel = None
        self.remove_class("-batch")
        self.refresh_bindings()
        wall_s = time.monotonic() - self.batch_started_s
        if event.results is None:
            self.notify(event.error, severity="error", title="batch")
            return
        if event.error:
            self.notify(f"not saved: {event.error}", severity="error", title="batch")
        kept = ", ".join(event.results["goals"]) or "nothing"
        if not event.results["goals"]:
            self.notify("batch cancelled before any goal and mode finished", title="batch")
            return
        if event.saved is not None:
            self.open_results(event.saved, announce=False)
        else:
            self.show_results(event.results)
            self.results_path = None
            self.query_one("#results-path", Input).value = ""
        where = f", saved to {event.saved}" if event.saved else " (not saved)"
        done = f"done in {wall_s:.0f} s"
        what = f"cancelled; kept {kept}" if event.results.get("interrupted") else done
        self.notify(f"batch {what}{where}", title="batch")
        self.focus_default()

    def on_unmount(self) -> None:
        if self.batch_cancel is not None:  # the app is quitting: stop the batch's thread
            self.batch_cancel.set()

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
        for goal, modes in goals.items():
            for mode, m in modes.items():
                ci = m.get("wilson95")
                lo, hi = ci[:2] if isinstance(ci, list) and len(ci) >= 2 else (0.0, 1.0)
                failures = m.get("failures") if isinstance(m.get("failures"), dict) else {}
                fails = ", ".join(f"{k} {v}" for k, v in sorted(failures.items())) or "-"
                wall = self.wall_s[goal, mode] = _number(m.get("wall_s"))
                table.add_row(
                    Text(goal),
                    Text(MODE_SHORT.get(mode, mode)),
                    f"{m['success_rate']:.0%}",
                    f"{lo:.0%}-{hi:.0%}",
                    f"{_number(m.get('mean_replans')) or 0.0:.2f}",
                    Text(fails),
                    f"{wall:.1f}" if wall is not None else "-",
                )
        self.query_one("#fig6", IntervalChart).show(fig6_rows(data))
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
        self.query_one("#events", Static).update(out or Text("(no events)", "dim"))
        self.query_one("#events-box", VerticalScroll).scroll_home(animate=False)

    def on_data_table_row_highlighted(self, event: DataTable.RowHighlighted) -> None:
        event.stop()
        if event.data_table.id == "worlds" and event.row_key.value is not None:
            self.show_world(self.rows[int(event.row_key.value)])
