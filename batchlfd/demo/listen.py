"""Live recordings over TCP: a VR application streams the recording format, we keep it.

A :class:`Listener` accepts one connection. The client sends the recording format (README,
"File formats"): the header line first, then one frame per line, each ending in ``\\n``.
Every complete line is checked as :func:`batchlfd.demo.recording.load_demonstration` would check it
(:mod:`batchlfd.demo.lines`); a good line is appended to the output file at once and
flushed, so a dropped connection or a crash keeps every complete line and loses only a
partial last one. A bad line is skipped: its error, the file loader's text with the
connection as the file (``tcp://HOST:PORT:LINE: FIELD: problem``), goes back on the connection
as ``error: ...`` and to ``err``, and the recording goes on. Until a good header arrives,
each line is read as a header.

Every ``recognise_every_s`` a background thread analyses what has arrived
(:func:`batchlfd.pipeline.analyse`) and reports the episodes it has become sure of: a take
(Pick, Unstack) once its put follows, a put once the recording has run
``Thresholds.rest_window_s`` past its end (a prefix's last episode may still grow). The
recording ends when the client closes the connection (or it drops), on Ctrl-C, or when
another thread calls :meth:`Listener.stop` (the TUI's Record screen records in a worker
thread); the remaining episodes are then reported from the whole recording.
"""

from __future__ import annotations

import socket
import sys
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from batchlfd.config import DEFAULT_THRESHOLDS, Thresholds
from batchlfd.demo.lines import FrameRow, Header, LineChecker, demonstration_of
from batchlfd.demo.recognition import Episode, Skill
from batchlfd.demo.recording import Demonstration
from batchlfd.errors import BatchLfdError, RecordingError

# A line longer than this is no recording line (about 100 cubes' poses): it is dropped.
MAX_LINE_BYTES = 1 << 20
# Accepting and reading wake this often to see whether stop() was called.
POLL_S = 0.1
TAKES = (Skill.PICK, Skill.UNSTACK)


def _stderr(text: str) -> None:
    print(text, file=sys.stderr, flush=True)


def _stdout(text: str) -> None:
    print(text, flush=True)


@dataclass
class ListenSummary:
    """What one connection brought: line counts, the episodes reported, how it ended."""

    out: str
    peer: str = ""
    lines: int = 0
    frames: int = 0
    bad_lines: int = 0
    partial_bytes: int = 0
    episodes: list[str] = field(default_factory=list)
    ended: str = "end of stream"

    @property
    def interrupted(self) -> bool:
        return self.ended == "interrupted"

    @property
    def stopped(self) -> bool:
        return self.ended == "stopped"


class StreamRecording:
    """A recording that grows line by line, appended to ``out`` (open for writing) as it is
    checked. ``label`` stands for the file in error messages; ``on_frame`` is called with
    the header and each good frame, in the thread that feeds."""

    def __init__(self, out, label: str,
                 on_frame: Callable[[Header, FrameRow], None] | None = None) -> None:  # fmt: skip
        self.out, self.label, self.on_frame = out, label, on_frame
        self.checker = LineChecker(label)
        self.frames: list[FrameRow] = []
        self.lock = threading.Lock()

    def close(self) -> None:
        self.checker.close()

    def feed(self, lineno: int, text: str) -> None:
        """Check one line and append it; raises RecordingError (the line is not kept)."""
        frame = None
        if self.checker.header_text is None:
            self.checker.header(lineno, text)
        else:
            frame = self.checker.frame(lineno, text)
            with self.lock:
                self.frames.append(frame)
        self.out.write(text + "\n")
        self.out.flush()
        if frame is not None and self.on_frame is not None and self.checker.parsed is not None:
            self.on_frame(self.checker.parsed, frame)

    def demonstration(self, path: str) -> Demonstration | None:
        """The recording so far (None before the first frame)."""
        with self.lock:
            frames = list(self.frames)
            template = self.checker.template
        if template is None or not frames:
            return None
        return demonstration_of(template, frames, path)


class EpisodeReporter:
    """Reports each episode once, as soon as recognition over a prefix is sure of it."""

    def __init__(self, report: Callable[[str], None], thresholds: Thresholds) -> None:
        self.report, self.thresholds = report, thresholds
        self.reported: list[str] = []

    def update(self, demo: Demonstration, final: bool = False) -> None:
        from batchlfd.demo.analysis import analyse

        episodes = analyse(demo, self.thresholds).recognition.episodes
        sure = list(episodes) if final else self._sure(episodes, demo)
        labels = [e.label() for e in sure]
        if labels[: len(self.reported)] != self.reported:
            self.report(f"recognition revised; episodes so far: {', '.join(labels) or 'none'}")
            self.reported = labels
            return
        for e in sure[len(self.reported) :]:
            self.reported.append(e.label())
            when = float(demo.t_s[e.key_frame])
            what = "grasped" if e.skill in TAKES else "released"
            self.report(f"episode {len(self.reported)}: {e.label()} ({what} at {when:.2f} s)")

    def _sure(self, episodes: tuple[Episode, ...], demo: Demonstration) -> list[Episode]:
        if not episodes:
            return []
        last = episodes[-1]
        settled = demo.t_s[-1] - demo.t_s[last.end_frame] >= self.thresholds.rest_window_s
        return list(episodes) if last.skill not in TAKES and settled else list(episodes[:-1])


