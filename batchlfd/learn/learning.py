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
   says a picked cube rests on the table. ``mode="thesis"`` keeps Table 2 literally.
4. Preconditions: the initial values of every atom whose arguments are all active objects
   (negative ones kept). Since a postcondition's negated new value is its initial value, the
   thesis's "negate and add" step is included. Effects are kept only where all arguments are
   active; a change to any other object is reported as a side effect.

Lifting maps active cubes to parameters ``?x`` (moved cube) and ``?y`` (the other), keeps the
``table`` and ``gripper`` as constants; schemas of one skill with the same effects merge
(preconditions that held every time), identical schemas are deduplicated up to renaming,
and each schema keeps its support count and source episodes.
"""

from __future__ import annotations

import itertools
import logging
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from batchlfd.config import DEFAULT_THRESHOLDS, Thresholds
from batchlfd.demo.recognition import Episode, Skill
from batchlfd.demo.recording import Demonstration
from batchlfd.scene import GRIPPER, TABLE
from batchlfd.symbols import PREDICATES, Atom, PredicateTables

log = logging.getLogger(__name__)

MODES = ("default", "thesis")
CONSTANTS = (TABLE, GRIPPER)
# Table 2: the roles that are active objects, in parameter order.
ACTIVE_ROLES = {
    Skill.PICK: ("picked",),
    Skill.RELEASE: ("released",),
    Skill.STACK: ("in_hand", "under_hand"),
    Skill.UNSTACK: ("in_hand", "under_hand"),
}
PARAMS = ("?x", "?y")

Literal = tuple[str, tuple[str, ...], bool]  # (predicate, args, value)


@dataclass(frozen=True)
class GroundAction:
    """Algorithm 1's result for one episode, over concrete objects."""

    episode: Episode
    active: tuple[str, ...]
    interacting: tuple[str, ...]
    preconditions: frozenset[Literal]
    effects: frozenset[Literal]
    side_effects: frozenset[Literal]


@dataclass(frozen=True)
class SourceEpisode:
    demo: str
    index: int
    skill: str
    start_frame: int
    end_frame: int
    objects: tuple[str, ...]


@dataclass(frozen=True)
class ActionSchema:
    """A lifted action: typed parameters, literals over parameters and constants."""

    name: str
    skill: str
    parameters: tuple[tuple[str, str], ...]
    preconditions: frozenset[Literal]
    effects: frozenset[Literal]
    support: int
    sources: tuple[SourceEpisode, ...]

    def canonical(self) -> tuple:
        """A key equal for schemas identical up to parameter renaming."""
        best = None
        names = [p for p, _ in self.parameters]
        for perm in itertools.permutations(range(len(names))):
            ren = {names[i]: PARAMS[k] for k, i in enumerate(perm)}
            types = tuple(self.parameters[i][1] for i in perm)

            def r(lits: Iterable[Literal], ren=ren) -> tuple:
                return tuple(
                    sorted((p, tuple(ren.get(a, a) for a in args), v) for p, args, v in lits)
                )

            key = (types, r(self.preconditions), r(self.effects))
            best = key if best is None or key < best else best
        return best  # type: ignore[return-value]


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
    """Algorithm 1 for one episode."""
    if mode not in MODES:
        raise ValueError(f"unknown learning mode {mode!r} (expected one of {', '.join(MODES)})")
    names = demo.cube_names
    s, e = episode.start_frame, episode.end_frame
    dist = np.linalg.norm(demo.cube_pos_m[s : e + 1] - demo.hand_pos_m[s : e + 1, None, :], axis=2)
    close = dist <= thresholds.near_hand_m
    first: dict[str, int] = {}
    for i, n in enumerate(names):
        if close[:, i].any():
            first[n] = s + int(np.argmax(close[:, i]))
    active_cubes = tuple(o for _, o in episode.objects)
    for c in active_cubes:  # an active cube interacts even if tracking lost it near the hand
        first.setdefault(c, s)
    interacting = tuple(n for n in names if n in first)
    active = set(active_cubes) | {GRIPPER}
    if mode == "default":
        active.add(episode.support)

    pre: set[Literal] = set()
    eff: set[Literal] = set()
    side: set[Literal] = set()
    for atom in atoms_over(interacting):
        pred, args = atom
        cube_args = [a for a in args if a not in CONSTANTS]
        f0 = min((first[a] for a in cube_args), default=s)
        v0 = atom_value(tables, names, atom, f0)
        v1 = atom_value(tables, names, atom, e)
        all_active = all(a in active for a in args)
        if all_active:
            pre.add((pred, args, v0))
        if v0 != v1:
            (eff if all_active else side).add((pred, args, v1))
    return GroundAction(
        episode, active_cubes, interacting, frozenset(pre), frozenset(eff), frozenset(side)
    )


def lift(action: GroundAction) -> ActionSchema:
    """Active cubes -> parameters ?x, ?y (by role); the table and gripper stay constants."""
    ren = dict(zip(action.active, PARAMS, strict=False))

    def r(lits: Iterable[Literal]) -> frozenset[Literal]:
        return frozenset((p, tuple(ren.get(a, a) for a in args), v) for p, args, v in lits)

    ep = action.episode
    source = SourceEpisode(ep.demo, ep.index, ep.name, ep.start_frame, ep.end_frame, action.active)
    return ActionSchema(
        name=ep.name,
        skill=ep.name,
        parameters=tuple((ren[c], "cube") for c in action.active),
        preconditions=r(action.preconditions),
        effects=r(action.effects),
        support=1,
        sources=(source,),
    )


