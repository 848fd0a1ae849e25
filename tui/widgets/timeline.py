"""A frame timeline: episodes as coloured spans on a bar, the current frame as a cursor."""

from __future__ import annotations

from collections.abc import Sequence

from rich.text import Text
from textual import events
from textual.message import Message
from textual.reactive import reactive
from textual.widget import Widget

from batchlfd.demo.recognition import Episode

SKILL_STYLES = {"pick": "#1f77b4", "release": "#2ca02c", "stack": "#d62728", "unstack": "#ff7f0e"}


class Timeline(Widget):
    """Click to move the cursor; posts ``Timeline.Seek`` with the frame."""

    DEFAULT_CSS = "Timeline { height: 3; }"
    frame: reactive[int] = reactive(0)

    class Seek(Message):
        def __init__(self, frame: int) -> None:
            super().__init__()
            self.frame = frame

    def __init__(self, frame_count: int = 1, episodes: Sequence[Episode] = (), **kwargs) -> None:
        super().__init__(**kwargs)
        self.frame_count = max(1, frame_count)
        self.episodes = tuple(episodes)

    def set_demo(self, frame_count: int, episodes: Sequence[Episode]) -> None:
        self.frame_count, self.episodes = max(1, frame_count), tuple(episodes)
        self.refresh()

    def _col(self, frame: int, width: int) -> int:
        return min(width - 1, frame * width // self.frame_count)

    def render(self) -> Text:
        width = max(10, self.size.width)
        bar = [("─", "dim")] * width
        labels = [" "] * width
        for ep in self.episodes:
            a, b = self._col(ep.start_frame, width), self._col(ep.end_frame, width)
            style = SKILL_STYLES.get(ep.name, "white")
            for c in range(a, b + 1):
                bar[c] = ("━" if c not in (a, b) else "┃", f"bold {style}")
            for k, ch in enumerate(ep.name[: max(0, b - a - 1)]):
                labels[a + 1 + k] = ch
        cur = self._col(self.frame, width)
        out = Text()
        out.append("".join(labels) + "\n", "dim")
        for ch, style in bar:
            out.append(ch, style)
        out.append("\n" + " " * cur + "▲", style="bold yellow")
        return out

    def on_click(self, event: events.Click) -> None:
        width = max(10, self.size.width)
        self.post_message(self.Seek(min(self.frame_count - 1, event.x * self.frame_count // width)))
