"""The synthetic demonstrator: shipped demos, goal reached, clean skills, determinism.

Predicates are those of the Warp kernel on the CPU (compiled once, cached). The motion checks
run on in-memory demonstrations from :func:`batchlfd.demo.synth.synthesise_steps`, which also
reports the frame ranges of every move (transit, hold, transport, put).
"""

from __future__ import annotations

from functools import cache
from importlib import resources
from pathlib import Path

import numpy as np
import pytest

from batchlfd.demo.recording import Demonstration, load_demonstration
from batchlfd.demo.synth import SynthResult, synthesise, synthesise_steps
from batchlfd.errors import ScenarioError
from batchlfd.kernels.evaluator import evaluate
from batchlfd.reference import HELD_NONE
from batchlfd.scenario import load_scenario
from batchlfd.symbols import state_of

SHIPPED = {"goal1": 1, "goal2": 2, "goal3": 3}  # goal -> seed of scenarios/demos/thesis-*.jsonl
RELATIONS = ("above", "in_touch", "on_table", "interactable")


@cache
def scenario():
    return load_scenario("thesis")


@cache
def shipped(goal: str) -> Demonstration:
    root = resources.files("batchlfd.scenarios").joinpath("demos")
    return load_demonstration(Path(str(root.joinpath(f"thesis-{goal}.jsonl"))))


@cache
def result(goal: str, seed: int, noise_mm: float = 1.0) -> SynthResult:
    return synthesise_steps(scenario(), goal, seed=seed, noise_mm=noise_mm)


def tables(demo: Demonstration):
    return evaluate(
        demo.edges_m,
        demo.cube_pos_m,
        demo.cube_quat_xyzw,
        demo.hand_pos_m,
        demo.hand_closed.astype(np.int32),
        demo.held,
    )


def relations_equal(a, b) -> bool:
    return all(np.array_equal(getattr(a, f), getattr(b, f)) for f in RELATIONS)


def arrangement_tables(arr, names, edges):
    return evaluate(edges, arr.positions(names)[None], arr.quats(names)[None])


@pytest.mark.parametrize("goal", list(SHIPPED))
def test_shipped_demo_loads_and_reaches_its_goal(goal: str) -> None:
    demo = shipped(goal)
    sc = scenario()
    assert demo.side == "human"
    assert demo.rate_hz == 90.0
    assert demo.cube_names == sc.cube_names
    assert demo.meta["goal"] == goal
    assert demo.meta["seed"] == SHIPPED[goal]
    assert demo.meta["generator"] == "batchlfd synth"
    assert np.all(np.diff(demo.t_s) > 0)
    assert (demo.held != -2).all()  # held known throughout
    assert np.array_equal(demo.hand_closed, demo.held >= 0)  # open unless holding
    # The file is what the generator makes today (scripts/make_demos.py).
    fresh = synthesise(sc, goal, seed=SHIPPED[goal], rate_hz=90.0, noise_mm=1.0)
    assert fresh.frame_count == demo.frame_count
    assert np.allclose(fresh.cube_pos_m, demo.cube_pos_m, atol=2e-5)
    assert np.allclose(fresh.hand_pos_m, demo.hand_pos_m, atol=2e-5)
    assert np.allclose(fresh.cube_quat_xyzw, demo.cube_quat_xyzw, atol=2e-5)
    assert fresh.meta["skills"] == demo.meta["skills"]
    # First and last frame: the start and goal arrangements' relations (hand open).
    names, edges = sc.cube_names, demo.edges_m
    start = arrangement_tables(sc.human_start, names, edges)
    target = arrangement_tables(sc.goals[goal], names, edges)
    first = evaluate(edges, demo.cube_pos_m[:1], demo.cube_quat_xyzw[:1])
    last = evaluate(
        edges,
        demo.cube_pos_m[-1:],
        demo.cube_quat_xyzw[-1:],
        demo.hand_pos_m[-1:],
        np.zeros(1, np.int32),
        np.full(1, HELD_NONE, np.int32),
    )
    assert relations_equal(first, start)
    assert relations_equal(last, target)
    assert 10.0 < demo.duration_s < 45.0
    if goal == "goal3":
        assert 20.0 <= demo.duration_s <= 45.0


