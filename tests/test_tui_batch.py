"""A batch started from the Rollouts screen (a real tiny CPU one, and a cancelled one with a
stand-in for the simulation), and Fig. 7 (planner times) on the Plan screen; snapshots."""

from __future__ import annotations

import json
import time

import pytest
from textual.widgets import Input, ProgressBar, Select, SelectionList, Static
from tui_support import sync

from batchlfd.execute.results import load_results
from batchlfd.tui.app import BatchlfdApp

pytestmark = [
    pytest.mark.tui,
    pytest.mark.filterwarnings("ignore:Pyperplan does not support timeout"),
]
SIZE = (100, 32)
TIMES = {
    "machine": "test",
    "fig7": [
        {"planner": p, "actions": n, "runs": 3, "status": "solved", "mean_s": s * n, "std_s": 0.01}
        for p, s in (("enhsp", 0.05), ("fast-downward", 0.03), ("pyperplan", 0.01))
        for n in (4, 8, 16, 32)
    ]
    + [{"planner": "pyperplan", "actions": 64, "status": "timeout", "mean_s": 120.0}],
}


def fill_form(screen, goals, worlds="2", preset="none", save=""):
    goal_list = screen.query_one("#batch-goals", SelectionList)
    goal_list.deselect_all()
    for g in goals:
        goal_list.select(g)
    screen.query_one("#batch-worlds", Input).value = worlds
    screen.query_one("#batch-preset", Select).value = preset
    screen.query_one("#batch-save", Input).value = save


async def wait_until(pilot, done, timeout_s: float = 120.0) -> None:
    t0 = time.monotonic()
    while not done():
        assert time.monotonic() - t0 < timeout_s, "timed out"
        await pilot.pause(0.1)


@sync
async def test_a_tiny_cpu_batch_from_the_form_lands_in_rollouts(session, tmp_path):
    """goal2, 2 worlds, no perturbations, on the CPU (Newton with MuJoCo C): the progress
    bar follows, the rates of each mode show as it ends, the file written is a results
    file and the Rollouts screen shows its worlds."""
    out = tmp_path / "batch.json"
    app = BatchlfdApp(session)
    async with app.run_test(size=SIZE) as pilot:
        await pilot.press("5", "n")
        form = app.screen
        assert type(form).__name__ == "BatchFormScreen"
        fill_form(form, ["goal2"], save=str(out))
        await pilot.press("ctrl+r")
        await pilot.pause()
        rollouts = app.pane("rollouts")
        assert type(app.screen).__name__ != "BatchFormScreen" and rollouts.batch_running
        assert rollouts.has_class("-batch")
        await wait_until(pilot, lambda: not rollouts.batch_running)
        await pilot.pause()
        assert not rollouts.has_class("-batch")
        rates = str(app.query_one("#batch-rates", Static).render())
        assert "goal2 OL " in rates and "goal2 EH 2/2 100%" in rates
        data = load_results(out)
        assert data["worlds"] == 2 and data["perturb"] == "none" and data["device"] == "cpu"
        assert set(data["goals"]["goal2"]) == {"open-loop", "error-handling"}
        assert data["goals"]["goal2"]["error-handling"]["successes"] == 2
        assert "interrupted" not in data
        assert rollouts.results_path == str(out)
        assert len(rollouts.worlds) == 4
        assert "seed 0, device cpu" in str(app.query_one("#run-details", Static).render())
        assert any("batch done" in n.message for n in app._notifications)


@pytest.fixture
def stand_in_sim(monkeypatch):
    """run_goal returns 2 of 2 rollouts at once for goal1; for goal2 it reports progress
    until the progress callback stops it (the cancel key), as the executor does."""
    import batchlfd.execute.batch as batch
    import batchlfd.execute.sim.worlds as worlds
    from batchlfd.execute.execution import WorldLog
    from batchlfd.execute.stats import ModeResult

    def run_goal(scenario, goal, schemas, n, spec, seed, device, max_replans, planner, *,
                 progress, modes, **kwargs):  # fmt: skip
        (mode,) = modes
        if goal == "goal2":
            for _ in range(600):
                progress(goal, mode, 0, n, None)
                time.sleep(0.05)
            raise AssertionError("the batch was not cancelled")
        progress(goal, mode, n, n, None)
        stop = {"kind": "stop", "outcome": "success"}
        logs = [WorldLog(w, [stop], "success", 0, 6, 10) for w in range(n)]
        return {mode: ModeResult(mode, n, n, 0.0, 1, 0, {}, 0.5, 10 * n, logs, slots=n)}

    monkeypatch.setattr(batch, "run_goal", run_goal)
    monkeypatch.setattr(worlds, "ArmWorlds", lambda *args, **kwargs: object())
    # The stand-ins live in this process: the batch runs in the worker thread here.
    from batchlfd.tui.screens.batch_runner import BatchRunner

    monkeypatch.setattr(BatchRunner, "batch_in_process", False)


