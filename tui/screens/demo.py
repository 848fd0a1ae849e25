"""Demonstration: play a recording at its real speed or scrub it frame by frame, episode
by episode or to a frame or time, with the scene, the recogniser's phase, the true atoms and
the recognised episodes."""

from __future__ import annotations

from typing import ClassVar

from rich.text import Text
from textual.app import ComposeResult
from textual.binding import Binding, BindingType
from textual.containers import Horizontal, Vertical, VerticalScroll
from textual.reactive import reactive
from textual.widgets import OptionList, Static
from textual.widgets.option_list import Option

from batchlfd.demo.recognition import Phase
from batchlfd.symbols import format_state, state_of
from batchlfd.tui.playback import PlaybackTimer, parse_position
from batchlfd.tui.screens.goto import GoToScreen
from batchlfd.tui.session import Session
from batchlfd.tui.widgets.scene_view import SceneView
from batchlfd.tui.widgets.timeline import Timeline


class DemoPane(PlaybackTimer, Vertical, can_focus=True):
    BINDINGS: ClassVar[list[BindingType]] = [
        Binding("space", "play", "Play/pause"),
        Binding("right", "step(1)", "Next frame", show=False),
        Binding("left", "step(-1)", "Prev frame", show=False),
        Binding("shift+right", "step(10)", "+10 frames", show=False),
        Binding("shift+left", "step(-10)", "-10 frames", show=False),
        Binding("home", "go(0)", "First frame", show=False),
        Binding("end", "go(-1)", "Last frame", show=False),
        Binding("g", "go_to", "Go to frame/time"),
        Binding("n", "episode(1)", "Next episode", show=False),
        Binding("p", "episode(-1)", "Prev episode", show=False),
        Binding("d", "demo(1)", "Next demo"),
        Binding("D,shift+d", "demo(-1)", "Prev demo", key_display="shift+d", show=False),
    ]
    frame: reactive[int] = reactive(0)

    def __init__(self, session: Session, **kwargs) -> None:
        super().__init__(**kwargs)
        self.session = session
        self.demo_index = 0

    @property
    def analysis(self):
        return self.session.analyses[self.demo_index]

    def compose(self) -> ComposeResult:
        sc = self.session.scenario
        yield Static(id="demo-title")
        with Horizontal(id="demo-body"):
            yield SceneView.for_scenario(sc, id="scene")
            with Vertical(id="demo-side"):
                yield Static(id="phase")
                with VerticalScroll(id="atoms-box"):
                    yield Static(id="atoms")
                yield OptionList(id="episodes")
        yield Timeline(id="timeline")

    def on_mount(self) -> None:
        self.load_demo(0)

    def set_session(self, session: Session, show: str | None = None) -> None:
        """Show the demonstrations of a new session: recording ``show`` if given, else the
        one shown before (by name), else the first."""
        name = show or (self.analysis.demo.name if self.session.analyses else None)
        self.session = session
        index = session.demo_index(name) if name else None
        self.load_demo(index or 0, self.frame if index is not None and show is None else 0)

    def load_demo(self, index: int, frame: int = 0) -> None:
        self.pause(redraw=False)  # another recording: playback stops
        if not self.session.analyses:
            self.query_one("#demo-title", Static).update("no demonstrations loaded")
            return
        self.demo_index = index % len(self.session.analyses)
        a = self.analysis
        self.query_one(Timeline).set_demo(a.demo.frame_count, a.recognition.episodes)
        eps = self.query_one("#episodes", OptionList)
        eps.clear_options()
        eps.add_options(
            Option(Text(f"{e.index}: {e.label()}  [{e.start_frame}-{e.end_frame}]"), id=str(e.index))
            for e in a.recognition.episodes
        )
        self.frame = -1  # force a redraw even when the frame number stays the same
        self.frame = min(max(0, frame), a.demo.frame_count - 1)

    def watch_frame(self, frame: int) -> None:
        if frame < 0 or not self.session.analyses:
            return
        a = self.analysis
        demo, rec = a.demo, a.recognition
        self.query_one("#scene", SceneView).show(
            demo.cube_pos_m[frame], demo.hand_pos_m[frame], demo.hand_closed[frame]
        )
        self.query_one(Timeline).frame = frame
        ep = self.episode_at(frame)
        self.query_one("#demo-title", Static).update(
            Text.assemble(
                ("▶ " if self.playing else "", "bold green"),
                (f"{demo.name}", "bold"),
                f"  ({self.demo_index + 1}/{len(self.session.analyses)})  ",
                (f"frame {frame}/{demo.frame_count - 1}", "bold cyan"),
                f"  t={demo.t_s[frame] - demo.t_s[0]:.2f}/{demo.t_s[-1] - demo.t_s[0]:.2f} s  ",
                (f"episode {ep.index}: {ep.label()}" if ep else "between episodes", "italic"),
            )
        )
        phase = Phase(int(rec.phase[frame])).name
        held = int(rec.held[frame])
        held_name = demo.cube_names[held] if held >= 0 else "nothing"
        self.query_one("#phase", Static).update(
            Text.assemble("state: ", (phase, "bold magenta"), "   held: ", (held_name, "bold"))
        )
        atoms = format_state(state_of(a.tables, frame, demo.cube_names))
        self.query_one("#atoms", Static).update(Text("\n".join(atoms) or "(no true atoms)"))
        if ep is not None:
            eps = self.query_one("#episodes", OptionList)
            idx = list(rec.episodes).index(ep)
            if eps.highlighted != idx:
                eps.highlighted = idx

    def episode_at(self, frame: int):
        """The episode shown at `frame`: on the frame where one ends and the next starts (a
        Release starts where its Pick ended), the one that starts there."""
        here = [e for e in self.analysis.recognition.episodes if e.start_frame <= frame <= e.end_frame]
        return max(here, key=lambda e: e.start_frame) if here else None

    def seek(self, frame: int) -> None:
        """Show ``frame`` (clamped to the recording); playback goes on from there."""
        if not self.session.analyses:
            return
        self.frame = min(max(0, frame), self.analysis.demo.frame_count - 1)
        self.restart_playback()

    def action_step(self, delta: int) -> None:
        self.seek(self.frame + delta)

    def action_go(self, frame: int) -> None:
        """Frame ``frame``; a negative one counts from the end (-1: the last)."""
        if self.session.analyses:
            self.seek(frame if frame >= 0 else self.analysis.demo.frame_count + frame)

    def playback_t_s(self):
        """The shown recording's frame times, (frame_count,) s (None: nothing loaded)."""
        return self.analysis.demo.t_s if self.session.analyses else None

    def show_frame(self, frame: int) -> None:
        self.frame = frame

    def show_playing(self) -> None:
        if self.session.analyses and self.frame >= 0:
            frame, self.frame = self.frame, -1
            self.frame = frame

    def action_go_to(self) -> None:
        if not self.session.analyses:
            return
        demo = self.analysis.demo
        hint = (f"{demo.name}: frames 0-{demo.frame_count - 1}, "
                f"{demo.t_s[-1] - demo.t_s[0]:.2f} s (enter: go, esc: cancel)")  # fmt: skip
        self.app.push_screen(GoToScreen(hint), self.go_to)

    def go_to(self, text: str | None) -> None:
        if not text or not text.strip() or not self.session.analyses:
            return
        try:
            self.seek(parse_position(text, self.analysis.demo.t_s))
        except ValueError as exc:
            self.notify(str(exc), severity="warning", title="go to")

    def action_episode(self, delta: int) -> None:
        if not self.session.analyses:
            return
        starts = [e.start_frame for e in self.analysis.recognition.episodes]
        if delta > 0:
            later = [s for s in starts if s > self.frame]
            if later:
                self.seek(later[0])
        else:
            earlier = [s for s in starts if s < self.frame]
            if earlier:
                # From inside an episode, p goes to its start first, like a music player.
                self.seek(earlier[-1])

    def action_demo(self, delta: int) -> None:
        self.load_demo(self.demo_index + delta)

    def show_frames(self, demo: str, frame: int) -> bool:
        index = self.session.demo_index(demo)
        if index is None:
            return False
        if index != self.demo_index:
            self.load_demo(index, frame)
        else:
            self.seek(frame)
        return True

    def on_option_list_option_selected(self, event: OptionList.OptionSelected) -> None:
        event.stop()
        ep = self.analysis.recognition.episodes[event.option_index]
        self.seek(ep.start_frame)

    def on_timeline_seek(self, event: Timeline.Seek) -> None:
        self.seek(event.frame)
