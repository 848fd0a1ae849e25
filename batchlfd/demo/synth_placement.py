"""Where the synthetic person puts a cube.

* :func:`free_spot`: a table spot for a cube put aside, in the human side's area, within the
  robot's reach (30-78 cm from its base), ``FREE_SPOT_GAP_M`` from every tower and, where
  possible, from the goal spots still to be filled; a person puts a cube aside near where it
  was but clearly apart (15-19 cm away).
* :func:`put_down_pose`: where the cube is let go over its target (a table spot or the top of
  a tower): ``PLACE_ERR_M`` off in xy, and ``PLACE_ERR_RAD`` off the quarter turn of the
  target's yaw nearest the cube's own, so that the wrist turns little.

Lengths in metres, angles in radians, in the human side frame.
"""

from __future__ import annotations

import math

import numpy as np

from batchlfd.demo.synth_motion import Recorder
from batchlfd.errors import ScenarioError
from batchlfd.scene import TABLE, Arrangement, Scenario

SIDE = "human"  # the side of the table the person works on
FREE_SPOT_GAP_M = 0.12  # a free table spot is this far from every other tower
PLACE_ERR_M = (0.002, 0.005)  # placement error in xy
PLACE_ERR_RAD = (math.radians(1.0), math.radians(3.0))


def free_spot(
    scenario: Scenario,
    near_xy,
    others: list,
    pending: list,
    rng: np.random.Generator,
) -> tuple[float, float]:
    """A table spot in the human area, >= 12 cm from every tower, near ``near_xy``.

    ``others`` are the xy of the other towers, ``pending`` the goal xy to keep free where
    possible.
    """
    xmin, xmax, ymin, ymax = scenario.sides[SIDE].area_m
    margin = max(c.edge_m for c in scenario.cubes) * 0.75 + 0.02
    xs = np.arange(xmin + margin, xmax - margin + 1e-9, 0.01)
    ys = np.arange(ymin + margin, ymax - margin + 1e-9, 0.01)
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    cand = np.stack([gx.ravel(), gy.ravel()], axis=1)
    reach = np.hypot(*(cand - np.asarray(scenario.robot.base_m[:2])).T)
    ok = (reach >= 0.3) & (reach <= 0.78)
    for o in others:
        ok &= np.hypot(*(cand - np.asarray(o)).T) >= FREE_SPOT_GAP_M
    hard = ok.copy()
    for p in pending:
        ok &= np.hypot(*(cand - np.asarray(p)).T) >= FREE_SPOT_GAP_M
    if not ok.any():
        ok = hard
    if not ok.any():
        raise ScenarioError(
            f"{scenario.source or scenario.name}: no free table spot left on the human side"
        )
    # A person puts a cube aside near where it was, but clearly apart (15-19 cm), so that
    # it is well clear of its old tower on the way.
    d = np.hypot(*(cand - np.asarray(near_xy)).T)
    score = np.abs(d - 0.17) + rng.uniform(0.0, 0.03, len(cand))
    score[~ok] = np.inf
    x, y = cand[int(np.argmin(score))]
    return (round(float(x), 4), round(float(y), 4))


def nearest_quarter(angle: float, to: float) -> float:
    """`angle` turned by the whole number of quarter turns that brings it nearest `to` [rad]."""
    return angle + round((to - angle) / (math.pi / 2)) * (math.pi / 2)


def put_down_pose(
    rec: Recorder,
    goal: Arrangement,
    cube: str,
    dst: str,
    dst_xy: tuple[float, float] | None,
) -> tuple[np.ndarray, float, float]:
    """Where ``cube`` is put down on ``dst`` (a cube, or the table at ``dst_xy``): the cube's
    centre xy (2,), the height of its support's top and the cube's yaw when let go.

    A cube put on the table takes the yaw its goal gives it at that spot (else 0); one put
    on a cube takes that cube's yaw. A cube put against another (its goal's ``beside``, at
    ``dst_xy``) is let go with its face 0.2-0.8 mm from that cube's, aligned with it, at most
    1 mm off along the face and 0.5 degrees turned: a person pushes it against the other.
    """
    rng = rec.rng
    i = rec.idx[cube]
    against = next((p.beside for p in goal.placements if p.cube == cube and p.beside), None)
    if dst == TABLE and against is not None:
        j = rec.idx[against]
        out = np.asarray(dst_xy, float) - rec.pos[j, :2]
        dist = float(np.linalg.norm(out))
        touching = rec.half[i] + rec.half[j]  # centre to centre, faces touching
        if dist < 1.5 * touching:  # the spot against it, not one aside
            # The face of the other cube that looks that way (it may stand turned).
            face = nearest_quarter(float(rec.yaw[j]), math.atan2(out[1], out[0]))
            out = np.array([math.cos(face), math.sin(face)])
            gap = rng.uniform(0.0002, 0.0008)
            along = np.array([-out[1], out[0]]) * rng.uniform(-0.001, 0.001)
            xy = rec.pos[j, :2] + out * (touching + gap) + along
            return xy, 0.0, float(rec.yaw[j]) + rng.uniform(-1.0, 1.0) * math.radians(0.5)
    err_r = rng.uniform(*PLACE_ERR_M)
    err_a = rng.uniform(0.0, 2 * math.pi)
    err = err_r * np.array([math.cos(err_a), math.sin(err_a)])
    yaw_err = rng.uniform(*PLACE_ERR_RAD) * rng.choice([-1.0, 1.0])
    if dst == TABLE:
        xy = np.asarray(dst_xy, float) + err
        dst_top = 0.0
        base_yaw = 0.0
        for p in goal.placements:
            if (
                p.cube == cube
                and p.on == TABLE
                and p.xy_m is not None
                and math.dist(p.xy_m, dst_xy) < 1e-6  # type: ignore[arg-type]
            ):
                base_yaw = p.yaw_rad
    else:
        j = rec.idx[dst]
        xy = rec.pos[j, :2] + err
        dst_top = rec.top(j)
        base_yaw = float(rec.yaw[j])
    # Nearest multiple of 90 deg to the cube's yaw, so the wrist turns little.
    base_yaw = nearest_quarter(base_yaw, float(rec.yaw[i]))
    return xy, dst_top, base_yaw + yaw_err