@sync
async def test_cancel_keeps_the_goals_that_finished(session, stand_in_sim):
    app = BatchlfdApp(session)
    async with app.run_test(size=SIZE) as pilot:
        await pilot.press("5", "n")
        fill_form(app.screen, ["goal1", "goal2"], preset="default")
        await pilot.press("ctrl+r")
        rollouts = app.pane("rollouts")
        status = app.query_one("#batch-status", Static)
        await wait_until(pilot, lambda: "goal2 open-loop 0/2" in str(status.render()), 30)
        assert "goal1 OL 2/2 100%" in str(app.query_one("#batch-rates", Static).render())
        assert app.query_one("#batch-bar", ProgressBar).total == 2
        await pilot.press("x")
        await wait_until(pilot, lambda: not rollouts.batch_running, 30)
        await pilot.pause()
        assert {r.goal for r in rollouts.rows} == {"goal1"} and len(rollouts.worlds) == 4
        assert rollouts.results_path is None  # shown, not saved
        details = str(app.query_one("#run-details", Static).render())
        assert "interrupted, unfinished: goal2" in details
        assert any("cancelled; kept goal1 (open-loop and error-handling)" in n.message
                   for n in app._notifications)  # fmt: skip
        await pilot.press("n")  # the next batch can start
        assert type(app.screen).__name__ == "BatchFormScreen"


@sync
async def test_the_form_refuses_bad_fields(session, tmp_path):
    app = BatchlfdApp(session)
    async with app.run_test(size=SIZE) as pilot:
        await pilot.press("5", "n")
        form = app.screen
        error = form.query_one("#batch-error", Static)
        fill_form(form, ["goal1"], worlds="0")
        await pilot.press("ctrl+r")
        assert "worlds must be at least 1" in str(error.render())
        fill_form(form, [], worlds="2")
        await pilot.press("ctrl+r")
        assert "choose at least one goal" in str(error.render())
        fill_form(form, ["goal1"])
        form.query_one("#batch-rates", Input).value = "drop=2"
        await pilot.pause()
        assert form.query_one("#batch-preset", Select).value == "rates"
        await pilot.press("ctrl+r")
        assert "outside [0, 1]" in str(error.render())
        form.query_one("#batch-rates", Input).value = ""
        form.query_one("#batch-preset", Select).value = "none"
        kept = tmp_path / "results.json"
        kept.write_text('{"goals": {}}')  # an earlier, perhaps long, run
        fill_form(form, ["goal1"], save=str(kept))
        await pilot.press("ctrl+r")
        assert "exists already" in str(error.render())
        assert kept.read_text() == '{"goals": {}}' and not app.pane("rollouts").batch_running
        assert type(app.screen).__name__ == "BatchFormScreen"
        await pilot.press("escape")
        assert type(app.screen).__name__ != "BatchFormScreen"
        assert not app.pane("rollouts").batch_running


def test_fig7_rows_and_drawing(tmp_path):
    from batchlfd.tui.planner_times import PlannerTimesError, load_planner_times
    from batchlfd.tui.widgets.time_chart import render_fig7

    path = tmp_path / "times.json"
    path.write_text(json.dumps(TIMES))
    rows = load_planner_times(path)
    assert len(rows) == 13 and rows[0].planner == "enhsp" and rows[0].mean_s == pytest.approx(0.2)
    text = render_fig7(rows, 80, 20)
    lines = str(text).splitlines()
    assert lines[0].startswith("Fig. 7") and "enhsp" in str(text) and "pyperplan" in str(text)
    assert "not solved: pyperplan 64 (timeout)" in str(text)
    assert any(line.rstrip().endswith("32") and " 4 " in f" {line} " for line in lines)  # solved
    assert "x: actions in the domain" in lines[-1] and "y: time to plan (s, log)" in lines[-1]
    assert any(line.strip().startswith("1┤") for line in lines)  # a decade on the time axis
    assert any(any(0x2800 < ord(c) <= 0x28FF for c in line) for line in lines)  # braille
    colours = {str(s.style) for s in text.spans}
    assert any("#5fafff" in c for c in colours) and any("#5fd75f" in c for c in colours)
    assert len(lines) <= 20 and max(len(line) for line in lines) <= 80
    bad = tmp_path / "bad.json"
    for content, message in (("{", "not valid JSON"), ('{"rows": []}', '"fig7"'),
                             ('{"fig7": [{"planner": "x", "actions": 4}]}', r"fig7\[0\]\.mean_s")):  # fmt: skip
        bad.write_text(content)
        with pytest.raises(PlannerTimesError, match=message):
            load_planner_times(bad)


