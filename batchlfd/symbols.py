"""The symbolic vocabulary: Table 1 predicates as ground atoms, and symbolic states.

An atom is ``(predicate, args)``, e.g. ``("is_above", ("blue", "red"))``. A state is the
frozenset of the atoms that hold (closed world: every other atom is false). Objects are the
cubes (by colour), the ``table`` and the ``gripper``.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from batchlfd.scene import GRIPPER, TABLE

Atom = tuple[str, tuple[str, ...]]
State = frozenset[Atom]

# Predicate name -> parameter types. ``is_on_table`` is IsInTouch(cube, table): the support
# relation that DESIGN.md's soundness note needs (Table 1 has no way to say a cube rests on
# the table).
PREDICATES: dict[str, tuple[str, ...]] = {
    "is_interactable": ("cube",),
    "is_grasped": ("cube",),
    "is_reachable": ("cube",),
    "is_on_table": ("cube", "surface"),
    "is_above": ("cube", "cube"),
    "is_in_touch": ("cube", "cube"),
    "is_gripper_empty": ("hand",),
}

# The thesis's names (Table 1), for plain-language output.
THESIS_NAMES = {
    "is_interactable": "IsObjectInteractable",
    "is_grasped": "IsGrasped",
    "is_reachable": "IsReachable",
    "is_on_table": "IsInTouch(·, table)",
    "is_above": "IsAbove",
    "is_in_touch": "IsInTouch",
    "is_gripper_empty": "IsGripperEmpty",
}

PLAIN_WORDS = {
    "is_interactable": "nothing rests on {0}",
    "is_grasped": "{0} is in the gripper",
    "is_reachable": "{0} is within the robot's reach",
    "is_on_table": "{0} rests on the {1}",
    "is_above": "{0} is above {1}",
    "is_in_touch": "{0} touches {1}",
    "is_gripper_empty": "the {0} is empty",
}


# Words a cube may not be called: the world's other objects, the PDDL types and predicates
# (unified-planning refuses an object named like a type or fluent), and PDDL's keywords.
RESERVED_NAMES = frozenset({
    TABLE, GRIPPER, "cube", "surface", "hand", "object", *PREDICATES,
    "and", "or", "not", "imply", "exists", "forall", "when", "either", "define", "domain",
    "problem", "action", "parameters", "precondition", "effect", "init", "goal", "objects",
    "types", "constants", "predicates", "requirements", "increase", "decrease", "number",
})  # fmt: skip
CUBE_NAME = "a letter, then letters, digits or _"


def cube_name_problem(name) -> str | None:
    """Why ``name`` cannot name a cube (None: it can). Cube names become PDDL objects."""
    if not isinstance(name, str) or not name:
        return f"expected a cube name, got {name!r}"
    if len(name) > 64 or not name.isascii() or not name.isidentifier() or name.startswith("_"):
        shown = name if len(name) <= 40 else name[:37] + "..."
        return f"{shown!r} is not a usable cube name ({CUBE_NAME}, at most 64)"
    if name.lower() in RESERVED_NAMES:
        return f"{name!r} is reserved (the table, the gripper, a type, a predicate or PDDL word)"
    return None


def atom_text(atom: Atom) -> str:
    name, args = atom
    return f"{name}({', '.join(args)})"


def plain_text(atom: Atom, value: bool = True) -> str:
    name, args = atom
    text = PLAIN_WORDS[name].format(*args)
    return text if value else f"not: {text}"


def out_of_reach(state: State, cubes: Iterable[str]) -> list[str]:
    """The cubes, in the order given, that the state does not find within the robot's reach."""
    return [c for c in cubes if ("is_reachable", (c,)) not in state]


def resting_on_nothing(state: State, cubes: Sequence[str]) -> list[str]:
    """The cubes seen neither on the table, nor above and touching a cube, nor grasped."""
    out = []
    for c in cubes:
        on_something = any(
            ("is_above", (c, o)) in state and ("is_in_touch", (c, o)) in state
            for o in cubes if o != c
        )  # fmt: skip
        if not (on_something or ("is_on_table", (c, TABLE)) in state or ("is_grasped", (c,)) in state):
            out.append(c)
    return out


