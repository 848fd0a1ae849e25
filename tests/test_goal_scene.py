"""Goals read from the human's scene: a shipped recording's end is the goal it performs, and a
scene that is no arrangement fails with one line naming the cube and why."""

from __future__ import annotations

from dataclasses import replace
from importlib import resources
from pathlib import Path

import numpy as np
import pytest

from batchlfd.demo.analysis import analyse
from batchlfd.demo.recording import Demonstration, load_demonstration
from batchlfd.plan.goal_scene import GoalSceneError, goal_from_recording
from batchlfd.plan.problem import arrangement_state, goal_of, scenario_goal
from batchlfd.scenario import load_scenario
from batchlfd.scene import TABLE

DEMOS = Path(str(resources.files("batchlfd.scenarios").joinpath("demos")))


@pytest.fixture(scope="module")
def thesis():
    return load_scenario("thesis")


@pytest.fixture(scope="module")
def goal1() -> Demonstration:
    return load_demonstration(DEMOS / "thesis-goal1.jsonl")


def supports(arrangement) -> dict[str, str]:
    return {p.cube: p.on for p in arrangement.placements}


@pytest.mark.parametrize("goal", ["goal1", "goal2", "goal3"])
def test_a_recordings_end_is_the_goal_it_performs(thesis, goal):
    demo = load_demonstration(DEMOS / f"thesis-{goal}.jsonl")
    arrangement = goal_from_recording(demo, scenario=thesis)
    assert supports(arrangement) == supports(thesis.goals[goal])
    assert arrangement.stacks() == thesis.goals[goal].stacks()
    assert [p.cube for p in arrangement.placements] == list(thesis.cube_names)
    # Usable by planning: the same goal atoms as the scenario's goal.
    assert goal_of(arrangement_state(thesis, arrangement, "human")) == scenario_goal(thesis, goal)


def test_a_table_cube_keeps_where_it_stands_and_stacks_rest_exactly(thesis, goal1):
    arrangement = goal_from_recording(goal1, scenario=thesis)
    red = next(p for p in arrangement.placements if p.cube == "red")
    assert red.on == TABLE
    np.testing.assert_allclose(red.xy_m, thesis.goals["goal1"].poses["red"].position_m[:2], atol=0.01)
    green = arrangement.poses["green"].position_m
    np.testing.assert_allclose(green, (*arrangement.poses["red"].position_m[:2], 0.075), atol=1e-12)


def test_the_scene_at_a_time_and_from_an_analysis(goal1):
    a = analyse(goal1)
    start = goal_from_recording(a, at_s=0.0)  # the analysis is reused, not redone
    assert supports(start) == {"red": TABLE, "green": TABLE, "blue": "red", "yellow": TABLE}
    with pytest.raises(GoalSceneError, match=r"thesis-goal1\.jsonl: goal scene at 5\.00 s: blue is in the hand$"):
        goal_from_recording(a, at_s=5.0)
    with pytest.raises(GoalSceneError, match=r"--goal-at: 99 s is outside the recording \(0 to 23\.8444 s\)$"):
        goal_from_recording(a, at_s=99.0)


def moved_at_end(demo: Demonstration, cube: str, offset_m, seconds: float = 2.0) -> Demonstration:
    """The recording with ``cube`` shifted by ``offset_m`` (side frame) over its last seconds."""
    i = demo.cube_names.index(cube)
    pos = demo.cube_pos_m.copy()
    pos[demo.t_s >= demo.t_s[-1] - seconds, i] += np.asarray(offset_m)
    return replace(demo, cube_pos_m=pos)


@pytest.mark.parametrize(
    ("cube", "offset_m", "message"),
    [
        ("yellow", (0.0, 0.0, 0.06), "yellow rests on nothing (in mid-air, its bottom 0.060 m above the table)"),
        # yellow beside red (under green and blue), faces 2 mm apart: in touch within the
        # tracked tolerance, and neither is above the other
        ("yellow", (0.0, -0.448, 0.0), "red and yellow touch side by side"),
        ("yellow", (0.0, -0.48, 0.0), "red and yellow overlap"),
    ],
)
def test_a_scene_that_is_no_arrangement_names_the_cube(goal1, cube, offset_m, message):
    with pytest.raises(GoalSceneError) as e:
        goal_from_recording(moved_at_end(goal1, cube, offset_m))
    assert str(e.value) == f"{goal1.path}: goal scene at 23.84 s: {message}"


def test_the_recording_must_have_the_scenarios_cubes(thesis, goal1):
    fewer = replace(goal1, cube_names=("red", "green", "blue", "purple"))
    with pytest.raises(GoalSceneError, match=r"goal scene at 23\.84 s: the recording has no cube 'yellow'$"):
        goal_from_recording(fewer, scenario=thesis)


def test_a_goal_from_a_bag_plans_like_the_scenarios(tmp_path, thesis):
    from batchlfd.demo.bag_export import export_bag
    from batchlfd.plan.goal_scene import goal_from_file, with_goal

    bag = export_bag(load_demonstration(DEMOS / "thesis-goal3.jsonl"), tmp_path / "g3")
    arrangement = goal_from_file(bag, scenario=thesis)
    assert supports(arrangement) == supports(thesis.goals["goal3"])
    assert supports(goal_from_file(DEMOS / "thesis-goal2.jsonl")) == supports(thesis.goals["goal2"])
    extended = with_goal(thesis, "scene", arrangement)
    assert scenario_goal(extended, "scene") == scenario_goal(thesis, "goal3")
    with pytest.raises(GoalSceneError, match=r"goals\.goal1: the scenario already has a goal of that name$"):
        with_goal(thesis, "goal1", arrangement)


def test_run_and_stats_take_the_goal_from_a_recording(monkeypatch, capsys):
    """`--goal-from` reaches the batch as the goal "scene", the human's arrangement."""
    import batchlfd.execute.stats as stats
    from batchlfd.cli import main

    seen = []

    class Stop(BaseException):
        pass

    def run_goal(scenario, goal, *args, **kwargs):
        seen.append((goal, scenario.goals[goal]))
        raise Stop

    monkeypatch.setattr(stats, "run_goal", run_goal)
    recording = str(DEMOS / "thesis-goal2.jsonl")
    for command in (["run"], ["stats", "--worlds", "1"]):
        with pytest.raises(Stop):
            main([*command, "--goal-from", recording, "--planner", "pyperplan"])
    scenario = load_scenario("thesis")
    assert [g for g, _ in seen] == ["scene", "scene"]
    for _, arrangement in seen:
        assert {p.cube: p.on for p in arrangement.placements} == {
            p.cube: p.on for p in scenario.goals["goal2"].placements
        }
