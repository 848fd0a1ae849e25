"""What does an action need and change? Algorithm 1 of the thesis, lifting and merging.

For each recognised episode:

1. InteractingObjects: the cubes whose centre comes within ``near_hand_m`` of the hand during
   the episode, each with its state at the frame it first came close (an atom over several
   objects takes its value at the earliest of those frames; the gripper's at the start).
2. Postconditions (effects): the atoms whose value differs between that initial state and the
   state at the episode's last frame.
3. Active objects (Table 2): Pick -> picked cube; Release -> released cube; Stack and Unstack ->
   cube in hand and cube under the hand. The gripper, the actor of every skill, is always
   active. In the default mode the supporting surface the moved cube leaves or lands on is
   active too (the table for Pick and Release): this closes Table 2's hole, where nothing
   says a picked cube rests on the table. So are the cubes the moved cube stops or starts
   touching (a cube taken from beside another): what a skill does to a contact is then an
   effect, not a side effect. ``mode="thesis"`` keeps Table 2 literally.
4. Preconditions: the initial values of every atom whose arguments are all active objects
   (negative ones kept). Since a postcondition's negated new value is its initial value, the
   thesis's "negate and add" step is included. Effects are kept only where all arguments are
   active; a change to any other object is reported as a side effect.

Lifting maps active cubes to parameters ``?x`` (moved cube), ``?y`` (the other of Table 2)
and the contacts, and keeps the ``table`` and ``gripper`` as constants; the lifted episodes
merge into actions by support (:mod:`batchlfd.learn.merge`). The same Algorithm 1 learns
from the robot's own trials in simulation (:mod:`batchlfd.learn.practice`).
"""

from __future__ import annotations

import itertools
import logging
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from batchlfd.config import DEFAULT_THRESHOLDS, Thresholds
from batchlfd.demo.recognition import Episode, Skill
from batchlfd.demo.recording import Demonstration
from batchlfd.learn.merge import QUORUM, VARIANT_MIN, VARIANT_SHARE, merge
from batchlfd.learn.schema import PARAMS, ActionSchema, Literal, SourceEpisode
from batchlfd.scene import GRIPPER, TABLE
from batchlfd.symbols import PREDICATES, Atom, PredicateTables

log = logging.getLogger(__name__)

__all__ = [
    "MODES", "PARAMS", "QUORUM", "VARIANT_MIN", "VARIANT_SHARE", "ActionSchema", "GroundAction",
    "LearnedDomain", "Literal", "SourceEpisode", "algorithm1", "learn", "learn_episode", "lift",
    "merge",
]  # fmt: skip

MODES = ("default", "thesis")
CONSTANTS = (TABLE, GRIPPER)
# Table 2: the roles that are active objects, in parameter order.
ACTIVE_ROLES = {
    Skill.PICK: ("picked",),
    Skill.RELEASE: ("released",),
    Skill.STACK: ("in_hand", "under_hand"),
    Skill.UNSTACK: ("in_hand", "under_hand"),
}


@dataclass(frozen=True)
class GroundAction:
    """Algorithm 1's result for one episode, over concrete objects. ``active`` are the active
    cubes in parameter order: Table 2's roles, then the contacts (default mode)."""

    episode: Episode
    active: tuple[str, ...]
    interacting: tuple[str, ...]
    preconditions: frozenset[Literal]
    effects: frozenset[Literal]
    side_effects: frozenset[Literal]


def atom_value(tables: PredicateTables, names: Sequence[str], atom: Atom, f: int) -> bool:
    pred, args = atom
    idx = {n: i for i, n in enumerate(names)}
    if pred == "is_gripper_empty":
        return bool(tables.gripper_empty[f])
    if pred in ("is_above", "is_in_touch"):
        table = tables.above if pred == "is_above" else tables.in_touch
        return bool(table[f, idx[args[0]], idx[args[1]]])
    field = {
        "is_interactable": "interactable",
        "is_grasped": "grasped",
        "is_reachable": "reachable",
        "is_on_table": "on_table",
    }[pred]
    return bool(getattr(tables, field)[f, idx[args[0]]])


def atoms_over(cubes: Sequence[str]) -> list[Atom]:
    """Every atom whose cube arguments are among ``cubes`` (plus the gripper's)."""
    out: list[Atom] = [("is_gripper_empty", (GRIPPER,))]
    for c in cubes:
        out += [("is_interactable", (c,)), ("is_grasped", (c,)), ("is_reachable", (c,))]
        out.append(("is_on_table", (c, TABLE)))
    for a, b in itertools.permutations(cubes, 2):
        out += [("is_above", (a, b)), ("is_in_touch", (a, b))]
    return out


