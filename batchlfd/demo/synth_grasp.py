"""How the synthetic person takes a cube and lets it go.

* :func:`grasp_point`: the hand grips a cube 12-14 mm above its centre, up to 2.5 mm off in
  xy, and first comes to a pre-grasp point ``PREGRASP_M`` above that;
* :func:`take`: a short pause, the hand descends onto the grasp point, closes for
  ``CLOSE_S`` and lifts straight up until the cube's bottom is ``LIFT_M`` above its support;
  a tilted cube is turned upright in the hand as it rises (``STRAIGHTEN_S``), and a tilted
  cube that leaned on it falls flat onto the table where it stands (``SETTLE_S``);
* :func:`let_go`: the hand descends over the target, opens ``DROP_M`` above the support,
  the cube settles in ``SETTLE_S`` to rest exactly on it, and the hand retracts
  ``RETRACT_M`` straight up.

Each runs on a :class:`~batchlfd.demo.synth_motion.Recorder`, appending frames. Lengths in
metres, times in seconds.
"""

from __future__ import annotations

import numpy as np

from batchlfd.demo.synth_motion import UPRIGHT, Recorder, slerp, smoothstep5
from batchlfd.demo.synth_plan import Move
from batchlfd.reference import HELD_NONE
from batchlfd.scene import TABLE, leaning_on, quat_mul, yaw_quat

PREGRASP_M = (0.08, 0.10)  # hand above the grasp point before descending
LIFT_M = (0.10, 0.12)  # cube bottom above its support after the lift
RETRACT_M = 0.13  # hand straight up after letting go (> the recogniser's 12 cm)
DROP_M = (0.001, 0.003)  # the cube is let go this far above its support
SETTLE_S = 0.1
CLOSE_S = 0.2
STRAIGHTEN_S = 0.5


def grasp_point(rec: Recorder, cube: str) -> tuple[np.ndarray, np.ndarray]:
    """The hand's grasp point on ``cube`` and the pre-grasp point above it, (3,) each; sets
    the grasp offset (hand - cube centre) the cube keeps while held."""
    rng = rec.rng
    i = rec.idx[cube]
    rec.offset = np.array(
        [rng.uniform(-0.0025, 0.0025), rng.uniform(-0.0025, 0.0025), rng.uniform(0.012, 0.014)]
    )
    grasp = rec.pos[i] + rec.offset
    pre = grasp + np.array([0.0, 0.0, rng.uniform(*PREGRASP_M)])
    return grasp, pre


def take(rec: Recorder, m: Move, grasp: np.ndarray) -> tuple[int, float]:
    """From the pre-grasp point: descend to ``grasp``, close on ``m.cube`` and lift it.

    Returns the first frame with the cube in the closed hand and the height of the lifted
    cube's bottom.
    """
    rng = rec.rng
    i = rec.idx[m.cube]
    rec.hold(rng.uniform(0.15, 0.3))
    rec.move(grasp)
    rec.hold(rng.uniform(0.08, 0.15))
    rec.held = i
    hold_start = rec.frames
    rec.hold(CLOSE_S)
    sup_top = 0.0 if m.src == TABLE else rec.top(rec.idx[m.src])
    lift_top = sup_top + rng.uniform(*LIFT_M)
    rec.support[m.cube] = "hand"
    leaning = _leaning_on(rec, i)
    rec.straighten(i, STRAIGHTEN_S)
    rec.move(rec.hand + np.array([0.0, 0.0, lift_top - sup_top]))
    for j in leaning:
        _fall_flat(rec, j)
    return hold_start, lift_top


def _leaning_on(rec: Recorder, i: int) -> list[int]:
    """The tilted cubes on the table that lean on cube ``i`` (touch it within ``scene.LEANS_ON_M``)."""
    q = quat_mul(np.array([yaw_quat(y) for y in rec.yaw]), rec.tilt)
    return [j for j in leaning_on(rec.pos, q, rec.half, i) if rec.support[rec.names[j]] == TABLE]


def _fall_flat(rec: Recorder, j: int) -> None:
    """Cube ``j``, its prop taken away, falls flat onto the table where it stands (yaw kept)
    in ``SETTLE_S``, the hand still."""
    k = rec.n_frames(SETTLE_S)
    s = smoothstep5(np.arange(1, k + 1) / k)
    z0, z1, q0 = float(rec.pos[j, 2]), float(rec.half[j]), rec.tilt[j].copy()
    for zk, qk in zip(z0 + (z1 - z0) * s, slerp(q0, UPRIGHT, s), strict=True):
        rec.pos[j, 2], rec.tilt[j] = zk, qk
        rec.emit(rec.hand[None].copy())


def let_go(rec: Recorder, m: Move, hand_xy: np.ndarray, dst_top: float) -> int:
    """From above the target (the hand at ``hand_xy``): descend, let ``m.cube`` go onto its
    support (top at ``dst_top``), let it settle and retract.

    Returns the first frame with the hand open.
    """
    rng = rec.rng
    i = rec.idx[m.cube]
    half = rec.half[i]
    drop = rng.uniform(*DROP_M)
    rec.move(np.array([*hand_xy, dst_top + drop + half + rec.offset[2]]))
    rec.hold(rng.uniform(0.12, 0.22))
    rec.held = HELD_NONE
    released = rec.frames
    rec.support[m.cube] = m.dst
    # The cube settles onto its support while the open hand stays.
    k = rec.n_frames(SETTLE_S)
    z0, z1 = float(rec.pos[i, 2]), dst_top + half
    zs = z0 + (z1 - z0) * smoothstep5(np.arange(1, k + 1) / k)
    for z in zs:
        rec.pos[i, 2] = z
        rec.emit(rec.hand[None].copy())
    rec.pos[i, 2] = z1
    rec.hold(rng.uniform(0.08, 0.15))
    rec.move(rec.hand + np.array([0.0, 0.0, RETRACT_M]))
    rec.hold(rng.uniform(0.1, 0.2))
    return released
