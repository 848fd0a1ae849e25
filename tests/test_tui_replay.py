"""A world's pose replay in the replay view, opened from the Rollouts world list (r) or
given to the app; a synthetic replay written with save_replay, no simulation."""

from __future__ import annotations

import json
from types import SimpleNamespace

import numpy as np
import pytest
from tui_support import static_text, sync

from batchlfd.execute.replay import Replay, save_replay
from batchlfd.report import event_line
from batchlfd.tui.app import BatchlfdApp
from batchlfd.tui.playback import frame_at
from batchlfd.tui.replays import ReplayError, load_replay, world_replay_path
from batchlfd.tui.screens.replay import ReplayScreen

pytestmark = [
    pytest.mark.tui,
    pytest.mark.filterwarnings("ignore:Pyperplan does not support timeout"),
]
SIZE = (100, 32)
CUBES = ("red", "green", "blue", "yellow")
FRAME_COUNT = 41  # frames at 0.02 s + 0.1 s k: 0.02 ... 4.02 s
EVENTS = [
    {"kind": "plan", "status": "solved", "plan": ["pick(green)", "stack(green, red)"], "t_s": 0.0},
    {"kind": "check", "check": "pre", "action": "pick(green)", "ok": True, "t_s": 0.0},
    {"kind": "action", "action": "pick(green)", "status": "done", "steps": 500, "t_s": 1.0},
    {"kind": "perturbation", "perturbation": "drop", "action": "stack(green, red)",
     "cube": "green", "t_s": 1.5, "to": [0.45, 0.05, 0.025]},
    {"kind": "action", "action": "stack(green, red)", "status": "done", "steps": 500, "t_s": 2.5},
    {"kind": "check", "check": "post", "action": "stack(green, red)", "ok": False,
     "failed": ["is_above(green, red) expected true"], "t_s": 2.5},
    {"kind": "plan", "status": "solved", "plan": ["pick(green)", "stack(green, red)"], "t_s": 2.5},
    {"kind": "stop", "outcome": "replan-budget", "reason": "5 replans", "t_s": 4.1},
]  # fmt: skip


def write_replay(path, events=EVENTS) -> None:
    """Green goes from the table into the hand, up and over red; the hand closes at 1 s."""
    k = np.arange(FRAME_COUNT)
    t_s = 0.02 + 0.1 * k
    s = k / (FRAME_COUNT - 1)
    hand = np.stack([0.30 + 0.15 * s, -0.20 + 0.25 * s, 0.20 - 0.05 * s], axis=1)
    cubes = np.tile(np.array([[0.45, 0.05, 0.025], [0.30, -0.20, 0.025],
                              [0.60, -0.30, 0.025], [0.40, 0.25, 0.025]]), (FRAME_COUNT, 1, 1))  # fmt: skip
    held = np.where((k >= 10) & (k < 15), 1, -1)
    cubes[held == 1, 1] = hand[held == 1] - [0, 0, 0.03]
    cubes[k >= 15, 1] = [0.45, 0.05, 0.075]
    quat = np.tile([0.0, 0.0, 0.0, 1.0], (FRAME_COUNT, len(CUBES), 1))
    log = SimpleNamespace(world=0, outcome="replan-budget", events=events)
    replay = Replay(0, t_s, cubes, quat, hand, held == 1, held, log)
    save_replay(replay, path, CUBES, [0.05] * 4, {"goal": "goal1", "mode": "error-handling"})


def results_with_replays(directory) -> str:
    """goal1 error-handling: world 0 has a replay, world 1 none, world 2 a missing file and
    world 3 a file that is no recording."""
    (directory / "replays").mkdir()
    write_replay(directory / "replays" / "goal1-error-handling-0.jsonl")
    (directory / "replays" / "bad.jsonl").write_text("not json\n")
    stop = {"kind": "stop", "outcome": "replan-budget"}
    worlds = [
        {"world": 0, "outcome": "replan-budget", "replans": 5, "actions": 2, "events": EVENTS,
         "replay": "replays/goal1-error-handling-0.jsonl"},
        {"world": 1, "outcome": "replan-budget", "replans": 5, "actions": 2, "events": [stop]},
        {"world": 2, "outcome": "replan-budget", "replans": 5, "actions": 2, "events": [stop],
         "replay": "replays/gone.jsonl"},
        {"world": 3, "outcome": "replan-budget", "replans": 5, "actions": 2, "events": [stop],
         "replay": "replays/bad.jsonl"},
    ]  # fmt: skip
    data = {"scenario": "thesis", "worlds": 4, "seed": 7, "device": "cpu",
            "goals": {"goal1": {"error-handling": {
                "mode": "error-handling", "worlds": 4, "successes": 0, "success_rate": 0.0,
                "wilson95": [0.0, 0.49], "mean_replans": 5.0, "per_world": worlds}}}}  # fmt: skip
    (directory / "results.json").write_text(json.dumps(data))
    return str(directory / "results.json")


