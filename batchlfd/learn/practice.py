"""What do the robot's own trials teach? Practice transitions as Algorithm 1 episodes.

In a dead end (no plan from an observed state) the robot tries the learned skills whose
preconditions nearly hold: it plans with the *relaxed* actions (:func:`relaxed`) and
executes that plan in simulation (:mod:`batchlfd.execute.practice`). Each executed action is
a :class:`Trial`: the state before and after, and whether it succeeded physically
(:func:`physical_failure`). A successful trial is an episode like a demonstrated one:
Algorithm 1 reads its effects from what changed and its preconditions from the initial values
over its active objects (:func:`trial_action`); a failed one teaches nothing.

Relaxation: a learned action's negative preconditions over two cubes (``not
is_in_touch(?x, ?y)``, ``not is_above(?y, ?x)``) are relations the demonstrations only
ever saw absent, so Algorithm 1 cannot tell whether the skill needs them absent. The
relaxed actions drop them; everything else (what is held, what rests where, what is
clear, what is in reach) stays, so a relaxed plan is made of the same skills on the same
kinds of objects, and the trials say what those skills really do there.

Where a cube rests on nothing (wedged between two cubes, leaning on one after a drop on a
tower's edge), no learned action applies to it: the demonstrations only ever picked a cube
from the table, so Algorithm 1 made ``is_on_table(?x)`` a precondition of Pick, and cannot
tell whether the skill needs the table under the cube. In such a scene practice also leaves
that open (``relaxed(..., support=True)`` drops the positive ``is_on_table`` preconditions):
the robot tries to pick the cube from where it lies, and its trials say whether it can. What
it learns there needs the trial's own evidence as any practised variant does, and the
blocksworld check of :func:`batchlfd.refine.refine` keeps it from applying where a cube
stands on another.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from batchlfd.demo.recognition import Episode, Skill
from batchlfd.learn.learning import GroundAction, algorithm1, lift
from batchlfd.learn.schema import ActionSchema
from batchlfd.scene import TABLE
from batchlfd.symbols import Atom, State

CUBE_PAIR_PREDICATES = ("is_in_touch", "is_above")


def relaxed(schemas: Sequence[ActionSchema], support: bool = False) -> list[ActionSchema]:
    """The actions with their negative preconditions over two cubes dropped, and with
    `support` their positive ``is_on_table`` ones too (module docstring): what practice
    plans with."""
    out = []
    for sc in schemas:
        pre = frozenset(
            lit for lit in sc.preconditions
            if not (lit[0] in CUBE_PAIR_PREDICATES and not lit[2])
            and not (support and lit[0] == "is_on_table" and lit[2])
        )  # fmt: skip
        out.append(replace(sc, preconditions=pre))
    return out


@dataclass(frozen=True)
class Trial:
    """One action the robot tried in practice: skill and cubes (``args``, the action's
    parameters in order), the observed states before and after, and whether it succeeded
    physically (``failure`` None) or why not."""

    situation: str
    index: int
    skill: str
    args: tuple[str, ...]
    before: State
    after: State
    failure: str | None

    @property
    def ok(self) -> bool:
        return self.failure is None

    def text(self) -> str:
        return f"{self.skill}({', '.join(self.args)})"


def roles(skill: str, args: Sequence[str]) -> tuple[tuple[tuple[str, str], ...], str]:
    """Table 2's active objects by role, and the surface the moved cube leaves or lands on."""
    if skill == "pick":
        return (("picked", args[0]),), TABLE
    if skill == "release":
        return (("released", args[0]),), TABLE
    if skill in ("stack", "unstack"):
        return (("in_hand", args[0]), ("under_hand", args[1])), args[1]
    raise ValueError(f"unknown skill {skill!r}")


def trial_action(trial: Trial, cube_names: Sequence[str], mode: str = "default") -> GroundAction:
    """Algorithm 1 on a successful trial: every cube interacts (the robot observes all of
    them), before and after are the observed states."""
    objects, support = roles(trial.skill, trial.args)
    skill = Skill[trial.skill.upper()]
    episode = Episode(skill, 0, 0, 0, objects, support, demo=f"practice:{trial.situation}",
                      index=trial.index)  # fmt: skip

    def before(atom: Atom) -> bool:
        return atom in trial.before

    def after(atom: Atom) -> bool:
        return atom in trial.after

    return algorithm1(episode, tuple(cube_names), before, after, mode)


def practice_episodes(
    trials: Sequence[Trial], cube_names: Sequence[str], mode: str = "default"
) -> list[ActionSchema]:
    """The lifted episodes (origin ``practice``) of the physically successful trials; a trial
    that failed physically teaches nothing."""
    return [lift(trial_action(t, cube_names, mode), origin="practice") for t in trials if t.ok]


def physical_failure(
    skill: str,
    moved: int,
    onto: int,
    status: str,
    pos_before: np.ndarray,
    pos_after: np.ndarray,
    held_after: int,
    edges_m: np.ndarray,
    moved_m: float,
) -> str | None:
    """Why a trial failed physically, or None: the skill did not end ``done``; the moved
    cube (index `moved`) is not where the skill puts it (held after Pick and Unstack; on the
    table after Release; on cube `onto`, within a third of an edge of its centre and resting
    on it, after Stack); or another cube ended farther than `moved_m` [m] from where it was.
    Geometry, not predicates: the trial's verdict does not lean on what it is to teach.
    Positions (n, 3) [m] in the robot's workspace frame."""
    if status != "done":
        return f"the skill ended {status}"
    p = pos_after[moved]
    half = edges_m[moved] / 2
    if skill in ("pick", "unstack"):
        if held_after != moved:
            return "the cube is not in the gripper"
    elif held_after == moved:
        return "the cube is still in the gripper"
    elif skill == "release":
        if abs(p[2] - half) > 0.25 * edges_m[moved]:
            return f"the cube did not come to rest on the table (z {p[2]:.3f} m)"
    elif skill == "stack":
        q = pos_after[onto]
        rest = q[2] + (edges_m[onto] + edges_m[moved]) / 2
        if np.linalg.norm(p[:2] - q[:2]) > edges_m[onto] / 3 or abs(p[2] - rest) > 0.25 * edges_m[moved]:
            return "the cube did not come to rest on the one below"
    others = [i for i in range(len(pos_after)) if i != moved]
    for i in others:
        d = float(np.linalg.norm(pos_after[i] - pos_before[i]))
        if d > moved_m:
            return f"cube {i} moved {d * 1000:.0f} mm"
    return None
