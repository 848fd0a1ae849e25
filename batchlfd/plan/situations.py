"""Where does the robot get stuck? Dead-end situations, and scenes that show them.

A situation is an observed state from which the learned actions reach no plan to a goal
the robot was after. They come from a statistics results file (its ``unsolvable`` stops:
the state of the last replan, or the start when the first plan already failed; identical
states of one goal are one situation, counted) and from a scenario (a goal that does not
plan from its start).

To practise in a situation it must be set up: the start arrangement it came from, or an
arrangement realised from the observed state alone (:func:`realise`: towers from the
support relations, towers whose cubes touch side by side placed against each other), kept
only when the predicates find the state it was made from. A state with a cube in the hand or
resting on nothing has no arrangement; where the results kept the true poses of the stop
(``poses``), the scene is those poses (a cube wedged or leaning stays so); a cube that was
in the gripper stands upright on what it was held over (:func:`held_set_down`), and practice
takes it there before the trials (:mod:`batchlfd.execute.practice`).

A request for a demonstration (:mod:`batchlfd.plan.requests`) starts from the same scene:
the arrangement, or the observed poses written as cubes given by their poses
(:func:`observed_scene`), unless a cube is held or out of the robot's reach.
"""

from __future__ import annotations

import itertools
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from batchlfd.errors import ScenarioError
from batchlfd.scene import BESIDE_SIDES, TABLE, Arrangement, Scenario
from batchlfd.symbols import Atom, State, dead_end_situations

# Free table spots for the realised towers of a scene (robot side frame, m), away from
# the arm's carry spot; a group of towers against each other grows from one spot.
SPOT_X_M = (0.35, 0.55, 0.7)
SPOT_Y_M = (-0.3, -0.1, 0.1, 0.3)


@dataclass(frozen=True)
class Situation:
    """A dead end: observed ``state`` from which goal ``goal_name`` (``goal`` its atoms) did
    not plan; ``kinds`` and ``texts`` what :func:`batchlfd.symbols.dead_end_situations` sees
    in it; ``seen`` how many stops showed it, ``where`` which (``results goal3
    error-handling rollouts 4, 17`` or ``scenario start``); ``arrangement`` a scene that
    shows it (robot side), or None; ``poses`` the true cube poses of the first stop that
    showed it ((n, 3) m and (n, 4) x, y, z, w, robot side, in the scenario's cube order), or
    None, and ``held`` the cube then in the gripper."""

    name: str
    goal_name: str
    goal: frozenset[Atom]
    state: State
    kinds: tuple[str, ...]
    texts: tuple[str, ...]
    seen: int
    where: str
    arrangement: Arrangement | None = None
    poses: tuple[np.ndarray, np.ndarray] | None = None
    held: str | None = None

    def request_start(self, scenario: Scenario) -> Arrangement | None:
        """The start of a request for a demonstration from this dead end: its arrangement,
        or else the stop's observed poses (:func:`observed_scene`) where no cube was held
        and none is out of reach (a person's demonstration there would teach the robot a
        reach it does not have); None when neither shows it."""
        if self.arrangement is not None:
            return self.arrangement
        if self.poses is None or self.held_cube() is not None or "out of reach" in self.kinds:
            return None
        return observed_scene(self.poses[0], self.poses[1], scenario)

    def held_cube(self) -> str | None:
        """The cube in the gripper at the dead end: the stop's, or the observed state's."""
        if self.held is not None:
            return self.held
        return next((a[1][0] for a in sorted(self.state) if a[0] == "is_grasped"), None)

    def scene(self, scenario: Scenario) -> tuple[np.ndarray, np.ndarray, bool] | None:
        """Cube positions and orientations to practise in, and whether they were observed
        (not arranged); None when no scene shows the situation (module docstring). A cube
        held at the dead end stands, upright, on the cube it was held over (or on the table
        below it): practice takes it from there (:func:`held_set_down`)."""
        names = scenario.cube_names
        if self.arrangement is not None:
            return self.arrangement.positions(names), self.arrangement.quats(names), False
        if self.poses is None:
            return None
        held = self.held_cube()
        if held is None:
            return self.poses[0], self.poses[1], True
        down = held_set_down(self.poses[0], self.poses[1], scenario, held, self.state)
        return None if down is None else (*down, True)

