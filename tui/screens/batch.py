"""Start a batch: a modal form of what ``batchlfd stats`` takes (goals, worlds,
perturbations, seed, device, planner) and where to save the results. Dismissed with a
:class:`BatchRequest` (checked with ``check_parameters``: an error shows in the form) or None."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

from rich.text import Text
from textual.app import ComposeResult
from textual.binding import Binding, BindingType
from textual.containers import Horizontal, Vertical
from textual.screen import ModalScreen
from textual.widget import Widget
from textual.widgets import Footer, Input, Select, SelectionList, Static

from batchlfd.execute.batch import BatchError, BatchParameters, check_parameters
from batchlfd.plan.solve import PLANNERS
from batchlfd.scene import Scenario

RATES = "rates"  # the perturbation choice that takes the rates field


def form_row(label: str, field: Widget, extra_class: str = "") -> Horizontal:
    """One labelled field of the form."""
    classes = f"form-row {extra_class}".strip()
    return Horizontal(Static(label, classes="form-label"), field, classes=classes)


@dataclass(frozen=True)
class BatchRequest:
    params: BatchParameters
    save_path: str | None  # the results JSON to write (None: shown, not saved)


def _count(text: str, name: str, least: int) -> int:
    try:
        value = int(text.strip())
    except ValueError:
        raise BatchError(f"{name}: {text.strip()!r} is not a whole number") from None
    if value < least:
        raise BatchError(f"{name} must be at least {least}, got {value}")
    return value


class BatchFormScreen(ModalScreen[BatchRequest | None]):
    BINDINGS: ClassVar[list[BindingType]] = [
        Binding("ctrl+r", "run", "Run the batch"),
        Binding("escape", "cancel", "Cancel"),
    ]

    def __init__(
        self, scenario: Scenario, devices: Sequence[str], planner: str, goal: str | None = None
    ) -> None:
        super().__init__()
        self.scenario = scenario
        self.devices = list(devices)
        self.planner = planner if planner in PLANNERS else next(iter(PLANNERS))
        self.first_goal = goal if goal in scenario.goals else next(iter(scenario.goals))

    def compose(self) -> ComposeResult:
        presets = list(self.scenario.perturbation_presets)
        with Vertical(id="batch-box"):
            yield Static(f"new batch on {self.scenario.name}", classes="heading", markup=False)
            yield form_row("goals", SelectionList(
                *[(Text(g), g, g == self.first_goal) for g in self.scenario.goals],
                id="batch-goals", compact=True,
            ), "-goals")  # fmt: skip
            yield form_row("worlds", Input("2", id="batch-worlds", type="integer", compact=True))
            yield form_row("perturbations", Select(
                [(Text(p), p) for p in presets] + [(Text("rates below"), RATES)],
                value="default" if "default" in presets else RATES, allow_blank=False,
                id="batch-preset", compact=True,
            ))  # fmt: skip
            yield form_row("rates", Input(
                placeholder="name=rate[:magnitude],... e.g. drop=0.05,displace=0.1:0.08",
                id="batch-rates", compact=True,
            ))  # fmt: skip
            yield form_row("seed", Input("0", id="batch-seed", type="integer", compact=True))
            yield form_row("device", Select(
                [(d, d) for d in self.devices], value=self.devices[0], allow_blank=False,
                id="batch-device", compact=True,
            ))  # fmt: skip
            yield form_row("planner", Select(
                [(p, p) for p in PLANNERS], value=self.planner, allow_blank=False,
                id="batch-planner", compact=True,
            ))  # fmt: skip
            yield form_row("save to", Input(
                placeholder="results JSON (empty: show, do not save)", id="batch-save",
                compact=True,
            ))  # fmt: skip
            yield Static("", id="batch-error")
            yield Static(
                "tab: next field  space: choose goal  enter/ctrl+r: run  esc: cancel",
                id="batch-hint",
            )
        yield Footer()

    def on_mount(self) -> None:
        self.query_one("#batch-worlds", Input).focus()

    def request(self) -> BatchRequest:
        """The form as a request; raises BatchError naming the first bad field."""
        goals = tuple(self.query_one("#batch-goals", SelectionList).selected)
        preset = self.query_one("#batch-preset", Select).value
        perturb = (
            self.query_one("#batch-rates", Input).value.strip() if preset == RATES else str(preset)
        )
        if not perturb:
            raise BatchError("rates: give name=rate[:magnitude],... or choose a preset")
        params = BatchParameters(
            goals=tuple(g for g in self.scenario.goals if g in goals),
            worlds=_count(self.query_one("#batch-worlds", Input).value, "worlds", 1),
            perturb=perturb,
            seed=_count(self.query_one("#batch-seed", Input).value, "seed", 0),
            device=str(self.query_one("#batch-device", Select).value),
            planner=str(self.query_one("#batch-planner", Select).value),
        )
        check_parameters(params, self.scenario)
        save = self.query_one("#batch-save", Input).value.strip()
        if save and Path(save).is_dir():
            raise BatchError(f"save to: {save} is a directory; name a .json file in it")
        if save and not Path(save).parent.is_dir():
            raise BatchError(f"save to: no directory {Path(save).parent}")
        if save and Path(save).exists():  # a results file is never replaced unasked
            raise BatchError(f"save to: {save} exists already; name another file")
        return BatchRequest(params, save or None)

    def action_run(self) -> None:
        try:
            request = self.request()
        except BatchError as exc:
            self.query_one("#batch-error", Static).update(Text(str(exc), "bold red"))
            return
        self.dismiss(request)

    def on_input_submitted(self, event: Input.Submitted) -> None:
        event.stop()
        self.action_run()

    def on_input_changed(self, event: Input.Changed) -> None:
        if event.input.id == "batch-rates" and event.value.strip():
            self.query_one("#batch-preset", Select).value = RATES

    def action_cancel(self) -> None:
        self.dismiss(None)
