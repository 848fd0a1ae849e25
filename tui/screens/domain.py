"""Domain & problem: the learned PDDL domain and the problem of the selected goal."""

from __future__ import annotations

from typing import ClassVar

from rich.text import Text
from textual.app import ComposeResult
from textual.binding import Binding, BindingType
from textual.containers import Horizontal, Vertical, VerticalScroll
from textual.widgets import Select, Static

from batchlfd.errors import BatchLfdError
from batchlfd.tui.session import Session
from batchlfd.tui.widgets.pddl import PddlView


class DomainPane(Vertical, can_focus=True):
    BINDINGS: ClassVar[list[BindingType]] = [Binding("g", "next_goal", "Next goal")]

    def __init__(self, session: Session, **kwargs) -> None:
        super().__init__(**kwargs)
        self.session = session

    def compose(self) -> ComposeResult:
        goals = self.session.goals
        with Horizontal(classes="toolbar"):
            yield Static("goal ", classes="label")
            yield Select(
                [(Text(g), g) for g in goals], value=goals[0], allow_blank=False, id="domain-goal"
            )
        with Horizontal(id="pddl-columns"):
            with VerticalScroll(id="domain-scroll"):
                yield Static("domain.pddl", classes="heading")
                yield PddlView(id="domain-text")
            with VerticalScroll(id="problem-scroll"):
                yield Static("problem.pddl", classes="heading")
                yield PddlView(id="problem-text")

    def on_mount(self) -> None:
        self.query_one("#domain-text", PddlView).show(self.session.domain_text())
        self.show_goal(self.session.goals[0])

    def refresh_goals(self, session: Session) -> None:
        """The goal list of a session whose scenario gained a goal (a scene used as the goal)."""
        select = self.query_one("#domain-goal", Select)
        current = select.value
        select.set_options([(Text(g), g) for g in session.goals])
        if current in session.goals:
            select.value = current

    def set_session(self, session: Session) -> None:
        """The domain of a new session (learned again), and its problem for the goal shown."""
        if session.goals != self.session.goals:
            self.refresh_goals(session)
        self.session = session
        self.query_one("#domain-text", PddlView).show(session.domain_text())
        self.show_goal(str(self.query_one("#domain-goal", Select).value))

    def show_goal(self, goal: str) -> None:
        try:
            text = self.session.problem_text(goal)
        except BatchLfdError as exc:
            self.notify(str(exc), severity="error", title="problem")
            return
        self.query_one("#problem-text", PddlView).show(text)

    def on_select_changed(self, event: Select.Changed) -> None:
        event.stop()
        self.show_goal(str(event.value))

    def action_next_goal(self) -> None:
        sel = self.query_one("#domain-goal", Select)
        goals = self.session.goals
        sel.value = goals[(goals.index(str(sel.value)) + 1) % len(goals)]