class FakeClock:
    def __init__(self) -> None:
        self.now_s = 100.0

    def __call__(self) -> float:
        return self.now_s


def test_a_replay_file_gives_its_events_and_which_event_a_frame_shows(tmp_path):
    write_replay(tmp_path / "r.jsonl")
    r = load_replay(tmp_path / "r.jsonl")
    assert (r.goal, r.mode, r.rollout, r.outcome) == ("goal1", "error-handling", 0, "replan-budget")
    assert r.demo.frame_count == FRAME_COUNT and len(r.events) == len(EVENTS)
    assert r.event_at(0) == 1  # both events at 0 s have happened by the first frame (0.02 s)
    assert r.event_at(14) == 2  # 1.42 s: the pick ended at 1.0 s
    assert r.event_at(15) == 3  # 1.52 s: the drop at 1.5 s
    assert r.event_frame(3) == 15  # the first frame at or after the event
    assert r.event_at(FRAME_COUNT - 1) == len(EVENTS) - 1  # the stop after the last frame


def test_missing_and_malformed_replays_are_one_line_errors(tmp_path):
    with pytest.raises(ReplayError, match=r"gone\.jsonl"):
        load_replay(tmp_path / "gone.jsonl")
    write_replay(tmp_path / "r.jsonl")
    header, *frames = (tmp_path / "r.jsonl").read_text().splitlines()
    plain = json.loads(header)
    del plain["replay"]
    (tmp_path / "plain.jsonl").write_text("\n".join([json.dumps(plain), *frames]) + "\n")
    with pytest.raises(ReplayError, match=r"plain\.jsonl: not a replay"):
        load_replay(tmp_path / "plain.jsonl")
    untimed = json.loads(header)
    del untimed["replay"]["events"][2]["t_s"]
    (tmp_path / "untimed.jsonl").write_text("\n".join([json.dumps(untimed), *frames]) + "\n")
    with pytest.raises(ReplayError, match=r"untimed\.jsonl: replay\.events\[2\]\.t_s"):
        load_replay(tmp_path / "untimed.jsonl")
    assert world_replay_path({"world": 1}, "x/results.json") is None
    assert world_replay_path({"replay": "r/a.jsonl"}, "x/results.json").as_posix() == "x/r/a.jsonl"


@sync
async def test_r_on_a_world_plays_its_replay_and_esc_returns(session, tmp_path):
    app = BatchlfdApp(session, results=results_with_replays(tmp_path))
    async with app.run_test(size=SIZE) as pilot:
        await pilot.press("5", "w", "r")
        screen = app.screen
        assert isinstance(screen, ReplayScreen)
        demo = screen.replay.demo
        assert screen.frame == 0 and "frame 0/40" in static_text(screen, "#replay-title")
        scene = screen.query_one("#replay-scene")
        assert np.allclose(scene.hand_pos_m, demo.hand_pos_m[0])
        assert np.allclose(scene.cube_pos_m, demo.cube_pos_m[0])
        assert event_line(EVENTS[1]) in static_text(screen, "#replay-event")
        # space plays at the replay's real speed; space again pauses.
        screen.clock = clock = FakeClock()
        await pilot.press("space")
        assert screen.playing and "▶" in static_text(screen, "#replay-title")
        clock.now_s += 1.65
        screen.tick()
        assert screen.frame == frame_at(demo.t_s, 0.02 + 1.65) == 16
        assert event_line(EVENTS[3]) in static_text(screen, "#replay-event")  # the drop
        await pilot.press("space")
        assert not screen.playing
        await pilot.press("end")
        assert screen.frame == 40 and "frame 40/40" in static_text(screen, "#replay-title")
        assert np.allclose(scene.hand_pos_m, demo.hand_pos_m[-1])
        assert event_line(EVENTS[-1]) in static_text(screen, "#replay-event")
        # Scrubbing: home, a frame at a time, an event at a time (ties one by one).
        await pilot.press("home", *["right"] * 26)
        assert screen.frame == 26 and screen.event == 6  # 2.62 s: the replan at 2.5 s
        await pilot.press("left_square_bracket")
        assert screen.frame == 25 and screen.event == 5
        assert event_line(EVENTS[5]) in static_text(screen, "#replay-event")  # the failed check
        await pilot.press("shift+left", "shift+left")
        assert (screen.frame, screen.event) == (15, 3)
        await pilot.press("right_square_bracket")
        assert (screen.frame, screen.event) == (25, 4)
        await pilot.press("escape")
        assert not isinstance(app.screen, ReplayScreen)
        assert app.query_one("#tabs").active == "tab-rollouts"


