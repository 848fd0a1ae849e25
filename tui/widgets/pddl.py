"""PDDL text, syntax highlighted (PDDL is an s-expression language: the lisp lexer fits)."""

from __future__ import annotations

import re

from rich.syntax import Syntax
from textual.widgets import Static


def pddl_syntax(text: str) -> Syntax:
    # PDDLWriter indents init atoms by 13 spaces; too wide for an 80-column terminal.
    text = re.sub(r"(?m)^ {5,}", "   ", text)
    return Syntax(text, "lisp", theme="monokai", word_wrap=True, background_color="default")


class PddlView(Static):
    DEFAULT_CSS = "PddlView { height: auto; }"

    def show(self, text: str) -> None:
        self.pddl_text = text
        self.update(pddl_syntax(text))
