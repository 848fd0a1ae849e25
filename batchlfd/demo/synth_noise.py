"""Tracking noise on a synthetic demonstration that leaves its symbols as they were.

:func:`add_noise` puts Gaussian noise (``sigma_m`` std per axis, independent per frame) on
the hand and on every cube, resting or not. Cube noise is drawn so that it does not flip a
Table 1 predicate: a frame whose noisy predicates differ from its noise-free ones is drawn
again, and left noise-free after ten tries, so the recording's symbols are those of the
scripted motion. The hand's noise is drawn once.
"""

from __future__ import annotations

import numpy as np

from batchlfd.reference import evaluate_reference
from batchlfd.scene import Scenario
from batchlfd.symbols import TABLE_FIELDS


def add_noise(
    scenario: Scenario, clean: dict[str, np.ndarray], sigma_m: float, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """Noisy hand (frame_count, 3) and cube (frame_count, cube_count, 3) positions of the
    noise-free ``clean`` arrays (see :meth:`Recorder.arrays
    <batchlfd.demo.synth_motion.Recorder.arrays>`), every predicate as it was."""
    hand, pos = clean["hand"], clean["pos"]
    hand_n = hand + rng.normal(0.0, sigma_m, hand.shape)
    if sigma_m == 0.0:
        return hand_n, pos.copy()
    edges = scenario.edges_m
    base = scenario.robot.base_m

    def tables(p, frames):
        return evaluate_reference(
            edges,
            p[frames],
            clean["quat"][frames],
            hand[frames],
            clean["closed"][frames].astype(np.int32),
            clean["held"][frames],
            robot_base_m=base,
        )

    every = np.arange(pos.shape[0])
    ref = tables(pos, every)
    pos_n = pos + rng.normal(0.0, sigma_m, pos.shape)
    bad = every
    for attempt in range(11):
        got = tables(pos_n, bad)
        diff = np.zeros(len(bad), bool)
        for f in TABLE_FIELDS:
            a, b = getattr(got, f), getattr(ref, f)[bad]
            diff |= (a != b).reshape(len(bad), -1).any(axis=1)
        bad = bad[diff]
        if not len(bad):
            break
        if attempt == 10:
            pos_n[bad] = pos[bad]
        else:
            pos_n[bad] = pos[bad] + rng.normal(0.0, sigma_m, pos[bad].shape)
    return hand_n, pos_n
