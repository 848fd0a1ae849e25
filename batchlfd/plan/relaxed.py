"""A quick proof that no plan exists: the goal is out of reach of a relaxation of the problem.

The relaxation lets an action add its atoms without deleting any, and takes an action's
negative precondition as possible unless its atom holds at the start and no action that can
fire ever deletes it. Whatever a plan makes true, the relaxation reaches too (it reaches
more): every action of a plan has its positive preconditions among the atoms reached, and
each of its negative ones was false from the start or deleted by an earlier action of the
plan. So when the relaxation's fixpoint from the initial state misses a goal atom, no plan
exists. A cube out of the robot's reach (every action that moves it needs ``is_reachable``),
or one resting on nothing (every action that takes it needs it on the table or on a cube),
is found unsolvable in about a millisecond, where a complete search visits every state it
can reach first. The converse does not hold: a relaxed goal can still be unsolvable, and
then the planner decides.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence

from unified_planning.model import Problem

from batchlfd.symbols import Atom, State


class RelaxedReach:
    """The learned domain's actions grounded over `cube_names` (a cube parameter over every
    cube, another over the domain's objects of its type; a repeat is allowed unless its
    preconditions contradict each other), as (positive preconditions, negative
    preconditions, adds, deletes)."""

    def __init__(self, domain: Problem, cube_names: Sequence[str]) -> None:
        self.ground: list[tuple[frozenset[Atom], ...]] = []
        for action in domain.actions:
            params = [p.name for p in action.parameters]
            choices = [
                list(cube_names) if p.type.name == "cube" else [str(o) for o in domain.objects(p.type)]
                for p in action.parameters
            ]  # fmt: skip
            literals = _literals(action.preconditions)
            needs = [_atom(c) for c in literals if c.is_fluent_exp()]
            needs_not = [_atom(c.arg(0)) for c in literals if c.is_not()]
            adds = [_atom(e.fluent) for e in action.effects if e.value.is_true()]
            dels = [_atom(e.fluent) for e in action.effects if e.value.is_false()]
            for values in itertools.product(*choices):
                bind = dict(zip(params, values, strict=True))
                g = tuple(frozenset(_bound(a, bind) for a in group) for group in (needs, needs_not, adds, dels))
                if not g[0] & g[1]:  # (a repeat that asks an atom both to hold and not: never fires)
                    self.ground.append(g)

    def reaches(self, init: State, goal: frozenset[Atom]) -> bool:
        """Whether the relaxation reaches every atom of `goal` from `init` (False: no plan)."""
        reached = set(init)
        kept = set(init)  # atoms of the start no action fired so far deletes
        left = list(self.ground)
        while not goal <= reached:
            fire = [g for g in left if g[0] <= reached and not g[1] & kept]
            if not fire:
                return False
            left = [g for g in left if not (g[0] <= reached and not g[1] & kept)]
            for _, _, adds, dels in fire:
                reached |= adds
                kept -= dels
        return True


def _literals(conditions) -> list:
    """The atoms and negated atoms of a conjunction of conditions (a domain read from PDDL
    keeps an action's preconditions as one ``and``); any other condition is left out, which
    only loosens the relaxation."""
    out = []
    for c in conditions:
        if c.is_and():
            out += _literals(c.args)
        elif c.is_fluent_exp() or (c.is_not() and c.arg(0).is_fluent_exp()):
            out.append(c)
    return out


def _atom(fnode) -> tuple[str, tuple]:
    """A fluent expression as (name, args): a parameter's name, or a constant object's."""
    args = tuple(
        ("?", a.parameter().name) if a.is_parameter_exp() else str(a.object()) for a in fnode.args
    )
    return fnode.fluent().name, args


def _bound(atom: tuple[str, tuple], bind: dict) -> Atom:
    pred, args = atom
    return pred, tuple(bind[a[1]] if isinstance(a, tuple) else a for a in args)
