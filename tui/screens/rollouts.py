"""Rollouts: a statistics results JSON (``batchlfd stats`` output) as a success-rate table and
bar chart; pick a world to replay its event log with failed checks in red.

Starting a batch from the UI is not offered: run ``batchlfd stats`` and open its JSON here.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import ClassVar

from rich.text import Text
from textual.app import ComposeResult
from textual.binding import Binding, BindingType
from textual.containers import Horizontal, Vertical, VerticalScroll
from textual.widgets import DataTable, Input, OptionList, Static
from textual.widgets.option_list import Option

from batchlfd.errors import BatchLfdError
from batchlfd.report import event_line

MODES = ("open-loop", "error-handling")


class ResultsError(BatchLfdError, ValueError):
    """A results file that cannot be read or is not a stats results JSON."""


# The fields each event kind needs (README, "Statistics results"), and their JSON types.
EVENT_FIELDS: dict[str, dict[str, type | tuple[type, ...]]] = {
    "plan": {"status": str, "plan": list},
    "check": {"check": str, "action": str, "ok": bool},
    "action": {"action": str},
    "perturbation": {"cube": str, "what": str},
    "stop": {"outcome": str},
}


def load_results(path: str | Path) -> dict:
    """Read and check a ``stats --out`` file: every goal and mode with a success rate in
    [0, 1], every per-world log with the fields the Rollouts tab shows. Raises ResultsError
    naming the file and the first bad field."""
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ResultsError(f"{path}: cannot read ({exc.strerror})") from None
    except UnicodeDecodeError as exc:
        raise ResultsError(f"{path}: not UTF-8 text (byte {exc.start})") from None
    except RecursionError:
        raise ResultsError(f"{path}: nested too deeply to be a results file") from None
    except ValueError as exc:  # JSONDecodeError, or an integer of thousands of digits
        where = f" at line {exc.lineno}" if isinstance(exc, json.JSONDecodeError) else ""
        raise ResultsError(f"{path}: not valid JSON ({str(exc).split(':')[0]}{where})") from None
    goals = data.get("goals") if isinstance(data, dict) else None
    if not isinstance(goals, dict) or not goals:
        raise ResultsError(
            f'{path}: expected {{"goals": {{goal: {{"open-loop": ..., "error-handling": ...}}}}}}'
        )
    for goal, modes in goals.items():
        if not isinstance(modes, dict):
            raise ResultsError(f"{path}: goals.{goal}: expected an object of modes")
        for mode, m in modes.items():
            key = f"goals.{goal}.{mode}"
            rate = m.get("success_rate") if isinstance(m, dict) else None
            if isinstance(rate, bool) or not isinstance(rate, int | float):
                raise ResultsError(f"{path}: {key}: missing success_rate")
            if not 0.0 <= rate <= 1.0:
                raise ResultsError(f"{path}: {key}.success_rate: {rate} is not a fraction in [0, 1]")
            _check_worlds(path, key, m.get("per_world", []))
    return data


def _check_worlds(path: Path, key: str, worlds) -> None:
    if not isinstance(worlds, list):
        raise ResultsError(f"{path}: {key}.per_world: expected a list")
    for i, w in enumerate(worlds):
        if not isinstance(w, dict):
            raise ResultsError(f"{path}: {key}.per_world[{i}]: expected an object")
        events = w.get("events", [])
        if not isinstance(events, list):
            raise ResultsError(f"{path}: {key}.per_world[{i}].events: expected a list")
        for j, ev in enumerate(events):
            at = f"{key}.per_world[{i}].events[{j}]"
            kind = ev.get("kind") if isinstance(ev, dict) else None
            if kind not in EVENT_FIELDS:
                raise ResultsError(f"{path}: {at}.kind: expected one of {', '.join(EVENT_FIELDS)}")
            for name, want in EVENT_FIELDS[kind].items():
                if not isinstance(ev.get(name), want):
                    raise ResultsError(f"{path}: {at}.{name}: missing or not a {_type_name(want)}")


def _type_name(want) -> str:
    return {str: "string", list: "list", bool: "boolean"}.get(want, "value")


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


def bar_chart(goals: dict, width: int = 20) -> Text:
    out = Text()
    for goal, modes in goals.items():
        for mode, m in modes.items():
            rate = float(m["success_rate"])
            full = round(rate * width)
            out.append(f"{goal} {mode}\n", "bold")
            out.append("█" * full, "green" if mode == "error-handling" else "blue")
            out.append("·" * (width - full), "dim")
            out.append(f" {rate:6.1%}\n")
    return out


class RolloutsPane(Vertical, can_focus=True):
    BINDINGS: ClassVar[list[BindingType]] = [
        Binding("o", "open", "Open results"),
        Binding("w", "worlds", "Worlds"),
        Binding("escape", "leave_field", "Leave the path field", show=False),
    ]

    def __init__(self, results: str | None = None, **kwargs) -> None:
        super().__init__(**kwargs)
        self.results_path = results
        self.worlds: list[dict] = []

    def compose(self) -> ComposeResult:
        yield Input(
            placeholder="results JSON path (enter to open)",
            value=self.results_path or "",
            id="results-path",
        )
        with Horizontal(id="rollout-top"):
            yield DataTable(id="rates", cursor_type="row")
            yield Static("no results loaded", id="chart")
        with Horizontal(id="rollout-bottom"):
            yield OptionList(id="worlds")
            with VerticalScroll(id="events-box"):
                yield Static("select a world", id="events")

    def on_mount(self) -> None:
        table = self.query_one("#rates", DataTable)
        table.add_columns("goal", "mode", "success", "95% CI", "replans", "failures")
        if self.results_path:
            self.open_results(self.results_path)

    def focus_default(self) -> None:
        """The world list (or the pane), never the path field: keys stay the app's."""
        worlds = self.query_one("#worlds", OptionList)
        if worlds.option_count:
            worlds.focus()
        else:
            self.focus()

    def action_leave_field(self) -> None:
        self.focus_default()

    def action_open(self) -> None:
        self.query_one("#results-path", Input).focus()

    def action_worlds(self) -> None:
        worlds = self.query_one("#worlds", OptionList)
        worlds.focus()
        if worlds.option_count and worlds.highlighted is None:
            worlds.highlighted = 0

    def on_input_submitted(self, event: Input.Submitted) -> None:
        event.stop()
        if event.value.strip():
            self.open_results(event.value.strip())

    def open_results(self, path: str) -> bool:
        try:
            data = load_results(path)
        except ResultsError as exc:
            self.notify(str(exc), severity="error", title="results")
            return False
        goals = data["goals"]
        table = self.query_one("#rates", DataTable)
        table.clear()
        worlds = self.query_one("#worlds", OptionList)
        worlds.clear_options()
        self.worlds = []
        for goal, modes in goals.items():
            for mode, m in modes.items():
                lo, hi = (m.get("wilson95") or [0.0, 1.0])[:2]
                fails = (
                    ", ".join(f"{k} {v}" for k, v in sorted((m.get("failures") or {}).items()))
                    or "-"
                )
                table.add_row(
                    Text(goal),
                    Text(mode),
                    f"{m['success_rate']:.0%}",
                    f"{lo:.0%}-{hi:.0%}",
                    f"{m.get('mean_replans', 0):.2f}",
                    Text(fails),
                )
                for w in m.get("per_world", []):
                    self.worlds.append(w)
                    bad = sum(
                        1
                        for e in w.get("events", [])
                        if e.get("kind") == "check" and e.get("ok") is False
                    )
                    label = Text(f"{goal} {mode} world {w.get('world')}: {w.get('outcome')}")
                    if bad:
                        label.append(f" ({bad} failed checks)", "red")
                    worlds.add_option(Option(label))
        self.query_one("#chart", Static).update(bar_chart(goals))
        self.results_path = path
        self.notify(f"opened {path}", title="results")
        return True

    def on_option_list_option_highlighted(self, event: OptionList.OptionHighlighted) -> None:
        event.stop()
        w = self.worlds[event.option_index]
        out = Text()
        out.append(
            f"world {w.get('world')}: {w.get('outcome')}, {w.get('actions', 0)} actions, "
            f"{w.get('replans', 0)} replans\n",
            "bold",
        )
        for ev in w.get("events", []):
            out.append_text(event_text(ev))
        self.query_one("#events", Static).update(out)
