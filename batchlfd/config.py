"""Thresholds of the predicates and of skill recognition, in one place (metres, seconds).

Kernels receive these values as arguments; no threshold is a literal in a kernel. Each value
says why it is what it is: the cubes are 5 cm, a person's tracker jitters by up to 8 mm per
axis and glitches by a few centimetres for a frame, and a person's deliberate motions (a lift,
a hover, a hand moving away) are centimetres, not millimetres.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Thresholds:
    """Geometric tolerances of the Table 1 predicates and the recogniser's temporal evidence.

    Predicates (both sides):
        contact_tol_m: two surfaces closer than this (or interpenetrating) are in touch. The
            simulator's settled contacts are within 1 mm; a tracked cube's filtered pose at
            rest is within about 2 mm.
        overlap_min_m: footprints must overlap by at least this much in x and y for one cube
            to be above another (a fifth of a 5 cm cube: a placement a few mm or 15 degrees
            off still overlaps by far more).
        grasp_radius_m: when the recorder does not say which cube the hand holds, only cubes
            whose centre is this close to the closed hand are candidates (a hand on a 5 cm
            cube is within 3 cm of its centre; the cube below is 5 cm further).
        near_hand_m: a cube whose centre comes this close to the hand interacts with it
            (Algorithm 1's InteractingObjects).
        reach_m: the robot reaches cube centres within this distance of its base (Doosan
            A0509: 0.9 m).
        min_reach_m: closer to the base than this the arm cannot reach either.

    Recognition of a tracked demonstration (see :mod:`batchlfd.demo.filtering`):
        tracked_contact_tol_m: ``contact_tol_m`` for Algorithm 1 on a tracked recording.
            A filtered cube at rest is within about 2 mm of its true pose, a short rest
            within 3 mm, so a stacked pair can look 4-5 mm interpenetrating: 8 mm keeps it
            in touch and above, while the lowest lift a person makes on purpose (1.5 cm) is
            still clear of it.
        debounce_s: a changed condition (hand closed or open, cube lifted off, hand away) must
            hold this long before the recogniser acts on it; the change is dated at its first
            frame. Longer than a tracker's flicker, shorter than a person's quickest regrasp.
        outlier_m: a tracked position farther than this from the median of its neighbouring
            frames is a single-frame glitch and is replaced by that median (8 mm of jitter
            almost never moves a sample 3 cm from its neighbours' median; a glitch of 5 cm
            does).
        outlier_frames: the neighbours on each side for that median (a count of frames, not
            a time: the filter removes single-frame glitches at any rate).
        rest_window_s: a cube out of the hand is averaged over this half-window (clipped to
            the time it spends out of the hand): 8 mm of jitter averages down to about 1.5 mm
            at 30 Hz, while a nudge of a few mm is still followed within a second.
        motion_window_s: the hand and a held cube are averaged over this half-window only
            (1.5 m/s moves 6 cm in 40 ms: a longer window would cut corners).
        settle_s: frames this soon after a cube leaves the hand are left out of its rest
            average (it drops a few mm and settles).
        rest_gap_m: the recogniser's ObjectInTouch: a cube whose bottom is within this of a
            surface's top (both filtered) rests on it. Three times the filtered noise, a
            third of the lowest lift a person makes on purpose.
        hand_away_m: a placement ends when the open hand is this far from the placed cube's
            centre; larger than ``near_hand_m`` (hysteresis: the hand is near at 12 cm and
            away only at 15 cm, so jitter at the boundary does not end a skill twice).
        follow_m: with the held cube unknown, a cube that keeps its offset to the closed hand
            within this (median over the grasp) moves with the hand; a cube resting next to
            it does not.
        close_margin: a decision whose measured value lies within this fraction of its
            threshold is reported as close (how sure the recogniser is).
    """

    contact_tol_m: float = 0.004
    overlap_min_m: float = 0.01
    grasp_radius_m: float = 0.06
    near_hand_m: float = 0.12
    reach_m: float = 0.9
    min_reach_m: float = 0.15
    debounce_s: float = 0.1
    tracked_contact_tol_m: float = 0.008
    outlier_m: float = 0.03
    outlier_frames: int = 2
    rest_window_s: float = 1.0
    motion_window_s: float = 0.04
    settle_s: float = 0.15
    rest_gap_m: float = 0.012
    hand_away_m: float = 0.15
    follow_m: float = 0.025
    close_margin: float = 0.35

    def __post_init__(self) -> None:
        for name, value in self.__dict__.items():
            if not value >= 0.0:
                raise ValueError(f"threshold {name} must be non-negative, got {value}")
        if self.hand_away_m < self.near_hand_m:
            raise ValueError("threshold hand_away_m must be at least near_hand_m (hysteresis)")

    def tracked(self) -> Thresholds:
        """The thresholds Algorithm 1 reads a tracked recording with: contact within
        ``tracked_contact_tol_m``."""
        from dataclasses import replace

        return replace(self, contact_tol_m=self.tracked_contact_tol_m)

    def recognition(self) -> Thresholds:
        """The thresholds the recogniser's conditions (ObjectInTouch, ObjectAbove) are read
        with: contact within ``rest_gap_m`` instead of ``contact_tol_m``."""
        from dataclasses import replace

        return replace(self, contact_tol_m=self.rest_gap_m)


DEFAULT_THRESHOLDS = Thresholds()


@dataclass(frozen=True)
class PracticeSettings:
    """How the robot's own trials in the batch simulator (``batchlfd refine``) become evidence.

    min_successes: a literal or an action variant that only practice shows enters the domain
        with at least this many physically successful trials showing it, and practice drops a
        demonstrated literal only when this many successful trials went without it. Eight
        successes in eight trials put the 95% Wilson interval of the skill's success rate in
        that situation above 0.67; four of four (above 0.51) would admit a skill that works
        about as often as it fails.
    trials: worlds each situation is practised in at once (``refine --worlds``): enough for
        ``min_successes`` even when a few trials fail.
    rounds: practice rounds: a round practises every situation still open, learns, and plans
        again; a second round starts from the scenes the first one reached.
    jitter_m: each trial's cubes start up to this far (per axis) from the situation's scene,
        so the trials are not one trial repeated; cubes placed against each other stay within
        the contact tolerance (4 mm).
    moved_m: a trial fails physically when a cube the skill did not move ends farther than
        this from where it was (knocked, dragged), or the skill does not end done, or the
        moved cube does not end where the skill puts it.
    """

    min_successes: int = 8
    trials: int = 10
    rounds: int = 3
    jitter_m: float = 0.001
    moved_m: float = 0.01

    def __post_init__(self) -> None:
        for name in ("min_successes", "trials", "rounds"):
            if int(getattr(self, name)) < 0:
                raise ValueError(f"practice setting {name} must be 0 or more")


DEFAULT_PRACTICE = PracticeSettings()
