"""A rollout's timeline: its events as marks on the frame bar (perturbations and failed
checks loudest), the current frame as a cursor. Clicks seek like the Demonstration's."""

from __future__ import annotations

from collections.abc import Sequence

from rich.text import Text

from batchlfd.tui.widgets.timeline import Timeline

# kind -> (mark above the bar, mark on the bar, style, rank: the higher wins a shared column)
MARKS = {
    "failed": ("✗", "┃", "bold red", 5),
    "perturbation": ("!", "┃", "bold yellow", 4),
    "stop": ("■", "┃", "bold", 3),
    "plan": ("P", "┃", "cyan", 2),
    "action": (" ", "┆", "#5f87af", 1),
    "check": (" ", "╎", "green", 0),
}


def mark_kind(ev: dict) -> str:
    if ev.get("kind") == "check" and ev.get("ok") is False:
        return "failed"
    return str(ev.get("kind"))


class EventTimeline(Timeline):
    """``set_events(frame_count, events, frames)``: ``frames`` holds each event's frame."""

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self.marks: tuple[tuple[int, str], ...] = ()  # (frame, mark kind) per event

    def set_events(self, frame_count: int, events: Sequence[dict], frames: Sequence[int]) -> None:
        self.frame_count = max(1, frame_count)
        self.marks = tuple((f, mark_kind(ev)) for ev, f in zip(events, frames, strict=True))
        self.refresh()

    def render(self) -> Text:
        width = max(10, self.size.width)
        best: dict[int, str] = {}
        for frame, kind in self.marks:
            c = self._col(frame, width)
            if kind in MARKS and (c not in best or MARKS[kind][3] > MARKS[best[c]][3]):
                best[c] = kind
        out = Text()
        for row in (0, 1):  # the marks above the bar, then the bar
            for c in range(width):
                kind = best.get(c)
                if kind is None:
                    out.append(" " if row == 0 else "─", "dim")
                else:
                    out.append(MARKS[kind][row], MARKS[kind][2])
            out.append("\n")
        out.append(" " * self._col(self.frame, width) + "▲", style="bold yellow")
        return out
