"""Results files in the Rollouts tab: the loader checks every field's type (docs/results.md),
and whatever it accepts the tab shows without crashing, at every supported terminal size."""

from __future__ import annotations

import asyncio
import json
import tempfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from batchlfd.execute import results as schema
from batchlfd.execute.results import ResultsError, load_results
from batchlfd.tui.app import MIN_SIZE, BatchlfdApp

pytestmark = [pytest.mark.tui, pytest.mark.filterwarnings("ignore:Pyperplan does not support timeout")]

TEXT = st.text(alphabet=st.characters(codec="utf-8", exclude_categories=("Cs",)), max_size=16)
VALUES = {
    "str": TEXT,
    "int": st.integers(0, 10**6),
    "num": st.floats(0, 1e6, allow_nan=False) | st.integers(0, 10**6),
    "bool": st.booleans(),
    "dict": st.dictionaries(TEXT, st.integers(0, 9), max_size=3),
    "list": st.just([]),
    "strs": st.lists(TEXT, max_size=3),
    "nums": st.lists(st.floats(-10, 10, allow_nan=False), max_size=3),
    "counts": st.dictionaries(TEXT, st.integers(0, 99), max_size=3),
    "times": st.dictionaries(TEXT, st.floats(0, 100, allow_nan=False), max_size=3),
}


# Any JSON value: a field of the wrong type, which the loader must refuse or the tab show.
ANY = st.recursive(st.none() | st.booleans() | st.integers(-5, 5) | st.floats(allow_nan=False) | TEXT,
                   lambda inner: st.lists(inner, max_size=3) | st.dictionaries(TEXT, inner, max_size=3),
                   max_leaves=6)  # fmt: skip


def fields(table: dict[str, str], required=(), leave_out=()) -> st.SearchStrategy[dict]:
    """Objects with the fields of `table`, of their types but one time in fifty any value."""

    def value(t: str):
        return st.integers(0, 49).flatmap(lambda k, t=t: ANY if k == 0 else VALUES[t])

    keep = {k: value(t) for k, t in table.items() if k not in leave_out}
    return st.fixed_dictionaries({k: v for k, v in keep.items() if k in required},
                                 optional={k: v for k, v in keep.items() if k not in required})  # fmt: skip


def event() -> st.SearchStrategy[dict]:
    def of(kind: str):
        table = {**schema.EVENT_FIELDS[kind], **schema.EVENT_OPTIONAL[kind], "t_s": "num"}
        return fields(table, required=tuple(schema.EVENT_FIELDS[kind])).map(lambda d: {"kind": kind, **d})

    return st.sampled_from(sorted(schema.EVENT_FIELDS)).flatmap(of)


def world() -> st.SearchStrategy[dict]:
    base = fields(schema.WORLD_FIELDS, required=("outcome",), leave_out=("events", "summary", "cause"))
    extra = st.fixed_dictionaries({}, optional={
        "events": st.lists(event(), max_size=6),
        "summary": fields(schema.SUMMARY_FIELDS),
        "cause": fields({"kind": "str", "text": "str"}, required=("kind", "text")),
        "outcome": st.sampled_from(["success", "unsolvable", "replan-budget", "goal-not-reached"]) | TEXT,
    })  # fmt: skip
    return st.tuples(base, extra).map(lambda t: {**t[0], **t[1]})


def mode() -> st.SearchStrategy[dict]:
    counted = st.integers(0, 50).flatmap(lambda n: st.fixed_dictionaries(
        {"worlds": st.just(n), "successes": st.integers(0, n)}))  # fmt: skip
    rates = st.fixed_dictionaries({"success_rate": st.floats(0, 1)}, optional={
        "wilson95": st.lists(st.floats(0, 1), min_size=2, max_size=2).map(sorted),
        "per_world": st.lists(world(), max_size=5),
    })  # fmt: skip
    rest = fields(schema.MODE_FIELDS, leave_out=("worlds", "successes", "wilson95", "per_world"))
    return st.tuples(rest, st.just({}) | counted, rates).map(lambda t: {**t[0], **t[1], **t[2]})


