"""Messages the panes send to the app."""

from __future__ import annotations

from typing import TYPE_CHECKING

from textual.message import Message

if TYPE_CHECKING:
    from batchlfd.tui.session import Session


class JumpToFrames(Message):
    """Show frames of a demonstration on the Demonstration screen."""

    def __init__(self, demo: str, frame: int) -> None:
        super().__init__()
        self.demo, self.frame = demo, frame


class Relearned(Message):
    """Saved recordings (``paths``) joined the session's demonstrations: ``session`` is the
    session with them, its domain learned again from all recordings (None when learning
    failed: ``error`` says why). ``taught`` names the actions the new recordings support;
    ``error`` is also set when they taught nothing (the session then has them, unlearned)."""

    def __init__(
        self, session: Session | None, paths: tuple[str, ...], taught: tuple[str, ...] = (),
        error: str = "",
    ) -> None:  # fmt: skip
        super().__init__()
        self.session, self.paths, self.taught, self.error = session, paths, taught, error


class SceneGoal(Message):
    """The Record screen's arrangement is to be the goal: ``arrangement`` as goal ``name``."""

    def __init__(self, name: str, arrangement) -> None:
        super().__init__()
        self.name, self.arrangement = name, arrangement
