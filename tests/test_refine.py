"""No dead ends: scenes that touch, practice in simulation, the refined domain, requests."""

import re
from importlib import resources
from pathlib import Path

import numpy as np
import pytest

from batchlfd.config import PracticeSettings
from batchlfd.errors import ScenarioError
from batchlfd.learn.learning import merge
from batchlfd.learn.practice import Trial, physical_failure, practice_episodes, relaxed
from batchlfd.learn.schema import ActionSchema, SourceEpisode
from batchlfd.pipeline import learn_from_files, robot_init_state
from batchlfd.plan.problem import scenario_goal
from batchlfd.plan.situations import parse_atom, realise, towers_of
from batchlfd.scenario import load_scenario, scenario_path
from batchlfd.symbols import dead_end_situations

THESIS = scenario_path("thesis").read_text()
DEMOS = sorted(Path(str(resources.files("batchlfd.scenarios").joinpath("demos"))).glob("thesis-goal*.jsonl"))
GREEN_AT = 'green = { on = "table", xy_m = [0.50, 0.05] }'
BESIDE = 'green = { on = "table", beside = "red", side = "+y" }'


def scenario_file(tmp_path, text=THESIS, goals=("goal1", "goal2", "goal3"), name="s.toml"):
    """The thesis scenario with `text`'s changes, keeping only `goals`."""
    parts = re.split(r"(?=^\[)", text, flags=re.M)
    kept = [p for p in parts if not p.startswith("[goals.") or p.split("]")[0][7:] in goals]
    path = tmp_path / name
    path.write_text("".join(kept))
    return path


@pytest.fixture(scope="module")
def schemas():
    return learn_from_files(DEMOS)[0].schemas


# --- scenes that touch -------------------------------------------------------------------


def test_a_cube_beside_another_touches_it_face_to_face(tmp_path):
    s = load_scenario(scenario_file(tmp_path, THESIS.replace(GREEN_AT, BESIDE)))
    red, green = (np.array(s.robot_start.poses[c].position_m) for c in ("red", "green"))
    gap = green[1] - red[1] - 0.05
    assert 0.0 <= gap <= 0.001 and green[0] == red[0] and green[2] == red[2]
    state = robot_init_state(s)
    assert ("is_in_touch", ("green", "red")) in state
    assert ("is_above", ("green", "red")) not in state
    assert ("side by side", "red touches green side by side") in dead_end_situations(state, s.cube_names)
    placement = next(p for p in s.robot_start.placements if p.cube == "green")
    assert (placement.beside, placement.side) == ("red", "+y")


@pytest.mark.parametrize(
    ("new", "message"),
    [
        ('green = { on = "table", beside = "blue", side = "+y" }', r"robot_start\.green\.beside: 'blue' rests on 'red'"),
        ('green = { on = "table", beside = "red", side = "up" }', r"robot_start\.green\.side: 'up' is not a side"),
        ('green = { on = "table", beside = "green", side = "+x" }', r"robot_start\.green\.beside: .*beside itself"),
        ('green = { on = "table", beside = "red", side = "+x", xy_m = [0.5, 0.05] }', r"robot_start\.green\.xy_m: .*takes its position"),
        ('green = { on = "table", beside = "red" }', r"robot_start\.green\.side: missing"),
        ('green = { on = "red", beside = "red", side = "+x" }', r"robot_start\.green\.beside: .*rests on the table"),
        ('green = { on = "table", beside = "purple", side = "+x" }', r"robot_start\.green\.beside: unknown cube 'purple'"),
    ],
)
def test_bad_beside_placements_give_one_line_errors(tmp_path, new, message):
    with pytest.raises(ScenarioError, match=message) as info:
        load_scenario(scenario_file(tmp_path, THESIS.replace(GREEN_AT, new)))
    assert "\n" not in str(info.value)


def test_two_cubes_beside_one_on_the_same_side_overlap_and_are_refused(tmp_path):
    text = THESIS.replace(GREEN_AT, BESIDE).replace(
        'yellow = { on = "table", xy_m = [0.40, 0.25] }\n\n[human_start]',
        'yellow = { on = "table", beside = "red", side = "+y" }\n\n[human_start]')
    with pytest.raises(ScenarioError, match=r"robot_start\.(green|yellow)\.xy_m: .*two cubes in one place"):
        load_scenario(scenario_file(tmp_path, text))


def test_a_cube_beside_a_turned_cube_is_refused(tmp_path):
    text = THESIS.replace('red = { on = "table", xy_m = [0.45, -0.20] }',
                          'red = { on = "table", xy_m = [0.45, -0.20], yaw_deg = 30 }').replace(GREEN_AT, BESIDE)
    with pytest.raises(ScenarioError, match=r"green\.beside: 'red' is turned by 30 degrees"):
        load_scenario(scenario_file(tmp_path, text))


TILTED = "quat_xyzw = [0.0, 0.294488, 0.0, 0.955655]"  # 34.3 degrees about y


def test_a_cube_given_by_its_pose_keeps_it_and_is_seen_as_it_lies(tmp_path):
    """A green tilted onto one edge: its pose is kept as written, and the predicates see it
    on the table (its lowest edge touches it)."""
    posed = f'green = {{ on = "table", pos_m = [0.50, 0.05, 0.034], {TILTED} }}'
    s = load_scenario(scenario_file(tmp_path, THESIS.replace(GREEN_AT, posed)))
    pose = s.robot_start.poses["green"]
    assert pose.position_m == (0.50, 0.05, 0.034)
    assert np.allclose(pose.quat_xyzw, (0.0, 0.294488, 0.0, 0.955655), atol=1e-6)
    assert ("is_on_table", ("green", "table")) in robot_init_state(s)
    # Flat on the table, a pose is a plain placement: the same state as xy_m.
    flat = 'green = { on = "table", pos_m = [0.50, 0.05, 0.025], quat_xyzw = [0, 0, 0, 1] }'
    assert robot_init_state(load_scenario(scenario_file(tmp_path, THESIS.replace(GREEN_AT, flat)))) == \
        robot_init_state(load_scenario(scenario_file(tmp_path)))


