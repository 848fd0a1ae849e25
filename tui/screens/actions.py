"""Learned actions: parameters, preconditions and effects in words and in PDDL, the support
count and the source episodes (selecting one shows its frames on the Demonstration screen)."""

from __future__ import annotations

from typing import ClassVar

from rich.text import Text
from textual.app import ComposeResult
from textual.binding import Binding, BindingType
from textual.containers import Horizontal, VerticalScroll
from textual.widgets import OptionList, Static
from textual.widgets.option_list import Option

from batchlfd.learn.learning import ActionSchema
from batchlfd.report import literal_words
from batchlfd.tui.messages import JumpToFrames
from batchlfd.tui.session import Session, action_pddl
from batchlfd.tui.widgets.pddl import PddlView


def schema_words(s: ActionSchema) -> Text:
    """The action in words; where practice contributed, the support by origin, and for each
    literal the demonstrated and practised episodes that showed it."""
    out = Text()
    out.append(f"{s.name}", "bold")
    out.append(f"({', '.join(f'{p[1:]}: {t}' for p, t in s.parameters)})  ")
    by = s.support_by_origin()
    practised = by["practice"] > 0
    support = f"support {s.support}"
    if practised:
        support += f" ({by['demonstration']} demonstrated, {by['practice']} practised)"
    out.append(support + "\n", "cyan")
    shown = {(ls.kind, ls.literal): ls for ls in s.literal_support}

    def origin(kind: str, lit) -> str:
        ls = shown.get((kind, lit))
        if not practised or ls is None:
            return ""
        return f"  [{ls.demonstration} shown, {ls.practice} practised]"

    out.append("needs\n", "bold underline")
    for lit in sorted(s.preconditions):
        out.append(f"  • {literal_words(lit)}", "" if lit[2] else "yellow")
        out.append(origin("precondition", lit) + "\n", "dim")
    out.append("changes (+ becomes true, - becomes false)\n", "bold underline")
    for lit in sorted(s.effects, key=lambda lit: (lit[2], lit)):
        # A removed atom reads better as "- the gripper is empty" than as a negated phrase.
        out.append(
            f"  {'+' if lit[2] else '-'} {literal_words((lit[0], lit[1], True))}",
            "green" if lit[2] else "red",
        )
        out.append(origin("effect", lit) + "\n", "dim")
    return out


class ActionsPane(Horizontal, can_focus=True):
    BINDINGS: ClassVar[list[BindingType]] = [
        Binding("a", "focus_list('schemas')", "Actions"),
        Binding("e", "focus_list('sources')", "Source episodes"),
    ]

    def __init__(self, session: Session, **kwargs) -> None:
        super().__init__(**kwargs)
        self.session = session
        self.current: ActionSchema | None = None

    def compose(self) -> ComposeResult:
        yield OptionList(
            *(Option(Text(f"{s.name} ({s.support})"), id=s.name) for s in self.session.schemas),
            id="schemas",
        )
        with VerticalScroll(id="schema-detail"):
            yield Static(id="schema-words")
            yield PddlView(id="schema-pddl")
            yield Static("source episodes (enter: show frames)", classes="heading")
            yield OptionList(id="sources")

    def action_focus_list(self, which: str) -> None:
        self.query_one(f"#{which}", OptionList).focus()

    def focus_default(self) -> None:
        self.query_one("#schemas", OptionList).focus()

    def set_session(self, session: Session) -> None:
        """The actions of a new session; the one shown stays shown where it still exists."""
        shown = self.current.name if self.current is not None else None
        self.session = session
        schemas = self.query_one("#schemas", OptionList)
        schemas.clear_options()
        schemas.add_options(Option(Text(f"{s.name} ({s.support})"), id=s.name)
                            for s in session.schemas)  # fmt: skip
        names = [s.name for s in session.schemas]
        self.current = None
        if names:
            index = names.index(shown) if shown in names else 0
            schemas.highlighted = index
            self.show_schema(session.schemas[index])
        else:
            self.show_empty()

    def on_mount(self) -> None:
        if self.session.schemas:
            self.show_schema(self.session.schemas[0])
        else:
            self.show_empty()

    def show_empty(self) -> None:
        self.query_one("#schema-words", Static).update(
            "no learned actions (domain without actions.json)"
        )
        self.query_one("#schema-pddl", PddlView).show("")
        self.query_one("#sources", OptionList).clear_options()

    def show_schema(self, s: ActionSchema) -> None:
        self.current = s
        self.query_one("#schema-words", Static).update(schema_words(s))
        self.query_one("#schema-pddl", PddlView).show(
            action_pddl(self.session.domain_text(), s.name)
        )
        sources = self.query_one("#sources", OptionList)
        sources.clear_options()
        sources.add_options(
            Option(Text(
                f"{e.demo} #{e.index} {e.skill}({', '.join(e.objects)}) "
                + (f"frames {e.start_frame}-{e.end_frame}" if e.origin == "demonstration"
                   else "a trial in simulation")
            ))
            for e in s.sources
        )  # fmt: skip
        if s.sources:
            sources.highlighted = 0

    def on_option_list_option_highlighted(self, event: OptionList.OptionHighlighted) -> None:
        if event.option_list.id == "schemas":
            event.stop()
            self.show_schema(self.session.schemas[event.option_index])

    def on_option_list_option_selected(self, event: OptionList.OptionSelected) -> None:
        event.stop()
        if event.option_list.id == "schemas":
            self.show_schema(self.session.schemas[event.option_index])
            self.query_one("#sources", OptionList).focus()
        elif self.current is not None:
            e = self.current.sources[event.option_index]
            if e.origin != "demonstration":
                self.notify("a practice trial in simulation: it has no recording to show")
                return
            self.post_message(JumpToFrames(e.demo, e.start_frame))