def learn_episode(
    demo: Demonstration,
    tables: PredicateTables,
    episode: Episode,
    mode: str = "default",
    thresholds: Thresholds = DEFAULT_THRESHOLDS,
) -> GroundAction:
    """Algorithm 1 for one demonstrated episode: each interacting cube's initial state at
    the frame it first came close to the hand, the final state at the episode's last frame."""
    check_mode(mode)
    names = demo.cube_names
    s, e = episode.start_frame, episode.end_frame
    dist = np.linalg.norm(demo.cube_pos_m[s : e + 1] - demo.hand_pos_m[s : e + 1, None, :], axis=2)
    close = dist <= thresholds.near_hand_m
    first: dict[str, int] = {}
    for i, n in enumerate(names):
        if close[:, i].any():
            first[n] = s + int(np.argmax(close[:, i]))
    for _, c in episode.objects:  # an active cube interacts even if tracking lost it near the hand
        first.setdefault(c, s)
    interacting = tuple(n for n in names if n in first)

    def before(atom: Atom) -> bool:
        cube_args = [a for a in atom[1] if a not in CONSTANTS]
        return atom_value(tables, names, atom, min((first[a] for a in cube_args), default=s))

    return algorithm1(episode, interacting, before,
                      lambda atom: atom_value(tables, names, atom, e), mode)  # fmt: skip


def check_mode(mode: str) -> None:
    if mode not in MODES:
        raise ValueError(f"unknown learning mode {mode!r} (expected one of {', '.join(MODES)})")


def algorithm1(
    episode: Episode,
    interacting: Sequence[str],
    before: Callable[[Atom], bool],
    after: Callable[[Atom], bool],
    mode: str = "default",
) -> GroundAction:
    """Algorithm 1 from the interacting cubes and each atom's value before and after the
    skill: effects are the atoms that changed, preconditions the initial values of the atoms
    over active objects; a change to an atom over other objects is a side effect.

    Active objects: Table 2's roles and the gripper; in the default mode also the surface the
    moved cube leaves or lands on, and the cubes it stops or starts touching (its contacts,
    in name order, up to ``len(PARAMS)`` active cubes in all)."""
    roles = tuple(o for _, o in episode.objects)
    atoms = atoms_over(interacting)
    value0 = {a: bool(before(a)) for a in atoms}
    value1 = {a: bool(after(a)) for a in atoms}
    active_cubes = roles
    active = set(roles) | {GRIPPER}
    if mode == "default":
        active.add(episode.support)
        moved = episode.moved
        contacts = sorted(
            c for c in interacting
            if c not in roles and any(value0[t] != value1[t] for t in (
                ("is_in_touch", (moved, c)), ("is_in_touch", (c, moved))))
        )  # fmt: skip
        active_cubes = (*roles, *contacts[: len(PARAMS) - len(roles)])
        active.update(active_cubes)
    pre: set[Literal] = set()
    eff: set[Literal] = set()
    side: set[Literal] = set()
    for atom in atoms:
        pred, args = atom
        v0, v1 = value0[atom], value1[atom]
        all_active = all(a in active for a in args)
        if all_active:
            pre.add((pred, args, v0))
        if v0 != v1:
            (eff if all_active else side).add((pred, args, v1))
    return GroundAction(
        episode, active_cubes, tuple(interacting), frozenset(pre), frozenset(eff), frozenset(side)
    )


def lift(action: GroundAction, origin: str = "demonstration") -> ActionSchema:
    """Active cubes -> parameters ?x, ?y, ?z (by role, then contacts); the table and gripper
    stay constants."""
    ren = dict(zip(action.active, PARAMS, strict=False))

    def r(lits: Iterable[Literal]) -> frozenset[Literal]:
        return frozenset((p, tuple(ren.get(a, a) for a in args), v) for p, args, v in lits)

    ep = action.episode
    source = SourceEpisode(ep.demo, ep.index, ep.name, ep.start_frame, ep.end_frame,
                           action.active, origin)  # fmt: skip
    return ActionSchema(
        name=ep.name,
        skill=ep.name,
        parameters=tuple((ren[c], "cube") for c in action.active),
        preconditions=r(action.preconditions),
        effects=r(action.effects),
        support=1,
        sources=(source,),
    )


@dataclass(frozen=True)
class LearnedDomain:
    schemas: tuple[ActionSchema, ...]
    ground: tuple[GroundAction, ...]
    warnings: tuple[str, ...]
    mode: str


def learn(
    items: Sequence[tuple[Demonstration, PredicateTables, Sequence[Episode]]],
    mode: str = "default",
    thresholds: Thresholds = DEFAULT_THRESHOLDS,
) -> LearnedDomain:
    """Learn action schemas from every episode of every demonstration."""
    ground: list[GroundAction] = []
    warnings: list[str] = []
    for demo, tables, episodes in items:
        for ep in episodes:
            g = learn_episode(demo, tables, ep, mode, thresholds)
            if g.side_effects:
                shown = ", ".join(f"{p}({', '.join(a)})={v}" for p, a, v in sorted(g.side_effects))
                warnings.append(
                    f"{demo.name} episode {ep.index} {ep.label()}: side effects ignored: {shown}"
                )
            ground.append(g)
    schemas, merge_warnings = merge([lift(g) for g in ground])
    return LearnedDomain(tuple(schemas), tuple(ground), tuple(warnings + merge_warnings), mode)


def check_vocabulary(schemas: Iterable[ActionSchema]) -> None:
    for sc in schemas:
        for p, _args, _v in (*sc.preconditions, *sc.effects):
            if p not in PREDICATES:
                raise ValueError(f"action {sc.name} uses unknown predicate {p}")
