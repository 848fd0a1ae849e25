"""Scenario files: the shipped thesis set-up, and one-line errors for bad files."""

import re

import pytest

from batchlfd.errors import ScenarioError
from batchlfd.scenario import load_scenario, scenario_path

THESIS = scenario_path("thesis").read_text()


def test_thesis_scenario_has_three_goals_and_four_cubes():
    s = load_scenario("thesis")
    assert s.cube_names == ("red", "green", "blue", "yellow")
    assert set(s.goals) == {"goal1", "goal2", "goal3"}
    assert s.robot.reach_m == pytest.approx(0.9)
    assert s.goals["goal3"].stacks() == [["yellow", "green", "blue", "red"]]
    assert sorted(map(len, s.goals["goal2"].stacks())) == [2, 2]
    # goal1 needs an Unstack: red carries blue at the start and green in the goal.
    assert s.robot_start.support_of("blue") == "red"
    assert s.goals["goal1"].support_of("green") == "red"


def test_stacked_cube_rests_exactly_on_its_support():
    s = load_scenario("thesis")
    red = s.robot_start.poses["red"].position_m
    blue = s.robot_start.poses["blue"].position_m
    assert blue[:2] == red[:2]
    assert blue[2] == pytest.approx(red[2] + 0.05)


def write(tmp_path, text):
    p = tmp_path / "bad.toml"
    p.write_text(text)
    return p


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        ('blue = { on = "green" }\nyellow = { on = "table", xy_m = [0.40, 0.25] }\n\n# goal2',
         'blue = { on = "purple" }\nyellow = { on = "table", xy_m = [0.40, 0.25] }\n\n# goal2',
         r"bad\.toml: goals\.goal1\.blue\.on: unknown cube 'purple'"),
        ('[goals.goal3]\nyellow = { on = "table", xy_m = [0.40, 0.25] }',
         '[goals.goal3]\nmagenta = { on = "table", xy_m = [0.6, 0.3] }\nyellow = { on = "table", xy_m = [0.40, 0.25] }',
         r"goals\.goal3\.magenta: unknown cube 'magenta'"),
        ('green = { on = "table", xy_m = [0.50, 0.05] }',
         'green = { on = "table", xy_m = [0.46, -0.19] }',
         r"robot_start\.green\.xy_m: .*two cubes in one place"),
        ('green = { on = "yellow" }\nblue = { on = "green" }',
         'green = { on = "yellow" }\nblue = { on = "yellow" }',
         r"goals\.goal3\.blue\.on: 'yellow' already carries 'green': two cubes in one place"),
        ("edge_m = 0.05\ncolor = \"#d62728\"", "edge_m = \"big\"\ncolor = \"#d62728\"",
         r"cubes\[0\]\.edge_m: expected a number"),
        ("reach_m = 0.9", "reach_m = -1.0", r"robot\.reach_m: must be positive"),
        ("[robot]", "[robot]\nreach_m = -1.0\n[unused]", r"bad\.toml: unused: unknown key"),
        ("size_m = [2.0, 1.0]", "size_m = [2.0, 1.0]\nlength_m = 3", r"table\.length_m: unknown key"),
        ("size_m = [2.0, 1.0]", "size_m = [2.0, 0.0]", r"table\.size_m: must be positive"),
        ("size_m = [2.0, 1.0]", "size_m = [1.2, 1.0]", r"sides\.(robot|human)\.area_m: corner .* off the table"),
        ('name = "red"\nedge_m = 0.05', 'name = "red"\nedge_m = 0.05\nmass_kg = 1', r"cubes\[0\]\.mass_kg: unknown key"),
        ('name = "red"', 'name = "cube"', r"cubes\[0\]\.name: 'cube' is reserved"),
        ('name = "red"', 'name = "is_above"', r"cubes\[0\]\.name: 'is_above' is reserved"),
        ('name = "green"', 'name = "RED"', r"cubes\[1\]\.name: duplicate cube 'RED'"),
        ("reach_m = 0.9", "reach_m = " + "9" * 400, r"robot\.reach_m: must be a finite number"),
        ("reach_m = 0.9", "reach_m = " + "9" * 5000, r"bad\.toml: not valid TOML"),
        ("reach_m = 0.9", "reach_m = inf", r"robot\.reach_m: must be a finite number"),
    ],
)
def test_bad_scenarios_give_one_line_errors(tmp_path, old, new, message):
    assert old in THESIS
    path = write(tmp_path, THESIS.replace(old, new, 1))
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    text = str(info.value)
    assert "\n" not in text
    assert re.search(message, text), text


def test_unreadable_scenarios_give_one_line_errors(tmp_path):
    (tmp_path / "utf16.toml").write_bytes(THESIS.encode("utf-16"))
    (tmp_path / "binary.toml").write_bytes(bytes(range(256)))
    (tmp_path / "deep.toml").write_text("x = " + "[" * 100_000 + "]" * 100_000)
    (tmp_path / "adir.toml").mkdir()
    for name, pattern in (("utf16.toml", "not UTF-8 text"), ("binary.toml", "not UTF-8 text"),
                          ("deep.toml", "nested too deeply|not valid TOML"),
                          ("adir.toml", "is a directory")):  # fmt: skip
        with pytest.raises(ScenarioError, match=pattern) as info:
            load_scenario(tmp_path / name)
        assert "\n" not in str(info.value) and name in str(info.value)


def test_not_toml(tmp_path):
    with pytest.raises(ScenarioError, match=r"bad\.toml: not valid TOML"):
        load_scenario(write(tmp_path, "[table\nsize_m = 1"))


def test_missing_file_lists_shipped(tmp_path):
    with pytest.raises(ScenarioError, match=r"no such scenario file.*thesis"):
        load_scenario(tmp_path / "nope.toml")
