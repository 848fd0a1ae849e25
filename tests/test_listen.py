"""Live recordings over TCP: what a client streams is kept line by line, bad lines get the
file loader's error and do not end the recording, a dropped connection loses only its partial
last line, and episodes are reported as they are recognised."""

from __future__ import annotations

import argparse
import json
import socket
import threading
import time
from importlib import resources
from pathlib import Path

import pytest

from batchlfd.demo.analysis import analyse
from batchlfd.demo.lines import LineChecker, demonstration_of, header_of, read_header
from batchlfd.demo.listen import Listener, parse_address
from batchlfd.demo.recording import load_demonstration
from batchlfd.errors import RecordingError
from batchlfd.pipeline import learn_from_analyses

DEMO = Path(str(resources.files("batchlfd.scenarios").joinpath("demos"))) / "thesis-goal1.jsonl"
LINES = DEMO.read_text().splitlines()


def learned(demo):
    a = analyse(demo)
    schemas = learn_from_analyses([a])[0].schemas
    return [e.label() for e in a.recognition.episodes], sorted((s.name, s.preconditions, s.effects) for s in schemas)


@pytest.fixture(scope="module")
def reference():
    return learned(load_demonstration(DEMO))


class Session:
    """A listener on a free port recording in a thread, its printed lines collected."""

    def __init__(self, out: Path, every_s: float = 0.05) -> None:
        self.out_lines: list[str] = []
        self.err_lines: list[str] = []
        self.listener = Listener("127.0.0.1", 0, out, recognise_every_s=every_s,
                                 out=self.out_lines.append, err=self.err_lines.append)  # fmt: skip
        self.summary = None
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        try:
            self.summary = self.listener.record()
        finally:
            self.listener.close()

    def connect(self) -> socket.socket:
        return socket.create_connection(self.listener.address, timeout=30)

    def wait(self) -> None:
        self.thread.join(timeout=60)
        assert not self.thread.is_alive()


def read_all(sock: socket.socket) -> list[str]:
    chunks = []
    while data := sock.recv(1 << 16):
        chunks.append(data)
    return b"".join(chunks).decode().splitlines()


def wait_for(predicate, timeout_s: float = 30.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not predicate():
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.01)


def bad_frame(**change) -> str:
    obj = json.loads(LINES[1])
    obj.update(change)
    return json.dumps(obj)


def test_a_streamed_demonstration_with_bad_lines_learns_the_same(tmp_path, reference):
    out = tmp_path / "live.jsonl"
    s = Session(out)
    sent = [LINES[0], LINES[1], "{not json", bad_frame(t=0.0), *LINES[2:700],
            json.dumps({"t": 99.0}), "", *LINES[700:]]  # fmt: skip
    with s.connect() as sock:
        # Half the recording, then wait until the first episodes are reported live.
        half = sent.index(LINES[1200])
        sock.sendall(("\n".join(sent[:half]) + "\n").encode())
        wait_for(lambda: len(s.out_lines) >= 2)
        sock.sendall(("\n".join(sent[half:]) + "\n").encode())
        sock.shutdown(socket.SHUT_WR)
        replies = read_all(sock)
    s.wait()
    peer = s.summary.peer
    assert replies == [
        f"error: {peer}:3: not valid JSON (Expecting property name enclosed in double quotes at column 2)",
        f"error: {peer}:4: t: time does not increase (0.0 after 0.0)",
        f"error: {peer}:703: hand: missing field",
    ]
    assert s.err_lines[1:] == [r.removeprefix("error: ") for r in replies]
    saved = load_demonstration(out)
    assert out.read_text().splitlines() == LINES
    assert learned(saved) == reference
    assert s.summary.episodes == reference[0]
    demo = load_demonstration(DEMO)
    expected = []
    for k, e in enumerate(analyse(demo).recognition.episodes):
        what = "grasped" if e.name in ("pick", "unstack") else "released"
        expected.append(f"episode {k + 1}: {e.label()} ({what} at {demo.t_s[e.key_frame]:.2f} s)")
    assert s.out_lines == expected
    assert (s.summary.lines, s.summary.bad_lines, s.summary.ended) == (len(sent), 3, "end of stream")


