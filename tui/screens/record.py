"""Record: drive the hand over the human-side table, grab and release cubes, and save the
recording; it joins the session's demonstrations, which are learned from again (in a worker
thread), and the Demonstration, Learned actions, Domain and Plan screens follow."""

from __future__ import annotations

from pathlib import Path
from typing import ClassVar

from rich.text import Text
from textual import work
from textual.app import ComposeResult
from textual.binding import Binding, BindingType
from textual.containers import Horizontal, Vertical, VerticalScroll
from textual.widgets import Static
from textual.worker import get_current_worker

from batchlfd.demo.analysis import analyse
from batchlfd.demo.recording import load_demonstration, save_demonstration
from batchlfd.errors import BatchLfdError
from batchlfd.pipeline import nothing_recognised
from batchlfd.tui.messages import Relearned, SceneGoal
from batchlfd.tui.recorder import PAUSE_FRAMES, STEP_M, Recorder, next_recording_path
from batchlfd.tui.screens.actions import schema_words
from batchlfd.tui.session import Session
from batchlfd.tui.widgets.scene_view import SceneView

DEFAULT_RECORD_DIR = Path("recordings")  # under the working directory, made at the first save


class RecordPane(Vertical, can_focus=True):
    BINDINGS: ClassVar[list[BindingType]] = [
        Binding("up,w", "move(-1, 0)", "Move hand", key_display="arrows"),
        # w a x d rather than w a s d: s saves.
        Binding("down,x", "move(1, 0)", "Hand down (+x)", show=False),
        Binding("left,a", "move(0, -1)", "Hand left (-y)", show=False),
        Binding("right,d", "move(0, 1)", "Hand right (+y)", show=False),
        Binding("g", "grab", "Grab/release"),
        Binding("u", "use_as_goal", "Use this arrangement as the goal", show=False),
        Binding("s", "save", "Save & learn"),
        Binding("c", "clear", "Clear", show=False),
    ]

    def __init__(self, session: Session, record_dir: str | Path | None = None, **kwargs) -> None:
        super().__init__(**kwargs)
        self.session = session
        self.record_dir = Path(record_dir) if record_dir is not None else DEFAULT_RECORD_DIR
        self.recorder = Recorder(session.scenario)
        self.learned_names: tuple[str, ...] = ()
        self.pending: list[str] = []  # saved, not yet in the session

    def compose(self) -> ComposeResult:
        sc = self.session.scenario
        yield Static(id="record-status")
        with Horizontal(id="record-body"):
            yield SceneView.for_scenario(sc, id="record-scene")
            with VerticalScroll(id="record-learned-box"):
                yield Static(
                    Text(
                        "arrows/wasd (x for down) move the hand, g grabs/releases, s saves into "
                        f"{self.record_dir}/ and learns from every recording"
                    ),
                    id="record-learned",
                )

    def on_mount(self) -> None:
        self.redraw()

    def set_session(self, session: Session) -> None:
        self.session = session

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

    def action_use_as_goal(self) -> None:
        """The arrangement on the table now becomes goal "scene", planned at once (the
        thesis's way of giving a goal: the person arranges their own cubes)."""
        from batchlfd.plan.goal_scene import goal_from_recording

        demo = self.recorder.demonstration("record screen")
        try:
            arrangement = goal_from_recording(demo, None, self.session.scenario)
        except BatchLfdError as exc:
            self.notify(str(exc), severity="error", title="goal")
            return
        self.post_message(SceneGoal("scene", arrangement))

    def action_clear(self) -> None:
        self.recorder.reset()
        self.redraw("cleared")

    def action_save(self) -> None:
        if len(self.recorder.frames) <= PAUSE_FRAMES:  # only the still start
            # An empty recording teaches nothing and would only be a file to delete.
            self.notify("nothing recorded yet: move the hand, grab and release a cube",
                        severity="warning", title="record")  # fmt: skip
            return
        try:
            self.record_dir.mkdir(parents=True, exist_ok=True)
            path = next_recording_path(self.record_dir)
            save_demonstration(self.recorder.demonstration(path), path)
        except OSError as exc:
            where = exc.filename or self.record_dir
            self.notify(f"{where}: cannot write ({exc.strerror})", severity="error", title="record")
            return
        self.pending.append(str(path))
        self.redraw(f"saved {path}, learning …")
        self.learn_worker(self.session, tuple(self.pending))

    @work(thread=True, exclusive=True)
    def learn_worker(self, session: Session, paths: tuple[str, ...]) -> None:
        """The session with the recordings at ``paths`` added and learned from (a later save
        cancels this worker and learns with its recordings too)."""
        worker = get_current_worker()
        try:
            added = [analyse(load_demonstration(p)) for p in paths]
            relearned = session.with_recordings(added)
        except BatchLfdError as exc:
            message = Relearned(None, paths, error=str(exc))
        else:
            names = {a.demo.name for a in added}
            taught = tuple(s.name for s in relearned.schemas
                           if any(e.demo in names for e in s.sources))  # fmt: skip
            empty = [f"{a.demo.path}: no complete skill recognised ({nothing_recognised(a)})"
                     for a in added if not a.recognition.episodes]  # fmt: skip
            message = Relearned(relearned, paths, taught, "; ".join(empty))
        if not worker.is_cancelled:
            self.post_message(message)

    def show_learned(self, event: Relearned) -> None:
        """What the saved recordings taught, after the app has taken the new session."""
        self.pending = [p for p in self.pending if p not in event.paths]
        saved = ", ".join(event.paths)
        if event.error:
            self.notify(event.error, severity="error", title="learning", timeout=8)
            self.query_one("#record-learned", Static).update(Text(event.error, "bold red"))
            self.redraw(f"saved {saved}; nothing learned")
            return
        self.learned_names = event.taught
        count = len(self.session.analyses)
        self.notify(f"learned {', '.join(event.taught)} from {saved}; domain learned again "
                    f"from {count} recordings", title="learning")  # fmt: skip
        text = Text()
        text.append(f"saved {saved}\nlearned from all {count} recordings", "bold")
        text.append(" (* supported by the new recording):\n")
        for s in self.session.schemas:
            text.append("* " if s.name in event.taught else "  ", "bold green")
            text.append_text(schema_words(s))
        self.query_one("#record-learned", Static).update(text)
        self.redraw(f"saved {saved}")
