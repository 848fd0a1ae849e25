"""What did the tracker really see? A recording filtered for recognition and learning.

A person's tracker jitters by millimetres every frame, glitches by centimetres for a frame,
drops frames and runs at 30 to 120 Hz; a person regrasps and hesitates. Recognition and
Algorithm 1 therefore read a filtered recording, never single raw frames:

1. **Glitches.** A position farther than ``outlier_m`` from the median of its
   ``outlier_frames`` neighbours on each side (and itself) is replaced by that median.
2. **Closure.** The hand's open/closed signal is debounced in time: a change counts once it
   has held for ``debounce_s``, dated at its first frame.
3. **Grasps.** Each closed stretch holds at most one cube: the one the recorder names most
   often (``held_known``); when it does not name one, the candidate within
   ``grasp_radius_m`` of the closing hand that keeps its offset to the hand (moves with it),
   or, while the hand stays put, the nearest.
4. **Poses.** A cube out of the hand is averaged over ``rest_window_s`` (a time window,
   clipped to its stretch out of the hand, leaving out the first ``settle_s`` after a
   release); the hand and a held cube over ``motion_window_s``. Orientations are averaged
   the same way (sign-aligned quaternion mean, renormalised).

Windows are in seconds and use the recorded times, so dropped frames shorten a window
instead of shifting it. The result has the recording's frames and times; its ``held`` names
the grasped cube on every frame of a grasp and is ``HELD_NONE`` elsewhere.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from batchlfd.config import DEFAULT_THRESHOLDS, Thresholds
from batchlfd.demo.recording import Demonstration
from batchlfd.reference import HELD_NONE, HELD_UNKNOWN


@dataclass(frozen=True)
class Grasp:
    """One closed stretch of the hand, frames [start_frame, end_frame] inclusive.

    ``cube`` is the held cube's index (-1: the hand closed on nothing). ``how`` says how it was
    decided ("recorded", "moves with the hand", "nearest", "none within reach") and
    ``margin`` how clearly, from 0 (a tie) to 1 (no contest).
    """

    start_frame: int
    end_frame: int
    cube: int
    how: str
    margin: float = 1.0


@dataclass(frozen=True)
class Filtered:
    """A filtered recording (same frames) with its grasps and the glitches removed."""

    demo: Demonstration
    grasps: tuple[Grasp, ...]
    outliers: int
    gaps: tuple[tuple[int, float], ...]  # (frame after the gap, gap length s), gaps > 2 frames


def runs(values: np.ndarray) -> list[tuple[int, int, object]]:
    """Maximal runs of equal values: ``(first, last, value)``, frames inclusive."""
    if len(values) == 0:
        return []
    change = np.nonzero(values[1:] != values[:-1])[0] + 1
    starts = np.concatenate([[0], change])
    ends = np.concatenate([change - 1, [len(values) - 1]])
    return [(int(s), int(e), values[s].item()) for s, e in zip(starts, ends, strict=True)]


def debounce(signal: np.ndarray, t_s: np.ndarray, hold_s: float) -> np.ndarray:
    """Hysteresis in time: a new value replaces the current one once it has held for
    ``hold_s`` (first frame to last, plus one frame period); the change is then dated at its
    first frame. Works for bool and int arrays; dropped frames count as the time they span."""
    out = np.array(signal, copy=True)
    n = len(signal)
    if n == 0 or hold_s <= 0:
        return out
    period = float(np.median(np.diff(t_s))) if n > 1 else 0.0
    current = signal[0]
    run_start, run_value = 0, signal[0]
    for f in range(n):
        v = signal[f]
        if v != run_value:
            run_start, run_value = f, v
        lasted = t_s[f] - t_s[run_start] + period
        if run_value != current and lasted >= hold_s - 1e-9:
            out[run_start : f + 1] = run_value
            current = run_value
        else:
            out[f] = current
    return out


def reject_outliers(x: np.ndarray, neighbours: int, limit_m: float) -> tuple[np.ndarray, int]:
    """Replace single-frame glitches of ``x`` (frame_count, ..., 3) by the median of the
    ``2 * neighbours + 1`` frames around them; returns (cleaned, number replaced)."""
    n = x.shape[0]
    if neighbours <= 0 or n < 3:
        return x.copy(), 0
    k = min(neighbours, (n - 1) // 2)
    pad = np.concatenate([np.repeat(x[:1], k, 0), x, np.repeat(x[-1:], k, 0)])
    win = np.lib.stride_tricks.sliding_window_view(pad, 2 * k + 1, axis=0)  # (F, ..., 3, w)
    med = np.partition(win, k, axis=-1)[..., k]  # the median of an odd window
    bad = np.linalg.norm(x - med, axis=-1) > limit_m
    out = np.where(bad[..., None], med, x)
    return out, int(bad.sum())


def window_mean(
    t_s: np.ndarray,
    x: np.ndarray,
    first: np.ndarray,
    last: np.ndarray,
    half_s: float,
    weight: np.ndarray | None = None,
) -> np.ndarray:
    """Mean of ``x`` (frame_count, d) over ``|t - t_f| <= half_s`` clipped to frames
    [first[f], last[f]] (the stretch frame f belongs to), weighted by ``weight`` where at
    least half of its window has weight, unweighted elsewhere (a short stretch keeps all
    the frames it has)."""
    lo = np.maximum(np.searchsorted(t_s, t_s - half_s, "left"), first)
    hi = np.minimum(np.searchsorted(t_s, t_s + half_s, "right") - 1, last)
    w = np.ones(len(t_s)) if weight is None else weight.astype(float)
    cw = np.concatenate([[0.0], np.cumsum(w)])
    cx = np.concatenate([np.zeros((1, x.shape[1])), np.cumsum(w[:, None] * x, axis=0)])
    c1 = np.concatenate([[0.0], np.cumsum(np.ones(len(t_s)))])
    cx1 = np.concatenate([np.zeros((1, x.shape[1])), np.cumsum(x, axis=0)])
    wsum = cw[hi + 1] - cw[lo]
    count = c1[hi + 1] - c1[lo]
    weighted = (cx[hi + 1] - cx[lo]) / np.maximum(wsum, 1e-12)[:, None]
    plain = (cx1[hi + 1] - cx1[lo]) / count[:, None]
    return np.where((wsum >= 0.5 * count)[:, None], weighted, plain)


def _stretch_bounds(labels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For every frame, the first and last frame of its run of equal labels."""
    first = np.empty(len(labels), np.int64)
    last = np.empty(len(labels), np.int64)
    for s, e, _v in runs(labels):
        first[s : e + 1], last[s : e + 1] = s, e
    return first, last