def test_a_client_that_drops_mid_line_loses_only_that_line(tmp_path):
    out = tmp_path / "dropped.jsonl"
    s = Session(out, every_s=10.0)
    with s.connect() as sock:
        sock.sendall(("\n".join(LINES[:11]) + "\n" + LINES[11][:40]).encode())
    s.wait()
    assert out.read_text().splitlines() == LINES[:11]
    assert load_demonstration(out).frame_count == 10
    assert s.summary.partial_bytes == 40
    assert s.err_lines[-1] == f"{s.summary.peer}:12: incomplete last line (40 bytes) dropped"


def test_lines_before_a_good_header_are_each_read_as_the_header(tmp_path):
    out = tmp_path / "late.jsonl"
    s = Session(out, every_s=10.0)
    with s.connect() as sock:
        sock.sendall(("\n".join([LINES[1], *LINES[:4]]) + "\n").encode())
        sock.shutdown(socket.SHUT_WR)
        replies = read_all(sock)
    s.wait()
    assert replies == [f"error: {s.summary.peer}:1: format: expected 'batchlfd-demo', got None"]
    assert out.read_text().splitlines() == LINES[:4]


def test_the_output_file_is_not_overwritten(tmp_path):
    out = tmp_path / "exists.jsonl"
    out.write_text("keep\n")
    with pytest.raises(RecordingError, match=r"exists\.jsonl: exists already \(pass --force to replace it\)$"):
        Listener("127.0.0.1", 0, out)
    assert out.read_text() == "keep\n"


# The stream's checks are the file loader's, word for word.
BAD = [
    (0, '{"format": "other"}'),
    (0, LINES[0].replace('"version": 1', '"version": 2')),
    (0, LINES[0].replace('"rate_hz": 90.0', '"rate_hz": -1')),
    (0, LINES[0].replace('"side": "human"', '"side": "left"')),
    (0, LINES[0].replace('"name": "green"', '"name": "red"')),
    (0, "[1, 2]"),
    (2, LINES[1]),
    (1, LINES[1].replace('"closed":false', '"closed":0')),
    (1, LINES[1].replace('"holds":null', '"holds":"purple"')),
    (1, LINES[1].replace('"red":', '"purple":')),
    (1, LINES[1].replace('"quat":[0.0,0.0,1.0,0.0]', '"quat":[0.0,0.0,2.0,0.0]', 1)),
    (1, LINES[1].replace('"pos":[1.11801', '"pos":[NaN')),
    (1, LINES[1].replace('"t":0.0', '"t":"now"')),
    (1, '{"t": 1.0, "hand": {"pos": [0, 0, 0], "closed": true}}'),
]


def check(checker: LineChecker, lines: list[str]) -> None:
    checker.header(1, lines[0])
    for k, text in enumerate(lines[1:], start=2):
        checker.frame(k, text)


@pytest.mark.parametrize(("where", "line"), BAD)
def test_line_checks_say_what_the_file_loader_says(tmp_path, where, line):
    lines = list(LINES[:3])
    lines[where] = line
    path = tmp_path / "x.jsonl"
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(RecordingError) as from_file:
        load_demonstration(path)
    with LineChecker(str(path)) as checker, pytest.raises(RecordingError) as from_lines:
        check(checker, lines)
    assert str(from_lines.value) == str(from_file.value)


def test_a_streamed_line_is_named_by_its_place_in_the_stream():
    with LineChecker("tcp://peer:1") as checker:
        checker.header(7, LINES[0])
        checker.frame(8, LINES[1])
        with pytest.raises(RecordingError, match=r"^tcp://peer:1:1042: t: time does not increase \(0\.0 after 0\.0\)$"):
            checker.frame(1042, LINES[1])
        assert checker.frame(1043, LINES[2]).t_s == 0.011111


def test_lines_make_the_recording_the_file_loader_makes():
    with LineChecker(str(DEMO)) as checker:
        checker.header(1, LINES[0])
        rows = [checker.frame(k, text) for k, text in enumerate(LINES[1:], start=2)]
        a, b = demonstration_of(checker.template, rows, str(DEMO)), load_demonstration(DEMO)
    for f in ("t_s", "hand_pos_m", "hand_closed", "held", "cube_pos_m", "cube_quat_xyzw", "edges_m"):
        assert (getattr(a, f) == getattr(b, f)).all(), f
    assert (a.frame, a.cube_names, a.meta, a.rate_hz) == (b.frame, b.cube_names, b.meta, b.rate_hz)
    header = read_header("x", 1, LINES[0])
    assert (header.frame, header.cube_names, header.meta) == (b.frame, b.cube_names, b.meta)


