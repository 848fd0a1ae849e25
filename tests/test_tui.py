"""The Textual UI driven through Pilot: every screen's main interaction, plus snapshots."""

from __future__ import annotations

import json

import pytest
from textual.widgets import OptionList, Static
from tui_support import static_text, sync

from batchlfd.demo.recognition import Phase
from batchlfd.tui.app import BatchlfdApp, make_app

pytestmark = [
    pytest.mark.tui,
    pytest.mark.filterwarnings("ignore:Pyperplan does not support timeout"),
]
SIZE = (100, 32)


def results_file(tmp_path):
    def world(w, outcome, events):
        return {"world": w, "outcome": outcome, "replans": 1, "actions": 6, "events": events}

    failed_check = {
        "kind": "check",
        "check": "post",
        "action": "pick(green)",
        "ok": False,
        "failed": ["is_grasped(green) should be true"],
    }
    data = {
        "goals": {
            "goal1": {
                "open-loop": {
                    "success_rate": 0.5,
                    "wilson95": [0.09, 0.91],
                    "mean_replans": 0.0,
                    "failures": {"goal-not-reached": 1},
                    "per_world": [
                        world(
                            0, "success", [{"kind": "action", "action": "pick(green)", "status": "done"}]
                        ),
                        world(1, "goal-not-reached", []),
                    ],
                },
                "error-handling": {
                    "success_rate": 1.0,
                    "wilson95": [0.34, 1.0],
                    "mean_replans": 0.5,
                    "failures": {},
                    "per_world": [
                        world(
                            0,
                            "success",
                            [failed_check, {"kind": "plan", "status": "solved", "plan": []}],
                        )
                    ],
                },
            }
        }
    }
    path = tmp_path / "results.json"
    path.write_text(json.dumps(data))
    return path


@sync
async def test_make_app_steps_frames_and_episodes():
    app = make_app()
    async with app.run_test(size=SIZE) as pilot:
        demo = app.pane("demo")
        assert demo.frame == 0
        assert "frame 0/" in static_text(app, "#demo-title")
        await pilot.press("right", "right", "shift+right")
        assert demo.frame == 12
        assert "frame 12/" in static_text(app, "#demo-title")
        await pilot.press("left")
        assert demo.frame == 11
        episodes = demo.analysis.recognition.episodes
        await pilot.press("n")
        assert demo.frame == episodes[1].start_frame
        await pilot.press("n", "n")
        assert demo.frame == episodes[3].start_frame
        await pilot.press("p")
        assert demo.frame == episodes[2].start_frame
        # The phase shown follows the recogniser's phase at the frame.
        phase = Phase(int(demo.analysis.recognition.phase[demo.frame])).name
        assert phase in static_text(app, "#phase")
        await pilot.press("d")
        assert demo.demo_index == 1
        assert demo.frame == 0