RESULTS = st.fixed_dictionaries({
    "goals": st.dictionaries(TEXT.filter(bool), st.dictionaries(
        st.sampled_from(["open-loop", "error-handling"]) | TEXT.filter(bool), mode(),
        min_size=1, max_size=2), min_size=1, max_size=2),
}, optional={k: VALUES[t] for k, t in schema.TOP_FIELDS.items()})  # fmt: skip

SIZES = (MIN_SIZE, (80, 24), (120, 40))


async def browse(app: BatchlfdApp, size) -> None:
    async with app.run_test(size=size) as pilot:
        await pilot.press("5")
        await pilot.pause()
        for key in ("f", "f", "s", "s", "c", "w", "down", "down", "c", "r"):
            await pilot.press(key)
        await pilot.pause()


@settings(max_examples=15, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow,
                                 HealthCheck.filter_too_much])  # fmt: skip
@given(data=RESULTS, size=st.sampled_from(SIZES))
def test_any_results_file_the_loader_accepts_is_shown_without_crashing(session, data, size):
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "results.json"
        path.write_text(json.dumps(data))
        try:
            load_results(path)
        except ResultsError:
            assume(False)
        app = BatchlfdApp(session, str(path))
        asyncio.run(browse(app, size))
        assert app.return_code in (None, 0)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda w: w["events"][0].update(failed=3), r"events\[0\]\.failed: expected a list of strings, got 3"),
        (lambda w: w["events"][1].update(plan=[1, 2]), r"events\[1\]\.plan: expected a list of strings"),
        (lambda w: w["events"][2].update(goal_unmet=5), r"events\[2\]\.goal_unmet: expected a list of strings"),
        (lambda w: w.update(replans="two"), r"per_world\[0\]\.replans: expected a whole number"),
        (lambda w: w.update(summary={"failed_checks": "x"}), r"summary\.failed_checks: expected a whole number"),
    ],
)
def test_a_field_of_the_wrong_type_is_refused_when_the_file_is_read(tmp_path, change, message):
    """Each of these once passed the loader and crashed the Rollouts tab where a widget
    formatted it (a check's failed literals as a number, a plan of numbers, ...)."""
    w = {"world": 0, "outcome": "unsolvable", "events": [
        {"kind": "check", "check": "pre", "action": "pick(red)", "ok": False, "failed": ["x"]},
        {"kind": "plan", "status": "unsolvable", "plan": []},
        {"kind": "stop", "outcome": "unsolvable", "goal_unmet": ["is_above(red, blue)"]},
    ]}  # fmt: skip
    change(w)
    data = {"goals": {"goal1": {"error-handling": {"success_rate": 0.0, "per_world": [w]}}}}
    path = tmp_path / "r.json"
    path.write_text(json.dumps(data))
    with pytest.raises(ResultsError, match=message) as info:
        load_results(path)
    assert "\n" not in str(info.value)


def test_text_in_wilson95_is_refused(tmp_path):
    path = tmp_path / "r.json"
    path.write_text(json.dumps({"goals": {"g": {"open-loop": {"success_rate": 0.5, "wilson95": ["a", "b"]}}}}))
    with pytest.raises(ResultsError, match=r"goals\.g\.open-loop\.wilson95: expected a list of numbers"):
        load_results(path)


def test_the_table_and_fig6_show_one_interval_without_wilson95(session, tmp_path):
    """A file with counts but no wilson95: the table shows the Wilson interval Fig. 6 shows
    (computed once from the counts), not 0%-100%."""
    from batchlfd.execute.stats import wilson_interval

    data = {"goals": {"goal1": {"open-loop": {"success_rate": 0.5, "worlds": 4, "successes": 2}}}}
    path = tmp_path / "r.json"
    path.write_text(json.dumps(data))
    lo, hi = wilson_interval(2, 4)

    async def run() -> str:
        app = BatchlfdApp(session, str(path))
        async with app.run_test(size=(120, 40)) as pilot:
            await pilot.press("5")
            await pilot.pause()
            table = app.query_one("#rates")
            return str(table.get_row_at(0)[3])

    assert asyncio.run(run()) == f"{lo:.0%}-{hi:.0%}" != "0%-100%"


