"""Thresholds of the predicates and of skill recognition, in one place (metres, seconds).

Kernels receive these values as arguments; no threshold is a literal in a kernel.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Thresholds:
    """Geometric tolerances of the Table 1 predicates and the recogniser's hysteresis.

    Attributes:
        contact_tol_m: two surfaces closer than this (or interpenetrating) are in touch.
        overlap_min_m: footprints must overlap by at least this much in x and y for
            one cube to be above another.
        grasp_radius_m: when the recorder does not say which cube the hand holds, a closed
            hand holds the nearest cube whose centre is within this distance.
        near_hand_m: a cube whose centre comes this close to the hand interacts with it
            (Algorithm 1's InteractingObjects).
        reach_m: the robot reaches cube centres within this distance of its base (Doosan
            A0509: 0.9 m).
        min_reach_m: closer to the base than this the arm cannot reach either.
        debounce_s: a recognised condition must hold this long before the recogniser acts
            on it (hysteresis against tracking jitter).
    """

    contact_tol_m: float = 0.004
    overlap_min_m: float = 0.01
    grasp_radius_m: float = 0.06
    near_hand_m: float = 0.12
    reach_m: float = 0.9
    min_reach_m: float = 0.15
    debounce_s: float = 0.1

    def __post_init__(self) -> None:
        for name, value in self.__dict__.items():
            if not value >= 0.0:
                raise ValueError(f"threshold {name} must be non-negative, got {value}")


DEFAULT_THRESHOLDS = Thresholds()
