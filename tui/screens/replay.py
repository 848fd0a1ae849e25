"""Replay: a rollout's poses played back at their real speed in the Demonstration's scene
view (top and side), its events as marks on the timeline and listed beside the scene, the
current event (the most recent at the frame shown) in a line under it. Opened from the
Rollouts world list (r) or with a replay file (``BatchlfdApp(replay=...)``)."""

from __future__ import annotations

from typing import ClassVar

from rich.text import Text
from textual.app import ComposeResult
from textual.binding import Binding, BindingType
from textual.containers import Horizontal, VerticalScroll
from textual.reactive import reactive
from textual.screen import Screen
from textual.widgets import Footer, Static

from batchlfd.report import event_line
from batchlfd.tui.playback import PlaybackTimer, parse_position
from batchlfd.tui.replays import RolloutReplay, stands_out
from batchlfd.tui.screens.goto import GoToScreen
from batchlfd.tui.widgets.event_timeline import EventTimeline
from batchlfd.tui.widgets.scene_view import SceneView
from batchlfd.tui.worlds import MODE_SHORT

FALLBACK_COLORS = ("#d62728", "#2ca02c", "#1f77b4", "#e6c229", "#9467bd", "#8c564b")
KIND_STYLES = {"plan": "cyan", "check": "green", "perturbation": "bold yellow", "stop": "bold"}


def event_style(ev: dict) -> str:
    if ev.get("kind") == "check" and ev.get("ok") is False:
        return "bold red"
    return KIND_STYLES.get(str(ev.get("kind")), "")


class EventList(VerticalScroll, can_focus=False):
    """Scrolls with the shown event (and the mouse); never takes the keys of the screen."""