def test_the_header_export_writes_is_the_one_save_writes(tmp_path):
    from batchlfd.demo.recording import save_demonstration

    demo = load_demonstration(DEMO)
    save_demonstration(demo, tmp_path / "s.jsonl")
    assert header_of(demo) == json.loads((tmp_path / "s.jsonl").read_text().splitlines()[0])


def test_addresses():
    assert parse_address("127.0.0.1:7001") == ("127.0.0.1", 7001)
    assert parse_address(":0") == ("0.0.0.0", 0)
    assert parse_address("[::1]:9") == ("::1", 9)
    from batchlfd.commands.ingest import add_parsers

    p = argparse.ArgumentParser(prog="batchlfd")
    add_parsers(p.add_subparsers(dest="command"))
    args = p.parse_args(["record", "--listen", "localhost:7001", "-o", "x.jsonl"])
    assert (args.listen, args.recognise_every, args.force) == (("localhost", 7001), 2.0, False)
    with pytest.raises(SystemExit):
        p.parse_args(["record", "--listen", "localhost", "-o", "x.jsonl"])


# Ctrl-C is SIGINT; a process started from a background job inherits SIGINT ignored, so the
# recorder restores Python's own handler first (as it has in a terminal).
RECORD = """\
import argparse, signal, sys
signal.signal(signal.SIGINT, signal.default_int_handler)
from batchlfd.commands.ingest import add_parsers
p = argparse.ArgumentParser(prog="batchlfd")
add_parsers(p.add_subparsers(dest="command", required=True))
args = p.parse_args(sys.argv[1:])
sys.exit(args.func(args))
"""


def test_ctrl_c_ends_the_recording_and_keeps_every_line(tmp_path):
    import re
    import signal
    import subprocess
    import sys

    out = tmp_path / "cc.jsonl"
    proc = subprocess.Popen(
        [sys.executable, "-c", RECORD, "record", "--listen", "127.0.0.1:0", "-o", str(out)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        port = int(re.search(r"listening on 127\.0\.0\.1:(\d+);", proc.stderr.readline()).group(1))
        with socket.create_connection(("127.0.0.1", port), timeout=30) as sock:
            sock.sendall(("\n".join(LINES[:301]) + "\n").encode())
            wait_for(lambda: out.exists() and len(out.read_text().splitlines()) == 301)
            proc.send_signal(signal.SIGINT)
            stdout, _ = proc.communicate(timeout=30)
    finally:
        proc.kill()
    assert proc.returncode == 130
    assert "300 frames from tcp://127.0.0.1:" in stdout and "interrupted" in stdout
    assert out.read_text().splitlines() == LINES[:301]


def test_a_stream_of_no_frame_leaves_no_file(tmp_path):
    """Stopped before a client came, or a client that sent only a header or bad lines: no
    file is left (an empty or header-only file blocked the next run, as docs/streaming.md
    says it should not)."""
    quiet = tmp_path / "nobody.jsonl"
    s = Session(quiet, every_s=10.0)
    time.sleep(0.2)
    s.listener.stop()
    s.wait()
    assert s.summary.ended == "stopped" and not quiet.exists()
    for name, lines in (("header.jsonl", LINES[:1]), ("bad.jsonl", [LINES[0], "{not json", "[]"])):
        out = tmp_path / name
        s = Session(out, every_s=10.0)
        with s.connect() as sock:
            sock.sendall(("\n".join(lines) + "\n").encode())
        s.wait()
        assert s.summary.frames == 0 and not out.exists(), name
    kept = tmp_path / "one.jsonl"
    s = Session(kept, every_s=10.0)
    with s.connect() as sock:
        sock.sendall(("\n".join(LINES[:2]) + "\n").encode())
    s.wait()
    assert kept.read_text().splitlines() == LINES[:2]
