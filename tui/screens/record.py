"""Record: drive the hand over the human-side table, grab and release cubes, and save the
recording; it joins the session's demonstrations, which are learned from again (in a worker
thread), and the Demonstration, Learned actions, Domain and Plan screens follow.

Or listen for a live stream (``l``; :mod:`batchlfd.tui.live`): a VR app's frames drive the
scene instead of the keys, and when the stream ends its recording is saved and learned from
as a keyboard recording is."""

from __future__ import annotations

from pathlib import Path
from typing import ClassVar

import numpy as np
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
from batchlfd.tui.live import DEFAULT_ADDRESS, LiveEnded, LiveFrame, LiveNote, LiveState, LiveStream
from batchlfd.tui.messages import Relearned, SceneGoal
from batchlfd.tui.recorder import PAUSE_FRAMES, STEP_M, Recorder, next_recording_path
from batchlfd.tui.screens.actions import schema_words
from batchlfd.tui.screens.address import AddressScreen
from batchlfd.tui.session import Session
from batchlfd.tui.widgets.scene_view import SceneView

DEFAULT_RECORD_DIR = Path("recordings")  # under the working directory, made at the first save
# The keyboard hand's actions, disabled while a stream drives the scene.
KEYBOARD_ACTIONS = frozenset({"move", "grab", "use_as_goal", "save", "clear"})
# Bad lines beyond this many in one stream are counted in the status line, not notified.
NOTIFIED_PROBLEMS = 20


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
        Binding("l", "listen", "Listen for a live stream (VR app) / stop", show=False),
    ]

    def __init__(self, session: Session, record_dir: str | Path | None = None, **kwargs) -> None:
        super().__init__(**kwargs)
        self.session = session
        self.record_dir = Path(record_dir) if record_dir is not None else DEFAULT_RECORD_DIR
        self.recorder = Recorder(session.scenario)
        self.learned_names: tuple[str, ...] = ()
        self.pending: list[str] = []  # saved, not yet in the session
        self.address = DEFAULT_ADDRESS
        self.stream: LiveStream | None = None  # listening or recording
        self.live: LiveState | None = None  # shown instead of the keyboard hand

    def compose(self) -> ComposeResult:
        sc = self.session.scenario
        yield Static(id="record-status")
        with Horizontal(id="record-body"):
            yield SceneView.for_scenario(sc, id="record-scene")
            with VerticalScroll(id="record-learned-box"):
                yield Static(
                    Text(
                        "arrows/wasd (x for down) move the hand, g grabs/releases, s saves into "
                        f"{self.record_dir}/ and learns from every recording; l listens for a "
                        "live stream"
                    ),
                    id="record-learned",
                )

    def on_mount(self) -> None:
        self.redraw()

    def notify(self, message: str, *, title: str = "", severity="information",
               timeout: float | None = None, markup: bool = False) -> None:  # fmt: skip
        """As the app's: file names and a stream's lines are shown as they are, no markup
        (Widget.notify would turn it on)."""
        super().notify(message, title=title, severity=severity, timeout=timeout, markup=markup)

    def set_session(self, session: Session) -> None:
        self.session = session

    def on_unmount(self) -> None:
        if self.stream is not None:
            self.stream.stop()

    def check_action(self, action: str, parameters: tuple[object, ...]) -> bool | None:
        """The keys that move the hand are shown disabled while a stream moves it."""
        if action in KEYBOARD_ACTIONS and self.stream is not None:
            return None
        return True

    def redraw(self, note: str = "") -> None:
        if self.live is not None:
            self.redraw_live(note)
            return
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
        self.leave_live()
        self.recorder.move(dx * STEP_M, dy * STEP_M)
        self.redraw()

    def action_grab(self) -> None:
        self.leave_live()
        note = self.recorder.grab_or_release()
        if note.startswith("no cube"):
            self.notify(note, severity="warning", title="record")
        self.redraw(note)

    def action_use_as_goal(self) -> None:
        """The arrangement on the table now becomes goal "scene", planned at once (the
        thesis's way of giving a goal: the person arranges their own cubes)."""
        from batchlfd.plan.goal_scene import goal_from_recording

        try:
            live = self.live
            if live is not None and live.summary is not None and live.summary.frames:
                demo = load_demonstration(live.path)  # the streamed scene on show
            else:
                self.leave_live()
                demo = self.recorder.demonstration("record screen")
            arrangement = goal_from_recording(demo, None, self.session.scenario)
        except BatchLfdError as exc:
            self.notify(str(exc), severity="error", title="goal")
            return
        self.post_message(SceneGoal("scene", arrangement))

    def action_clear(self) -> None:
        self.leave_live()
        self.recorder.reset()
        self.redraw("cleared")

    def action_save(self) -> None:
        self.leave_live()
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
        self.learn_saved(path)

    def learn_saved(self, path: Path) -> None:
        """A saved recording joins the session: learn again from all, in a worker thread."""
        self.pending.append(str(path))
        self.redraw(f"saved {path}, learning …")
        self.learn_worker(self.session, tuple(self.pending))

    def action_listen(self) -> None:
        """Listen for a live stream on an address asked for; while one runs: stop it."""
        if self.stream is not None:
            self.stream.stop()
            self.redraw("stopping …")
            return
        self.app.push_screen(AddressScreen(self.address), self.listen_at)

    def listen_at(self, address: str | None) -> None:
        if not address:
            return
        try:
            self.record_dir.mkdir(parents=True, exist_ok=True)
            path = next_recording_path(self.record_dir)
            stream = LiveStream(self, address, path)
        except OSError as exc:
            where = exc.filename or self.record_dir
            self.notify(f"{where}: cannot write ({exc.strerror})", severity="error", title="stream")
            return
        except BatchLfdError as exc:
            self.notify(str(exc), severity="error", title="stream")
            return
        self.address, self.stream = address, stream
        self.live = LiveState(stream.address, path)
        self.refresh_bindings()
        self.listen_worker(stream)
        host, port = stream.address
        self.notify(f"listening on {host}:{port}, recording into {path}", title="stream")
        self.redraw_live_panel()
        self.redraw()

    @work(thread=True, exclusive=True, group="listen")
    def listen_worker(self, stream: LiveStream) -> None:
        """Record the stream; it reports through LiveFrame, LiveNote and LiveEnded messages."""
        stream.run()

    def on_live_frame(self, message: LiveFrame) -> None:
        message.stop()
        if self.live is not None:
            self.live.take(message)
            self.redraw_live()

    def on_live_note(self, message: LiveNote) -> None:
        message.stop()
        if self.live is None:
            return
        self.live.take(message)
        if message.kind == "problem":
            count = len(self.live.problems)
            if count <= NOTIFIED_PROBLEMS:
                text = " ".join(message.text.splitlines())
                self.notify(text, severity="warning", title="stream")
            if count == NOTIFIED_PROBLEMS:
                self.notify(
                    "more bad lines are counted in the status line only",
                    severity="warning",
                    title="stream",
                )
        self.redraw_live_panel()
        self.redraw()

    def on_live_ended(self, message: LiveEnded) -> None:
        """Save as the keyboard recording is saved: the file joins the session's recordings."""
        message.stop()
        self.stream = None
        self.refresh_bindings()
        if self.live is None:
            return
        self.live.take(message)
        summary = message.summary
        if summary is None:
            self.notify(message.error, severity="error", title="stream")
            self.redraw("recording failed")
            return
        how = f"{summary.lines} lines, {summary.bad_lines} bad, {summary.ended}"
        if not summary.frames:  # as for the keyboard: no file for a recording of nothing
            message.path.unlink(missing_ok=True)
            self.notify(
                f"nothing recorded from {summary.peer or 'no client'} ({how})",
                severity="warning",
                title="stream",
            )
            self.redraw_live_panel()
            self.redraw("nothing recorded")
            return
        self.notify(
            f"{message.path}: {summary.frames} frames from {summary.peer} ({how})", title="stream"
        )
        self.redraw_live_panel()
        self.learn_saved(message.path)

    def leave_live(self) -> None:
        """The keyboard hand takes the scene back from a stream that has ended."""
        if self.live is None:
            return
        self.live = None
        sc = self.session.scenario
        self.show_cubes(sc.cube_names, sc.edges_m)

    def show_cubes(self, names: tuple[str, ...], edges_m) -> None:
        """The scene draws these cubes (a stream's may not be the scenario's)."""
        view = self.query_one("#record-scene", SceneView)
        if view.names != tuple(names):
            colors = {c.name: c.color for c in self.session.scenario.cubes}
            view.names = tuple(names)
            view.cube_colors = tuple(colors.get(n, "white") for n in names)
            view.edges_m = np.asarray(edges_m, float)

    def redraw_live(self, note: str = "") -> None:
        live = self.live
        if live.header is not None and live.row is not None:
            self.show_cubes(live.header.cube_names, live.header.edges_m)
            row = live.row
            self.query_one("#record-scene", SceneView).show(
                row.cube_pos_m, row.hand_pos_m, row.closed
            )
        status = live.status(self.stream is not None)
        self.query_one("#record-status", Static).update(status.append(f"  {note}"))

    def redraw_live_panel(self) -> None:
        self.query_one("#record-learned", Static).update(self.live.panel())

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
