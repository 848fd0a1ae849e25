"""What the monitor sees: symbolic states of every world from one predicate launch, the
checks of literals on them, and what a noisy observation got wrong."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, fields, replace

import numpy as np

from batchlfd.learn.symbolic import GroundLiteral, failed
from batchlfd.symbols import State, atom_text, state_of


def literal_failure(lit: GroundLiteral) -> str:
    pred, args = lit.atom
    return f"{pred}({', '.join(args)}) expected {'true' if lit.value else 'false'}"


def check_result(lits: list[GroundLiteral], state: State) -> tuple[bool, list[str]]:
    """(every literal holds, the texts of those that do not) on an observed state."""
    bad = failed(lits, state)
    return not bad, [literal_failure(b) for b in bad]


def state_difference(seen: State, true: State) -> list[str]:
    """What an observation got wrong: ``+atom`` seen but not true, ``-atom`` true but not seen."""
    return [f"+{atom_text(a)}" for a in sorted(seen - true)] + [
        f"-{atom_text(a)}" for a in sorted(true - seen)
    ]


class Observer:
    """Observed symbolic states of worlds, from one predicate launch a call; identical
    predicate rows share one State object (so grouping by state is cheap).

    Asked for a few worlds (`which`), it evaluates only those: their poses are gathered
    into a batch padded to a power of two (at least `MIN_BATCH`), each size with an
    evaluator of its own so that its buffers and recorded launches are kept. A world's
    predicates depend on its own poses alone, so the states are those of evaluating every
    world."""

    MIN_BATCH = 64

    def __init__(self, evaluator, cube_names: Sequence[str]) -> None:
        self.evaluator = evaluator
        self.cube_names = tuple(cube_names)
        self._memo: dict[bytes, State] = {}
        self._sized: dict[int, object] = {}

    def _evaluator_for(self, batch: int):
        ev = self._sized.get(batch)
        if ev is None:
            ev = self._sized[batch] = self.evaluator.sibling()
        return ev

    def states(self, obs, which: Sequence[int] | None = None) -> list[State | None]:
        """One State per world; with `which` (indices), only those worlds are evaluated and
        the others are None."""
        held_all = np.asarray(obs.held)
        w = len(held_all)
        rows = np.arange(w) if which is None else np.asarray(which, dtype=np.int64)
        out: list[State | None] = [None] * w
        if len(rows) == 0:
            return out
        size = max(self.MIN_BATCH, 1 << int(len(rows) - 1).bit_length())
        if which is None or size >= w:  # every world, in place
            pick, ev, sel = slice(None), self.evaluator, rows
        else:  # the due worlds, padded with copies of the first
            pick = np.full(size, rows[0], np.int64)
            pick[: len(rows)] = rows
            ev, sel = self._evaluator_for(size), np.arange(len(rows))
        held = np.asarray(held_all[pick])
        t = ev.evaluate(
            np.asarray(obs.cube_pos_m)[pick],
            np.asarray(obs.cube_quat_xyzw)[pick],
            np.asarray(obs.hand_pos_m)[pick],
            np.asarray(obs.hand_closed)[pick].astype(np.int32),
            np.where(held >= 0, held, -1).astype(np.int32),
        )
        b = t.batch
        table = np.concatenate(
            [
                t.interactable,
                t.grasped,
                t.reachable,
                t.on_table,
                t.above.reshape(b, -1),
                t.in_touch.reshape(b, -1),
                t.gripper_empty[:, None],
            ],
            axis=1,
        )
        packed = np.packbits(table[sel], axis=1)  # row i: world rows[i]
        for i, world in enumerate(rows):
            key = packed[i].tobytes()
            st = self._memo.get(key)
            if st is None:
                st = state_of(t, int(sel[i]), self.cube_names)
                self._memo[key] = st
            out[int(world)] = st
        return out


@dataclass
class View:
    """One observation of every world: the true one, what the monitor sees (noisy), the
    monitor's symbolic states and the true symbolic states (both built only for the worlds
    that need one; the same list when the observation is noise-free)."""

    true: object
    seen: object
    states: list
    true_states: list


def merge_views(view: View, new: View, rows: np.ndarray) -> View:
    """`view` with the worlds `rows` (indices) taken from `new`, a later observation."""

    def merged(old, fresh):
        if old is fresh:
            return old
        out = {}
        for f in fields(old):
            a, b = getattr(old, f.name), getattr(fresh, f.name)
            if isinstance(a, np.ndarray) and a.ndim and len(a) == len(view.states):
                a = a.copy()
                a[rows] = b[rows]
            out[f.name] = a
        return replace(old, **out)

    true = merged(view.true, new.true)
    seen = true if new.seen is new.true else merged(view.seen, new.seen)
    states, true_states = list(view.states), list(view.true_states)
    for w in rows:
        states[w], true_states[w] = new.states[w], new.true_states[w]
    return View(true, seen, states, states if seen is true else true_states)
