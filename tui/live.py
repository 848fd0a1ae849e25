"""The Record screen's live stream: a :class:`~batchlfd.demo.listen.Listener` (the server of
``batchlfd record --listen``) that records in a Textual worker thread and tells the screen
what arrives only through messages (``post_message`` is safe from any thread).

The listener writes the file as lines arrive, so a stream's recording is on disk, line for
line as the client sent it, the moment the stream ends.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from rich.text import Text
from textual.message import Message
from textual.message_pump import MessagePump

from batchlfd.demo.lines import FrameRow, Header
from batchlfd.demo.listen import Listener, ListenSummary, parse_address
from batchlfd.errors import BatchLfdError
from batchlfd.reference import HELD_NONE

DEFAULT_ADDRESS = "127.0.0.1:7777"
RECOGNISE_EVERY_S = 2.0


class LiveFrame(Message):
    """A good frame arrived: ``row`` in the side frame, ``header`` its stream's header."""

    def __init__(self, header: Header, row: FrameRow) -> None:
        super().__init__()
        self.header, self.row = header, row


class LiveNote(Message):
    """A line from the listener: ``kind`` is "episode" (an episode recognition is sure of,
    or a revision), "problem" (a bad line and the like) or "client" (a client connected)."""

    def __init__(self, kind: str, text: str) -> None:
        super().__init__()
        self.kind, self.text = kind, text


class LiveEnded(Message):
    """The stream ended (the client closed, dropped, or :meth:`LiveStream.stop`):
    ``summary`` of it, or None with ``error`` when recording failed; ``path`` its file."""

    def __init__(self, summary: ListenSummary | None, path: Path, error: str = "") -> None:
        super().__init__()
        self.summary, self.path, self.error = summary, path, error


@dataclass
class LiveState:
    """What the Record screen shows of a stream: ``address`` (host, port) it listens on."""

    address: tuple[str, int]
    path: Path
    client: str = ""  # "recording tcp://HOST:PORT into PATH", once a client connected
    header: Header | None = None
    row: FrameRow | None = None
    frames: int = 0
    problems: list[str] = field(default_factory=list)
    episodes: list[str] = field(default_factory=list)
    summary: ListenSummary | None = None  # once it has ended
    error: str = ""  # why recording failed, if it did

    def take(self, message: Message) -> None:
        """Follow a LiveFrame, LiveNote or LiveEnded."""
        if isinstance(message, LiveFrame):
            self.header, self.row = message.header, message.row
            self.frames += 1
        elif isinstance(message, LiveNote):
            if message.kind == "episode":
                self.episodes.append(message.text)
            elif message.kind == "problem":
                self.problems.append(message.text)
            elif message.kind == "client":
                self.client = message.text
        elif isinstance(message, LiveEnded):
            self.summary, self.error = message.summary, message.error

    def status(self, streaming: bool) -> Text:
        """One line: frames, time, the hand and what it holds, the problems so far."""
        host, port = self.address
        text = Text()
        if self.header is None or self.row is None:
            text.append("listening " if streaming else "listened ", "bold red")
            text.append(f"on {host}:{port}" + (" (l stops)" if streaming else ""))
        else:
            text.append("streaming " if streaming else "streamed ", "bold red")
            row = self.row
            if row.held >= 0:
                held = self.header.cube_names[row.held]
            else:  # HELD_UNKNOWN: the recorder does not say which cube
                held = "a cube" if row.closed and row.held != HELD_NONE else "nothing"
            text.append(f"{self.frames} frames ({row.t_s:.1f} s) on {host}:{port}  hand "
                        f"x={row.hand_pos_m[0]:.3f} y={row.hand_pos_m[1]:.3f} m  holds ")  # fmt: skip
            text.append(held, "bold")
        if self.problems:
            count = len(self.problems)
            text.append(f"  {count} problem{'s' if count > 1 else ''}", "yellow")
        return text

    def panel(self) -> Text:
        """Where it listens and records, the client, how it ended, the episodes so far."""
        host, port = self.address
        text = Text()
        if self.summary is None and not self.error:
            text.append(f"listening on {host}:{port}", "bold")
            text.append(f" (l stops), recording into {self.path}\n")
        else:  # the stream has ended: it listens no more
            text.append(f"listened on {host}:{port}", "bold")
            text.append(f", recorded into {self.path}\n")
        if self.client:
            text.append(self.client + "\n")
        if self.summary is not None:
            s = self.summary
            text.append(f"ended ({s.ended}): {s.frames} frames, {s.lines} lines, "
                        f"{s.bad_lines} bad\n", "bold")  # fmt: skip
        elif self.error:
            text.append(self.error + "\n", "bold red")
        for line in self.episodes:
            text.append(line + "\n")
        return text


class LiveStream:
    """A listener on ``address`` (``HOST:PORT``, port 0: any free port) recording into
    ``path``, whose episodes, problems, client and frames are posted to ``target`` as
    LiveNote and LiveFrame messages, and its end as LiveEnded. Bound on construction
    (raises BatchLfdError when it cannot listen); :meth:`run` records, in a worker thread."""

    def __init__(self, target: MessagePump, address: str, path: Path,
                 recognise_every_s: float = RECOGNISE_EVERY_S) -> None:  # fmt: skip
        try:
            host, port = parse_address(address)
        except BatchLfdError as exc:
            raise BatchLfdError(str(exc).removeprefix("--listen: ")) from None
        self.target, self.path = target, path
        post = target.post_message
        self.listener = Listener(
            host, port, path, recognise_every_s=recognise_every_s,
            out=lambda text: post(LiveNote("episode", text)),
            err=lambda text: post(LiveNote("problem", text)),
            info=lambda text: post(LiveNote("client", text)),
            on_frame=lambda header, row: post(LiveFrame(header, row)),
        )  # fmt: skip

    @property
    def address(self) -> tuple[str, int]:
        return self.listener.address

    def stop(self) -> None:
        """End the recording (from any thread); what has arrived is kept."""
        self.listener.stop()

    def run(self) -> None:
        """Accept one client and record it until it ends, then post LiveEnded."""
        try:
            summary = self.listener.record()
        except BatchLfdError as exc:
            self.target.post_message(LiveEnded(None, self.path, str(exc)))
            return
        finally:
            self.listener.close()
        self.target.post_message(LiveEnded(summary, self.path))