@sync
async def test_fig7_from_the_constructor_and_from_a_path_typed_in(session, tmp_path):
    path = tmp_path / "times.json"
    path.write_text(json.dumps(TIMES))
    app = BatchlfdApp(session, planner_times=path)
    async with app.run_test(size=(80, 24)) as pilot:
        await pilot.press("4")
        chart = app.query_one("#fig7")
        assert chart.region.height > 10 and "Fig. 7" in str(chart.render())
        await pilot.press("t")  # back to the plan
        assert chart.region.height == 0 and app.query_one("#plan-steps").region.height > 0
    app = BatchlfdApp(session)
    async with app.run_test(size=(80, 24)) as pilot:
        await pilot.press("4", "t")
        assert app.focused is not None and app.focused.id == "times-path"
        await pilot.press(*str(path), "enter")
        await pilot.pause()
        assert "Fig. 7" in str(app.query_one("#fig7").render())
        assert any(f"opened {path}" in n.message for n in app._notifications)
        await pilot.press("t", "2")  # the keys are the app's again
        assert app.query_one("#tabs").active == "tab-actions"


@pytest.mark.parametrize("size", [(80, 24), (120, 40)], ids=["80x24", "120x40"])
def test_snapshot_batch_form(snap_compare, session, size):
    assert snap_compare(BatchlfdApp(session), terminal_size=size, press=["5", "n"])


@pytest.mark.parametrize("size", [(80, 24), (120, 40)], ids=["80x24", "120x40"])
def test_snapshot_fig7(snap_compare, session, tmp_path, monkeypatch, size):
    monkeypatch.chdir(tmp_path)  # the path shown is the same on every machine
    (tmp_path / "times.json").write_text(json.dumps(TIMES))
    app = BatchlfdApp(session, planner_times="times.json")
    assert snap_compare(app, terminal_size=size, press=["4"])


@sync
async def test_a_batch_runs_in_a_process_of_its_own_that_quitting_ends(session):
    """A CPU batch stepped its worlds in the UI's process: keys took seconds and ctrl+q
    left a blank terminal for 7-10 s. The batch runs in a child process; quitting says it
    stops the batch, and the child is gone."""
    import os

    app = BatchlfdApp(session)
    async with app.run_test(size=SIZE) as pilot:
        await pilot.press("5", "n")
        fill_form(app.screen, ["goal3"], worlds="2")
        await pilot.press("ctrl+r")
        rollouts = app.pane("rollouts")
        await wait_until(pilot, lambda: rollouts.batch_pid is not None, 60)
        pid = rollouts.batch_pid
        assert pid != os.getpid()
        os.kill(pid, 0)  # alive
        await pilot.press("ctrl+q")
    assert any("stopping the batch" in n.message for n in app._notifications)
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            break
        time.sleep(0.1)
    else:
        raise AssertionError("the batch's process outlived the UI")


@sync
async def test_cancelling_the_batchs_process_keeps_the_goals_that_finished(session):
    app = BatchlfdApp(session)
    async with app.run_test(size=SIZE) as pilot:
        await pilot.press("5", "n")
        fill_form(app.screen, ["goal2", "goal3"], worlds="1")
        await pilot.press("ctrl+r")
        rollouts = app.pane("rollouts")
        rates = app.query_one("#batch-rates", Static)
        await wait_until(pilot, lambda: "goal2 EH" in str(rates.render()), 180)
        await pilot.press("x")
        await wait_until(pilot, lambda: not rollouts.batch_running, 180)
        await pilot.pause()
        assert {r.goal for r in rollouts.rows} == {"goal2"}
        assert any("cancelled; kept goal2 (open-loop and error-handling)" in n.message
                   for n in app._notifications)  # fmt: skip
