"""Plan: choose a goal, plan it in a worker thread, step through the plan with the symbolic
state before and after each action (the learned schemas applied with batchlfd.learn.symbolic).

``t`` shows Fig. 7 instead (planning time against domain size, per planner) from a
``batchlfd bench planner`` JSON: the one the app was given, or one opened by its path here.
"""

from __future__ import annotations

from pathlib import Path
from typing import ClassVar

from rich.text import Text
from textual import work
from textual.app import ComposeResult
from textual.binding import Binding, BindingType
from textual.containers import Horizontal, Vertical, VerticalScroll
from textual.message import Message
from textual.widgets import Input, OptionList, Select, Static
from textual.widgets.option_list import Option
from textual.worker import get_current_worker

from batchlfd.errors import BatchLfdError
from batchlfd.learn.symbolic import apply, failed, preconditions
from batchlfd.plan.solve import PlanOutcome
from batchlfd.symbols import State, atom_text
from batchlfd.tui.planner_times import PlannerTimesError, load_planner_times
from batchlfd.tui.session import Session
from batchlfd.tui.widgets.time_chart import PlannerTimesChart


def state_diff(before: State, after: State) -> Text:
    out = Text()
    for atom in sorted(before | after):
        if atom in after and atom not in before:
            out.append(f"+ {atom_text(atom)}\n", "bold green")
        elif atom in before and atom not in after:
            out.append(f"- {atom_text(atom)}\n", "bold red")
        else:
            out.append(f"  {atom_text(atom)}\n", "dim")
    return out


