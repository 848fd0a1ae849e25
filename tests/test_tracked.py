"""Recognition and learning on tracked demonstrations from the second demonstrator.

:mod:`batchlfd.demo.demonstrator` is not :mod:`batchlfd.demo.synth`: random plans over 3-10 cubes, a
person's habits and a tracker's noise, each switchable and seeded. Every test here runs over
many small demonstrations (property tests over seeds), never over the shipped recordings.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from batchlfd.demo.analysis import analyse
from batchlfd.demo.demonstrator import Habits, TrackerNoise, random_demonstration
from batchlfd.demo.filtering import debounce, filter_demonstration, reject_outliers
from batchlfd.errors import RecognitionError
from batchlfd.learn.soundness import check_bisimulation
from batchlfd.pipeline import learn_from_analyses

RATES = (30, 60, 90, 120)
EVERYTHING = {"orientation_deg": 3.0, "outlier_rate": 0.005, "drop_rate_hz": 0.3}
TARGET = {4.0: 0.99, 8.0: 0.95}
BLOCKSWORLD = ["pick", "release", "stack", "unstack"]


def exact(performed) -> bool:
    rec = analyse(performed.demo).recognition
    return [e.label() for e in rec.episodes] == performed.skills and not rec.unrecognised


def rate_of_exact(seeds, **kwargs) -> tuple[float, list[int]]:
    wrong = [s for s in seeds if not exact(random_demonstration(s, **kwargs))]
    return 1 - len(wrong) / len(seeds), wrong


@pytest.mark.parametrize("held_known", [True, False], ids=["held-known", "held-unknown"])
@pytest.mark.parametrize("rate_hz", RATES)
@pytest.mark.parametrize("jitter_mm", sorted(TARGET))
def test_exact_recognition_under_every_noise_kind(jitter_mm, rate_hz, held_known):
    """Skills and their cubes, in order, with jitter, 3 degrees of orientation jitter,
    single-frame 5 cm glitches, dropped frames, every habit on, 3-10 cubes."""
    noise = TrackerNoise(jitter_mm=jitter_mm, held_known=held_known, **EVERYTHING)
    seeds = range(1000 * rate_hz, 1000 * rate_hz + 100)
    rate, wrong = rate_of_exact(seeds, cubes=(3, 10), moves=(2, 4), rate_hz=rate_hz, noise=noise)
    assert rate >= TARGET[jitter_mm], f"{rate:.1%} exact; wrong seeds {wrong}"


NOISE_KINDS = {
    "none": TrackerNoise(),
    "jitter 8 mm": TrackerNoise(jitter_mm=8.0),
    "orientation 3 deg": TrackerNoise(orientation_deg=3.0),
    "outliers 5 cm": TrackerNoise(outlier_rate=0.02),
    "dropped frames": TrackerNoise(drop_rate_hz=1.0),
    "held unknown": TrackerNoise(held_known=False),
}
HABITS_ONLY = Habits(tower_to_tower=0.0, regrasp=0.0, hesitate=0.0, pass_over=False,
                     place_err_m=0.0, place_yaw_deg=0.0, nudge=0.0)  # fmt: skip
HABITS = {
    "tower to tower": replace(HABITS_ONLY, tower_to_tower=1.0),
    "regrasp": replace(HABITS_ONLY, regrasp=1.0),
    "hesitate": replace(HABITS_ONLY, hesitate=1.0),
    "pass over 3 cm": replace(HABITS_ONLY, pass_over=True),
    "placement off": replace(HABITS_ONLY, place_err_m=0.005, place_yaw_deg=15.0),
    "fast hand": replace(HABITS_ONLY, speed_m_s=(1.5, 1.5)),
    "slow hand": replace(HABITS_ONLY, speed_m_s=(0.2, 0.2)),
    "nudge": replace(HABITS_ONLY, nudge=1.0),
}


@pytest.mark.parametrize("kind", list(NOISE_KINDS))
def test_each_noise_kind_alone(kind):
    seeds = range(40)
    rate, wrong = rate_of_exact(seeds, rate_hz=60, noise=NOISE_KINDS[kind])
    assert rate == 1.0, f"{kind}: wrong seeds {wrong}"


@pytest.mark.parametrize("habit", list(HABITS))
def test_each_habit_alone_with_8_mm_of_jitter(habit):
    noise = TrackerNoise(jitter_mm=8.0)
    moves = (1, 2) if habit == "slow hand" else (2, 4)
    rate, wrong = rate_of_exact(range(30), moves=moves, rate_hz=30, habits=HABITS[habit], noise=noise)
    assert rate >= 0.95, f"{habit}: wrong seeds {wrong}"


def test_tower_to_tower_moves_are_recognised_without_jitter():
    """A cube taken off a tower and put straight onto the one 10 cm away, lifted 1.5-2.5 cm."""
    habits = replace(Habits(), tower_to_tower=1.0)
    for seed in range(30):
        p = random_demonstration(seed, cubes=(4, 6), rate_hz=90, habits=habits)
        assert exact(p), (seed, p.skills)


def test_the_held_cube_is_inferred_as_when_the_recorder_names_it():
    """held_known false: the cube that moves with the closed hand, at 8 mm of jitter."""
    grasps = right = 0
    for seed in range(60):
        kw = {"cubes": (3, 10), "rate_hz": 60}
        truth = random_demonstration(seed, noise=TrackerNoise(jitter_mm=8.0), **kw).demo
        blind = random_demonstration(seed, noise=TrackerNoise(jitter_mm=8.0, held_known=False), **kw)
        assert (blind.demo.held == -2).all()
        for g in filter_demonstration(blind.demo).grasps:
            named = truth.held[g.start_frame : g.end_frame + 1]
            grasps += 1
            right += g.cube == int(np.bincount(named[named >= 0]).argmax())
    assert right / grasps >= 0.995, f"{right} of {grasps} grasps"


@pytest.mark.parametrize("held_known", [True, False], ids=["held-known", "held-unknown"])
@pytest.mark.parametrize("batch", range(3))
def test_eight_noisy_demonstrations_learn_the_blocksworld(batch, held_known):
    """Eight demonstrations at 8 mm (and every other noise kind) learn the four actions and
    nothing else, and the domain is the four-operator blocksworld."""
    noise = TrackerNoise(jitter_mm=8.0, held_known=held_known, **EVERYTHING)
    rates = RATES * 2
    demos = [
        random_demonstration(500 + 10 * batch + k, cubes=(3, 8), rate_hz=rates[k], noise=noise)
        for k in range(8)
    ]
    analyses = [analyse(p.demo) for p in demos]
    learned, _ = learn_from_analyses(analyses)
    assert sorted(s.name for s in learned.schemas) == BLOCKSWORLD, learned.warnings
    for cubes in (3, 5):
        names = [f"c{i}" for i in range(cubes)]
        problems = check_bisimulation(learned.schemas, names, samples=30, seed=batch)
        assert problems == [], [p.problem for p in problems[:3]]


def test_recordings_merge_whatever_their_cubes_and_header_order():
    a = random_demonstration(7, cubes=4).demo
    order = [2, 0, 3, 1]
    shuffled = replace(
        a,
        path="shuffled",
        cube_names=tuple(a.cube_names[i] for i in order),
        edges_m=a.edges_m[order],
        held=np.where(a.held >= 0, np.argsort(order)[np.maximum(a.held, 0)], a.held).astype(np.int32),
        cube_pos_m=a.cube_pos_m[:, order],
        cube_quat_xyzw=a.cube_quat_xyzw[:, order],
    )
    one = learn_from_analyses([analyse(a)])[0]
    both = learn_from_analyses([analyse(a), analyse(shuffled)])[0]
    assert [e.label() for e in analyse(shuffled).recognition.episodes] == [
        e.label() for e in analyse(a).recognition.episodes
    ]
    assert [(s.name, s.preconditions, s.effects) for s in both.schemas] == [
        (s.name, s.preconditions, s.effects) for s in one.schemas
    ]
    other = random_demonstration(8, cubes=6).demo  # other cubes (six colours, not four)
    assert set(other.cube_names) != set(a.cube_names)
    mixed = learn_from_analyses([analyse(a), analyse(other)])[0]
    assert {s.skill for s in mixed.schemas} <= set(BLOCKSWORLD)


def test_a_recording_with_nothing_recognised_is_reported_and_skipped():
    good = random_demonstration(3).demo
    idle = replace(random_demonstration(4).demo, path="idle.jsonl")
    idle = replace(idle, hand_closed=np.zeros_like(idle.hand_closed),
                   held=np.full_like(idle.held, -1))  # fmt: skip
    learned, _ = learn_from_analyses([analyse(good), analyse(idle)])
    assert sorted(s.name for s in learned.schemas) <= BLOCKSWORLD
    skipped = [w for w in learned.warnings if w.startswith("idle.jsonl: no complete skill")]
    assert len(skipped) == 1, learned.warnings
    assert f"frames 0-{idle.frame_count - 1}" in skipped[0]
    assert "never grasped" in skipped[0] and skipped[0].endswith("skipped")
    with pytest.raises(RecognitionError, match=r"idle\.jsonl: no complete skill.*never grasped"):
        learn_from_analyses([analyse(idle)])


def test_a_close_decision_is_reported():
    """A cube let go 9 mm above its support (within the 12 mm contact of the recogniser)
    is a release, reported as a close decision."""
    p = random_demonstration(11, cubes=3, moves=1, rate_hz=60)
    a = analyse(p.demo)
    ep = a.recognition.episodes[-1]
    c = p.demo.cube_names.index(ep.moved)
    lifted = p.demo.cube_pos_m.copy()
    lifted[ep.key_frame :, c, 2] += 0.009
    b = analyse(replace(p.demo, cube_pos_m=lifted))
    assert [e.label() for e in b.recognition.episodes] == p.skills
    close = b.recognition.close_decisions()
    assert any(f"{ep.moved} comes to rest on" in d.text for d in close), b.recognition.decisions
    assert not any(f"{ep.moved} comes to rest on" in d.text
                   for d in a.recognition.close_decisions())  # fmt: skip


def test_glitches_are_replaced_and_time_debounce_counts_dropped_frames():
    rng = np.random.default_rng(0)
    x = np.cumsum(rng.normal(0, 0.002, (200, 3)), axis=0)
    glitched = x.copy()
    glitched[[20, 90, 150]] += 0.05
    cleaned, count = reject_outliers(glitched, 2, 0.03)
    assert count == 3
    assert np.abs(cleaned - x).max() < 0.01
    t = np.r_[np.arange(10), np.arange(16, 30)] / 60.0  # a gap of 0.1 s
    closed = np.zeros(len(t), bool)
    closed[8:11] = True  # the two frames before the gap and one after: 0.12 s
    assert debounce(closed, t, 0.1)[8:11].all()
    closed[:] = False
    closed[3:5] = True  # two frames, 0.033 s: jitter
    assert not debounce(closed, t, 0.1).any()
