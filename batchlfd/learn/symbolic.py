"""Learned actions applied to symbolic states (closed world): the monitor's checks.

Semantics: an action is applicable when every positive precondition atom is in the state
and no negative one is; applying it removes the atoms of negative effects, then adds those
of positive effects (deletes before adds, as in PDDL).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

from batchlfd.learn.learning import ActionSchema, Literal
from batchlfd.symbols import Atom, State


@dataclass(frozen=True)
class GroundLiteral:
    atom: Atom
    value: bool

    def holds(self, state: State) -> bool:
        return (self.atom in state) == self.value

    def text(self) -> str:
        pred, args = self.atom
        return f"{'' if self.value else 'not '}{pred}({', '.join(args)})"


def bind(schema: ActionSchema, args: Sequence[str]) -> dict[str, str]:
    if len(args) != len(schema.parameters):
        raise ValueError(f"{schema.name} takes {len(schema.parameters)} arguments, got {len(args)}")
    return {p: a for (p, _t), a in zip(schema.parameters, args, strict=True)}


def ground(lits: Iterable[Literal], binding: dict[str, str]) -> list[GroundLiteral]:
    return [GroundLiteral((p, tuple(binding.get(a, a) for a in args)), v) for p, args, v in lits]


def preconditions(schema: ActionSchema, args: Sequence[str]) -> list[GroundLiteral]:
    return ground(sorted(schema.preconditions), bind(schema, args))


def effects(schema: ActionSchema, args: Sequence[str]) -> list[GroundLiteral]:
    return ground(sorted(schema.effects), bind(schema, args))


def failed(lits: Iterable[GroundLiteral], state: State) -> list[GroundLiteral]:
    """The literals that do not hold in ``state`` (empty: all hold)."""
    return [lit for lit in lits if not lit.holds(state)]


def apply(schema: ActionSchema, args: Sequence[str], state: State) -> State:
    effs = effects(schema, args)
    out = set(state)
    out.difference_update(e.atom for e in effs if not e.value)
    out.update(e.atom for e in effs if e.value)
    return frozenset(out)


def applicable(schema: ActionSchema, args: Sequence[str], state: State) -> bool:
    return not failed(preconditions(schema, args), state)
