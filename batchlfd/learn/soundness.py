"""Does a learned domain behave like the classic four-operator blocksworld?

States are arrangements of stacks with at most one cube in the gripper. Each is realised
geometrically (towers on a grid in reach, the held cube in the hand) and its atoms are
evaluated by the predicate kernel, so the check covers the whole chain: predicates ->
learned schemas. For every sampled state the set of applicable learned ground actions must
equal the set of applicable blocksworld operators (pick-up, put-down, stack, unstack) and each
successor's atoms must equal the atoms of the blocksworld successor. That is a bisimulation
on the sampled states: every plan the domain finds is executable, and a plan exists whenever
a blocksworld plan does.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from batchlfd.learn.learning import ActionSchema
from batchlfd.learn.symbolic import applicable, apply
from batchlfd.symbols import State, state_of

HAND = "hand"
TABLE = "table"
GRID_X_M = (0.30, 0.42, 0.54, 0.66)
GRID_Y_M = (-0.24, -0.12, 0.0, 0.12, 0.24)
HAND_POS_M = (0.48, 0.36, 0.30)

BWState = tuple[tuple[str, str], ...]  # sorted (cube, support) with support a cube, table or hand


def random_state(rng: np.random.Generator, cubes: Sequence[str], holding: bool) -> BWState:
    """A uniformly shuffled arrangement into random towers, optionally one cube held."""
    order = list(rng.permutation(list(cubes)))
    on: dict[str, str] = {}
    if holding:
        on[order.pop()] = HAND
    towers: list[list[str]] = []
    for c in order:
        if towers and rng.random() < 0.55:
            towers[int(rng.integers(len(towers)))].append(c)
        else:
            towers.append([c])
    for t in towers:
        for k, c in enumerate(t):
            on[c] = TABLE if k == 0 else t[k - 1]
    return tuple(sorted(on.items()))


def successors(state: BWState) -> dict[tuple[str, tuple[str, ...]], BWState]:
    """Blocksworld operators under batchlfd's skill names."""
    on = dict(state)
    clear = {c for c in on if c not in on.values()}
    held = [c for c, s in on.items() if s == HAND]
    out = {}

    def moved(c: str, s: str) -> BWState:
        new = dict(on)
        new[c] = s
        return tuple(sorted(new.items()))

    if held:
        x = held[0]
        out[("release", (x,))] = moved(x, TABLE)
        for y in clear:
            if y != x:
                out[("stack", (x, y))] = moved(x, y)
    else:
        for x in clear:
            if on[x] == TABLE:
                out[("pick", (x,))] = moved(x, HAND)
            else:
                out[("unstack", (x, on[x]))] = moved(x, HAND)
    return out


def realise(states: Sequence[BWState], cubes: Sequence[str], edge_m: float = 0.05):
    """Geometry of each state: (batch, n, 3) positions, quats, hand pos, closed, held."""
    n = len(cubes)
    idx = {c: i for i, c in enumerate(cubes)}
    spots = list(itertools.product(GRID_X_M, GRID_Y_M))
    pos = np.zeros((len(states), n, 3))
    quat = np.tile([0.0, 0.0, 0.0, 1.0], (len(states), n, 1))
    hand = np.tile(HAND_POS_M, (len(states), 1))
    closed = np.zeros(len(states), np.int32)
    held = np.full(len(states), -1, np.int32)
    for b, st in enumerate(states):
        on = dict(st)
        bases = [c for c, s in on.items() if s == TABLE]
        for k, base in enumerate(bases):
            x, y = spots[k]
            c, z = base, edge_m / 2
            while True:
                pos[b, idx[c]] = (x, y, z)
                above = [d for d, s in on.items() if s == c]
                if not above:
                    break
                c, z = above[0], z + edge_m
        for c, s in on.items():
            if s == HAND:
                pos[b, idx[c]] = HAND_POS_M
                closed[b], held[b] = 1, idx[c]
    return pos, quat, hand, closed, held


def atoms_of(states: Sequence[BWState], cubes: Sequence[str], device: str = "cpu") -> list[State]:
    from batchlfd.kernels.evaluator import PredicateEvaluator

    ev = PredicateEvaluator(np.full(len(cubes), 0.05), device=device)
    tables = ev.evaluate(*realise(states, cubes))
    return [state_of(tables, b, cubes) for b in range(len(states))]


@dataclass(frozen=True)
class Mismatch:
    """Where the learned actions differ from blocksworld: the state, the (skill, cubes) in
    question and the difference in words."""

    state: BWState
    problem: str
    key: tuple[str, tuple[str, ...]] | None = None


def check_bisimulation(
    schemas: Sequence[ActionSchema], cubes: Sequence[str], samples: int, seed: int = 0, device: str = "cpu"
) -> list[Mismatch]:
    """Compare learned actions with blocksworld on ``samples`` random states (half holding)."""
    rng = np.random.default_rng(seed)
    states = [random_state(rng, cubes, holding=bool(k % 2)) for k in range(samples)]
    succ = [successors(s) for s in states]
    # Evaluate every state and every blocksworld successor in one kernel launch.
    flat = list(states) + [t for s in succ for t in s.values()]
    atoms = atoms_of(flat, cubes, device)
    atom_of = dict(zip(flat, atoms, strict=True))
    by_skill: dict[str, list[ActionSchema]] = {}
    for sc in schemas:
        by_skill.setdefault(sc.skill, []).append(sc)
    problems: list[Mismatch] = []
    for st, ref in zip(states, succ, strict=True):
        a = atom_of[st]
        learned: dict[tuple[str, tuple[str, ...]], State] = {}
        for sc in schemas:
            for args in itertools.permutations(cubes, len(sc.parameters)):
                if applicable(sc, args, a):
                    learned[(sc.skill, args)] = apply(sc, args, a)
        for key in sorted(set(ref) - set(learned)):
            problems.append(Mismatch(st, f"blocksworld allows {key[0]}{key[1]} but no learned action applies", key))
        for key in sorted(set(learned) - set(ref)):
            problems.append(Mismatch(st, f"learned {key[0]}{key[1]} applies but blocksworld forbids it", key))
        for key in sorted(set(ref) & set(learned)):
            want, got = atom_of[ref[key]], learned[key]
            if want != got:
                extra = sorted(got - want)[:3]
                lost = sorted(want - got)[:3]
                problems.append(Mismatch(st, f"{key[0]}{key[1]} leads elsewhere: extra {extra}, missing {lost}", key))
    return problems
