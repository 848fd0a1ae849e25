"""Record: drive the hand over the human-side table, grab and release cubes, save the
recording and learn from it at once."""

from __future__ import annotations

from typing import ClassVar

from rich.text import Text
from textual import work
from textual.app import ComposeResult
from textual.binding import Binding, BindingType
from textual.containers import Horizontal, Vertical, VerticalScroll
from textual.message import Message
from textual.widgets import Static

from batchlfd.errors import BatchLfdError
from batchlfd.pipeline import analyse, learn_from_analyses
from batchlfd.recording import load_demonstration, save_demonstration
from batchlfd.tui.recorder import PAUSE_FRAMES, STEP_M, Recorder, next_recording_path
from batchlfd.tui.screens.actions import schema_words
from batchlfd.tui.session import Session
from batchlfd.tui.widgets.scene_view import SceneView


class RecordPane(Vertical, can_focus=True):
    BINDINGS: ClassVar[list[BindingType]] = [
        Binding("up,w", "move(-1, 0)", "Move hand", key_display="arrows"),
        # w a x d rather than w a s d: s saves.
        Binding("down,x", "move(1, 0)", "Hand down (+x)", show=False),
        Binding("left,a", "move(0, -1)", "Hand left (-y)", show=False),
        Binding("right,d", "move(0, 1)", "Hand right (+y)", show=False),
        Binding("g", "grab", "Grab/release"),
        Binding("s", "save", "Save"),
        Binding("c", "clear", "Clear"),
    ]

    class Learned(Message):
        def __init__(
            self, path: str, text: Text | None, error: str = "", names: tuple[str, ...] = ()
        ) -> None:
            super().__init__()
            self.path, self.text, self.error, self.names = path, text, error, names

    def __init__(self, session: Session, **kwargs) -> None:
        super().__init__(**kwargs)
        self.session = session
        self.recorder = Recorder(session.scenario)
        self.learned_names: tuple[str, ...] = ()

    def compose(self) -> ComposeResult:
        sc = self.session.scenario
        yield Static(id="record-status")
        with Horizontal(id="record-body"):
            yield SceneView.for_scenario(sc, id="record-scene")
            with VerticalScroll(id="record-learned-box"):
                yield Static(
                    "arrows/wasd (x for down) move the hand, g grabs/releases, s saves and learns",
                    id="record-learned",
                )

    def on_mount(self) -> None:
        self.redraw()

    def redraw(self, note: str = "") -> None:
        r = self.recorder
        self.query_one("#record-scene", SceneView).show(r.cube_pos_m, r.hand_pos_m, r.closed)
        held = r.names[r.held] if r.closed else "nothing"
        self.query_one("#record-status", Static).update(
            Text.assemble(
                ("recording ", "bold red"),
                f"{len(r.frames)} frames ({len(r.frames) / 30:.1f} s)  hand ",
                f"x={r.hand_pos_m[0]:.3f} y={r.hand_pos_m[1]:.3f} m  holds ",
                (held, "bold"),
                f"  {note}",
            )
        )

    def action_move(self, dx: int, dy: int) -> None:
        self.recorder.move(dx * STEP_M, dy * STEP_M)
        self.redraw()

    def action_grab(self) -> None:
        note = self.recorder.grab_or_release()
        if note.startswith("no cube"):
            self.notify(note, severity="warning", title="record")
        self.redraw(note)

    def action_clear(self) -> None:
        self.recorder.reset()
        self.redraw("cleared")

    def action_save(self) -> None:
        if len(self.recorder.frames) <= PAUSE_FRAMES:  # only the still start
            # An empty recording teaches nothing and would only be a file to delete.
            self.notify("nothing recorded yet: move the hand, grab and release a cube",
                        severity="warning", title="record")  # fmt: skip
            return
        path = next_recording_path()
        try:
            save_demonstration(self.recorder.demonstration(path), path)
        except OSError as exc:
            self.notify(f"{path}: cannot write ({exc.strerror})", severity="error", title="record")
            return
        self.redraw(f"saved {path}, learning …")
        self.learn_worker(str(path))

    @work(thread=True, exclusive=True)
    def learn_worker(self, path: str) -> None:
        try:
            learned, _ = learn_from_analyses([analyse(load_demonstration(path))])
        except BatchLfdError as exc:
            self.post_message(self.Learned(path, None, str(exc)))
            return
        text = Text()
        text.append(f"learned from {path}:\n", "bold")
        for s in learned.schemas:
            text.append_text(schema_words(s))
        self.post_message(self.Learned(path, text, names=tuple(s.name for s in learned.schemas)))

    def on_record_pane_learned(self, event: Learned) -> None:
        if event.text is None:
            self.notify(event.error, severity="error", title="learning", timeout=8)
            self.query_one("#record-learned", Static).update(Text(event.error, "bold red"))
            self.redraw(f"saved {event.path}; nothing learned")
            return
        self.learned_names = event.names
        names = ", ".join(event.names)
        self.notify(f"learned {names} from {event.path}", title="learning")
        self.query_one("#record-learned", Static).update(event.text)
        self.redraw(f"saved {event.path}")
