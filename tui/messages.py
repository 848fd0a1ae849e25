"""Messages the panes send to the app."""

from __future__ import annotations

from textual.message import Message


class JumpToFrames(Message):
    """Show frames of a demonstration on the Demonstration screen."""

    def __init__(self, demo: str, frame: int) -> None:
        super().__init__()
        self.demo, self.frame = demo, frame