QUORUM = 0.5
VARIANT_SHARE = 0.25
VARIANT_MIN = 2


def merge(
    schemas: Sequence[ActionSchema], quorum: float = QUORUM
) -> tuple[list[ActionSchema], list[str]]:
    """Merge the lifted episodes of each skill into actions. Returns (schemas, warnings).

    Rule (support per literal): a skill's episodes are grouped by their effects (up to
    parameter renaming). The largest group is the skill's action. Another group becomes an
    action of its own (``pick_2``) only when the demonstrations really differ: its effects are
    seen in at least ``VARIANT_MIN`` episodes and ``VARIANT_SHARE`` of the skill's episodes;
    a smaller group is noise and joins the largest. Within an action, a precondition or effect
    literal is kept when it holds in more than ``quorum`` of the action's episodes (with one
    or two episodes: in all of them). Every literal that holds in some but not all of an
    action's episodes gives a warning naming the episodes that disagree, whether it was kept
    or dropped. So one episode whose literals noise has changed neither splits an action nor
    weakens it, and eight noisy demonstrations still learn the four blocksworld actions.
    """
    warnings: list[str] = []
    by_skill: dict[str, dict[tuple, list[ActionSchema]]] = {}
    for sc in schemas:
        eff_key = ActionSchema(
            sc.name, sc.skill, sc.parameters, frozenset(), sc.effects, 1, ()
        ).canonical()
        by_skill.setdefault(sc.skill, {}).setdefault(eff_key, []).append(sc)
    out: list[ActionSchema] = []
    for skill in sorted(by_skill, key=lambda s: ["pick", "release", "stack", "unstack"].index(s)):
        groups = sorted(by_skill[skill].values(), key=lambda g: -len(g))
        total = sum(len(g) for g in groups)
        real = [g for g in groups[1:] if len(g) >= max(VARIANT_MIN, VARIANT_SHARE * total)]
        noise = [sc for g in groups[1:] if not any(g is r for r in real) for sc in g]
        actions = [groups[0] + noise, *real]
        if real:
            warnings.append(
                f"{skill}: demonstrations disagree on the effects ({len(actions)} variants, "
                f"support {', '.join(str(len(g)) for g in actions)}); kept as separate actions"
            )
        for k, group in enumerate(actions):
            name = skill if k == 0 else f"{skill}_{k + 1}"
            pre = _by_quorum(name, "precondition", group, lambda sc: sc.preconditions, quorum,
                             warnings)  # fmt: skip
            eff = _by_quorum(name, "effect", group, lambda sc: sc.effects, quorum, warnings)
            out.append(
                ActionSchema(
                    name=name,
                    skill=skill,
                    parameters=group[0].parameters,
                    preconditions=pre,
                    effects=eff,
                    support=sum(g.support for g in group),
                    sources=tuple(src for g in group for src in g.sources),
                )
            )
    # Identical up to renaming (e.g. two names for one behaviour): keep one.
    seen: dict[tuple, int] = {}
    unique: list[ActionSchema] = []
    for sc in out:
        key = sc.canonical()
        if key in seen:
            i = seen[key]
            old = unique[i]
            unique[i] = ActionSchema(
                old.name,
                old.skill,
                old.parameters,
                old.preconditions,
                old.effects,
                old.support + sc.support,
                old.sources + sc.sources,
            )
            warnings.append(f"{sc.name} is identical to {old.name} up to renaming; merged")
        else:
            seen[key] = len(unique)
            unique.append(sc)
    return unique, warnings


def _by_quorum(
    name: str,
    kind: str,
    group: Sequence[ActionSchema],
    literals,
    quorum: float,
    warnings: list[str],
) -> frozenset[Literal]:
    """The literals that hold in more than ``quorum`` of ``group`` (all of them with one or
    two schemas); a warning for each literal some but not all of the group have."""
    count: dict[Literal, list[ActionSchema]] = {}
    for sc in group:
        for lit in literals(sc):
            count.setdefault(lit, []).append(sc)
    n = len(group)
    need = n if n <= 2 else math.floor(quorum * n) + 1
    kept = frozenset(lit for lit, having in count.items() if len(having) >= need)
    for lit, having in sorted(count.items()):
        if len(having) == n:
            continue
        pred, args, value = lit
        text = f"{'' if value else 'not '}{pred}({', '.join(args)})"
        if lit in kept:
            odd = [sc for sc in group if not any(sc is h for h in having)]
            verdict = f"kept, holds in {len(having)} of {n} episodes; not in"
        else:
            odd = having
            verdict = f"dropped, holds in {len(having)} of {n} episodes:"
        warnings.append(f"{name}: {kind} {text} {verdict} {_episodes(odd)}")
    return kept


def _episodes(schemas: Sequence[ActionSchema], limit: int = 6) -> str:
    names = [f"{src.demo} episode {src.index}" for sc in schemas for src in sc.sources]
    more = f" and {len(names) - limit} more" if len(names) > limit else ""
    return ", ".join(names[:limit]) + more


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
