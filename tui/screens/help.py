"""The help screen: every screen's keys."""

from __future__ import annotations

from typing import ClassVar

from rich.table import Table
from textual.app import ComposeResult
from textual.binding import Binding, BindingType
from textual.containers import VerticalScroll
from textual.screen import ModalScreen
from textual.widgets import Static


class HelpScreen(ModalScreen[None]):
    BINDINGS: ClassVar[list[BindingType]] = [
        Binding("escape,q,question_mark", "dismiss", "Close help")
    ]

    def __init__(self, sections: dict[str, list[Binding]]) -> None:
        super().__init__()
        self.sections = sections

    def compose(self) -> ComposeResult:
        table = Table(title="batchlfd tui keys", expand=True, show_header=False)
        table.add_column("key", style="bold cyan", no_wrap=True, width=16)
        table.add_column("action")
        for section, bindings in self.sections.items():
            table.add_row(f"[bold underline]{section}[/]", "")
            for b in bindings:
                table.add_row(b.key_display or b.key, b.description)
        with VerticalScroll(id="help-box"):
            yield Static(table)
            yield Static(
                "ctrl+p: command palette (open screens, plan a goal)   esc: close", classes="dim"
            )