def _sign_aligned(q: np.ndarray) -> np.ndarray:
    """Quaternions (frame_count, 4) with signs flipped so consecutive ones agree."""
    if len(q) < 2:
        return q.copy()
    dots = np.einsum("fi,fi->f", q[1:], q[:-1])
    sign = np.concatenate([[1.0], np.cumprod(np.where(dots < 0, -1.0, 1.0))])
    return q * sign[:, None]


def _resolve_grasps(
    demo: Demonstration, closed: np.ndarray, hand: np.ndarray, pos: np.ndarray, th: Thresholds
) -> list[Grasp]:
    t = demo.t_s
    grasps = []
    for s, e, value in runs(closed):
        if not value:
            continue
        votes = demo.held[s : e + 1]
        known = votes[votes != HELD_UNKNOWN]
        if len(known) and (known >= 0).any():
            counts = np.bincount(known[known >= 0], minlength=len(demo.cube_names))
            best = int(np.argmax(counts))
            share = counts[best] / len(known)
            grasps.append(Grasp(s, e, best, "recorded", float(min(1.0, 2 * share - 1.0 + 1e-9))))
            continue
        if len(known) == len(votes):  # the recorder says the hand holds nothing
            grasps.append(Grasp(s, e, -1, "recorded"))
            continue
        grasps.append(_infer_grasp(t, s, e, hand, pos, th))
    return grasps


def _infer_grasp(
    t: np.ndarray, s: int, e: int, hand: np.ndarray, pos: np.ndarray, th: Thresholds
) -> Grasp:
    """The cube a closed hand holds over frames [s, e], from geometry and motion."""
    early = slice(s, int(np.searchsorted(t, t[s] + th.debounce_s, "right")))
    dist0 = np.median(np.linalg.norm(pos[early] - hand[early, None, :], axis=2), axis=0)
    cands = np.nonzero(dist0 <= th.grasp_radius_m)[0]
    if len(cands) == 0:
        return Grasp(s, e, -1, "none within reach")
    offset = pos[s : e + 1] - hand[s : e + 1, None, :]
    offset0 = np.median(offset[: early.stop - s], axis=0)
    drift = np.median(np.linalg.norm(offset - offset0[None], axis=2), axis=0)  # (n,)
    travel = float(np.median(np.linalg.norm(hand[s : e + 1] - hand[s], axis=1)))
    if travel < 2 * th.follow_m:  # the hand stays put: motion cannot tell, the nearest is held
        order = cands[np.argsort(dist0[cands])]
        margin = 1.0 if len(order) == 1 else _margin(dist0[order[0]], dist0[order[1]])
        return Grasp(s, e, int(order[0]), "nearest", margin)
    order = cands[np.argsort(drift[cands])]
    best = int(order[0])
    if drift[best] > max(th.follow_m, 0.5 * travel):
        return Grasp(s, e, -1, "no cube moves with the hand")
    margin = 1.0 if len(order) == 1 else _margin(drift[best], drift[order[1]])
    return Grasp(s, e, best, "moves with the hand", margin)