class PlanPane(Vertical, can_focus=True):
    BINDINGS: ClassVar[list[BindingType]] = [
        Binding("p", "plan", "Plan goal"),
        Binding("g", "next_goal", "Next goal"),
        Binding("t", "times", "Fig. 7"),
        Binding("escape", "leave_field", "Leave the path field", show=False),
    ]

    class Planned(Message):
        def __init__(self, goal: str, outcome: PlanOutcome | None, error: str = "") -> None:
            super().__init__()
            self.goal, self.outcome, self.error = goal, outcome, error

    def __init__(self, session: Session, planner_times: str | Path | None = None, **kwargs) -> None:
        super().__init__(**kwargs)
        self.session = session
        self.times_path = str(planner_times) if planner_times is not None else None
        self.outcome: PlanOutcome | None = None
        self.states: list[State] = []

    def compose(self) -> ComposeResult:
        goals = self.session.goals
        with Horizontal(classes="toolbar"):
            yield Static("goal ", classes="label")
            yield Select([(Text(g), g) for g in goals], value=goals[0], allow_blank=False, id="plan-goal")
            yield Static(f" planner: {self.session.planner}  (p: plan)", id="plan-status")
        with Horizontal(id="plan-body"):
            yield OptionList(id="plan-steps")
            with VerticalScroll(id="plan-state"):
                yield Static("press p to plan the selected goal", id="plan-detail")
        with Vertical(id="fig7-box"):
            yield Input(
                placeholder="planner benchmark JSON path (batchlfd bench planner), enter to open",
                value=self.times_path or "",
                id="times-path",
            )
            yield PlannerTimesChart(id="fig7")

    def on_mount(self) -> None:
        if self.times_path:
            self.open_times(self.times_path, announce=False)

    def action_times(self) -> None:
        """Fig. 7 or the plan; Fig. 7 without a file loaded starts in its path field."""
        self.toggle_class("-fig7")
        if self.has_class("-fig7") and not self.query_one("#fig7", PlannerTimesChart).rows:
            self.query_one("#times-path", Input).focus()
        elif not self.has_class("-fig7"):
            self.focus()

    def action_leave_field(self) -> None:
        self.focus()

    def on_input_submitted(self, event: Input.Submitted) -> None:
        event.stop()
        if event.value.strip():
            self.open_times(event.value.strip())

    def open_times(self, path: str, announce: bool = True) -> bool:
        try:
            rows = load_planner_times(path)
        except PlannerTimesError as exc:
            self.notify(str(exc), severity="error", title="planner times")
            return False
        self.query_one("#fig7", PlannerTimesChart).show(rows)
        self.times_path = path
        self.add_class("-fig7")
        if announce:
            self.focus()
            self.notify(f"opened {path}", title="planner times")
        return True

    @property
    def goal(self) -> str:
        return str(self.query_one("#plan-goal", Select).value)

    def action_next_goal(self) -> None:
        goals = self.session.goals
        self.query_one("#plan-goal", Select).value = goals[
            (goals.index(self.goal) + 1) % len(goals)
        ]

    def focus_is_here(self) -> bool:
        """Whether the focus is on this pane or a widget in it (the person is looking here)."""
        focused = self.app.focused
        return focused is not None and (focused is self or self in focused.ancestors)

    def action_plan(self, goal: str | None = None) -> None:
        if goal is not None:
            self.query_one("#plan-goal", Select).value = goal
        goal = goal or self.goal
        self.query_one("#plan-status", Static).update(
            Text(f" planning {goal} with {self.session.planner} …")
        )
        self.plan_worker(goal)

    def refresh_goals(self, session: Session) -> None:
        """The goal list of a session whose scenario gained a goal (a scene used as the goal)."""
        select = self.query_one("#plan-goal", Select)
        current = select.value
        select.set_options([(Text(g), g) for g in session.goals])
        if current in session.goals:
            select.value = current

    def set_session(self, session: Session) -> None:
        """A new session. Where its domain was learned again, the plan shown is stale: the
        selected goal is planned again with the new domain."""
        relearned = session.domain is not self.session.domain
        if session.goals != self.session.goals:
            self.refresh_goals(session)
        self.session = session
        if not relearned:
            return
        self.outcome, self.states = None, []
        self.query_one("#plan-steps", OptionList).clear_options()
        self.query_one("#plan-detail", Static).update(
            Text(f"domain learned again from {len(session.analyses)} recordings")
        )
        self.action_plan()

    @work(thread=True, exclusive=True)
    def plan_worker(self, goal: str) -> None:
        worker = get_current_worker()
        session = self.session
        try:
            message = self.Planned(goal, session.plan(goal))
        except BatchLfdError as exc:
            message = self.Planned(goal, None, str(exc))
        if not worker.is_cancelled:  # a newer plan (another goal or domain) replaced this one
            self.post_message(message)

    def on_plan_pane_planned(self, event: Planned) -> None:
        status = self.query_one("#plan-status", Static)
        steps = self.query_one("#plan-steps", OptionList)
        steps.clear_options()
        detail = self.query_one("#plan-detail", Static)
        if event.outcome is None:
            status.update(Text(f" {event.goal}: error"))
            detail.update(Text(event.error, "bold red"))
            self.notify(event.error, severity="error", title="planner")
            return
        o = self.outcome = event.outcome
        status.update(
            Text.assemble(
                f" {event.goal}: ",
                (o.status, "bold green" if o.ok else "bold red"),
                f" by {o.planner} in {o.time_s:.2f} s, {len(o.plan)} actions",
            )
        )
        self.states = [self.session.init]
        schemas = self.session.schema_by_name
        for s in o.plan:
            if s.action not in schemas:
                break
            self.states.append(apply(schemas[s.action], s.args, self.states[-1]))
        steps.add_options(Option(Text(f"{k + 1}. {s.text()}")) for k, s in enumerate(o.plan))
        if not o.ok:
            detail.update(Text(f"{o.status}: {o.reason}", "bold red"))
        elif o.plan:
            steps.highlighted = 0
            if self.focus_is_here():  # a plan made in the background moves no focus
                steps.focus()
        else:
            detail.update(o.reason or "empty plan")

    def on_option_list_option_highlighted(self, event: OptionList.OptionHighlighted) -> None:
        event.stop()
        o = self.outcome
        k = event.option_index
        if o is None or k >= len(o.plan):
            return
        step = o.plan[k]
        schema = self.session.schema_by_name.get(step.action)
        detail = self.query_one("#plan-detail", Static)
        if schema is None or k + 1 >= len(self.states):
            detail.update(Text(f"{step.text()}: no learned schema {step.action!r} to apply"))
            return
        before, after = self.states[k], self.states[k + 1]
        bad = failed(preconditions(schema, step.args), before)
        out = Text.assemble((f"step {k + 1}: {step.text()}\n", "bold"))
        out.append(
            "preconditions hold\n"
            if not bad
            else "preconditions FAIL: " + ", ".join(b.text() for b in bad) + "\n",
            "green" if not bad else "bold red",
        )
        out.append("state before → after (+ added, - removed)\n", "underline")
        out.append_text(state_diff(before, after))
        detail.update(out)

    def on_select_changed(self, event: Select.Changed) -> None:
        event.stop()