class ReplayScreen(PlaybackTimer, Screen[None]):
    """One replay over the tabs; esc or q goes back to them (the Rollouts world list when
    opened from there)."""

    BINDINGS: ClassVar[list[BindingType]] = [
        Binding("space", "play", "Play/pause"),
        Binding("right", "step(1)", "Next frame", show=False),
        Binding("left", "step(-1)", "Prev frame", show=False),
        Binding("right_square_bracket", "event(1)", "Next event", key_display="]"),
        Binding("left_square_bracket", "event(-1)", "Prev event", key_display="[", show=False),
        Binding("shift+right", "event(1)", "Next event", show=False),
        Binding("shift+left", "event(-1)", "Prev event", show=False),
        Binding("home", "go(0)", "First frame", show=False),
        Binding("end", "go(-1)", "Last frame", show=False),
        Binding("g", "go_to", "Go to", show=False),
        Binding("escape,q", "back", "Back", key_display="esc"),
    ]
    frame: reactive[int] = reactive(-1, init=False)

    def __init__(self, replay: RolloutReplay, scenario, **kwargs) -> None:
        super().__init__(**kwargs)
        self.replay = replay
        self.scenario = scenario
        self.event = -1  # the event shown: the frame's most recent, or the one [ ] went to

    @property
    def last_frame(self) -> int:
        return self.replay.demo.frame_count - 1

    def scene_view(self) -> SceneView:
        """The scenario's colours by cube name; the robot side's area, the replay's frame."""
        demo, sc = self.replay.demo, self.scenario
        by_name = {c.name: c.color for c in sc.cubes} if sc is not None else {}
        colors = [by_name.get(n, FALLBACK_COLORS[i % len(FALLBACK_COLORS)])
                  for i, n in enumerate(demo.cube_names)]  # fmt: skip
        side = sc.sides.get("robot") if sc is not None else None
        view = SceneView(demo.cube_names, colors, demo.edges_m, side.area_m if side else None,
                         robot=self.replay.robot, id="replay-scene")  # fmt: skip
        view.border_title = "robot side"
        return view

    def compose(self) -> ComposeResult:
        yield Static(id="replay-title")
        with Horizontal(id="replay-body"):
            yield self.scene_view()
            events_box = EventList(id="replay-events-box")
            events_box.border_title = f"events ({len(self.replay.events)})"
            with events_box:
                yield Static(id="replay-events")
        yield Static(id="replay-event")
        yield EventTimeline(id="replay-timeline")
        yield Footer()

    def on_mount(self) -> None:
        r = self.replay
        frames = [r.event_frame(i) for i in range(len(r.events))]
        self.query_one(EventTimeline).set_events(r.demo.frame_count, r.events, frames)
        self.show(0)

    def show(self, frame: int, event: int | None = None) -> None:
        """Show ``frame`` (clamped) and event ``event`` (None: the frame's most recent)."""
        frame = min(max(0, frame), self.last_frame)
        self.event = self.replay.event_at(frame) if event is None else event
        if self.frame == frame:
            self.redraw()
        self.frame = frame

    def watch_frame(self, frame: int) -> None:
        if frame >= 0:
            self.redraw()

    def redraw(self) -> None:
        r, frame = self.replay, self.frame
        demo = r.demo
        self.query_one("#replay-scene", SceneView).show(
            demo.cube_pos_m[frame], demo.hand_pos_m[frame], demo.hand_closed[frame]
        )
        self.query_one(EventTimeline).frame = frame
        self.query_one("#replay-title", Static).update(
            Text.assemble(
                ("▶ " if self.playing else "", "bold green"),
                (f"{r.goal} {MODE_SHORT.get(r.mode, r.mode)} rollout {r.rollout}", "bold"),
                (f" ({r.robot})" if r.robot else "", "dim"),
                " ", (r.outcome, "bold green" if r.outcome == "success" else "bold red"),
                "  ", (f"frame {frame}/{self.last_frame}", "bold cyan"),
                f"  t={demo.t_s[frame]:.2f}/{demo.t_s[-1]:.2f} s",
            )
        )  # fmt: skip
        self.query_one("#replay-event", Static).update(self.event_text())
        self.show_events()

    def event_text(self) -> Text:
        """The shown event in one line: its number, time and ``event_line``."""
        if self.event < 0:
            return Text("no event yet", "dim")
        ev = self.replay.events[self.event]
        return Text.assemble(
            (f"{self.event + 1}/{len(self.replay.events)} {self.replay.event_t_s[self.event]:.2f} s ",
             "dim"),
            (event_line(ev), event_style(ev)),
            no_wrap=True, overflow="ellipsis",
        )  # fmt: skip

    def show_events(self) -> None:
        """Every event on a line of its own, the shown one highlighted and kept in sight."""
        out = Text()  # one line an event (the style sheet cuts long ones)
        for i, ev in enumerate(self.replay.events):
            mark = "▶" if i == self.event else ("!" if stands_out(ev) else " ")
            style = event_style(ev) + (" reverse" if i == self.event else "")
            out.append(
                f"{mark}{self.replay.event_t_s[i]:6.2f} ", "reverse" if i == self.event else "dim"
            )
            out.append(event_line(ev), style.strip())
            if i < len(self.replay.events) - 1:
                out.append("\n")
        self.query_one("#replay-events", Static).update(out or Text("(no events)", "dim"))
        box = self.query_one("#replay-events-box", EventList)
        if self.event >= 0:
            rows = max(1, box.scrollable_content_region.height)
            top = box.scroll_y
            if not top <= self.event < top + max(1, rows - 2):  # a line or two of what comes
                box.scroll_to(y=max(0, self.event - rows // 3), animate=False)

    def seek(self, frame: int, event: int | None = None) -> None:
        """Show ``frame``; playback goes on from there."""
        self.show(frame, event)
        self.restart_playback()

    def action_step(self, delta: int) -> None:
        self.seek(self.frame + delta)

    def action_go(self, frame: int) -> None:
        """Frame ``frame``; a negative one counts from the end (-1: the last)."""
        self.seek(frame if frame >= 0 else self.last_frame + 1 + frame)

    def action_event(self, delta: int) -> None:
        """The next (previous) event, one by one also where several share a time."""
        index = self.event + delta
        if 0 <= index < len(self.replay.events):
            self.seek(self.replay.event_frame(index), index)

    def playback_t_s(self):
        """The replay's frame times, (frame_count,) s: what play plays."""
        return self.replay.demo.t_s

    def show_frame(self, frame: int) -> None:
        self.show(frame)

    def show_playing(self) -> None:
        self.redraw()

    def action_go_to(self) -> None:
        demo = self.replay.demo
        hint = (f"{self.replay.title}: frames 0-{self.last_frame}, {demo.duration_s:.2f} s "
                "(enter: go, esc: cancel)")  # fmt: skip
        self.app.push_screen(GoToScreen(hint), self.go_to)

    def go_to(self, text: str | None) -> None:
        if not text or not text.strip():
            return
        try:
            self.seek(parse_position(text, self.replay.demo.t_s))
        except ValueError as exc:
            self.notify(str(exc), severity="warning", title="go to")

    def action_back(self) -> None:
        self.pause()
        self.dismiss()

    def on_timeline_seek(self, event: EventTimeline.Seek) -> None:
        self.seek(event.frame)
