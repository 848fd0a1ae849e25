"""What a learned action is: a lifted schema, the episodes behind it and where each literal
comes from. Plain frozen dataclasses, no learning rule here (that is
:mod:`batchlfd.learn.learning` and :mod:`batchlfd.learn.merge`).
"""

from __future__ import annotations

import itertools
from collections.abc import Iterable
from dataclasses import dataclass

Literal = tuple[str, tuple[str, ...], bool]  # (predicate, args, value)

# Lifted parameters in role order: the moved cube, the other cube of Table 2 (Stack, Unstack),
# then the cubes the moved cube left or reached contact with (default mode).
PARAMS = ("?x", "?y", "?z")

# Where an episode comes from: a person's demonstration, or the robot's own trial in the
# batch simulator (`batchlfd refine`).
ORIGINS = ("demonstration", "practice")


@dataclass(frozen=True)
class SourceEpisode:
    """One episode an action was learned from: a demonstration's episode (frames) or a
    practice trial (``origin`` ``practice``, ``demo`` the situation it was tried in)."""

    demo: str
    index: int
    skill: str
    start_frame: int
    end_frame: int
    objects: tuple[str, ...]
    origin: str = "demonstration"


@dataclass(frozen=True)
class LiteralSupport:
    """How many of an action's episodes showed one of its literals, by origin."""

    kind: str  # "precondition" or "effect"
    literal: Literal
    demonstration: int
    practice: int

    @property
    def origin(self) -> str:
        """``demonstration``, ``practice`` or ``demonstration+practice``."""
        parts = [o for o, n in zip(ORIGINS, (self.demonstration, self.practice), strict=True) if n]
        return "+".join(parts) or "none"


@dataclass(frozen=True)
class ActionSchema:
    """A lifted action: typed parameters, literals over parameters and constants.

    ``support`` counts its episodes; ``literal_support`` (empty for an action read from
    PDDL) says for each literal how many of them, by origin, showed it."""

    name: str
    skill: str
    parameters: tuple[tuple[str, str], ...]
    preconditions: frozenset[Literal]
    effects: frozenset[Literal]
    support: int
    sources: tuple[SourceEpisode, ...]
    literal_support: tuple[LiteralSupport, ...] = ()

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

    def support_by_origin(self) -> dict[str, int]:
        """Episodes by origin (``demonstration``, ``practice``)."""
        out = dict.fromkeys(ORIGINS, 0)
        for src in self.sources:
            out[src.origin] = out.get(src.origin, 0) + 1
        return out
