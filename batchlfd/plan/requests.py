"""Asking the human: the dead ends practice could not close, as a scenario file.

``requests.toml`` is a scenario like any other (:mod:`batchlfd.scenario` reads it): the
source scenario's table, robot, sides and cubes, and per request a start (``[starts.NAME]``,
the dead-end scene), a goal (``[goals.NAME]``, the goal the robot was after) and
``[requests.NAME]`` with a sentence saying what to show. ``batchlfd synth requests.toml
--goal NAME`` performs one as the simulated person; a recording of it, learned with the
other demonstrations, closes the situation.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence

from batchlfd.plan.situations import Situation
from batchlfd.scene import TABLE, Arrangement, Placement, Scenario


def show_sentence(s: Situation) -> str:
    """What to show, in one sentence."""
    seen = "; ".join(s.texts) if s.texts else "a state no demonstration showed"
    return (f"On its way to {s.goal_name} the robot found no plan here ({seen}): from this "
            f"scene, show how you would reach {s.goal_name}.")  # fmt: skip


def askable(scenario: Scenario, situations: Sequence[Situation]) -> list[Situation]:
    """The situations a person can be asked to show: those with a request start
    (:meth:`Situation.request_start`: no cube held, none out of reach, a scene that shows it)."""
    return [s for s in situations if s.request_start(scenario) is not None]


def requests_toml(scenario: Scenario, situations: Sequence[Situation]) -> str:
    """The requests scenario for `situations` (each :func:`askable`)."""
    lines = [
        "# Demonstrations the robot asks for (batchlfd refine): each request's start is a",
        "# scene where it found no plan, its goal what it was after. Perform one with",
        "# `batchlfd synth FILE --goal NAME`, or record it; then learn it with the others.",
        "",
        "[scenario]",
        f"name = {_s(scenario.name + '-requests')}",
        f"description = {_s('Demonstrations requested for ' + scenario.name)}",
        "",
        "[table]",
        f"size_m = {_v(scenario.table.size_m)}",
        f"height_m = {_n(scenario.table.height_m)}",
        "",
        "[robot]",
        f"model = {_s(scenario.robot.model)}",
        f"base_m = {_v(scenario.robot.base_m)}",
        f"reach_m = {_n(scenario.robot.reach_m)}",
    ]
    for side, f in scenario.sides.items():
        lines += ["", f"[sides.{side}]", f"origin_m = {_v(f.origin_m)}",
                  f"yaw_deg = {_n(math.degrees(f.yaw_rad))}", f"area_m = {_v(f.area_m)}"]  # fmt: skip
    for c in scenario.cubes:
        lines += ["", "[[cubes]]", f"name = {_s(c.name)}", f"edge_m = {_n(c.edge_m)}",
                  f"color = {_s(c.color)}"]  # fmt: skip
    lines += ["", *_arrangement("robot_start", scenario.robot_start)]
    lines += ["", *_arrangement("human_start", scenario.human_start)]
    for k, s in enumerate(situations, 1):
        name = f"request-{k}"
        start = s.request_start(scenario)
        if start is None:
            raise ValueError(f"{s.name}: no scene to ask for a demonstration from ({s.where})")
        lines += ["", f"# {s.name}: {s.where}"]
        lines += _arrangement(f"starts.{name}", start)
        lines += ["", *_arrangement(f"goals.{name}", scenario.goals[s.goal_name])]
        lines += ["", f"[requests.{name}]", f"start = {_s(name)}", f"show = {_s(show_sentence(s))}",
                  f"situation = {_s(', '.join(s.kinds) or 'none of these')}", f"seen = {s.seen}"]  # fmt: skip
    if scenario.perturbation_presets:
        lines += ["", "[perturbations]"]
        lines += [f"{_key(k)} = {_s(v)}" for k, v in scenario.perturbation_presets.items()]
    return "\n".join(lines) + "\n"


def _arrangement(table: str, arr: Arrangement) -> list[str]:
    return [f"[{table}]", *(f"{_key(p.cube)} = {_placement(p)}" for p in arr.placements)]


def _placement(p: Placement) -> str:
    if p.pose is not None:
        return (f"{{ on = {_s(p.on)}, pos_m = {_v(p.pose.position_m)}, "
                f"quat_xyzw = {_v(p.pose.quat_xyzw)} }}")  # fmt: skip
    if p.on != TABLE:
        return f"{{ on = {_s(p.on)} }}"
    if p.beside is not None:
        return f"{{ on = {_s(TABLE)}, beside = {_s(p.beside)}, side = {_s(p.side or '')} }}"
    x, y = p.xy_m  # type: ignore[misc]
    yaw = f", yaw_deg = {_n(math.degrees(p.yaw_rad))}" if p.yaw_rad else ""
    return f"{{ on = {_s(TABLE)}, xy_m = [{_n(x)}, {_n(y)}]{yaw} }}"


def _s(text: str) -> str:
    """A TOML basic string (JSON's escapes are TOML's)."""
    return json.dumps(text, ensure_ascii=False)


def _key(name: str) -> str:
    return name if name.replace("_", "").replace("-", "").isalnum() and name.isascii() else _s(name)


def _n(x: float) -> str:
    return repr(round(float(x), 6))


def _v(xs) -> str:
    return "[" + ", ".join(_n(x) for x in xs) + "]"