def dead_end_situations(state: State, cubes: Sequence[str]) -> list[tuple[str, str]]:
    """What in an observed state the demonstrations never showed, and so no learned action
    starts from: a cube seen resting on nothing (not on the table, not above and touching a
    cube, not grasped: in the air, or in a hand seen empty), a cube in the gripper above
    another (a Stack that stopped short: the demonstrations only carried a cube clear of
    all), two cubes touching side by side (neither above the other), a cube out of reach.
    ``(kind, text)`` pairs: the kind names the situation without its cubes, for counting
    over many worlds."""
    out = []
    for c in cubes:
        if ("is_grasped", (c,)) in state:
            out += [("held above a cube", f"{c} is held above {o}")
                    for o in cubes if o != c and ("is_above", (c, o)) in state]  # fmt: skip
    out += [("resting on nothing", f"{c} is seen resting on nothing")
            for c in resting_on_nothing(state, cubes)]  # fmt: skip
    out += [("out of reach", f"{c} is out of reach") for c in out_of_reach(state, cubes)]
    for i, a in enumerate(cubes):
        for b in cubes[i + 1 :]:
            touch = ("is_in_touch", (a, b)) in state or ("is_in_touch", (b, a)) in state
            if touch and ("is_above", (a, b)) not in state and ("is_above", (b, a)) not in state:
                out.append(("side by side", f"{a} touches {b} side by side"))
    return out


def format_state(state: Iterable[Atom]) -> list[str]:
    return sorted(atom_text(a) for a in state)


@dataclass(frozen=True)
class PredicateTables:
    """Boolean predicate tables for a batch of configurations.

    Shapes: unary tables ``(batch, cube_count)``, pair tables ``(batch, cube_count,
    cube_count)`` with ``[b, i, j]`` = P(cube_i, cube_j), ``gripper_empty`` ``(batch,)``.
    """

    interactable: np.ndarray
    grasped: np.ndarray
    reachable: np.ndarray
    on_table: np.ndarray
    above: np.ndarray
    in_touch: np.ndarray
    gripper_empty: np.ndarray

    @property
    def batch(self) -> int:
        return int(self.gripper_empty.shape[0])

    def row(self, b: int) -> PredicateTables:
        """The tables of one configuration, keeping the batch axis (length 1)."""
        return PredicateTables(*(getattr(self, f)[b : b + 1] for f in TABLE_FIELDS))

    def equal(self, other: PredicateTables) -> bool:
        return all(np.array_equal(getattr(self, f), getattr(other, f)) for f in TABLE_FIELDS)


TABLE_FIELDS = (
    "interactable",
    "grasped",
    "reachable",
    "on_table",
    "above",
    "in_touch",
    "gripper_empty",
)


def state_of(tables: PredicateTables, b: int, cube_names: Sequence[str]) -> State:
    """The symbolic state (true atoms) of configuration ``b``."""
    atoms: set[Atom] = set()
    for i, c in enumerate(cube_names):
        if tables.interactable[b, i]:
            atoms.add(("is_interactable", (c,)))
        if tables.grasped[b, i]:
            atoms.add(("is_grasped", (c,)))
        if tables.reachable[b, i]:
            atoms.add(("is_reachable", (c,)))
        if tables.on_table[b, i]:
            atoms.add(("is_on_table", (c, TABLE)))
    ii, jj = np.nonzero(tables.above[b])
    atoms.update(("is_above", (cube_names[i], cube_names[j])) for i, j in zip(ii, jj, strict=True))
    ii, jj = np.nonzero(tables.in_touch[b])
    atoms.update(
        ("is_in_touch", (cube_names[i], cube_names[j])) for i, j in zip(ii, jj, strict=True)
    )
    if tables.gripper_empty[b]:
        atoms.add(("is_gripper_empty", (GRIPPER,)))
    return frozenset(atoms)


def states_of(tables: PredicateTables, cube_names: Sequence[str]) -> list[State]:
    return [state_of(tables, b, cube_names) for b in range(tables.batch)]


def all_atoms(cube_names: Sequence[str]) -> list[Atom]:
    """Every ground atom over these cubes (the closed-world universe)."""
    out: list[Atom] = []
    for c in cube_names:
        out += [("is_interactable", (c,)), ("is_grasped", (c,)), ("is_reachable", (c,))]
        out.append(("is_on_table", (c, TABLE)))
    for a in cube_names:
        for b in cube_names:
            if a != b:
                out += [("is_above", (a, b)), ("is_in_touch", (a, b))]
    out.append(("is_gripper_empty", (GRIPPER,)))
    return out