_ATOM = re.compile(r"^([a-z_]+)\(([^()]*)\)$")


def parse_atom(text: str) -> Atom:
    """``is_above(blue, red)`` -> ``("is_above", ("blue", "red"))``."""
    m = _ATOM.match(text.strip())
    if m is None:
        raise ValueError(f"not an atom: {text!r}")
    args = tuple(a.strip() for a in m.group(2).split(",")) if m.group(2).strip() else ()
    return m.group(1), args


def from_results(
    results: dict, scenario: Scenario, goal_atoms: Callable[[str], frozenset[Atom]],
    start_state: Callable[[str], State], source: str = "results",
) -> list[Situation]:  # fmt: skip
    """The unsolvable stops of a results file (``stats --out``), one situation per distinct
    (goal, observed state), most often seen first. `goal_atoms(goal)` and
    `start_state(goal)` give a goal's atoms and the robot's start state; `source` names the
    file in errors."""
    found: dict[tuple[str, State], list[str]] = {}
    stops: dict[tuple[str, State], dict] = {}
    for goal, modes in results.get("goals", {}).items():
        if goal not in scenario.goals:
            raise ScenarioError(f"{source}: goal {goal!r} is not a goal of scenario "
                                f"{scenario.name} (known: {', '.join(scenario.goals)})")  # fmt: skip
        for mode, m in modes.items():
            for w in m.get("per_world", []):
                if w.get("outcome") != "unsolvable":
                    continue
                state = _last_planned_state(w.get("events", []))
                if state is None:
                    state = start_state(goal)
                found.setdefault((goal, state), []).append(f"{mode} {w.get('world')}")
                stop = next((e for e in reversed(w.get("events", [])) if e.get("kind") == "stop"), {})
                if "poses" in stop:
                    stops.setdefault((goal, state), stop)
    out = []
    ranked = sorted(found.items(), key=lambda kv: (-len(kv[1]), kv[0][0], sorted(kv[0][1])))
    for k, ((goal, state), where) in enumerate(ranked, 1):
        seen = dead_end_situations(state, scenario.cube_names)
        shown = ", ".join(where[:4]) + (f" and {len(where) - 4} more" if len(where) > 4 else "")
        out.append(Situation(
            name=f"dead-end-{k}", goal_name=goal, goal=goal_atoms(goal), state=state,
            kinds=tuple(sorted({kind for kind, _ in seen})), texts=tuple(t for _, t in seen),
            seen=len(where), where=f"results {goal}: rollouts {shown}",
            arrangement=realise(state, scenario),
            **_stop_poses(stops.get((goal, state)), scenario, f"{source}: goals.{goal}"),
        ))  # fmt: skip
    return out


def _stop_poses(stop: dict | None, scenario: Scenario, where: str) -> dict:
    """A stop event's ``poses`` and ``held`` as Situation fields ({} without a stop);
    ScenarioError, naming `where`, where they name other cubes than the scenario's
    (load_results has checked each pose's seven numbers)."""
    if not stop:
        return {}
    names = scenario.cube_names
    poses = stop["poses"]
    if set(poses) != set(names):
        raise ScenarioError(f"{where}: a stop's poses name {sorted(poses)}, not the cubes of "
                            f"scenario {scenario.name} ({', '.join(names)})")  # fmt: skip
    arr = np.array([poses[c] for c in names], dtype=np.float64)
    held = stop.get("held")
    if held is not None and held not in names:
        raise ScenarioError(f"{where}: a stop holds {held!r}, not a cube of scenario {scenario.name}")
    return {"poses": (arr[:, :3], arr[:, 3:]), "held": held}