@pytest.mark.parametrize(
    ("new", "message"),
    [
        ('green = { on = "table", pos_m = [0.50, 0.05, 0.025], quat_xyzw = [0, 0, 0, 2] }', r"green\.quat_xyzw: not a unit quaternion \(length 2\.0000\)"),
        ('green = { on = "table", pos_m = [0.50, 0.05], quat_xyzw = [0, 0, 0, 1] }', r"green\.pos_m: expected 3 numbers"),
        ('green = { on = "table", pos_m = [0.50, 0.05, 0.025] }', r"green\.quat_xyzw: missing"),
        ('green = { on = "table", pos_m = [0.50, 0.05, 0.01], quat_xyzw = [0, 0, 0, 1] }', r"green\.pos_m: its lowest corner is 15\.0 mm below the table"),
        (f'green = {{ on = "table", pos_m = [0.45, -0.17, 0.034], {TILTED} }}', r"green\.pos_m: 'green' and '(red|blue)' overlap by more than 2 mm"),
        ('green = { on = "table", pos_m = [0.50, 0.05, 0.025], quat_xyzw = [0, 0, 0, 1], yaw_deg = 3 }', r"green\.yaw_deg: a cube given by its pose"),
        ('green = { on = "table", pos_m = [5.0, 0.05, 0.025], quat_xyzw = [0, 0, 0, 1] }', r"green\.pos_m: \[5\.0, 0\.05\] lies outside"),
    ],
)
def test_bad_poses_give_one_line_errors(tmp_path, new, message):
    with pytest.raises(ScenarioError, match=message) as info:
        load_scenario(scenario_file(tmp_path, THESIS.replace(GREEN_AT, new)))
    assert "\n" not in str(info.value)


@pytest.mark.parametrize(("into_mm", "ok"), [(1.5, True), (2.5, False)])
def test_cubes_given_by_their_poses_may_share_at_most_2_mm(tmp_path, into_mm, ok):
    """Green upright against red's +y face, `into_mm` into it."""
    y = -0.20 + 0.05 - into_mm / 1000
    posed = f'green = {{ on = "table", pos_m = [0.45, {y}, 0.025], quat_xyzw = [0, 0, 0, 1] }}'
    path = scenario_file(tmp_path, THESIS.replace(GREEN_AT, posed))
    if ok:
        assert ("is_in_touch", ("green", "red")) in robot_init_state(load_scenario(path))
    else:
        with pytest.raises(ScenarioError, match=r"robot_start\.green\.pos_m: 'green' and 'red' overlap"):
            load_scenario(path)


def test_a_cube_given_by_its_pose_on_another_rests_on_it(tmp_path):
    text = THESIS.replace('blue = { on = "red" }', 'blue = { on = "red", pos_m = [0.45, -0.20, 0.075], quat_xyzw = [0, 0, 0, 1] }', 1)
    text = text.replace('red = { on = "table", xy_m = [0.45, -0.20] }', 'red = { on = "table", pos_m = [0.45, -0.20, 0.025], quat_xyzw = [0, 0, 0, 1] }', 1)
    assert ("is_above", ("blue", "red")) in robot_init_state(load_scenario(scenario_file(tmp_path, text)))
    with pytest.raises(ScenarioError, match=r"robot_start\.blue\.on: its lowest corner is 20\.0 mm from the top of 'red'"):
        load_scenario(scenario_file(tmp_path, text.replace("0.075], quat", "0.095], quat", 1)))


def test_only_a_tilted_cube_standing_by_an_edge_on_the_table_leans_and_falls():
    """In the wedge, yellow stands on an edge against blue; blue, held up by green and yellow,
    leans on neither (it is taken first), and green (0.2 degrees off) is not tilted."""
    from batchlfd.scene import is_tilted, leaning_on

    scenario = load_scenario("thesis")
    poses = np.array([WEDGED[c] for c in scenario.cube_names])
    half, names = scenario.edges_m / 2, scenario.cube_names
    lean = {c: [names[j] for j in leaning_on(poses[:, :3], poses[:, 3:], half, names.index(c), 0.003)]
            for c in names}  # fmt: skip
    assert lean == {"red": [], "green": [], "blue": ["yellow"], "yellow": []}
    assert [is_tilted(poses[names.index(c), 3:]) for c in names] == [False, False, True, True]


def test_a_goal_takes_no_whole_pose(tmp_path):
    posed = BESIDE_GOAL.replace("[goals.beside]", "[goals.posed]").replace(
        'blue = { on = "yellow" }', 'blue = { on = "table", pos_m = [0.55, 0.0, 0.025], quat_xyzw = [0, 0, 0, 1] }')
    text = THESIS.replace("# Perturbation presets", posed + "# Perturbation presets")
    with pytest.raises(ScenarioError, match=r"goals\.posed\.blue\.pos_m: a goal places cubes .* is for starts"):
        load_scenario(scenario_file(tmp_path, text, goals=("posed",)))


def test_a_cube_on_or_beside_a_cube_given_by_its_pose_is_given_by_its_pose_too(tmp_path):
    posed = 'red = { on = "table", pos_m = [0.45, -0.20, 0.025], quat_xyzw = [0, 0, 0, 1] }'
    text = THESIS.replace('red = { on = "table", xy_m = [0.45, -0.20] }', posed)
    with pytest.raises(ScenarioError, match=r"robot_start\.blue\.on: 'red' is given by its pose"):
        load_scenario(scenario_file(tmp_path, text))
    text = text.replace('blue = { on = "red" }', 'blue = { on = "red", pos_m = [0.45, -0.20, 0.075], quat_xyzw = [0, 0, 0, 1] }', 1)
    assert load_scenario(scenario_file(tmp_path, text)).robot_start.poses["blue"].position_m == (0.45, -0.20, 0.075)
    with pytest.raises(ScenarioError, match=r"robot_start\.green\.beside: 'red' is given by its pose"):
        load_scenario(scenario_file(tmp_path, text.replace(GREEN_AT, BESIDE)))


