"""Which way the synthetic person's hand goes among the towers.

Each function returns the control point of a quadratic curve for :meth:`Recorder.move
<batchlfd.demo.synth_motion.Recorder.move>`, or a height or a duration for one:

* :func:`lift_curve` raises a curve until it passes ``PASS_OVER_M`` above every tower it
  crosses (the open hand, or the bottom of a carried cube);
* :func:`avoid_xy` bends a carry round the other towers so that the carried cube's centre
  keeps ``AVOID_XY_M`` from each in xy, and :func:`cruise_height` is the carry's height;
* :func:`careful_s` slows a short carry between towers close together, so that the cube is
  clear of both (above and touching nothing) for ``CLEAR_S``;
* :func:`plan_pass` picks the one open-hand transit that passes close to a cube not involved
  in the skill, and :func:`pass_by` bends that transit 6-10 cm past the cube.

Lengths in metres, times in seconds; points are (3,) arrays in the human side frame.
"""

from __future__ import annotations

import math

import numpy as np

from batchlfd.demo.synth_motion import (
    MOVE_S,
    REST_HAND_M,
    Recorder,
    bezier,
    control_through,
    seg_closest,
    smoothstep5,
)
from batchlfd.demo.synth_plan import Move
from batchlfd.errors import ScenarioError
from batchlfd.scene import TABLE

PASS_OVER_M = 0.04  # clearance above a tower the hand or a carried cube passes over
AVOID_XY_M = 0.085  # a carried cube keeps its centre this far (xy) from other towers
BYSTANDER_M = (0.062, 0.095)  # the open hand's closest approach to the bystander cube
CLEAR_S = 0.35  # a carried cube is clear of everything for at least this long


def lift_curve(rec: Recorder, a, b, below: float, exclude: set[int], control=None) -> np.ndarray:
    """A control point for a -> b that keeps PASS_OVER_M above every tower it crosses;
    ``below`` is how far the lowest point of what moves is under the hand."""
    c = (a + b) / 2.0 if control is None else np.array(control, float)
    s = np.linspace(0.0, 1.0, 81)
    for _ in range(40):
        path = bezier(a, c, b, s)
        deficit = 0.0
        for i in range(len(rec.names)):
            if i in exclude:
                continue
            dxy = np.hypot(*(path[:, :2] - rec.pos[i, :2]).T)
            near = dxy < rec.half[i] * 1.5 + 0.04
            if near.any():
                need = rec.top(i) + PASS_OVER_M - (path[near, 2] - below)
                w = 2 * s[near] * (1 - s[near])
                deficit = max(deficit, float(np.max(need / np.maximum(w, 0.05))))
        if deficit <= 0.0:
            return c
        c[2] += deficit + 0.005
    return c


# --- Carrying a cube -----------------------------------------------------------------------


def carry_obstacles(rec: Recorder, m: Move) -> list[int]:
    """Indices of the cubes a carry of ``m.cube`` goes round: all but its own and the source
    and target towers."""
    i = rec.idx[m.cube]
    src_tower = set()
    if m.src != TABLE:
        src_tower = {rec.idx[c] for c in rec.tower_of(m.src)}
    dst_tower = set() if m.dst == TABLE else {rec.idx[c] for c in rec.tower_of(m.dst)}
    return [j for j in range(len(rec.names)) if j != i and j not in src_tower | dst_tower]


def cruise_height(rec: Recorder, a_xy, b_xy, others: list[int], low_m: float) -> float:
    """The carried cube's bottom height on the way a_xy -> b_xy: at least ``low_m`` and
    PASS_OVER_M above every tower in ``others`` within 15 cm of the way."""
    cruise = low_m
    for j in others:
        d = np.linalg.norm(seg_closest(rec.pos[j, :2], a_xy, b_xy) - rec.pos[j, :2])
        if d < 0.15:
            cruise = max(cruise, rec.top(j) + PASS_OVER_M)
    return cruise


def careful_s(a, b, half_m: float) -> float:
    """How long a carry between towers close together takes at least, so that the cube
    (half edge ``half_m``) is clear of both (above and touching nothing) for CLEAR_S: over
    a short way a person moves slower."""
    length = float(np.linalg.norm(b[:2] - a[:2]))
    reach = 2 * half_m * 1.06 - 0.01 + 0.002  # footprints overlap within this
    if length <= 2 * reach:
        return MOVE_S[1] * 2
    s_a, s_b = reach / length, 1.0 - reach / length
    tau = np.linspace(0.0, 1.0, 2001)
    sm = smoothstep5(tau)
    t_a, t_b = np.interp(s_a, sm, tau), np.interp(s_b, sm, tau)
    return float(min(CLEAR_S / max(t_b - t_a, 1e-3), MOVE_S[1] * 2))