@sync
async def test_worlds_without_a_readable_replay_say_so(session, tmp_path):
    app = BatchlfdApp(session, results=results_with_replays(tmp_path))
    async with app.run_test(size=SIZE) as pilot:
        await pilot.press("5", "w", "down", "r")
        await pilot.pause()
        assert not isinstance(app.screen, ReplayScreen)
        assert "no replay was kept" in list(app._notifications)[-1].message
        await pilot.press("down", "r")
        await pilot.pause()
        message = list(app._notifications)[-1].message
        assert "gone.jsonl" in message and "\n" not in message
        await pilot.press("down", "r")
        await pilot.pause()
        message = list(app._notifications)[-1].message
        assert "bad.jsonl" in message and "\n" not in message
        assert not isinstance(app.screen, ReplayScreen)


@sync
async def test_the_app_opens_a_replay_file_directly(session, tmp_path):
    write_replay(tmp_path / "r.jsonl")
    app = BatchlfdApp(session, replay=tmp_path / "r.jsonl")
    async with app.run_test(size=SIZE) as pilot:
        await pilot.pause()
        assert isinstance(app.screen, ReplayScreen)
        await pilot.press("q")
        assert not isinstance(app.screen, ReplayScreen)
    app = BatchlfdApp(session, replay=tmp_path / "gone.jsonl")
    async with app.run_test(size=SIZE) as pilot:
        await pilot.pause()
        assert not isinstance(app.screen, ReplayScreen)
        assert "gone.jsonl" in list(app._notifications)[-1].message


@sync
async def test_a_long_event_list_scrolls_with_the_event_and_leaves_the_keys(session, tmp_path):
    checks = [{"kind": "check", "check": "pre", "action": "pick(green)", "ok": True, "t_s": 0.1 * i}
              for i in range(40)]  # fmt: skip
    write_replay(tmp_path / "r.jsonl", [*checks, EVENTS[-1]])
    app = BatchlfdApp(session, replay=tmp_path / "r.jsonl")
    async with app.run_test(size=SIZE) as pilot:
        await pilot.pause()
        screen = app.screen
        box = screen.query_one("#replay-events-box")
        assert box.max_scroll_y > 0  # more events than lines
        await pilot.press("end")  # the screen's key, not the list's
        assert screen.frame == FRAME_COUNT - 1 and screen.event == 40
        assert box.scroll_y == box.max_scroll_y
        await pilot.press("home")
        assert screen.frame == 0 and box.scroll_y == 0


@pytest.mark.parametrize("size", [(80, 24), (120, 40)], ids=["80x24", "120x40"])
def test_snapshot_replay(snap_compare, session, tmp_path, monkeypatch, size):
    monkeypatch.chdir(tmp_path)  # the paths are the same on every machine
    results_with_replays(tmp_path)
    app = BatchlfdApp(session, results="results.json")
    # At the drop (a perturbation): green let go of, on red.
    press = ["5", "w", "r", "right_square_bracket", "right_square_bracket"]
    assert snap_compare(app, terminal_size=size, press=press)