# --- situations and their scenes -----------------------------------------------------------


def test_an_observed_state_is_realised_as_a_scene_that_shows_it(tmp_path):
    s = load_scenario(scenario_file(tmp_path, THESIS.replace(GREEN_AT, BESIDE)))
    state = robot_init_state(s)
    arr = realise(state, s)
    assert arr is not None
    from batchlfd.plan.problem import arrangement_state

    assert arrangement_state(s, arr, "robot") == state
    # A cube resting on nothing (here: in the air) has no scene.
    floating = frozenset(a for a in state if a != ("is_on_table", ("yellow", "table")))
    assert towers_of(floating, s.cube_names) is None and realise(floating, s) is None


def test_atoms_are_read_back_from_their_text():
    assert parse_atom("is_above(blue, red)") == ("is_above", ("blue", "red"))
    assert parse_atom("is_gripper_empty(gripper)") == ("is_gripper_empty", ("gripper",))
    with pytest.raises(ValueError, match="not an atom"):
        parse_atom("is_above blue")


# --- learning from practice ----------------------------------------------------------------


def test_relaxed_actions_drop_only_negative_relations_between_two_cubes(schemas):
    for before, after in zip(schemas, relaxed(schemas), strict=True):
        dropped = before.preconditions - after.preconditions
        assert all(p in ("is_in_touch", "is_above") and not v for p, _a, v in dropped)
        assert after.effects == before.effects
    stack = next(s for s in relaxed(schemas) if s.name == "stack")
    assert ("is_grasped", ("?x",), True) in stack.preconditions
    assert ("is_in_touch", ("?x", "?y"), False) not in stack.preconditions


def _pick_beside_trial(k: int, ok: bool = True) -> Trial:
    """pick(green) where green touched red side by side, as practice observed it."""
    common = {("is_reachable", (c,)) for c in ("green", "red")} | {("is_interactable", ("red",))}
    common |= {("is_on_table", ("red", "table"))}
    before = frozenset(common | {("is_on_table", ("green", "table")), ("is_interactable", ("green",)),
                                 ("is_gripper_empty", ("gripper",)), ("is_in_touch", ("green", "red")),
                                 ("is_in_touch", ("red", "green"))})  # fmt: skip
    after = frozenset(common | {("is_grasped", ("green",)), ("is_interactable", ("green",))})
    return Trial("dead-end-1", k, "pick", ("green",), before, after,
                 None if ok else "cube 1 moved 30 mm")  # fmt: skip


def test_a_practised_variant_enters_only_with_enough_successful_trials(schemas):
    need = PracticeSettings().min_successes
    names = ("red", "green")
    few = practice_episodes([_pick_beside_trial(k) for k in range(need - 1)], names)
    merged, warnings = merge([*schemas, *few])
    assert sorted(s.name for s in merged) == sorted(s.name for s in schemas)
    assert any(f"had {need - 1} successful trials, fewer than the {need}" in w for w in warnings)
    enough = practice_episodes([_pick_beside_trial(k) for k in range(need)], names)
    merged, _ = merge([*schemas, *enough])
    variant = next(s for s in merged if s.name == "pick_2")
    assert [t for _p, t in variant.parameters] == ["cube", "cube"]
    assert ("is_in_touch", ("?x", "?y"), False) in variant.effects  # the contact ends
    assert ("is_in_touch", ("?x", "?y"), True) in variant.preconditions
    assert variant.support_by_origin() == {"demonstration": 0, "practice": need}
    assert all(ls.practice == need and ls.demonstration == 0 for ls in variant.literal_support)
    pick = next(s for s in merged if s.name == "pick")
    assert pick == next(s for s in schemas if s.name == "pick")  # the demonstrated one stays


def test_a_trial_that_failed_physically_teaches_nothing(schemas):
    need = PracticeSettings().min_successes
    failed = [_pick_beside_trial(k, ok=False) for k in range(3 * need)]
    assert practice_episodes(failed, ("red", "green")) == []


def test_practice_widens_a_demonstrated_action_only_with_enough_trials(schemas):
    """Trials of the demonstrated pick in states without one of its preconditions drop it
    only when min_successes of them went without it."""
    need = PracticeSettings().min_successes
    pick = next(s for s in schemas if s.name == "pick")
    lit = ("is_reachable", ("?x",), True)

    def trial_like(k):
        return ActionSchema("pick", "pick", pick.parameters, pick.preconditions - {lit},
                            pick.effects, 1, (SourceEpisode("practice:s", k, "pick", 0, 0, ("c",), "practice"),))  # fmt: skip

    kept, _ = merge([*schemas, *(trial_like(k) for k in range(need - 1))])
    assert lit in next(s for s in kept if s.name == "pick").preconditions
    dropped, warnings = merge([*schemas, *(trial_like(k) for k in range(need))])
    assert lit not in next(s for s in dropped if s.name == "pick").preconditions
    assert any("is_reachable(?x) dropped" in w for w in warnings)


def test_one_demonstration_that_acts_on_another_cube_is_a_variant_of_its_own(schemas):
    """A person shown once taking a cube from beside another: a variant with the contact as
    a parameter, not noise of the pick."""
    g = practice_episodes([_pick_beside_trial(0)], ("red", "green"))[0]
    src = SourceEpisode("request", 3, "pick", 10, 90, ("green", "red"), "demonstration")
    shown = ActionSchema(g.name, g.skill, g.parameters, g.preconditions, g.effects, 1, (src,))
    merged, _ = merge([*schemas, shown])
    assert any(s.name == "pick_2" and len(s.parameters) == 2 for s in merged)