def avoid_xy(rec: Recorder, a, b, obstacles: list[np.ndarray]) -> np.ndarray:
    """A control point (same height) keeping the carried cube AVOID_XY_M from every
    obstacle in xy that it neither starts nor ends beside: straight if possible, else bent
    round the nearest one."""
    s = np.linspace(0.0, 1.0, 121)

    def clearance(c) -> float:
        path = bezier(a, c, b, s)[:, :2]
        if not obstacles:
            return math.inf
        return min(float(np.min(np.hypot(*(path - o[:2]).T))) for o in obstacles)

    # A tower the carry starts or ends beside (a cube taken from against another) cannot be
    # gone round; the cruise height passes over it.
    obstacles = [o for o in obstacles
                 if min(np.hypot(*(o[:2] - a[:2])), np.hypot(*(o[:2] - b[:2]))) >= AVOID_XY_M]  # fmt: skip
    c = (a + b) / 2.0
    if clearance(c) >= AVOID_XY_M:
        return c
    blocking = min(
        obstacles,
        key=lambda o: np.linalg.norm(seg_closest(o[:2], a[:2], b[:2]) - o[:2]),
    )
    q = blocking[:2]
    cp = seg_closest(q, a[:2], b[:2])
    d = b[:2] - a[:2]
    perp = np.array([-d[1], d[0]]) / max(np.linalg.norm(d), 1e-9)
    sides = [perp, -perp]
    if np.linalg.norm(cp - q) > 1e-6:
        u = (cp - q) / np.linalg.norm(cp - q)
        sides = [u, -u]
    for u in sides:
        for r in np.arange(0.10, 0.30, 0.01):
            via = np.array([*(q + u * r), (a[2] + b[2]) / 2])
            cand = control_through(a, via, b)
            if clearance(cand) >= AVOID_XY_M:
                return cand
    sc = rec.scenario
    raise ScenarioError(f"{sc.source or sc.name}: no way round the towers for the carried cube")


# --- The open hand past a bystander cube ---------------------------------------------------


def plan_pass(
    rec: Recorder, moves: list[Move], involved: list[set[str]], never: set[str]
) -> tuple[int, str] | None:
    """Which open-hand transit (k: the one before move k; len(moves): the move home)
    passes close to which cube: one not involved in move k-1 or k (``involved[k]``), nor is
    any cube on it; preferring a cube the demonstration never touches (``never``) and a
    short detour. Reads the scene before the first move."""
    support = dict(rec.support)
    xy = {n: rec.pos[rec.idx[n], :2].copy() for n in rec.names}
    edge = dict(zip(rec.names, 2 * rec.half, strict=True))

    def z_of(c: str) -> float:
        z, s = edge[c] / 2, support[c]
        while s != TABLE:
            z += edge[s]
            s = support[s]
        return z

    def above(c: str) -> list[str]:
        out, cur = [], c
        while nxt := [x for x, s in support.items() if s == cur]:
            out.append(nxt[0])
            cur = nxt[0]
        return out

    rest = np.array(REST_HAND_M)
    prev_end = rest
    best = None
    for k in range(len(moves) + 1):
        if k < len(moves):
            m = moves[k]
            c = m.cube
            b = np.array([*xy[c], z_of(c) + 0.11])
        else:
            b = rest
        a = prev_end
        inv = set(involved[k - 1]) if k > 0 else set()
        if k < len(moves):
            inv |= involved[k]
        for n in rec.names:
            if n in inv or any(x in inv for x in above(n)):
                continue
            q = np.array([*xy[n], z_of(n)])
            d = float(np.linalg.norm(seg_closest(q[:2], a[:2], b[:2]) - q[:2]))
            dive = max(0.0, (a[2] + b[2]) / 2 - (q[2] + (0.05 if not above(n) else 0.0)))
            score = d + 0.5 * dive + (0.0 if n in never else 0.15)
            if best is None or score < best[0]:
                best = (score, k, n)
        if k < len(moves):
            m = moves[k]
            support[m.cube] = m.dst
            if m.dst == TABLE:
                xy[m.cube] = np.asarray(m.dst_xy, float)
                ztop = edge[m.cube]
            else:
                xy[m.cube] = xy[m.dst].copy()
                ztop = z_of(m.cube) + edge[m.cube] / 2
            prev_end = np.array([*xy[m.cube], ztop + 0.14])
    return None if best is None else (best[1], best[2])


def pass_by(rec: Recorder, a, b, i: int, exclude: set[int]) -> np.ndarray:
    """A control point that takes the open hand 6-10 cm past cube i's centre."""
    q = rec.pos[i]
    cp = seg_closest(q[:2], a[:2], b[:2])
    u = cp - q[:2]
    if np.linalg.norm(u) < 1e-3:
        d = b[:2] - a[:2]
        u = np.array([-d[1], d[0]])
    u = u / np.linalg.norm(u)
    lo, hi = BYSTANDER_M
    s = np.linspace(0.0, 1.0, 201)
    top = rec.tower_of(rec.names[i])[-1] == rec.names[i]
    # Past a tower top: beside and above it; past a lower cube: beside it, at its height.
    off_xy, off_z = (0.055, 0.05) if top else (0.075, 0.0)
    best = None
    # Beside the cube on the side of the way, else turned further round it.
    for turn_deg in (0, 45, -45, 90, -90, 135, -135, 180):
        ang = math.radians(turn_deg)
        rot = np.array([[math.cos(ang), -math.sin(ang)], [math.sin(ang), math.cos(ang)]])
        v = rot @ u
        scale = 1.0
        for _ in range(30):
            via = np.array([*(q[:2] + v * off_xy * scale), q[2] + off_z * scale])
            c = lift_curve(rec, a, b, 0.0, exclude, control_through(a, via, b))
            dmin = float(np.min(np.linalg.norm(bezier(a, c, b, s) - q, axis=1)))
            miss = max(lo - dmin, dmin - hi, 0.0)
            if best is None or miss < best[0]:
                best = (miss, c)
            if miss == 0.0:
                return c
            scale *= 1.04 if dmin < lo else 0.97
    return best[1]  # type: ignore[index]