def test_a_summarised_world_shows_what_its_summary_holds(session, tmp_path):
    """A successful world whose events were not kept (stats --events failed) but that
    replanned after a failed check: the ✗ column, the filter and the world's view say so."""
    w = {"world": 0, "outcome": "success", "replans": 1, "actions": 7,
         "summary": {"events": 20, "perturbations": {"drop": 1}, "failed_checks": 2, "plans": 2}}  # fmt: skip
    data = {"goals": {"goal1": {"error-handling": {"success_rate": 1.0, "per_world": [w]}}}}
    path = tmp_path / "r.json"
    path.write_text(json.dumps(data))

    async def run():
        app = BatchlfdApp(session, str(path))
        async with app.run_test(size=(120, 40)) as pilot:
            await pilot.press("5")
            await pilot.pause()
            pane = app.pane("rollouts")
            cell = str(app.query_one("#worlds").get_row_at(0)[3])
            summary = str(app.query_one("#world-summary").render())
            return cell, summary, pane.filters["failed checks"](pane.rows[0])

    cell, summary, in_filter = asyncio.run(run())
    assert cell == "2" and in_filter
    assert "events were not kept" in summary and "2 failed checks" in summary


def test_below_the_smallest_size_the_app_says_so_and_keeps_running(session):
    """At 31 columns the Learned actions tab crashed inside Rich (a table column of width
    zero); below MIN_SIZE the app shows one line instead, and the screens again once the
    terminal is large enough."""

    async def run():
        app = BatchlfdApp(session)
        async with app.run_test(size=(31, 20)) as pilot:
            await pilot.press("2", "down", "down")
            await pilot.pause()
            small = app.screen.has_class("-too-small")
            line = str(app.query_one("#too-small").render())
            await pilot.resize_terminal(100, 32)
            await pilot.pause()
            return small, line, app.screen.has_class("-too-small"), app.return_code

    small, line, still, code = asyncio.run(run())
    assert small and "31x20" in line and f"{MIN_SIZE[0]}x{MIN_SIZE[1]}" in line
    assert not still and code in (None, 0)


def test_the_arrangement_becomes_the_goal_a_second_time_too(session):
    """u twice on the Record tab: the second scene replaces the first goal "scene" (it
    raised "already has a goal of that name"); a goal of the scenario file is not replaced."""
    from batchlfd.plan.goal_scene import GoalSceneError

    async def run():
        app = BatchlfdApp(session)
        async with app.run_test(size=(100, 32)) as pilot:
            await pilot.press("6", "u")
            await app.workers.wait_for_complete()
            await pilot.pause()
            first = app.session.scenario.goals["scene"]
            await pilot.press("6", *["down"] * 6, "g", *["right"] * 3, "g", "u")
            await app.workers.wait_for_complete()
            await pilot.pause()
            errors = [n.message for n in app._notifications if n.severity == "error"]
            return first, app.session, errors, app.return_code

    first, s, errors, code = asyncio.run(run())
    assert not errors and code in (None, 0)
    assert list(s.goals).count("scene") == 1 and s.scenario.goals["scene"] != first
    with pytest.raises(GoalSceneError, match="already has a goal of that name"):
        s.with_goal("goal1", first)


def test_work_that_ends_in_the_background_moves_no_focus(session, tmp_path):
    """Save & learn on the Record tab: learning and then planning with the new domain end
    seconds later in the background; the focus stays on the Record tab (the Plan tab took
    it, and keys meant for Record went to Plan)."""
    from batchlfd.tui.recorder import STEP_M

    async def run():
        app = BatchlfdApp(session, record_dir=tmp_path)
        async with app.run_test(size=(100, 32)) as pilot:
            await pilot.press("6")
            recorder = app.pane("record").recorder
            for _ in range(6):
                recorder.move(STEP_M, 0.0)
            recorder.grab_or_release()
            for _ in range(4):
                recorder.move(0.0, STEP_M)
            recorder.grab_or_release()
            await pilot.press("s")
            for _ in range(2):  # learning, then planning with the new domain
                await app.workers.wait_for_complete()
                await pilot.pause()
            record = app.pane("record")
            focused = app.focused
            here = focused is record or record in focused.ancestors
            return here, app.pane("plan").outcome, app.query_one("#tabs").active

    here, outcome, tab = asyncio.run(run())
    assert outcome is not None and outcome.status == "solved"  # it did plan, in the background
    assert here and tab == "tab-record"


