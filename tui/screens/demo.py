"""Demonstration: scrub a recording frame by frame or episode by episode, with the scene,
the recogniser's phase, the true atoms and the recognised episodes."""

from __future__ import annotations

from typing import ClassVar

from rich.text import Text
from textual.app import ComposeResult
from textual.binding import Binding, BindingType
from textual.containers import Horizontal, Vertical, VerticalScroll
from textual.reactive import reactive
from textual.widgets import OptionList, Static
from textual.widgets.option_list import Option

from batchlfd.recognition import Phase
from batchlfd.symbols import format_state, state_of
from batchlfd.tui.session import Session
from batchlfd.tui.widgets.scene_view import SceneView
from batchlfd.tui.widgets.timeline import Timeline


class DemoPane(Vertical, can_focus=True):
    BINDINGS: ClassVar[list[BindingType]] = [
        Binding("right", "step(1)", "Next frame"),
        Binding("left", "step(-1)", "Prev frame", show=False),
        Binding("shift+right", "step(10)", "+10 frames", show=False),
        Binding("shift+left", "step(-10)", "-10 frames", show=False),
        Binding("n", "episode(1)", "Next episode"),
        Binding("p", "episode(-1)", "Prev episode", show=False),
        Binding("d", "next_demo", "Next demo"),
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

    def load_demo(self, index: int, frame: int = 0) -> None:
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
                (f"{demo.name}", "bold"),
                f"  ({self.demo_index + 1}/{len(self.session.analyses)})  ",
                (f"frame {frame}/{demo.frame_count - 1}", "bold cyan"),
                f"  t={demo.t_s[frame]:.2f} s  ",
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
        for e in self.analysis.recognition.episodes:
            if e.start_frame <= frame <= e.end_frame:
                return e
        return None

    def action_step(self, delta: int) -> None:
        if self.session.analyses:
            self.frame = min(max(0, self.frame + delta), self.analysis.demo.frame_count - 1)

    def action_episode(self, delta: int) -> None:
        if not self.session.analyses:
            return
        starts = [e.start_frame for e in self.analysis.recognition.episodes]
        if delta > 0:
            later = [s for s in starts if s > self.frame]
            if later:
                self.frame = later[0]
        else:
            earlier = [s for s in starts if s < self.frame]
            if earlier:
                # From inside an episode, p goes to its start first, like a music player.
                self.frame = earlier[-1]

    def action_next_demo(self) -> None:
        self.load_demo(self.demo_index + 1)

    def show_frames(self, demo: str, frame: int) -> bool:
        index = self.session.demo_index(demo)
        if index is None:
            return False
        if index != self.demo_index:
            self.load_demo(index, frame)
        else:
            self.frame = frame
        return True

    def on_option_list_option_selected(self, event: OptionList.OptionSelected) -> None:
        event.stop()
        ep = self.analysis.recognition.episodes[event.option_index]
        self.frame = ep.start_frame

    def on_timeline_seek(self, event: Timeline.Seek) -> None:
        self.frame = event.frame