def test_physical_verdicts_come_from_geometry():
    edges = np.full(2, 0.05)
    before = np.array([[0.4, 0.0, 0.025], [0.4, 0.05, 0.025]])
    held = before.copy()
    held[0] = (0.17, 0.0, 0.2)
    assert physical_failure("pick", 0, -1, "done", before, held, 0, edges, 0.01) is None
    assert "not in the gripper" in physical_failure("pick", 0, -1, "done", before, held, -1, edges, 0.01)
    assert "ended failed" in physical_failure("pick", 0, -1, "failed", before, held, 0, edges, 0.01)
    knocked = held.copy()
    knocked[1] += (0.03, 0.0, 0.0)
    assert "cube 1 moved 30 mm" in physical_failure("pick", 0, -1, "done", before, knocked, 0, edges, 0.01)
    stacked = before.copy()
    stacked[0] = (0.4, 0.05, 0.075)
    assert physical_failure("stack", 0, 1, "done", before, stacked, -1, edges, 0.01) is None
    off = stacked.copy()
    off[0] = (0.4, 0.09, 0.025)
    assert "did not come to rest on the one below" in physical_failure(
        "stack", 0, 1, "done", before, off, -1, edges, 0.01)


# --- the whole loop on the CPU -------------------------------------------------------------


@pytest.fixture(scope="module")
def beside_goal1(tmp_path_factory):
    path = scenario_file(tmp_path_factory.mktemp("beside"), THESIS.replace(GREEN_AT, BESIDE), ("goal1",))
    return load_scenario(path)


@pytest.fixture(scope="module")
def refined(schemas, beside_goal1):
    from batchlfd.refine import refine

    return refine(schemas, beside_goal1, settings=PracticeSettings())


@pytest.mark.slow
def test_the_side_by_side_start_of_goal1_is_a_dead_end_until_practice_closes_it(
    schemas, beside_goal1, refined
):
    from batchlfd.learn.domain import build_domain
    from batchlfd.plan.solve import solve

    init, goal = robot_init_state(beside_goal1), scenario_goal(beside_goal1, "goal1")
    names = beside_goal1.cube_names
    assert solve(build_domain(schemas), names, init, goal, planner="pyperplan").status == "unsolvable"
    (closure,) = refined.closures
    assert closure.status == "closed", closure.why
    assert closure.successes >= PracticeSettings().min_successes
    assert closure.reached == closure.runs > 0  # the refined plan, executed from the scene
    out = solve(build_domain(refined.schemas), names, init, goal, planner="pyperplan")
    assert out.status == "solved"
    assert any(step.action not in {s.name for s in schemas} for step in out.plan)
    practised = [s for s in refined.schemas if s.support_by_origin()["practice"]]
    assert practised and all(ls.practice or ls.demonstration for s in practised for ls in s.literal_support)


@pytest.mark.slow
def test_the_refined_domain_is_still_blocksworld(refined):
    from batchlfd.learn.domain import build_domain
    from batchlfd.learn.soundness import atoms_of, check_bisimulation, random_state, successors
    from batchlfd.plan.solve import solve

    for n in (3, 5, 8):
        cubes = [f"c{i}" for i in range(n)]
        assert check_bisimulation(refined.schemas, cubes, samples=30, seed=n) == []
    domain = build_domain(refined.schemas)
    rng = np.random.default_rng(11)
    for n in (3, 5, 7, 10):
        cubes = [f"c{i}" for i in range(n)]
        start, goal = random_state(rng, cubes, False), random_state(rng, cubes, False)
        init, goal_atoms = atoms_of([start, goal], cubes)
        goal_atoms = frozenset(a for a in goal_atoms if a[0] != "is_reachable")
        out = solve(domain, cubes, init, goal_atoms, planner="fast-downward", timeout_s=120)
        assert out.status in ("solved", "already-satisfied"), out.reason
        state = start
        for step in out.plan:
            skill = next(s.skill for s in refined.schemas if s.name == step.action)
            state = successors(state)[(skill, step.args[:1] if skill in ("pick", "release") else step.args[:2])]
        assert state == goal


@pytest.mark.slow
def test_the_refined_domain_runs_and_reaches_the_goal_from_the_scene(tmp_path, beside_goal1, refined):
    from batchlfd.cli import main
    from batchlfd.learn.domain import write_domain

    write_domain(refined.schemas, tmp_path)
    code = main(["run", "--scenario", beside_goal1.source, "--goal", "goal1", "--domain",
                 str(tmp_path / "actions.json"), "--perturb", "none", "--planner", "pyperplan"])  # fmt: skip
    assert code == 0


@pytest.mark.slow
def test_without_practice_a_request_is_written_and_a_demonstration_of_it_closes_it(tmp_path, capsys):
    from batchlfd.cli import main

    scen = scenario_file(tmp_path, THESIS.replace(GREEN_AT, BESIDE), ("goal1",))
    assert main(["learn", *map(str, DEMOS), "-o", str(tmp_path / "base")]) == 0
    out = tmp_path / "refined"
    assert main(["refine", "--domain", str(tmp_path / "base"), "--scenario", str(scen),
                 "--worlds", "0", "-o", str(out)]) == 0  # fmt: skip
    requests = load_scenario(out / "requests.toml")
    assert list(requests.requests) == ["request-1"]
    req = requests.requests["request-1"]
    assert "green touches" in req.show or "red touches green" in req.show
    assert requests.for_goal("request-1").robot_start.poses["green"] == load_scenario(scen).robot_start.poses["green"]
    capsys.readouterr()
    demo = tmp_path / "shown.jsonl"
    assert main(["synth", str(out / "requests.toml"), "--goal", "request-1", "-o", str(demo)]) == 0
    assert main(["learn", *map(str, DEMOS), str(demo), "-o", str(tmp_path / "taught")]) == 0
    capsys.readouterr()
    code = main(["plan", "--domain", str(tmp_path / "taught" / "domain.pddl"), "--scenario",
                 str(out / "requests.toml"), "--goal", "request-1", "--planner", "pyperplan"])  # fmt: skip
    assert code == 0, capsys.readouterr().out
    # The same scene as a start of its own: the taught domain leaves no dead end there.
    assert main(["refine", "--domain", str(tmp_path / "taught"), "--scenario", str(scen),
                 "--worlds", "0", "-o", str(tmp_path / "again")]) == 0  # fmt: skip
    assert not (tmp_path / "again" / "requests.toml").exists()