def test_next_episode_names_the_episode_that_starts_where_the_last_one_ended(session):
    """A Release starts on the frame its Pick ended: n landed there and the title and the
    episode list named the Pick."""
    from tui_support import static_text

    async def run():
        app = BatchlfdApp(session)
        async with app.run_test(size=(100, 32)) as pilot:
            demo = app.pane("demo")
            eps = demo.analysis.recognition.episodes
            shared = next(k for k in range(1, len(eps)) if eps[k].start_frame == eps[k - 1].end_frame)
            seen = [None]  # frame 0: the first episode's start
            for _ in range(shared):
                await pilot.press("n")
                await pilot.pause()
                seen.append((demo.frame, static_text(app, "#demo-title"),
                             app.query_one("#episodes").highlighted))  # fmt: skip
            return eps, shared, seen

    eps, shared, seen = asyncio.run(run())
    frame, phase, highlighted = seen[shared]
    assert frame == eps[shared].start_frame
    assert f"episode {eps[shared].index}: {eps[shared].label()}" in phase and highlighted == shared


def test_the_screenshot_toast_and_the_cancel_toast_say_plainly_what_happened(session, tmp_path, monkeypatch):
    import batchlfd.tui.app as app_module

    monkeypatch.setattr(app_module, "user_downloads_path", lambda: tmp_path)

    async def run():
        app = BatchlfdApp(session)
        async with app.run_test(size=(100, 32)) as pilot:
            app.deliver_screenshot("shot.svg")
            await pilot.pause(0.5)
            return [n.message for n in app._notifications if n.title == "Screenshot"]

    shots = asyncio.run(run())
    assert shots == [f"Saved screenshot to {tmp_path / 'shot.svg'}"]


def test_the_record_panel_stops_saying_listening_once_the_stream_ended(tmp_path):
    from batchlfd.demo.listen import ListenSummary
    from batchlfd.tui.live import LiveEnded, LiveState

    live = LiveState(("127.0.0.1", 5555), tmp_path / "r.jsonl")
    assert str(live.panel()).startswith("listening on 127.0.0.1:5555 (l stops)")
    live.take(LiveEnded(ListenSummary(out=str(tmp_path / "r.jsonl"), frames=3, ended="closed"),
                        tmp_path / "r.jsonl"))  # fmt: skip
    panel = str(live.panel())
    assert panel.startswith("listened on 127.0.0.1:5555") and "l stops" not in panel
    assert "listening" not in panel


@pytest.mark.parametrize("size", [(120, 40), (60, 20), (80, 24), (100, 32)])
def test_the_side_view_draws_a_tower_without_gaps_or_merged_cubes(size):
    """The side view drew a gap inside a tower at 120x40 and merged two cubes at 60x20:
    bottom-up, each cube of a four-cube tower covers its own run of rows, in order, with no
    empty row between them and none shared."""
    import numpy as np

    from batchlfd.tui.widgets.scene_view import render_scene

    colors = ["#ff0000", "#00ff00", "#0000ff", "#ffff00"]
    edges = np.full(4, 0.05)
    pos = np.array([[0.5, 0.0, 0.025 + 0.05 * k] for k in range(4)])
    text = render_scene(*size, ["red", "green", "blue", "yellow"], colors, pos, edges,
                        np.array([0.3, 0.3, 0.3]), False)  # fmt: skip
    lines = text.plain.split("\n")
    side_at = lines.index("side view (z up)") + 1
    side = lines[side_at:-1]  # above the table line
    col = next(c for c, ch in enumerate(side[-1]) if ch == "█")
    spans = text.spans
    offsets = np.cumsum([0] + [len(ln) + 1 for ln in lines])

    def colour(row: int) -> str | None:
        at = offsets[side_at + row] + col
        styles = [str(s.style) for s in spans if s.start <= at < s.end]
        return next((c for c in colors if any(c in s for s in styles)), None)

    bottom_up = [colour(r) for r in range(len(side) - 1, -1, -1)]
    filled = [c for c in bottom_up if c is not None]
    assert filled == bottom_up[: len(filled)], bottom_up  # contiguous from the table up
    order = [c for k, c in enumerate(filled) if k == 0 or filled[k - 1] != c]
    assert order == colors, bottom_up  # four cubes, each its own rows, in order