@sync
async def test_phase_changes_while_scrubbing(session):
    app = BatchlfdApp(session)
    async with app.run_test(size=SIZE) as pilot:
        demo = app.pane("demo")
        ep = demo.analysis.recognition.episodes[0]
        phases = demo.analysis.recognition.phase
        before = static_text(app, "#phase")
        await pilot.press(*["shift+right"] * ((ep.key_frame + 10) // 10))
        assert Phase(int(phases[demo.frame])).name in static_text(app, "#phase")
        assert static_text(app, "#phase") != before  # IDLE -> TAKING after the grasp


@sync
async def test_learned_action_episode_jumps_to_demo(session):
    app = BatchlfdApp(session)
    async with app.run_test(size=SIZE) as pilot:
        await pilot.press("2")
        assert app.query_one("#tabs").active == "tab-actions"
        actions = app.pane("actions")
        names = [s.name for s in session.schemas]
        await pilot.press("down")  # second schema
        assert actions.current.name == names[1]
        source = actions.current.sources[0]
        await pilot.press("e", "enter")
        assert app.query_one("#tabs").active == "tab-demo"
        demo = app.pane("demo")
        assert demo.analysis.demo.name == source.demo
        assert demo.frame == source.start_frame


@sync
async def test_plan_goal1_starts_with_unstack(session):
    app = BatchlfdApp(session)
    async with app.run_test(size=SIZE) as pilot:
        await pilot.press("4", "p")
        await app.workers.wait_for_complete()
        await pilot.pause()
        plan = app.pane("plan")
        assert plan.outcome is not None
        assert plan.outcome.status == "solved"
        assert plan.outcome.plan[0].action == "unstack"
        steps = app.query_one("#plan-steps", OptionList)
        assert "unstack(blue, red)" in str(steps.get_option_at_index(0).prompt)
        assert "step 1: unstack(blue, red)" in static_text(app, "#plan-detail")
        await pilot.press("down")
        assert "step 2: release(blue)" in static_text(app, "#plan-detail")
        assert "+ is_on_table(blue, table)" in static_text(app, "#plan-detail")


@sync
async def test_rollouts_world_with_failed_check(session, tmp_path):
    app = BatchlfdApp(session, results=str(results_file(tmp_path)))
    async with app.run_test(size=SIZE) as pilot:
        await pilot.press("5", "w")
        rollouts = app.pane("rollouts")
        assert len(rollouts.worlds) == 3
        await pilot.press("down", "down")
        events = app.query_one("#events", Static).render()
        assert "failed: is_grasped(green) should be true" in str(events)
        red = [s for s in events.spans if "red" in str(s.style)]
        assert red, "failed checks are drawn in red"


@sync
async def test_rollouts_bad_file_notifies(session, tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    app = BatchlfdApp(session, results=str(bad))
    async with app.run_test(size=SIZE) as pilot:
        await pilot.pause()
        assert any("not valid JSON" in n.message for n in app._notifications)
        assert app.pane("rollouts").worlds == []


@sync
async def test_record_pick_and_release_and_learn(session, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    app = BatchlfdApp(session)
    async with app.run_test(size=SIZE) as pilot:
        await pilot.press("6")
        record = app.pane("record")
        await pilot.press(*["down"] * 6)  # hand from x=0.30 to 0.45, over green
        await pilot.press("g")
        assert record.recorder.names[record.recorder.held] == "green"
        await pilot.press("right", "d", "d", "d")
        await pilot.press("g")  # release on the table
        assert not record.recorder.closed
        await pilot.press("s")
        await app.workers.wait_for_complete()
        await pilot.pause()
        assert (tmp_path / "recordings" / "recorded-1.jsonl").exists()
        assert {"pick", "release"} <= set(record.learned_names)
        assert any("learned" in n.message for n in app._notifications)


@sync
async def test_record_without_skill_notifies(session, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    app = BatchlfdApp(session)
    async with app.run_test(size=SIZE) as pilot:
        await pilot.press("6", "s")  # nothing recorded: nothing written
        await pilot.pause()
        assert any("nothing recorded yet" in n.message for n in app._notifications)
        assert not list(tmp_path.glob("*.jsonl"))
        await pilot.press("left", "s")
        await app.workers.wait_for_complete()
        await pilot.pause()
        assert any("no complete skill" in n.message for n in app._notifications)
        status = str(app.pane("record").query_one("#record-status").render())
        assert "nothing learned" in status and "learning" not in status


@sync
async def test_help_and_palette_commands(session):
    app = BatchlfdApp(session)
    async with app.run_test(size=SIZE) as pilot:
        await pilot.press("question_mark")
        assert type(app.screen).__name__ == "HelpScreen"
        await pilot.press("escape")
        app.action_plan_goal("goal2")
        await app.workers.wait_for_complete()
        await pilot.pause()
        assert app.query_one("#tabs").active == "tab-plan"
        assert app.pane("plan").outcome.status == "solved"


def test_snapshot_demo(snap_compare, session):
    assert snap_compare(BatchlfdApp(session), terminal_size=SIZE, press=["n", "n", "right"])


def test_snapshot_actions(snap_compare, session):
    assert snap_compare(BatchlfdApp(session), terminal_size=SIZE, press=["2", "down", "down"])


def test_snapshot_record_small_terminal(snap_compare, session):
    assert snap_compare(
        BatchlfdApp(session), terminal_size=(80, 24), press=["6", "down", "down", "right"]
    )


@sync
async def test_unsolvable_goal_shows_reason(session):
    import dataclasses

    from batchlfd.learn.domain import build_domain

    schemas = tuple(s for s in session.schemas if s.name != "unstack")
    crippled = dataclasses.replace(
        session, schemas=schemas, domain=build_domain(list(schemas)), goal_atoms={}
    )
    app = BatchlfdApp(crippled)
    async with app.run_test(size=SIZE) as pilot:
        await pilot.press("4", "p")
        await app.workers.wait_for_complete()
        await pilot.pause()
        outcome = app.pane("plan").outcome
        assert outcome.status == "unsolvable"
        assert outcome.reason
        assert outcome.reason in static_text(app, "#plan-detail")


@sync
async def test_domain_file_option(session, tmp_path):
    from batchlfd.learn.domain import write_domain

    domain_path, _ = write_domain(session.schemas, tmp_path)
    app = make_app(domain=domain_path, demos=[session.analyses[0].demo.path])
    async with app.run_test(size=SIZE) as pilot:
        await pilot.press("3")
        assert "(:action unstack" in app.query_one("#domain-text").pddl_text
        assert "(:goal" in app.query_one("#problem-text").pddl_text
        goal1 = app.query_one("#problem-text").pddl_text
        await pilot.press("g")
        goal2 = app.query_one("#problem-text").pddl_text
        assert goal2 != goal1 and "(is_above red green)" in goal2  # goal2: red on green


def test_planning_thread_stops_pyperplan_at_its_timeout(session):
    """The plan screen plans in a thread, where solve's SIGALRM deadline cannot reach
    pyperplan; the session then plans in a worker process, which stops it (30 random cubes
    took pyperplan more than 100 s on the development CPU), and which closing the session
    ends, a plan under way included."""
    import dataclasses
    import threading
    import time
    from types import SimpleNamespace

    import numpy as np

    from batchlfd.errors import PlanningError
    from batchlfd.learn.soundness import atoms_of, random_state

    cubes = [f"c{i}" for i in range(30)]
    rng = np.random.default_rng(3)
    start, goal = random_state(rng, cubes, False), random_state(rng, cubes, False)
    init, goal_atoms = atoms_of([start, goal], cubes)
    hard = dataclasses.replace(
        session, scenario=SimpleNamespace(cube_names=cubes), init=init, timeout_s=1.0,
        goal_atoms={"hard": frozenset(a for a in goal_atoms if a[0] != "is_reachable")},
    )
    outcomes = []
    thread = threading.Thread(target=lambda: outcomes.append(hard.plan("hard")), daemon=True)
    thread.start()
    thread.join(timeout=30)
    assert outcomes and outcomes[0].status == "timeout", "pyperplan ran past its timeout"

    # Quitting the TUI (Session.close) during a plan ends the worker and the plan at once.
    hard.timeout_s = 600.0
    hard.close()
    errors = []

    def plan_and_fail():
        try:
            hard.plan("hard")
        except PlanningError as exc:
            errors.append(str(exc))

    thread = threading.Thread(target=plan_and_fail, daemon=True)
    thread.start()
    time.sleep(3.0)  # the worker has started and is planning
    t0 = time.monotonic()
    hard.close()
    thread.join(timeout=20)
    assert not thread.is_alive() and errors and "died" in errors[0]
    assert time.monotonic() - t0 < 10 and hard._workers is None


@sync
async def test_escape_leaves_the_results_path_field(session):
    app = BatchlfdApp(session)
    async with app.run_test(size=SIZE) as pilot:
        await pilot.press("5", "o")
        assert app.focused is not None and app.focused.id == "results-path"
        await pilot.press("x", "escape")
        assert app.focused is None or app.focused.id != "results-path"
        await pilot.press("2")  # the keys are the app's again
        assert app.query_one("#tabs").active == "tab-actions"


@sync
async def test_screenshot_without_a_downloads_folder(session, tmp_path, monkeypatch):
    import batchlfd.tui.app as app_module

    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(app_module, "user_downloads_path", lambda: tmp_path / "no-such-dir")
    app = BatchlfdApp(session)
    async with app.run_test(size=SIZE) as pilot:
        app.deliver_screenshot("shot.svg")
        await pilot.pause(0.5)
    assert (tmp_path / "shot.svg").is_file()


@sync
async def test_quit_and_help_fit_the_footer_at_80_columns(session):
    from textual.widgets import Footer

    app = BatchlfdApp(session)
    async with app.run_test(size=(80, 24)) as pilot:
        for tab in "123456":
            await pilot.press(tab)
            await pilot.pause()
            footer = app.screen.query_one(Footer)
            keys = [k for k in footer.query("FooterKey") if k.region.width and k.region.right <= 80]
            shown = {k.description for k in keys}
            assert {"Quit", "Help"} <= shown, (tab, shown)


@sync
async def test_names_like_markup_are_shown_as_they_are(tmp_path):
    import shutil
    from importlib import resources
    from pathlib import Path

    root = Path(str(resources.files("batchlfd.scenarios")))
    text = (root / "thesis.toml").read_text().replace("[goals.goal1]", '[goals."[/]g[bold]"]')
    (tmp_path / "odd.toml").write_text(text.replace('name = "thesis"', 'name = "[/]odd"'))
    demo = tmp_path / "[b]demo[link=x].jsonl"
    shutil.copy(root / "demos" / "thesis-goal1.jsonl", demo)
    app = make_app(scenario=str(tmp_path / "odd.toml"), demos=[str(demo)], planner="pyperplan")
    async with app.run_test(size=SIZE) as pilot:
        for key in "123456":
            await pilot.press(key)
            await pilot.pause()
        await pilot.press("4", "p")
        await app.workers.wait_for_complete()
        await pilot.pause()
        app.notify("[/] a note")
        await pilot.pause()
        assert "[b]demo[link=x]" in static_text(app, "#demo-title")
    assert app.return_code in (None, 0)


# Issue 25: playback, record -> learn -> plan, Fig. 6 and the world list.


def rich_results_file(directory, name="results.json"):
    """Two goals; goal1 has failures of two causes, a failed check and replans."""

    def world(w, outcome, events, replans=0, actions=2):
        return {"world": w, "outcome": outcome, "replans": replans, "actions": actions,
                "events": events}  # fmt: skip

    plan = {"kind": "plan", "status": "solved", "plan": ["pick(green)", "stack(green, red)"]}
    act = {"kind": "action", "action": "pick(green)", "status": "done", "steps": 1500}
    bad_post = {"kind": "check", "check": "post", "action": "pick(green)", "ok": False,
                "failed": ["is_grasped(green) expected true"]}  # fmt: skip
    stop = {"kind": "stop", "outcome": "success"}
    unsolvable = {"kind": "stop", "outcome": "unsolvable", "reason": "no plan",
                  "seen": ["green on the table beside red"]}  # fmt: skip

    def mode(name, successes, ci, wall_s, per_world, failures):
        return {"mode": name, "worlds": 3, "successes": successes, "success_rate": successes / 3,
                "wilson95": ci, "mean_replans": 0.0, "failures": failures, "wall_s": wall_s,
                "per_world": per_world}  # fmt: skip

    data = {
        "scenario": "thesis", "worlds": 3, "batch": 3, "perturb": "default", "seed": 7,
        "device": "cpu", "max_replans": 5,
        "goals": {
            "goal1": {
                "open-loop": mode("open-loop", 1, [0.06, 0.79], 12.5, [
                    world(0, "success", [plan, act, stop]),
                    world(1, "goal-not-reached", [plan, act, {"kind": "perturbation", "cube":
                          "green", "perturbation": "drop"}, {"kind": "stop", "outcome": "goal-not-reached"}]),
                    world(2, "goal-not-reached", [plan, {"kind": "stop", "outcome": "goal-not-reached"}]),
                ], {"goal-not-reached": 2}),
                "error-handling": mode("error-handling", 2, [0.21, 0.94], 20.5, [
                    world(0, "success", [plan, act, bad_post, plan, act, stop], replans=1, actions=4),
                    world(1, "unsolvable", [plan, act, bad_post, unsolvable], replans=2, actions=1),
                    world(2, "success", [plan, act, stop]),
                ], {"unsolvable": 1}),
            },
            "goal2": {
                "open-loop": mode("open-loop", 3, [0.44, 1.0], 9.0, [], {}),
                "error-handling": mode("error-handling", 3, [0.44, 1.0], 9.5, [], {}),
            },
        },
    }  # fmt: skip
    path = directory / name
    path.write_text(json.dumps(data))
    return path


class FakeClock:
    def __init__(self) -> None:
        self.now_s = 100.0

    def __call__(self) -> float:
        return self.now_s


@sync
async def test_play_pause_follows_the_recordings_timestamps(session):
    from batchlfd.tui.playback import frame_at

    app = BatchlfdApp(session)
    async with app.run_test(size=SIZE) as pilot:
        demo = app.pane("demo")
        demo.clock = clock = FakeClock()
        t_s = demo.analysis.demo.t_s
        await pilot.press("space")
        assert demo.playing and "▶" in static_text(app, "#demo-title")
        clock.now_s += 1.5
        demo.tick()
        assert demo.frame == frame_at(t_s, t_s[0] + 1.5) > 0
        await pilot.press("space")  # pause
        assert not demo.playing and "▶" not in static_text(app, "#demo-title")
        paused_at = demo.frame
        clock.now_s += 5.0
        demo.tick()
        await pilot.pause()
        assert demo.frame == paused_at
        # Playing on past the end stops at the last frame; play from there starts again.
        await pilot.press("space")
        clock.now_s += float(t_s[-1] - t_s[0]) + 1.0
        demo.tick()
        assert demo.frame == demo.analysis.demo.frame_count - 1 and not demo.playing
        await pilot.press("space")
        assert demo.frame == 0 and demo.playing
        await pilot.press("space")


@sync
async def test_home_end_and_go_to_a_frame_or_a_time(session):
    from batchlfd.tui.playback import frame_at

    app = BatchlfdApp(session)
    async with app.run_test(size=SIZE) as pilot:
        demo = app.pane("demo")
        last = demo.analysis.demo.frame_count - 1
        await pilot.press("end")
        assert demo.frame == last and f"frame {last}/{last}" in static_text(app, "#demo-title")
        await pilot.press("home")
        assert demo.frame == 0
        await pilot.press("g")
        assert type(app.screen).__name__ == "GoToScreen"
        await pilot.press(*"frame 630", "enter")
        assert demo.frame == 630 and type(app.screen).__name__ != "GoToScreen"
        await pilot.press("g", *"7.0 s", "enter")
        t_s = demo.analysis.demo.t_s
        assert demo.frame == frame_at(t_s, t_s[0] + 7.0) and abs(t_s[demo.frame] - 7.0) < 0.05
        await pilot.press("g", *"99999", "enter")
        await pilot.pause()
        assert demo.frame == frame_at(t_s, t_s[0] + 7.0)
        assert any(f"frames 0-{last}" in n.message for n in app._notifications)
        await pilot.press("g", "1", "escape")
        assert type(app.screen).__name__ != "GoToScreen" and demo.frame != 1


def test_parse_position():
    import numpy as np

    from batchlfd.tui.playback import parse_position

    t_s = np.arange(100) / 10.0  # 10 Hz, 9.9 s
    assert parse_position("42", t_s) == 42
    assert parse_position("frame 42", t_s) == 42
    assert parse_position("f42", t_s) == 42
    assert parse_position("7.0 s", t_s) == 70
    assert parse_position("7s", t_s) == 70
    assert parse_position("t=7.05", t_s) == 70  # the frame at or before the time
    assert parse_position("2.5", t_s) == 25
    for bad in ("frame 100", "12 s", "soon", "-3"):
        with pytest.raises(ValueError, match=r"frames 0-99|lasts 9.90 s|say a frame"):
            parse_position(bad, t_s)


@sync
async def test_previous_and_next_demonstration(session):
    app = BatchlfdApp(session)
    async with app.run_test(size=SIZE) as pilot:
        demo = app.pane("demo")
        await pilot.press("d")
        assert demo.demo_index == 1
        await pilot.press("D")
        assert demo.demo_index == 0
        await pilot.press("D")  # before the first: the last
        assert demo.demo_index == len(session.analyses) - 1
        assert f"({len(session.analyses)}/{len(session.analyses)})" in static_text(app, "#demo-title")


@sync
async def test_saved_recording_joins_the_demos_and_is_learned_and_planned(session, tmp_path):
    from batchlfd.tui.recorder import STEP_M

    record_dir = tmp_path / "takes"
    app = BatchlfdApp(session, record_dir=record_dir)
    async with app.run_test(size=SIZE) as pilot:
        await pilot.press("6")
        recorder = app.pane("record").recorder  # the keys of the test above, without the keys
        for _ in range(6):
            recorder.move(STEP_M, 0.0)
        recorder.grab_or_release()
        for _ in range(4):
            recorder.move(0.0, STEP_M)
        recorder.grab_or_release()
        await pilot.press("s")
        for _ in range(2):  # learning, then planning with the new domain (nobody pressed p)
            await app.workers.wait_for_complete()
            await pilot.pause()
        saved = record_dir / "recorded-1.jsonl"
        assert saved.is_file()
        new = app.session
        assert new is not session and len(session.analyses) == 3  # the caller's is untouched
        assert [a.demo.name for a in new.analyses][-1] == "recorded-1" and len(new.analyses) == 4
        assert app.pane("record").learned_names and set(app.pane("record").learned_names) <= {
            s.name for s in new.schemas
        }
        demo = app.pane("demo")
        assert "recorded-1" in static_text(app, "#demo-title") and "(4/4)" in static_text(
            app, "#demo-title"
        )
        actions = app.pane("actions")
        assert actions.session is new and actions.current is new.schemas[0]
        assert actions.current.name == "pick"
        assert any(e.demo == "recorded-1" for e in actions.current.sources)
        sources = app.query_one("#sources", OptionList)
        prompts = [str(sources.get_option_at_index(i).prompt) for i in range(sources.option_count)]
        assert any(p.startswith("recorded-1 #0 pick(green)") for p in prompts), prompts
        assert app.query_one("#domain-text").pddl_text == new.domain_text()
        plan = app.pane("plan")
        assert plan.session is new and plan.outcome is not None and plan.outcome.status == "solved"
        assert "4 demos" in app.sub_title
        demo.show_frames("recorded-1", 5)
        assert demo.frame == 5


def test_demo_paths_add_to_the_shipped_ones_unless_only(tmp_path):
    from batchlfd.tui.session import demo_paths, shipped_demos

    extra = tmp_path / "mine.jsonl"
    shipped = shipped_demos()
    assert demo_paths() == shipped
    assert demo_paths([extra]) == [*shipped, extra]
    assert demo_paths([extra, shipped[0]]) == [*shipped, extra]  # one file counts once
    assert demo_paths([extra], only=True) == [extra]


def test_tui_options_are_checked_before_the_ui_starts(tmp_path, capsys):
    from batchlfd.cli import main

    assert main(["tui", "--only"]) == 2
    assert "--only needs --demo" in capsys.readouterr().err
    a_file = tmp_path / "file"
    a_file.write_text("")
    assert main(["tui", "--record-dir", str(a_file)]) == 2
    assert "--record-dir" in capsys.readouterr().err


@sync
async def test_rollouts_filter_and_sort_worlds(session, tmp_path):
    app = BatchlfdApp(session, results=str(rich_results_file(tmp_path)))
    async with app.run_test(size=SIZE) as pilot:
        await pilot.press("5")
        rollouts = app.pane("rollouts")
        assert len(rollouts.worlds) == len(rollouts.shown) == 6
        names = list(rollouts.filters)
        assert names == ["all", "failed", "outcome goal-not-reached", "outcome unsolvable",
                         "cause drop", "cause goal-not-reached", "cause unsolvable",
                         "perturbation drop", "failed checks", "replanned", "success"]  # fmt: skip
        expected = {"failed": 3, "outcome goal-not-reached": 2, "outcome unsolvable": 1,
                    "cause drop": 1, "cause goal-not-reached": 1, "cause unsolvable": 1,
                    "perturbation drop": 1, "failed checks": 2, "replanned": 2,
                    "success": 3}  # fmt: skip
        for name in names[1:]:
            await pilot.press("f")
            assert rollouts.filter_name == name
            assert len(rollouts.shown) == expected[name], name
            assert f"{expected[name]} of 6 worlds" in static_text(app, "#world-filter")
        await pilot.press("F", "F", "F", "F", "F", "F", "F")  # back to outcome unsolvable
        assert [r.outcome for r in rollouts.shown] == ["unsolvable"]
        await pilot.press(*"f" * 8)  # round to all
        assert rollouts.filter_name == "all"
        await pilot.press("s")
        assert rollouts.sort_name == "replans ↓"
        assert [r.replans for r in rollouts.shown] == [2, 1, 0, 0, 0, 0]
        assert "goal1 EH 1" in str(app.query_one("#worlds").get_row_at(0)[0])
        await pilot.press("s", "s")
        assert rollouts.sort_name == "outcome"
        assert [r.outcome for r in rollouts.shown][:3] == [
            "goal-not-reached", "goal-not-reached", "unsolvable"
        ]  # fmt: skip


@sync
async def test_rollouts_show_the_run_and_why_a_world_failed(session, tmp_path):
    app = BatchlfdApp(session, results=str(rich_results_file(tmp_path)))
    async with app.run_test(size=(80, 24)) as pilot:
        await pilot.press("5")
        details = static_text(app, "#run-details")
        for part in ("thesis", "perturbations default", "seed 7", "device cpu", "wall 51.5 s"):
            assert part in details
        await pilot.press("w", "down")  # goal1 open-loop world 1: no checks, the stop says
        summary = static_text(app, "#world-summary").splitlines()
        assert summary[0].startswith("stop  goal-not-reached")
        await pilot.press("down", "down", "down")  # goal1 error-handling world 1
        summary = static_text(app, "#world-summary").splitlines()
        assert summary[0] == "✗ post-check pick(green): is_grasped(green) expected true"
        assert "unsolvable" in summary[-1] and "mode wall 20.5 s" in " ".join(summary)
        box = app.query_one("#world-summary")
        assert box.region.height >= 1 and box.region.bottom <= 24 - 1  # above the footer


@sync
async def test_fig6_shows_each_goal_and_mode_with_its_interval(session, tmp_path):
    app = BatchlfdApp(session, results=str(rich_results_file(tmp_path)))
    async with app.run_test(size=(80, 24)) as pilot:
        await pilot.press("5")
        chart = app.query_one("#fig6")
        assert chart.region.height > 0  # at 80 columns Fig. 6 shows, the table after c
        lines = str(chart.render()).splitlines()
        bars = [line for line in lines if "▕" in line]
        assert len(bars) == 4
        for line, (goal, mode, ci) in zip(bars, [
            ("goal1", "OL", "33% 6%-79%"), ("", "EH", "67% 21%-94%"),
            ("goal2", "OL", "100% 44%-100%"), ("", "EH", "100% 44%-100%"),
        ], strict=True):  # fmt: skip
            assert line.split()[0] == (goal or mode) and f" {mode} " in f" {line} "
            assert line.rstrip().endswith(ci) and "●" in line
        assert "├" in bars[0] and "┤" in bars[0]
        await pilot.press("c")
        assert chart.region.height == 0 and app.query_one("#rates").region.height > 0


def test_snapshot_demo_80x24(snap_compare, session):
    assert snap_compare(BatchlfdApp(session), terminal_size=(80, 24), press=["n", "right"])


def test_snapshot_demo_120x40(snap_compare, session):
    assert snap_compare(BatchlfdApp(session), terminal_size=(120, 40), press=["d", "n", "n"])


@pytest.mark.parametrize("size", [(80, 24), (120, 40)], ids=["80x24", "120x40"])
def test_snapshot_rollouts(snap_compare, session, tmp_path, monkeypatch, size):
    monkeypatch.chdir(tmp_path)  # the path shown is the same on every machine
    rich_results_file(tmp_path)
    app = BatchlfdApp(session, results="results.json")
    assert snap_compare(app, terminal_size=size, press=["5", "w", "down", "down", "down", "down"])


@sync
async def test_the_record_screens_arrangement_becomes_the_goal(session):
    app = BatchlfdApp(session)
    async with app.run_test(size=SIZE) as pilot:
        await pilot.press("6", "u")  # the human side as it starts: blue on red
        await app.workers.wait_for_complete()
        await pilot.pause()
        assert "scene" in app.session.goals
        assert app.query_one("#tabs").active == "tab-plan"
        assert app.pane("plan").outcome.status in ("solved", "already-satisfied")
        await pilot.press("6", *["down"] * 6, "g", "u")  # a cube in the hand is no goal
        await pilot.pause()
        assert any("in the hand" in n.message for n in app._notifications)