def test_refine_needs_the_support_counts(tmp_path, capsys, schemas):
    from batchlfd.cli import main
    from batchlfd.learn.domain import write_domain

    write_domain(schemas, tmp_path / "d")
    (tmp_path / "d" / "actions.json").unlink()
    code = main(["refine", "--domain", str(tmp_path / "d" / "domain.pddl"), "-o", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert code == 1 and "needs the actions.json" in err and err.count("\n") == 1


def test_a_practised_variant_the_blocksworld_check_refutes_is_left_out(schemas):
    """A practised stack that would also add a contact with a third cube applies wherever
    stack does: it is left out with a warning, the rest stays, and a widening the check does
    not refute stays too."""
    from dataclasses import replace

    from batchlfd.refine import _sound

    stack = next(s for s in schemas if s.name == "stack")
    release = next(s for s in schemas if s.name == "release")
    src = (SourceEpisode("practice:s", 0, "stack", 0, 0, ("a", "b", "c"), "practice"),)
    bad = replace(stack, name="stack_2", parameters=(*stack.parameters, ("?z", "cube")),
                  effects=stack.effects | {("is_in_touch", ("?x", "?z"), True)}, sources=src)  # fmt: skip
    widened = replace(release, preconditions=release.preconditions - {("is_reachable", ("?x",), True)},
                      sources=release.sources + src)  # fmt: skip
    given = [widened if s.name == "release" else s for s in schemas] + [bad]
    warnings: list[str] = []
    out = _sound(given, schemas, warnings)
    assert [s.name for s in out] == [s.name for s in schemas]
    assert next(s for s in out if s.name == "release") == widened
    assert len(warnings) == 1 and warnings[0].startswith("stack_2 (1 trials) left out")


@pytest.mark.slow
def test_the_benchmarks_and_the_tui_take_the_refined_domain(tmp_path, refined, capsys):
    from batchlfd.bench.planner import domain_times
    from batchlfd.bench.rollout_setup import _learned
    from batchlfd.learn.domain import write_domain
    from batchlfd.tui.screens.actions import schema_words
    from batchlfd.tui.session import load_session

    write_domain(refined.schemas, tmp_path)
    _, schemas, _ = _learned("pyperplan", tmp_path)
    assert [s.name for s in schemas] == [s.name for s in refined.schemas]
    rows = domain_times({"refined": schemas}, planners=("pyperplan",), runs=1)
    assert {r["goal"] for r in rows} == {"goal1", "goal2", "goal3"}
    assert all(r["status"] == "solved" and r["actions"] == len(schemas) for r in rows)
    goal3 = next(r for r in rows if r["goal"] == "goal3")  # its replans, with kinds kept and without
    assert goal3["replan_states"] > 0 and goal3["replan_same_plans"] and goal3["replan_s"] > 0
    session = load_session(domain=tmp_path / "domain.pddl")
    practised = next(s for s in session.schemas if s.support_by_origin()["practice"])
    assert "practised" in schema_words(practised).plain


# --- a cube resting on nothing, practised from the poses its stop kept -------------------

# A stop's true poses (robot side; x, y, z, qx, qy, qz, qw), as MuJoCo C left them 3 s after
# blue was dropped, turned 45 degrees, into a 5 cm gap between green and yellow: blue is
# wedged between their top edges, resting on neither and not on the table.
WEDGED = {
    "red": [0.35, 0.25, 0.02489, 0.0, 0.0, 0.0, 1.0],
    "green": [0.44979, -0.1, 0.02483, 0.0, -0.00159, 0.0, 1.0],
    "blue": [0.49167, -0.1, 0.06819, 0.0, 0.29449, 0.0, 0.95566],
    "yellow": [0.53468, -0.1, 0.02855, 0.0, 0.08454, 0.0, 0.99642],
}


def wedged_results(scenario):
    from batchlfd.kernels.evaluator import PredicateEvaluator
    from batchlfd.symbols import atom_text, states_of

    names = scenario.cube_names
    poses = np.array([WEDGED[c] for c in names])
    ev = PredicateEvaluator(scenario.edges_m, scenario.robot.base_m, device="cpu")
    state = states_of(ev.evaluate(poses[None, :, :3], poses[None, :, 3:]), names)[0]
    stop = {"kind": "stop", "outcome": "unsolvable", "poses": WEDGED}
    plan = {"kind": "plan", "status": "unsolvable", "plan": [], "state": sorted(map(atom_text, state))}
    world = {"world": 7, "outcome": "unsolvable", "events": [plan, stop]}
    return {"goals": {"goal1": {"error-handling": {"per_world": [world]}}}}, state


def test_a_wedged_cube_is_seen_resting_on_nothing_and_set_up_from_its_poses():
    from batchlfd.plan.situations import from_results

    scenario = load_scenario("thesis")
    results, state = wedged_results(scenario)
    assert {k for k, _ in dead_end_situations(state, scenario.cube_names)} == {"resting on nothing", "side by side"}
    goal = scenario_goal(scenario, "goal1")
    (s,) = from_results(results, scenario, lambda g: goal, lambda g: robot_init_state(scenario))
    assert s.arrangement is None  # no arrangement shows a wedged cube ...
    pos, quat, observed = s.scene(scenario)  # ... its observed poses do
    assert observed and pos[2] == pytest.approx(WEDGED["blue"][:3]) and quat[2] == pytest.approx(WEDGED["blue"][3:])
    held = {**results}
    held["goals"]["goal1"]["error-handling"]["per_world"][0]["events"][1]["held"] = "blue"
    (s,) = from_results(held, scenario, lambda g: goal, lambda g: robot_init_state(scenario))
    assert s.held_cube() == "blue"
    assert s.scene(scenario) is None  # blue cannot stand where it was held: green and yellow are there


def test_only_where_a_cube_rests_on_nothing_does_practice_open_the_support_of_a_pick(schemas):
    from batchlfd.execute.practice import opened

    scenario = load_scenario("thesis")
    _, state = wedged_results(scenario)
    plain, loose = relaxed(schemas), relaxed(schemas, support=True)
    assert any(lit[0] == "is_on_table" and lit[2] for s in plain for lit in s.preconditions)
    assert not any(lit[0] == "is_on_table" and lit[2] for s in loose for lit in s.preconditions)
    assert [step.text() for step in opened(plain, loose, scenario.cube_names, state)] == ["pick(blue)"]
    # Where every cube rests on something, opening the support opens nothing new to try.
    assert opened(plain, loose, scenario.cube_names, robot_init_state(scenario)) == ()


@pytest.mark.slow
def test_practice_picks_a_wedged_cube_from_where_it_lies_and_plans_past_the_dead_end(schemas):
    from batchlfd.learn.domain import build_domain
    from batchlfd.plan.solve import solve
    from batchlfd.refine import refine

    scenario = load_scenario("thesis")
    results, state = wedged_results(scenario)
    goal, names = scenario_goal(scenario, "goal1"), scenario.cube_names
    assert solve(build_domain(schemas), names, state, goal, planner="pyperplan").status == "unsolvable"
    res = refine(schemas, scenario, results, settings=PracticeSettings())
    (closure,) = res.closures
    picks = [t for t in res.trials if t.text() == "pick(blue)" and ("is_on_table", ("blue", "table")) not in t.before]
    assert sum(t.ok for t in picks) >= PracticeSettings().min_successes  # picked from the wedge
    assert closure.status == "closed", closure.why
    assert solve(build_domain(res.schemas), names, state, goal, planner="pyperplan").status == "solved"
    new = [s for s in res.schemas if s.name not in {b.name for b in schemas}]
    assert new and all(s.support_by_origin()["practice"] >= PracticeSettings().min_successes for s in new)


def test_a_wedged_dead_end_is_requested_from_its_poses_and_a_demonstration_of_it_closes_it(tmp_path, capsys):
    """Practice off: the wedged stop becomes a request whose start is the stop's poses; the
    simulated person takes the wedged cube first (the cubes it leans on are not clear), the
    recogniser reads that grasp as a Pick, and learning it closes the dead end."""
    import json
    from dataclasses import replace

    from batchlfd.cli import main
    from batchlfd.demo.analysis import analyse
    from batchlfd.demo.synth import synthesise

    scenario = load_scenario("thesis")
    results, state = wedged_results(scenario)
    results["goals"]["goal1"]["error-handling"]["success_rate"] = 0.0
    path = tmp_path / "wedged.json"
    path.write_text(json.dumps(results))
    assert main(["learn", *map(str, DEMOS), "-o", str(tmp_path / "base")]) == 0
    out = tmp_path / "refined"
    assert main(["refine", "--domain", str(tmp_path / "base"), "--results", str(path),
                 "--worlds", "0", "-o", str(out)]) == 0  # fmt: skip
    requests = load_scenario(out / "requests.toml")
    assert list(requests.requests) == ["request-1"]
    assert "blue is seen resting on nothing" in requests.requests["request-1"].show
    start = requests.for_goal("request-1").robot_start
    for c in scenario.cube_names:
        assert start.poses[c].position_m == pytest.approx(WEDGED[c][:3], abs=1e-6)
        assert start.poses[c].quat_xyzw == pytest.approx(WEDGED[c][3:], abs=1e-5)
    assert robot_init_state(requests.for_goal("request-1")) == state
    # The Record tab's keyboard hand starts from the same poses; the cube it grabs stands
    # upright in the hand, and the tilted cubes that leaned on it fall flat.
    from batchlfd.tui.recorder import Recorder

    keys, blue = Recorder(requests.for_goal("request-1")), scenario.cube_names.index("blue")
    keys.hand_pos_m[:2] = keys.cube_pos_m[blue, :2]
    assert keys.grab_or_release() == "grabbed blue"
    taken = keys.demonstration(tmp_path / "keys.jsonl")
    assert taken.cube_quat_xyzw[0, blue] == pytest.approx(WEDGED["blue"][3:], abs=1e-5)
    for c in ("blue", "yellow"):
        assert taken.cube_quat_xyzw[-1, scenario.cube_names.index(c), :2] == pytest.approx([0, 0])
    assert taken.cube_pos_m[-1, scenario.cube_names.index("yellow"), 2] == pytest.approx(0.025)
    # The person's way out, over seeds: the wedged cube first, every skill recognised.
    for seed in range(4):
        demo = synthesise(requests, "request-1", seed=seed)
        assert demo.meta["skills"][0] == "pick blue", seed
        rec = analyse(demo).recognition
        assert not rec.unrecognised, (seed, rec.unrecognised)
        assert [ep.label() for ep in rec.episodes] == [
            s.replace(" ", "(", 1).replace(" ", ", ") + ")" for s in demo.meta["skills"]], seed
        assert any("propped against green, yellow" in d.text for d in rec.decisions), seed
    # A recording that begins as blue is grasped does not show it lying there: not a Pick.
    g0 = int(np.flatnonzero(demo.held >= 0)[0])
    cut = {k: getattr(demo, k)[g0 - 2:] for k in ("t_s", "hand_pos_m", "hand_closed", "held", "cube_pos_m", "cube_quat_xyzw")}
    rec = analyse(replace(demo, **cut)).recognition
    assert rec.unrecognised and "blue was grasped in mid-air" in rec.unrecognised[0].reason
    capsys.readouterr()
    shown = tmp_path / "shown.jsonl"
    assert main(["synth", str(out / "requests.toml"), "--goal", "request-1", "-o", str(shown)]) == 0
    assert main(["learn", *map(str, DEMOS), str(shown), "-o", str(tmp_path / "taught")]) == 0
    capsys.readouterr()
    code = main(["plan", "--domain", str(tmp_path / "taught" / "domain.pddl"), "--scenario",
                 str(out / "requests.toml"), "--goal", "request-1", "--planner", "pyperplan"])  # fmt: skip
    assert code == 0, capsys.readouterr().out
    assert main(["refine", "--domain", str(tmp_path / "taught"), "--results", str(path),
                 "--worlds", "0", "-o", str(tmp_path / "again")]) == 0  # fmt: skip
    assert not (tmp_path / "again" / "requests.toml").exists()


def test_a_stop_with_a_cube_in_the_gripper_is_not_requested(tmp_path, capsys):
    import json

    from batchlfd.cli import main

    results, _ = wedged_results(load_scenario("thesis"))
    results["goals"]["goal1"]["error-handling"]["success_rate"] = 0.0
    results["goals"]["goal1"]["error-handling"]["per_world"][0]["events"][1]["held"] = "blue"
    path = tmp_path / "held.json"
    path.write_text(json.dumps(results))
    assert main(["learn", *map(str, DEMOS), "-o", str(tmp_path / "base")]) == 0
    capsys.readouterr()
    assert main(["refine", "--domain", str(tmp_path / "base"), "--results", str(path),
                 "--worlds", "0", "-o", str(tmp_path / "o"), "--format", "json"]) == 0  # fmt: skip
    report = json.loads(capsys.readouterr().out)
    assert report["not_requested"] == ["dead-end-1"] and not (tmp_path / "o" / "requests.toml").exists()


HELD_ABOVE = {"red": [0.45, -0.20, 0.025, 0, 0, 0, 1], "green": [0.50, 0.05, 0.025, 0, 0, 0, 1],
              "blue": [0.45, -0.20, 0.11, 0, 0, 0, 1], "yellow": [0.40, 0.25, 0.025, 0, 0, 0, 1]}


@pytest.mark.slow
def test_practice_takes_a_held_cube_where_it_stood_and_closes_the_dead_end(schemas):
    """A Stack that stopped short: blue in the gripper 1 cm above red. No demonstration
    stacked a cube from above its target, so goal3 does not plan; practice stands blue on
    red, takes it and lifts it there (TAKE), and from there the relaxed Stack succeeds."""
    from batchlfd.kernels.evaluator import PredicateEvaluator
    from batchlfd.learn.domain import build_domain
    from batchlfd.plan.situations import from_results
    from batchlfd.plan.solve import solve
    from batchlfd.refine import refine
    from batchlfd.symbols import atom_text, states_of

    scenario = load_scenario("thesis")
    names, blue = scenario.cube_names, scenario.cube_names.index("blue")
    poses = np.array([HELD_ABOVE[c] for c in names])
    ev = PredicateEvaluator(scenario.edges_m, scenario.robot.base_m, device="cpu")
    tables = ev.evaluate(poses[None, :, :3], poses[None, :, 3:], poses[None, blue, :3] + [0, 0, 0.013],
                         np.ones(1, np.int32), np.array([blue], np.int32))  # fmt: skip
    state = states_of(tables, names)[0]
    assert {k for k, _ in dead_end_situations(state, names)} == {"held above a cube"}
    goal = scenario_goal(scenario, "goal3")
    assert solve(build_domain(schemas), names, state, goal, planner="pyperplan").status == "unsolvable"
    stop = {"kind": "stop", "outcome": "unsolvable", "poses": HELD_ABOVE, "held": "blue"}
    plan = {"kind": "plan", "status": "unsolvable", "plan": [], "state": sorted(map(atom_text, state))}
    results = {"goals": {"goal3": {"error-handling": {"per_world": [
        {"world": 3, "outcome": "unsolvable", "events": [plan, stop]}]}}}}
    (s,) = from_results(results, scenario, lambda g: goal, lambda g: robot_init_state(scenario))
    pos, quat, observed = s.scene(scenario)  # blue stands upright on red, centred
    assert observed and pos[blue] == pytest.approx([0.45, -0.20, 0.075]) and quat[blue] == pytest.approx([0, 0, 0, 1])
    res = refine(schemas, scenario, results, settings=PracticeSettings())
    (closure,) = res.closures
    stacks = [t for t in res.trials if t.text() == "stack(blue, red)" and ("is_grasped", ("blue",)) in t.before
              and ("is_above", ("blue", "red")) in t.before]  # fmt: skip
    assert sum(t.ok for t in stacks) >= PracticeSettings().min_successes
    assert closure.status == "closed" and closure.reached == closure.runs > 0, closure
    assert solve(build_domain(res.schemas), names, state, goal, planner="pyperplan").status == "solved"


def refine_errors_on_a_stop(tmp_path, capsys, poses):
    """`batchlfd refine` on a results file whose one unsolvable stop has `poses`: the path
    of that file and the lines refine printed to stderr (it must exit 1)."""
    import json

    from batchlfd.cli import main

    stop = {"kind": "stop", "outcome": "unsolvable", "poses": poses}
    world = {"world": 0, "outcome": "unsolvable", "events": [stop]}
    path = tmp_path / "r.json"
    path.write_text(json.dumps({"goals": {"goal1": {"error-handling": {"success_rate": 0.0, "per_world": [world]}}}}))
    assert main(["learn", *map(str, DEMOS), "-o", str(tmp_path / "base")]) == 0
    capsys.readouterr()
    assert main(["refine", "--domain", str(tmp_path / "base"), "--results", str(path), "-o", str(tmp_path / "o")]) == 1
    return path, capsys.readouterr().err.strip().splitlines()


def test_a_stop_whose_poses_are_not_seven_numbers_is_named_in_one_line(tmp_path, capsys):
    path, err = refine_errors_on_a_stop(tmp_path, capsys, {"red": [0.1, 0.2, 0.3]})
    assert err[-1].endswith("events[0].poses.red: expected [x, y, z, qx, qy, qz, qw] (7 numbers), got [0.1, 0.2, 0.3]")
    assert str(path) in err[-1] and "Traceback" not in "\n".join(err)


def test_a_stop_whose_poses_name_an_unknown_cube_names_the_results_file(tmp_path, capsys):
    poses = {**{c: v for c, v in WEDGED.items() if c != "blue"}, "purple": WEDGED["blue"]}
    path, err = refine_errors_on_a_stop(tmp_path, capsys, poses)
    assert len(err) == 1 and f"{path}: goals.goal1: a stop's poses name" in err[0] and "purple" in err[0]


# --- a goal that puts a cube against another ---------------------------------------------

@pytest.mark.slow
def test_the_release_against_a_cube_reaches_the_goal_on_mujoco_warp_too(tmp_path):
    """The same goal and taught domain on mujoco-warp (the GPU's solver, here on Warp's CPU
    device), one world, no perturbations: Release_2 leaves red against green and every check
    passes."""
    from batchlfd.cli import main
    from batchlfd.execute.sim.perturbations import PerturbationSpec
    from batchlfd.execute.sim.worlds import ArmWorlds
    from batchlfd.execute.stats import run_goal
    from batchlfd.learn.domain import build_domain, load_actions
    from batchlfd.plan.planner import Planner

    scen = tmp_path / "beside.toml"
    scen.write_text(THESIS.replace("# Perturbation presets", BESIDE_GOAL + "# Perturbation presets"))
    demo = tmp_path / "shown.jsonl"
    assert main(["synth", str(scen), "--goal", "beside", "-o", str(demo)]) == 0
    assert main(["learn", *map(str, DEMOS), str(demo), "-o", str(tmp_path / "taught")]) == 0
    schemas = load_actions(tmp_path / "taught" / "actions.json")
    scenario = load_scenario(scen)
    planner = Planner(build_domain(schemas), scenario.cube_names, "pyperplan")
    try:
        sim = ArmWorlds(scenario.edges_m, 1, solver="mujoco_warp")
        res = run_goal(scenario, "beside", schemas, 1, PerturbationSpec(), 0, "cpu", 5, planner,
                       sim_worlds=sim, modes=("error-handling",))["error-handling"]  # fmt: skip
    finally:
        planner.close()
    log = res.logs[0]
    actions = [e["action"] for e in log.events if e["kind"] == "action"]
    assert res.successes == 1, log.events[-1]
    assert any(a.startswith("release_2(") for a in actions), actions
    checks = [e for e in log.events if e["kind"] == "check"]
    assert checks and all(e["ok"] for e in checks)


BESIDE_GOAL = '''[goals.beside]
red = { on = "table", xy_m = [0.40, -0.25] }
green = { on = "table", beside = "red", side = "+y" }
yellow = { on = "table", xy_m = [0.40, 0.25] }
blue = { on = "yellow" }

'''


def test_a_release_that_leaves_its_cube_against_another_is_commanded_against_it(schemas):
    from batchlfd.execute.slots import against_spot, release_against

    assert [release_against(s) for s in schemas] == [None] * len(schemas)
    release = next(s for s in schemas if s.skill == "release")
    x, y = "?x", "?y"
    against = ActionSchema(
        "release_2", "release", ((x, "cube"), (y, "cube")),
        release.preconditions | {("is_on_table", (y, "table"), True)},
        release.effects | {("is_in_touch", (x, y), True), ("is_in_touch", (y, x), True)}, 1, (),
    )  # fmt: skip
    assert release_against(against) == 1
    # Cube 1 stands turned 90 degrees at (0.5, 0); cube 2 is 8 cm to its +y: cube 0 goes to
    # another face, the one towards the most room, 1.5 mm from it.
    xy = np.array([[0.2, 0.2], [0.5, 0.0], [0.5, 0.08]])
    quat = np.array([[0, 0, 0, 1], [0, 0, np.sin(np.pi / 4), np.cos(np.pi / 4)], [0, 0, 0, 1.0]])
    spot = against_spot(xy, quat, np.full(3, 0.05), 0, 1)
    assert np.allclose(np.abs(spot - xy[1]).max(), 0.0515) and spot[1] < 0.0


@pytest.mark.slow
def test_a_goal_with_a_cube_against_another_is_reached_after_learning_a_demonstration_of_it(tmp_path):
    """The demonstrated domain cannot reach it; `synth` performs it, and with that recording
    learned beside the others a Release variant leaves a cube against another, which the
    arm does (MuJoCo C): the goal is reached."""
    from batchlfd.cli import main
    from batchlfd.execute.slots import release_against
    from batchlfd.learn.domain import load_actions

    scen = tmp_path / "beside.toml"
    scen.write_text(THESIS.replace("# Perturbation presets", BESIDE_GOAL + "# Perturbation presets"))
    assert main(["learn", *map(str, DEMOS), "-o", str(tmp_path / "base")]) == 0
    assert main(["plan", "--domain", str(tmp_path / "base" / "domain.pddl"), "--scenario", str(scen),
                 "--goal", "beside", "--planner", "pyperplan"]) == 2  # fmt: skip
    demo = tmp_path / "shown.jsonl"
    assert main(["synth", str(scen), "--goal", "beside", "-o", str(demo)]) == 0
    assert main(["learn", *map(str, DEMOS), str(demo), "-o", str(tmp_path / "taught")]) == 0
    taught = load_actions(tmp_path / "taught" / "actions.json")
    assert [s.name for s in taught if release_against(s) is not None] == ["release_2"]
    assert main(["run", "--scenario", str(scen), "--goal", "beside", "--domain",
                 str(tmp_path / "taught" / "actions.json"), "--perturb", "none",
                 "--planner", "pyperplan"]) == 0  # fmt: skip
