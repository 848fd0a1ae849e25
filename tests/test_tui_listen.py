"""The Record screen takes a live stream: a client's frames drive the scene, bad lines are
notified and skipped, and when the client closes, the recording is saved, joins the session
and is learned from as a keyboard recording is."""

from __future__ import annotations

import asyncio
import socket
import threading
import time

import numpy as np
import pytest
from test_listen import DEMO, LINES, learned, read_all
from textual.widgets import Input

from batchlfd.demo.recording import load_demonstration
from batchlfd.tui.app import BatchlfdApp
from batchlfd.tui.session import load_session
from batchlfd.tui.widgets.scene_view import SceneView

pytestmark = [
    pytest.mark.tui,
    pytest.mark.filterwarnings("ignore:Pyperplan does not support timeout"),
]
BAD = "{not json"


@pytest.fixture(scope="module")
def session():
    return load_session(demos=[DEMO], planner="pyperplan")


async def until(pilot, predicate, timeout_s: float = 30.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not predicate():
        assert time.monotonic() < deadline, "timed out"
        await pilot.pause(0.05)


def status(record) -> str:
    return str(record.query_one("#record-status").render())


def test_a_streamed_demonstration_drives_the_scene_and_is_saved_and_learned(session, tmp_path):
    demo = load_demonstration(DEMO)
    grasped = int(np.flatnonzero(demo.held >= 0)[0]) + 50  # blue is in the hand here
    first = LINES[: grasped + 2]  # the header and frames 0 .. grasped
    rest = [BAD, *LINES[grasped + 2 :]]
    go_on, replies = threading.Event(), []

    def client(port: int) -> None:
        with socket.create_connection(("127.0.0.1", port), timeout=30) as sock:
            sock.sendall(("\n".join(first) + "\n").encode())
            go_on.wait(30)
            sock.sendall(("\n".join(rest) + "\n").encode())
            sock.shutdown(socket.SHUT_WR)
            replies.extend(read_all(sock))

    async def run() -> None:
        app = BatchlfdApp(session, record_dir=tmp_path / "takes")
        async with app.run_test(size=(100, 32)) as pilot:
            await pilot.press("6", "l")
            field = app.screen.query_one("#address-input", Input)
            assert field.value == "127.0.0.1:7777"
            field.value = "127.0.0.1:0"
            await pilot.press("enter")
            record = app.pane("record")
            host, port = record.live.address
            assert host == "127.0.0.1"
            assert port != 0 and f"listening on 127.0.0.1:{port}" in status(record)
            thread = threading.Thread(target=client, args=(port,), daemon=True)
            thread.start()

            # The stream's frames drive the scene: blue is in the hand.
            await until(pilot, lambda: record.live.frames == grasped + 1)
            view = record.query_one("#record-scene", SceneView)
            assert view.hand_closed
            assert np.allclose(view.hand_pos_m, demo.hand_pos_m[grasped])
            assert np.allclose(view.cube_pos_m, demo.cube_pos_m[grasped])
            assert "holds blue" in status(record)
            await pilot.press("g")  # the keyboard hand is off while a stream drives the scene
            assert not record.recorder.closed
            go_on.set()

            # The client closes: the recording is saved, joins the session and is learned.
            await until(pilot, lambda: record.stream is None)
            await until(pilot, lambda: not record.pending and record.learned_names)
            thread.join(30)
            peer = record.live.summary.peer
            bad = f"{peer}:{len(first) + 1}: not valid JSON"
            assert [r.removeprefix("error: ") for r in replies] == [
                n.message for n in app._notifications if n.message.startswith(bad)
            ]
            assert len(replies) == 1 and not any(n.markup for n in app._notifications)
            assert np.allclose(view.hand_pos_m, demo.hand_pos_m[-1]) and not view.hand_closed
            assert record.live.episodes[-1].startswith(f"episode {len(learned(demo)[0])}: ")
            saved = tmp_path / "takes" / "recorded-1.jsonl"
            assert saved.read_text().splitlines() == LINES
            assert app.session.analyses[-1].demo.path == str(saved)
            assert {"pick", "stack"} <= set(record.learned_names)
            await pilot.press("down")  # the keyboard hand takes the scene back
            assert "recording " in status(record) and not view.hand_closed

    asyncio.run(run())
    assert learned(load_demonstration(tmp_path / "takes" / "recorded-1.jsonl")) == learned(demo)


def test_the_stop_key_ends_a_stream_and_keeps_what_arrived(session, tmp_path):
    sent = LINES[:301]

    async def run() -> None:
        app = BatchlfdApp(session, record_dir=tmp_path)
        async with app.run_test(size=(100, 32)) as pilot:
            await pilot.press("6", "l")
            app.screen.query_one("#address-input", Input).value = "127.0.0.1:0"
            await pilot.press("enter")
            record = app.pane("record")
            with socket.create_connection(record.live.address, timeout=30) as sock:
                sock.sendall(("\n".join(sent) + "\n").encode())
                await until(pilot, lambda: record.live.frames == len(sent) - 1)
                await pilot.press("l")  # stop: the client is still connected
                await until(pilot, lambda: record.stream is None)
            assert record.live.summary.ended == "stopped"
            await until(pilot, lambda: not record.pending)
            assert app.session.analyses[-1].demo.path == str(tmp_path / "recorded-1.jsonl")
            # 300 frames of hand moving to the first cube: a recording, but no skill yet.
            assert any("no complete skill" in n.message for n in app._notifications)

    asyncio.run(run())
    assert (tmp_path / "recorded-1.jsonl").read_text().splitlines() == sent


def test_stopping_before_a_client_connects_leaves_no_file(session, tmp_path):
    async def run() -> None:
        app = BatchlfdApp(session, record_dir=tmp_path)
        async with app.run_test(size=(100, 32)) as pilot:
            await pilot.press("6", "l")
            app.screen.query_one("#address-input", Input).value = "127.0.0.1:0"
            await pilot.press("enter")
            record = app.pane("record")
            await until(pilot, lambda: record.stream is not None)  # listening, then stopped
            await pilot.press("l")
            await until(pilot, lambda: record.stream is None)
            await until(pilot, lambda: any("nothing recorded from no client" in n.message
                                           for n in app._notifications))  # fmt: skip
            assert any("nothing recorded from no client" in n.message for n in app._notifications)

    asyncio.run(run())
    assert not list(tmp_path.iterdir())


def test_quitting_while_listening_with_no_client_leaves_no_file(session, tmp_path):
    async def run():
        app = BatchlfdApp(session, record_dir=tmp_path)
        async with app.run_test(size=(100, 32)) as pilot:
            await pilot.press("6", "l")
            app.screen.query_one("#address-input", Input).value = "127.0.0.1:0"
            await pilot.press("enter")
            record = app.pane("record")
            await until(pilot, lambda: record.stream is not None)
            await pilot.press("ctrl+q")
        return app

    asyncio.run(run())
    deadline = time.monotonic() + 10
    while list(tmp_path.glob("*.jsonl")) and time.monotonic() < deadline:
        time.sleep(0.05)  # the listening thread ends within its poll period
    assert list(tmp_path.glob("*.jsonl")) == []