def parse_address(text: str) -> tuple[str, int]:
    """``HOST:PORT`` (``[::1]:PORT`` for IPv6; port 0: any free port)."""
    host, sep, port = text.rpartition(":")
    if not sep or not port.isdigit() or not 0 <= int(port) <= 65535:
        raise BatchLfdError(f"--listen: expected HOST:PORT, got {text!r}")
    return host.strip("[]") or "0.0.0.0", int(port)


def _holds_a_frame(path: Path) -> bool:
    """Whether a recording file has a line after its header."""
    try:
        with open(path, encoding="utf-8", errors="replace") as fh:
            return sum(1 for _, line in zip(range(2), fh, strict=False) if line.strip()) > 1
    except OSError:
        return False


class Listener:
    """A TCP server for one streamed recording into ``out_path`` (which must not exist unless
    ``overwrite``). Bound on construction, so :attr:`address` gives the port when 0 was asked.

    What it has to say goes to callbacks, called from the recording threads: ``out`` each
    episode, ``err`` each problem (a bad line, a dropped partial line), ``info`` (default:
    ``err``) the client that connected, and ``on_frame`` the header and each good frame (in
    the side frame)."""

    def __init__(
        self,
        host: str,
        port: int,
        out_path: str | Path,
        *,
        recognise_every_s: float = 2.0,
        thresholds: Thresholds = DEFAULT_THRESHOLDS,
        overwrite: bool = False,
        out: Callable[[str], None] = _stdout,
        err: Callable[[str], None] = _stderr,
        info: Callable[[str], None] | None = None,
        on_frame: Callable[[Header, FrameRow], None] | None = None,
    ) -> None:
        self.out_path = Path(out_path)
        if self.out_path.exists() and not overwrite:
            raise RecordingError(f"{self.out_path}: exists already (pass --force to replace it)")
        self.overwrite = overwrite
        self.recognise_every_s = recognise_every_s
        self.thresholds = thresholds
        self.out, self.err, self.info, self.on_frame = out, err, info or err, on_frame
        self._stop = threading.Event()
        try:
            infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM, flags=socket.AI_PASSIVE)
            family, _, _, _, addr = infos[0]
            self.sock = socket.socket(family, socket.SOCK_STREAM)
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            self.sock.bind(addr)
            self.sock.listen(1)
        except OSError as exc:
            raise BatchLfdError(
                f"--listen {host}:{port}: cannot listen ({exc.strerror or exc})"
            ) from None

    @property
    def address(self) -> tuple[str, int]:
        host, port = self.sock.getsockname()[:2]
        return host, port

    def close(self) -> None:
        self.sock.close()

    def stop(self) -> None:
        """End :meth:`record` from another thread, as Ctrl-C ends it: within :data:`POLL_S`,
        keeping the lines already received (``ended`` is then ``"stopped"``)."""
        self._stop.set()

    def record(self) -> ListenSummary:
        """Accept one connection and record it until it ends (or Ctrl-C, or :meth:`stop`).
        A recording of no frame leaves no file (no client came, or none of its lines was a
        frame): an empty or header-only file would only block the next run."""
        summary = ListenSummary(out=str(self.out_path))
        try:
            fh = open(self.out_path, "w" if self.overwrite else "x", encoding="utf-8")  # noqa: SIM115
        except OSError as exc:
            raise RecordingError(f"{self.out_path}: cannot write ({exc.strerror or exc})") from None
        try:
            return self._record_into(fh, summary)
        finally:
            if not summary.frames and not _holds_a_frame(self.out_path):
                self.out_path.unlink(missing_ok=True)

    def _record_into(self, fh, summary: ListenSummary) -> ListenSummary:
        with fh:
            try:
                accepted = self._accept()
            except KeyboardInterrupt:
                summary.ended = "interrupted"
                return summary
            if accepted is None:
                summary.ended = "stopped"
                return summary
            conn, peer = accepted
            # Also bounds a reply: a client that reads none and lets its buffer fill stops
            # getting them (see reply) rather than stalling the recording.
            conn.settimeout(POLL_S)
            summary.peer = f"tcp://{peer[0]}:{peer[1]}"
            self.info(f"recording {summary.peer} into {self.out_path}")
            rec = StreamRecording(fh, summary.peer, self.on_frame)
            try:
                self._record(conn, rec, summary)
            finally:
                rec.close()
        return summary

    def _accept(self) -> tuple[socket.socket, tuple] | None:
        """The client's connection, or None once stop() is called."""
        self.sock.settimeout(POLL_S)
        while not self._stop.is_set():
            try:
                return self.sock.accept()
            except TimeoutError:
                continue
        return None

    def _record(self, conn: socket.socket, rec: StreamRecording, summary: ListenSummary) -> None:
        reporter = EpisodeReporter(self.out, self.thresholds)
        stop = threading.Event()
        watcher = threading.Thread(target=self._watch, args=(rec, reporter, stop), daemon=True)
        watcher.start()
        with conn:
            try:
                self._receive(conn, rec, summary)
            finally:
                stop.set()
                watcher.join()
        demo = rec.demonstration(str(self.out_path))
        if demo is not None:
            self._recognise(reporter, demo, final=True)
        summary.frames = len(rec.frames)
        summary.episodes = list(reporter.reported)

    def _receive(self, conn: socket.socket, rec: StreamRecording, summary: ListenSummary) -> None:
        lines = _Lines(self, conn, rec, summary)
        try:
            while True:
                if self._stop.is_set():
                    summary.ended = "stopped"
                    break
                try:
                    data = conn.recv(1 << 16)
                except TimeoutError:
                    continue
                except ConnectionError:
                    summary.ended = "connection dropped"
                    break
                if not data:
                    break
                lines.take(data)
        except KeyboardInterrupt:
            summary.ended = "interrupted"
        if summary.interrupted or summary.stopped:
            # Keep what had already arrived: the lines waiting in the socket's buffer.
            conn.setblocking(False)
            while True:
                try:
                    data = conn.recv(1 << 16)
                except (BlockingIOError, ConnectionError):
                    break
                if not data:
                    break
                lines.take(data)
        lines.finish()

    def reply(self, conn: socket.socket, problem: str) -> bool:
        """Send an error back; False once the client no longer reads (it may have closed)."""
        try:
            conn.sendall(f"error: {problem}\n".encode())
        except OSError as exc:
            self.err(f"cannot send errors back to the client any more ({exc.strerror or exc})")
            return False
        return True

    def _watch(
        self, rec: StreamRecording, reporter: EpisodeReporter, stop: threading.Event
    ) -> None:
        seen = 0
        while not stop.wait(self.recognise_every_s):
            if len(rec.frames) == seen:
                continue
            seen = len(rec.frames)
            demo = rec.demonstration(str(self.out_path))
            if demo is not None:
                self._recognise(reporter, demo)

    def _recognise(
        self, reporter: EpisodeReporter, demo: Demonstration, final: bool = False
    ) -> None:
        try:
            reporter.update(demo, final)
        except BatchLfdError as exc:
            self.err(f"recognition over {demo.frame_count} frames failed: {exc}")