def _moves(t: np.ndarray, p: np.ndarray, g: Grasp, th: Thresholds) -> bool:
    """Whether a grasp moved its cube: its mean position over the grasp's last
    ``debounce_s`` is more than ``follow_m`` from that over its first."""
    s, e = g.start_frame, g.end_frame
    head = p[s : max(s + 1, int(np.searchsorted(t, t[s] + th.debounce_s, "right")))]
    tail = p[min(e, int(np.searchsorted(t, t[e] - th.debounce_s, "left"))) : e + 1]
    return bool(np.linalg.norm(tail.mean(axis=0) - head.mean(axis=0)) > th.follow_m)


def _margin(best: float, second: float) -> float:
    """How clearly ``best`` beats ``second`` (smaller is better): 0 a tie, 1 no contest."""
    return float(np.clip(1.0 - best / max(second, 1e-9), 0.0, 1.0))


def filter_demonstration(
    demo: Demonstration, thresholds: Thresholds = DEFAULT_THRESHOLDS
) -> Filtered:
    """Filter a recording for recognition (see the module docstring)."""
    th = thresholds
    t = demo.t_s
    n = len(demo.cube_names)
    hand, bad_hand = reject_outliers(demo.hand_pos_m, th.outlier_frames, th.outlier_m)
    pos, bad_pos = reject_outliers(demo.cube_pos_m, th.outlier_frames, th.outlier_m)
    closed = debounce(demo.hand_closed, t, th.debounce_s)
    # Light smoothing first, so that grasp inference compares motions, not jitter.
    whole = (np.zeros(len(t), np.int64), np.full(len(t), len(t) - 1, np.int64))
    hand_s = window_mean(t, hand, *whole, th.motion_window_s)
    pos_s = np.stack([window_mean(t, pos[:, i], *whole, th.motion_window_s) for i in range(n)], 1)
    grasps = _resolve_grasps(demo, closed, hand_s, pos_s, th)
    held = np.full(len(t), HELD_NONE, np.int32)
    carried = np.zeros((len(t), n), bool)  # in a grasp that moves the cube
    for g in grasps:
        if g.cube >= 0:
            held[g.start_frame : g.end_frame + 1] = g.cube
            if _moves(t, pos_s[:, g.cube], g, th):
                carried[g.start_frame : g.end_frame + 1, g.cube] = True
    out_pos = np.empty_like(pos)
    out_quat = np.empty_like(demo.cube_quat_xyzw)
    for i in range(n):
        # A grasp that leaves the cube where it was (a regrasp) does not split its rest.
        in_hand = carried[:, i]
        first, last = _stretch_bounds(in_hand)
        # Out of the hand: leave out the settling frames after a release.
        weight = np.ones(len(t))
        for s, _e, v in runs(in_hand):
            if not v and s > 0:
                weight[(t >= t[s]) & (t < t[s] + th.settle_s)] = 0.0
        rest = window_mean(t, pos[:, i], first, last, th.rest_window_s, weight)
        moving = window_mean(t, pos[:, i], first, last, th.motion_window_s)
        out_pos[:, i] = np.where(in_hand[:, None], moving, rest)
        q = _sign_aligned(demo.cube_quat_xyzw[:, i])
        q_rest = window_mean(t, q, first, last, th.rest_window_s, weight)
        q_moving = window_mean(t, q, first, last, th.motion_window_s)
        qi = np.where(in_hand[:, None], q_moving, q_rest)
        out_quat[:, i] = qi / np.linalg.norm(qi, axis=1, keepdims=True)
    dt = np.diff(t)
    period = float(np.median(dt)) if len(dt) else 0.0
    gaps = tuple((int(f + 1), float(dt[f])) for f in np.nonzero(dt > 2.5 * period)[0])
    filtered = replace(
        demo,
        hand_pos_m=hand_s,
        hand_closed=closed,
        held=held,
        cube_pos_m=out_pos,
        cube_quat_xyzw=out_quat,
    )
    return Filtered(filtered, tuple(grasps), bad_hand + bad_pos, gaps)