def test_shipped_skills() -> None:
    skills = {g: shipped(g).meta["skills"] for g in SHIPPED}
    assert skills["goal1"][0] == "unstack blue red"
    assert skills["goal1"][1].startswith("release blue")
    kinds = {s.split()[0] for ss in skills.values() for s in ss}
    assert kinds == {"pick", "release", "stack", "unstack"}
    for ss in skills.values():  # alternately taking and putting down
        assert [s.split()[0] in ("pick", "unstack") for s in ss] == [True, False] * (len(ss) // 2)


def test_same_seed_same_arrays_other_seed_differs() -> None:
    sc = scenario()
    a = synthesise(sc, "goal2", seed=7)
    b = synthesise(sc, "goal2", seed=7)
    c = synthesise(sc, "goal2", seed=8)
    for f in ("t_s", "hand_pos_m", "hand_closed", "held", "cube_pos_m", "cube_quat_xyzw"):
        assert np.array_equal(getattr(a, f), getattr(b, f)), f
    assert a.meta == b.meta
    assert c.frame_count != a.frame_count or not np.array_equal(c.cube_pos_m, a.cube_pos_m)


def test_unknown_goal_names_the_known_ones() -> None:
    with pytest.raises(ScenarioError, match=r"unknown goal 'goal9'.*goal1, goal2, goal3"):
        synthesise(scenario(), "goal9")


def _tower(demo: Demonstration, cube: str, frame: int) -> np.ndarray:
    """Cubes standing in one tower with ``cube`` (same xy) at ``frame``; none for the table."""
    if cube == "table":
        return np.zeros(len(demo.cube_names), bool)
    xy = demo.cube_pos_m[frame, :, :2]
    return np.linalg.norm(xy - xy[demo.cube_names.index(cube)], axis=1) < 0.03


@pytest.mark.parametrize(("goal", "seed"), [*SHIPPED.items(), ("goal3", 11), ("goal1", 12)])
def test_motion_is_clean(goal: str, seed: int) -> None:
    r = result(goal, seed)
    demo, names = r.demo, r.demo.cube_names
    t = tables(demo)
    rate = demo.rate_hz
    states = [state_of(t, f, names) for f in range(demo.frame_count)]
    spans = [st.transit[0] for st in r.steps] + [r.home[0]]
    for k, st in enumerate(r.steps):
        m, i = st.move, names.index(st.move.cube)
        h0, h1 = st.hold
        # Holding: the cube is grasped, the hand closed on it within 1-2 cm (plus noise).
        assert (demo.held[h0:h1] == i).all()
        assert demo.held[h0 - 1] == HELD_NONE
        assert demo.held[h1] == HELD_NONE
        assert t.grasped[h0:h1, i].all()
        assert not t.gripper_empty[h0:h1].any()
        assert t.gripper_empty[h1 : spans[k + 1]].all()
        d = np.linalg.norm(demo.hand_pos_m[h0:h1] - demo.cube_pos_m[h0:h1, i], axis=1)
        assert d.min() > 0.006
        assert d.max() < 0.021
        # A clean lift: leaving the support, one interval touching or above nothing that
        # covers the transport, then only the target (its tower) while setting down.
        rel = t.above[h0:h1, i] | t.in_touch[h0:h1, i] | t.above[h0:h1, :, i]
        rel |= t.in_touch[h0:h1, :, i]
        clear = ~rel.any(axis=1) & ~t.on_table[h0:h1, i]
        idx = np.nonzero(clear)[0]
        assert len(idx), "the carried cube is never clear"
        assert np.all(np.diff(idx) == 1), "one clear interval per carry"
        c0, c1 = h0 + idx[0], h0 + idx[-1] + 1
        assert (c1 - c0) / rate >= 0.3
        t0, t1 = st.transport
        assert c0 < t1
        assert c1 > t0
        src, dst = _tower(demo, m.src, h0), _tower(demo, m.dst, h1)
        src[i] = dst[i] = False
        assert not (rel[: c0 - h0] & ~src).any()
        assert not (rel[c1 - h0 :] & ~dst).any()
        # Letting go: open, then > 12 cm away for >= 0.1 s before the next skill begins.
        _p0, p1 = st.put
        far = np.linalg.norm(demo.hand_pos_m[h1:p1] - demo.cube_pos_m[h1:p1, i], axis=1) > 0.12
        assert far[-int(0.1 * rate) :].all()
        # Bystanders (outside the moved cube's source and target towers) never change state.
        s0, s1 = spans[k], spans[k + 1]
        towers = set(np.array(names)[_tower(demo, m.src, s0) | _tower(demo, m.dst, s1 - 1)])
        for b in set(names) - {m.cube, m.src, m.dst} - towers:
            atoms = {frozenset(a for a in states[f] if b in a[1]) for f in range(s0, s1)}
            assert len(atoms) == 1, (k, b)


@pytest.mark.parametrize(("goal", "seed"), [*SHIPPED.items(), ("goal2", 5)])
def test_person_like_motion(goal: str, seed: int) -> None:
    r = result(goal, seed)
    demo, names, rate = r.demo, r.demo.cube_names, r.demo.rate_hz
    # Idle at both ends; one hesitation.
    n_idle = int(0.5 * rate)
    for sl in (slice(0, n_idle), slice(-n_idle, None)):
        assert np.ptp(demo.hand_pos_m[sl], axis=0).max() < 0.012
    assert sum(st.hesitation for st in r.steps) + r.home_hesitation == 1
    # The open hand passes 6-10 cm from a cube not involved in the skill, never closer
    # than 5.5 cm to any cube while moving between skills.
    passes = [(st.transit, st.bystander) for st in r.steps] + [(r.home, r.home_bystander)]
    assert sum(b is not None for _, b in passes) == 1
    for (f0, f1), b in passes:
        d = np.linalg.norm(demo.hand_pos_m[f0:f1, None] - demo.cube_pos_m[f0:f1], axis=2)
        assert d.min() > 0.055
        assert not demo.hand_closed[f0:f1].any()
        if b is not None:
            assert 0.055 < d[:, names.index(b)].min() < 0.105
    # Cubes rest exactly on their supports at the end (noise-free run): touching, z = top.
    clean = result(goal, seed, 0.0).demo
    end = clean.cube_pos_m[-1]
    half = clean.edges_m / 2
    for p in scenario().goals[goal].placements:
        i = names.index(p.cube)
        below = 0.0 if p.on == "table" else end[names.index(p.on), 2] + half[names.index(p.on)]
        assert end[i, 2] - half[i] == pytest.approx(below, abs=1e-9)
    # Noise-free: the hand is 1-2 cm from the cube it holds.
    held = clean.held >= 0
    d = np.linalg.norm(clean.hand_pos_m[held] - clean.cube_pos_m[held, clean.held[held]], axis=1)
    assert d.min() >= 0.01
    assert d.max() <= 0.02


BESIDE_GOALS = '''
[goals.beside]
red = { on = "table", xy_m = [0.40, -0.25] }
green = { on = "table", beside = "red", side = "+y" }
yellow = { on = "table", xy_m = [0.40, 0.25] }
blue = { on = "yellow" }

[goals.beside_under]
yellow = { on = "table", xy_m = [0.40, 0.25] }
blue = { on = "table", beside = "yellow", side = "-x" }
green = { on = "blue" }
red = { on = "table", xy_m = [0.40, -0.25] }

[goals.beside_both]
red = { on = "table", xy_m = [0.45, 0.0] }
green = { on = "table", beside = "red", side = "+y" }
yellow = { on = "table", beside = "red", side = "-y" }
blue = { on = "table", xy_m = [0.40, 0.30] }

[goals.beside_chain]
red = { on = "table", xy_m = [0.45, -0.1] }
green = { on = "table", beside = "red", side = "+y" }
yellow = { on = "table", beside = "green", side = "+y" }
blue = { on = "red" }
'''
TURNED_RED = 'red = { on = "table", xy_m = [0.40, -0.25], yaw_deg = 30 }'


@pytest.mark.parametrize("goal", ["beside", "beside_under", "beside_both", "beside_chain", "beside turned"])
@pytest.mark.parametrize("seed", range(4))
def test_the_person_puts_a_cube_against_another_where_the_goal_says(tmp_path, goal, seed) -> None:
    """A goal that puts a cube against another (``beside``): the recording ends with the two
    touching, and every relation of the goal arrangement holds, whatever the seed: two cubes
    against one, a chain, and (``turned``) against a cube that starts turned by 30 degrees."""
    from batchlfd.scenario import DEFAULT_SCENARIO

    text = (resources.files("batchlfd.scenarios") / f"{DEFAULT_SCENARIO}.toml").read_text()
    goal, _, turned = goal.partition(" ")
    if turned:  # red starts turned on the human side (the first red of the file)
        text = text.replace('red = { on = "table", xy_m = [0.40, -0.25] }', TURNED_RED, 1)
    path = tmp_path / "beside.toml"
    path.write_text(text.replace("[perturbations]", BESIDE_GOALS + "\n[perturbations]"))
    sc = load_scenario(path)
    demo = synthesise(sc, goal, seed=seed, rate_hz=90.0, noise_mm=1.0)
    names, edges = sc.cube_names, demo.edges_m
    last = evaluate(edges, demo.cube_pos_m[-1:], demo.cube_quat_xyzw[-1:], demo.hand_pos_m[-1:],
                    np.zeros(1, np.int32), np.full(1, HELD_NONE, np.int32))  # fmt: skip
    target = arrangement_tables(sc.goals[goal], names, edges)
    for placed in (p for p in sc.goals[goal].placements if p.beside):
        i, j = names.index(placed.cube), names.index(placed.beside)
        assert last.in_touch[0, i, j]
        assert f"release {placed.cube}" in demo.meta["skills"]
        # Face to face, not into each other (without tracking noise): in j's frame (its
        # yaw) the centres are a cube's width apart along one axis.
        exact = synthesise(sc, goal, seed=seed, rate_hz=90.0, noise_mm=0.0)
        x, y, z, w = exact.cube_quat_xyzw[-1, j]
        yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
        d = exact.cube_pos_m[-1, i, :2] - exact.cube_pos_m[-1, j, :2]
        along = np.abs([d @ [np.cos(yaw), np.sin(yaw)], d @ [-np.sin(yaw), np.cos(yaw)]]).max()
        assert along >= (edges[i] + edges[j]) / 2 - 5e-4
    assert relations_equal(last, target)
