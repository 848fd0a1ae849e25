"""A batch started from the Rollouts pane: ``n`` opens the form, ``run_batch`` runs in a
process of its own (``batch_process``: stepping CPU worlds would starve the UI's keys) that a
worker thread follows and reports by messages only, a progress bar follows each goal and mode,
each finished (goal, mode)'s rate shows as it comes, ``x`` cancels (the finished runs are
kept), and the results are shown in the pane when it ends, saved first where the form names
a file."""

from __future__ import annotations

import json
import threading
import time

from rich.text import Text
from textual import work
from textual.app import ComposeResult
from textual.containers import Vertical
from textual.message import Message
from textual.widgets import Input, ProgressBar, Static

from batchlfd.errors import BatchLfdError
from batchlfd.execute.batch import BatchCancelled, available_devices, run_batch
from batchlfd.execute.stats import wilson_interval
from batchlfd.files import atomic_write_text
from batchlfd.tui.screens.batch import BatchFormScreen, BatchRequest
from batchlfd.tui.worlds import MODE_SHORT


class BatchRunner:
    """The batch part of ``RolloutsPane``: its ``#batch-run`` widgets, the form, the worker,
    its messages and cancelling. The pane gives ``session``, ``rows``, ``results_path``,
    ``open_results``, ``show_results`` and ``focus_default``."""

    class Progress(Message):
        """``done`` of ``total`` rollouts of (goal, mode) have stopped."""

        def __init__(self, goal: str, mode: str, done: int, total: int) -> None:
            super().__init__()
            self.goal, self.mode, self.done, self.total = goal, mode, done, total

    class ModeDone(Message):
        """A (goal, mode) of the batch finished: ``successes`` of ``worlds``."""

        def __init__(self, goal: str, mode: str, successes: int, worlds: int) -> None:
            super().__init__()
            self.goal, self.mode, self.successes, self.worlds = goal, mode, successes, worlds

    class Ended(Message):
        """The batch ended: its results (None on an error, which ``error`` says), the file
        they were saved to (None: not saved) and whether it was cancelled."""

        def __init__(self, results: dict | None, saved: str | None, error: str = "") -> None:
            super().__init__()
            self.results, self.saved, self.error = results, saved, error

    # The batch runs in a process of its own; False: in the worker thread (tests that stand
    # in for the simulation in this process).
    batch_in_process = True

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.batch_cancel: threading.Event | None = None  # set while a batch runs
        self.batch_abandon = threading.Event()  # the UI quits: the batch's process goes at once
        self.batch_pid: int | None = None  # the batch's process, while one runs
        self.batch_started_s = 0.0
        self.batch_rates: list[Text] = []  # each finished (goal, mode)'s rate

    def compose_batch(self) -> ComposeResult:
        with Vertical(id="batch-run"):
            yield Static(id="batch-status")
            yield ProgressBar(id="batch-bar", show_eta=False)
            yield Static(id="batch-rates")

    @property
    def batch_running(self) -> bool:
        return self.batch_cancel is not None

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
                self.post_message(self.Progress(goal, mode, done, total))

        def finished(goal: str, mode: str, result) -> None:
            self.post_message(self.ModeDone(goal, mode, result.successes, result.worlds))
            if cancel.is_set():
                raise BatchCancelled

        try:
            if self.batch_in_process:
                from batchlfd.tui.batch_process import run_batch_process

                def mode_done(goal: str, mode: str, successes: int, worlds: int) -> None:
                    self.post_message(self.ModeDone(goal, mode, successes, worlds))

                results = run_batch_process(
                    request.params, scenario, schemas,
                    lambda g, m, d, t: progress(g, m, d, t) if not cancel.is_set() else None,
                    mode_done, cancel, self.batch_abandon,
                    started=lambda pid: setattr(self, "batch_pid", pid),
                )  # fmt: skip
                if results is None:  # the UI is quitting
                    return
            else:
                results = run_batch(request.params, scenario, schemas, progress, finished)
        except BatchLfdError as exc:
            self.post_message(self.Ended(None, None, str(exc)))
            return
        saved = None
        if request.save_path and results["goals"]:
            try:
                atomic_write_text(request.save_path, json.dumps(results) + "\n")
                saved = request.save_path
            except OSError as exc:
                self.post_message(self.Ended(results, None, f"{request.save_path}: {exc}"))
                return
        self.post_message(self.Ended(results, saved))

    def on_batch_runner_progress(self, event: Progress) -> None:
        self.query_one("#batch-status", Static).update(
            Text.assemble(
                "batch: ", (f"{event.goal} {event.mode}", "bold"),
                f" {event.done}/{event.total} rollouts", "  (x: cancel)",
            )
        )  # fmt: skip
        self.query_one("#batch-bar", ProgressBar).update(total=event.total, progress=event.done)

    def on_batch_runner_mode_done(self, event: ModeDone) -> None:
        lo, hi = wilson_interval(event.successes, event.worlds)
        rate = event.successes / event.worlds if event.worlds else 0.0
        line = Text.assemble(
            (f"{event.goal} {MODE_SHORT.get(event.mode, event.mode)} ", "bold"),
            f"{event.successes}/{event.worlds} {rate:.0%} ({lo:.0%}-{hi:.0%})",
        )
        self.batch_rates.append(line)
        self.query_one("#batch-rates", Static).update(Text("   ").join(self.batch_rates))

    def on_batch_runner_ended(self, event: Ended) -> None:
        self.batch_cancel = None
        self.remove_class("-batch")
        self.refresh_bindings()
        wall_s = time.monotonic() - self.batch_started_s
        if event.results is None:
            self.notify(event.error, severity="error", title="batch")
            return
        if event.error:
            self.notify(f"not saved: {event.error}", severity="error", title="batch")
        kept = ", ".join(f"{goal} ({' and '.join(modes)})" for goal, modes in event.results["goals"].items())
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
        if self.batch_cancel is not None:  # the app is quitting: stop the batch at once
            self.batch_cancel.set()
            self.batch_abandon.set()