class _Lines:
    """Splits what arrives into lines and feeds each complete one to the recording; a bad
    line's error goes to ``err`` and back to the client."""

    def __init__(self, listener: Listener, conn: socket.socket, rec: StreamRecording,
                 summary: ListenSummary) -> None:  # fmt: skip
        self.listener, self.conn, self.rec, self.summary = listener, conn, rec, summary
        self.buf = b""
        self.skipping = False  # inside a line too long to keep
        self.replies = True  # the client still reads them

    def take(self, data: bytes) -> None:
        *complete, self.buf = (self.buf + data).split(b"\n")
        for raw in complete:
            if self.skipping:  # the end of a line already reported as too long
                self.skipping = False
                continue
            self.summary.lines += 1
            self.problem(self.check(raw))
        if self.skipping:
            self.buf = b""
        elif len(self.buf) > MAX_LINE_BYTES:
            self.summary.lines += 1
            self.problem(f"{self.rec.label}:{self.summary.lines}: line longer than "
                         f"{MAX_LINE_BYTES} bytes")  # fmt: skip
            self.skipping, self.buf = True, b""

    def finish(self) -> None:
        if self.buf.strip() and not self.skipping:
            self.summary.partial_bytes = len(self.buf)
            self.listener.err(f"{self.rec.label}:{self.summary.lines + 1}: incomplete last line "
                              f"({len(self.buf)} bytes) dropped")  # fmt: skip

    def check(self, raw: bytes) -> str | None:
        lineno = self.summary.lines
        try:
            text = raw.decode("utf-8").strip()
        except UnicodeDecodeError:
            return f"{self.rec.label}:{lineno}: not UTF-8 text"
        if not text:
            return None
        try:
            self.rec.feed(lineno, text)
        except RecordingError as exc:
            return str(exc)
        return None

    def problem(self, text: str | None) -> None:
        if text is None:
            return
        self.summary.bad_lines += 1
        self.listener.err(text)
        self.replies = self.replies and self.listener.reply(self.conn, text)
