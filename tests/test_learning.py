"""Recognition and learning on the shipped demonstrations; soundness of the learned domain."""

from importlib import resources
from pathlib import Path

import numpy as np
import pytest

from batchlfd.demo.analysis import analyse
from batchlfd.demo.recognition import Skill, recognise
from batchlfd.demo.recording import load_demonstration
from batchlfd.learn.learning import learn
from batchlfd.learn.soundness import check_bisimulation
from batchlfd.pipeline import learn_from_analyses

DEMOS = sorted(Path(str(resources.files("batchlfd.scenarios").joinpath("demos"))).glob("thesis-goal*.jsonl"))


@pytest.fixture(scope="module")
def analyses():
    assert len(DEMOS) == 3, DEMOS
    return [analyse(load_demonstration(p)) for p in DEMOS]


@pytest.fixture(scope="module")
def learned(analyses):
    return learn_from_analyses(analyses, "default")[0]


@pytest.fixture(scope="module")
def learned_thesis(analyses):
    return learn_from_analyses(analyses, "thesis")[0]


def test_goal1_demonstration_is_recognised_as_its_skills(analyses):
    goal1 = next(a for a in analyses if a.demo.name.endswith("goal1"))
    rec = goal1.recognition
    labels = [ep.label() for ep in rec.episodes]
    expected = [s.replace(" ", "(", 1).replace(" ", ", ") + ")" for s in goal1.demo.meta["skills"]]
    assert labels == expected
    assert rec.episodes[0].skill == Skill.UNSTACK
    assert not rec.unrecognised
    # Episodes are ordered; a put shares only its first frame with the take before it.
    for a, b in zip(rec.episodes, rec.episodes[1:], strict=False):
        if b.skill in (Skill.STACK, Skill.RELEASE):
            assert a.end_frame == b.start_frame < b.key_frame
        else:
            assert a.end_frame < b.start_frame


def test_every_demonstration_matches_what_the_demonstrator_did(analyses):
    for a in analyses:
        labels = [ep.label() for ep in a.recognition.episodes]
        expected = [s.replace(" ", "(", 1).replace(" ", ", ") + ")" for s in a.demo.meta["skills"]]
        assert labels == expected, a.demo.name
        assert a.recognition.programming_time_s(a.demo) > 0


def test_default_demonstrations_learn_four_actions(learned, analyses):
    assert sorted(s.name for s in learned.schemas) == ["pick", "release", "stack", "unstack"]
    episodes = sum(len(a.recognition.episodes) for a in analyses)
    assert sum(s.support for s in learned.schemas) == episodes
    for s in learned.schemas:
        assert len(s.sources) == s.support
    pick = next(s for s in learned.schemas if s.name == "pick")
    assert ("is_on_table", ("?x", "table"), True) in pick.preconditions
    assert ("is_grasped", ("?x",), False) in pick.preconditions  # negative preconditions kept
    assert ("is_gripper_empty", ("gripper",), False) in pick.effects


@pytest.mark.parametrize("cube_count", [3, 4, 6, 8, 10])
def test_default_domain_is_blocksworld(learned, cube_count):
    cubes = [f"c{i}" for i in range(cube_count)]
    problems = check_bisimulation(learned.schemas, cubes, samples=40, seed=cube_count)
    assert problems == [], [p.problem for p in problems[:5]]


def test_thesis_mode_keeps_table2_literally_and_its_hole(learned_thesis):
    pick = next(s for s in learned_thesis.schemas if s.name == "pick")
    assert not any(p == "is_on_table" for p, _a, _v in pick.preconditions)
    problems = check_bisimulation(learned_thesis.schemas, ["a", "b", "c"], samples=30, seed=1)
    assert any("pick" in p.problem and "forbids" in p.problem for p in problems)


def test_repeated_demonstrations_merge_with_support(analyses):
    items = [(a.demo, a.tables, a.recognition.episodes) for a in analyses] * 2
    twice = learn(items)
    once = learn(items[:3])
    assert [s.name for s in twice.schemas] == [s.name for s in once.schemas]
    assert [s.support for s in twice.schemas] == [2 * s.support for s in once.schemas]


def test_one_odd_episode_joins_its_action_with_a_warning_naming_it(analyses):
    from dataclasses import replace

    from batchlfd.learn.learning import lift, merge

    ground = learn([(a.demo, a.tables, a.recognition.episodes) for a in analyses]).ground
    schemas = [lift(g) for g in ground]
    clean, _ = merge(schemas)
    odd = next(s for s in schemas if s.skill == "pick")
    lost = ("is_on_table", ("?x", "table"), False)
    odd = replace(odd, effects=odd.effects - {lost},
                  preconditions=odd.preconditions | {("is_above", ("?x", "?x"), True)})
    merged, warnings = merge([*schemas, odd])
    # Noise in one episode neither splits the action nor changes it...
    assert [s.name for s in merged] == [s.name for s in clean]
    pick = next(s for s in merged if s.name == "pick")
    assert pick == replace(next(s for s in clean if s.name == "pick"), support=pick.support,
                           sources=pick.sources, literal_support=pick.literal_support)
    assert pick.support == next(s for s in clean if s.name == "pick").support + 1
    # ...and the warnings say which literal, how often, and name the odd episode.
    src = odd.sources[0]
    named = f"{src.demo} episode {src.index}"
    assert any("effect not is_on_table(?x, table) kept" in w and named in w for w in warnings)
    assert any("precondition is_above(?x, ?x) dropped, holds in 1 of" in w and named in w
               for w in warnings)


def test_a_variant_seen_often_gives_a_separate_action_and_a_warning(analyses):
    from dataclasses import replace

    from batchlfd.learn.learning import VARIANT_MIN, lift, merge

    ground = learn([(a.demo, a.tables, a.recognition.episodes) for a in analyses]).ground
    schemas = [lift(g) for g in ground]
    picks = [s for s in schemas if s.skill == "pick"]
    odd = replace(picks[0], effects=picks[0].effects - {("is_on_table", ("?x", "table"), False)})
    variants = [odd] * max(VARIANT_MIN, len(picks))  # the demonstrations really differ
    merged, warnings = merge([*schemas, *variants])
    assert {s.name for s in merged} >= {"pick", "pick_2"}
    assert any("disagree" in w for w in warnings)


def test_jitter_does_not_split_and_a_pass_by_is_not_a_skill(analyses):
    a = analyses[0]
    rec = a.recognition
    ep = next(e for e in rec.episodes if e.skill in (Skill.STACK, Skill.RELEASE))
    tables = a.tables
    grasped = tables.grasped.copy()
    # Two frames of lost grasp in the middle of the carry phase.
    mid = (rec.episodes[ep.index - 1].end_frame + ep.key_frame) // 2
    grasped[mid : mid + 2] = False
    from dataclasses import replace

    jittered = replace(tables, grasped=grasped, gripper_empty=tables.gripper_empty.copy())
    assert [e.label() for e in recognise(a.demo, jittered).episodes] == [e.label() for e in rec.episodes]
    # A hand that comes near cubes but never closes yields no skill at all.
    empty = replace(tables, grasped=np.zeros_like(grasped), gripper_empty=np.ones_like(tables.gripper_empty))
    still = recognise(a.demo, empty)
    assert still.episodes == ()