def _last_planned_state(events: Sequence[dict]) -> State | None:
    """The observed state of the last replan (``plan`` events with ``state``)."""
    for ev in reversed(events):
        if ev.get("kind") == "plan" and isinstance(ev.get("state"), list):
            try:
                return frozenset(parse_atom(t) for t in ev["state"])
            except (ValueError, TypeError):
                return None
    return None


def towers_of(state: State, cubes: Sequence[str]) -> list[list[str]] | None:
    """Towers bottom-up from the support relations (a cube rests on the table, or on the
    one cube it is above and touches); None when a cube is held, rests on nothing, or two
    rest on one."""
    on: dict[str, str] = {}
    for c in cubes:
        if ("is_grasped", (c,)) in state:
            return None
        under = [d for d in cubes if d != c and ("is_above", (c, d)) in state
                 and ("is_in_touch", (c, d)) in state]  # fmt: skip
        if ("is_on_table", (c, TABLE)) in state and not under:
            on[c] = TABLE
        elif len(under) == 1 and ("is_on_table", (c, TABLE)) not in state:
            on[c] = under[0]
        else:
            return None
    if len({v for v in on.values() if v != TABLE}) != sum(v != TABLE for v in on.values()):
        return None
    towers = []
    for base in (c for c in cubes if on[c] == TABLE):
        tower = [base]
        while (top := next((c for c in cubes if on[c] == tower[-1]), None)) is not None:
            tower.append(top)
        towers.append(tower)
    if sum(map(len, towers)) != len(cubes):
        return None  # a support cycle
    return towers


def realise(state: State, scenario: Scenario) -> Arrangement | None:
    """An arrangement (robot side) whose predicates give `state`, or None (module docstring).
    Towers touching side by side are placed against each other, each group of them from a
    free spot; other towers stand apart."""
    from batchlfd.plan.problem import arrangement_state
    from batchlfd.scenario import TomlReader, parse_arrangement

    cubes = scenario.cube_names
    towers = towers_of(state, cubes)
    if towers is None:
        return None
    tower_of = {c: k for k, t in enumerate(towers) for c in t}
    touching: dict[int, set[int]] = {k: set() for k in range(len(towers))}
    for a in cubes:
        for b in cubes:
            if tower_of[a] != tower_of[b] and ("is_in_touch", (a, b)) in state:
                touching[tower_of[a]].add(tower_of[b])
    spots = [(x, y) for x in SPOT_X_M for y in SPOT_Y_M]
    spec: dict[str, dict] = {}
    placed: set[int] = set()
    for k in range(len(towers)):
        if k in placed:
            continue
        if not spots:
            return None
        x, y = spots.pop(0)
        spec[towers[k][0]] = {"on": TABLE, "xy_m": [x, y]}
        placed.add(k)
        queue = [k]
        while queue:  # the towers against this group, each on a free side of one in it
            j = queue.pop(0)
            sides = iter(BESIDE_SIDES)
            for n in sorted(touching[j] - placed):
                side = next(sides, None)
                if side is None:
                    return None
                spec[towers[n][0]] = {"on": TABLE, "beside": towers[j][0], "side": side}
                placed.add(n)
                queue.append(n)
    for t in towers:
        for below, above in itertools.pairwise(t):
            spec[above] = {"on": below}
    try:
        arr = parse_arrangement(spec, "scene", {c.name: c.edge_m for c in scenario.cubes},
                                scenario.sides["robot"], TomlReader("realised scene"))  # fmt: skip
    except ScenarioError:
        return None
    if arrangement_state(scenario, arr, "robot") != state:
        return None
    return arr


# A cube whose lowest corner is this close to a cube's top face, its centre over that face,
# is lifted from that cube; otherwise from the table.
LIFTED_FROM_M = 0.005


