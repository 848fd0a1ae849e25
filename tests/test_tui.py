"""The Textual UI driven through Pilot: every screen's main interaction, plus snapshots."""

from __future__ import annotations

import asyncio
import functools
import json

import pytest
from textual.widgets import OptionList, Static

from batchlfd.recognition import Phase
from batchlfd.tui.app import BatchlfdApp, make_app
from batchlfd.tui.session import load_session

pytestmark = [
    pytest.mark.tui,
    pytest.mark.filterwarnings("ignore:Pyperplan does not support timeout"),
]
SIZE = (100, 32)


@pytest.fixture(scope="module")
def session():
    """The shipped scenario and demos, learned once for the module (pyperplan plans)."""
    return load_session(planner="pyperplan")


def sync(test):
    """Run an async Pilot test with asyncio (the project has no pytest async plugin)."""

    @functools.wraps(test)
    def run(*args, **kwargs):
        return asyncio.run(test(*args, **kwargs))

    return run


def static_text(app, selector: str) -> str:
    return str(app.query_one(selector, Static).render())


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
                            0, "success", [{"kind": "action", "action": "pick(green)", "status": 1}]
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
        assert (tmp_path / "recorded-1.jsonl").exists()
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

    from batchlfd.domain import build_domain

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
    from batchlfd.domain import write_domain

    domain_path, _ = write_domain(session.schemas, tmp_path)
    app = make_app(domain=domain_path, demos=[session.analyses[0].demo.path])
    async with app.run_test(size=SIZE) as pilot:
        await pilot.press("3")
        assert "(:action unstack" in app.query_one("#domain-text").pddl_text
        assert "(:goal" in app.query_one("#problem-text").pddl_text
        await pilot.press("g")
        assert "thesis-goal2" in app.query_one("#problem-text").pddl_text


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
    from batchlfd.soundness import atoms_of, random_state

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