def held_set_down(
    pos_m: np.ndarray, quat_xyzw: np.ndarray, scenario: Scenario, held: str, state: State
) -> tuple[np.ndarray, np.ndarray] | None:
    """The observed poses with the held cube stood upright (its turn about z kept) on the
    highest cube the state sees it above, centred, or on the table below it; None where that
    cube is tilted or the held one would overlap another cube there."""
    from batchlfd.reference import aabb_half_extent
    from batchlfd.scene import boxes_overlap, is_tilted, upright

    names, edges = scenario.cube_names, scenario.edges_m
    h = names.index(held)
    half_z = aabb_half_extent(np.asarray(quat_xyzw, np.float32), (edges / 2).astype(np.float32))[:, 2]
    under = [names.index(d) for d in names if ("is_above", (held, d)) in state]
    pos, quat = np.array(pos_m, np.float64), np.array(quat_xyzw, np.float64)
    quat[h] = upright(quat[h])
    if under:
        b = max(under, key=lambda j: pos[j][2] + half_z[j])
        if is_tilted(quat[b]):
            return None  # it would stand on an edge, and fall
        pos[h] = [pos[b][0], pos[b][1], pos[b][2] + half_z[b] + edges[h] / 2]
    else:
        pos[h][2] = edges[h] / 2
    shrink = 0.001  # contact, not overlap
    if any(j != h and boxes_overlap(pos[h], quat[h], edges[h] / 2 - shrink, pos[j], quat[j], edges[j] / 2 - shrink)
           for j in range(len(names))):  # fmt: skip
        return None
    return pos, quat


def observed_scene(pos_m: np.ndarray, quat_xyzw: np.ndarray, scenario: Scenario) -> Arrangement | None:
    """The observed poses (robot side, the scenario's cube order) as an arrangement of
    cubes given by their poses, each ``on`` what a person would lift it from; None where
    they are not a scene a scenario accepts on both sides (a cube outside a side's area,
    cubes sunk into each other)."""
    from batchlfd.reference import aabb_half_extent
    from batchlfd.scenario import TomlReader, parse_arrangement
    from batchlfd.scene import lowest_z

    names, edges = scenario.cube_names, scenario.edges_m
    half_z = aabb_half_extent(np.asarray(quat_xyzw, np.float32), (edges / 2).astype(np.float32))
    spec: dict[str, dict] = {}
    for i, c in enumerate(names):
        low = lowest_z(pos_m[i], quat_xyzw[i], edges[i] / 2)
        on = TABLE
        for j, d in enumerate(names):
            top = pos_m[j][2] + half_z[j][2]
            over = all(abs(pos_m[i][k] - pos_m[j][k]) <= half_z[j][k] for k in range(2))
            if j != i and over and abs(low - top) <= LIFTED_FROM_M:
                on = d
        spec[c] = {"on": on, "pos_m": [float(v) for v in pos_m[i]],
                   "quat_xyzw": [float(v) for v in quat_xyzw[i]]}  # fmt: skip
    edge_of = {c.name: c.edge_m for c in scenario.cubes}
    try:
        parse_arrangement(spec, "scene", edge_of, scenario.sides["human"], TomlReader("observed scene"))
        return parse_arrangement(spec, "scene", edge_of, scenario.sides["robot"], TomlReader("observed scene"))
    except ScenarioError:
        return None


def from_scenario(
    scenario: Scenario,
    unsolvable: Callable[[State, frozenset[Atom]], bool],
    goal_atoms: Callable[[str], frozenset[Atom]],
    start_state: Callable[[str], State],
) -> list[Situation]:
    """The scenario's goals that do not plan from their start (`unsolvable(state, goal)`)."""
    out = []
    for goal in scenario.goals:
        state, atoms = start_state(goal), goal_atoms(goal)
        if not unsolvable(state, atoms):
            continue
        seen = dead_end_situations(state, scenario.cube_names)
        out.append(Situation(
            name=f"start-{goal}", goal_name=goal, goal=atoms, state=state,
            kinds=tuple(sorted({kind for kind, _ in seen})), texts=tuple(t for _, t in seen),
            seen=1, where=f"scenario {scenario.name}: the start of {goal}",
            arrangement=scenario.for_goal(goal).robot_start,
        ))  # fmt: skip
    return out
