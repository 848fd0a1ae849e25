"""What did the recogniser see? A recording filtered, its predicates evaluated (one kernel
launch for Algorithm 1, one for the recogniser's conditions) and its skills recognised."""

from __future__ import annotations

from dataclasses import dataclass

from batchlfd.config import DEFAULT_THRESHOLDS, Thresholds
from batchlfd.demo.filtering import Filtered, filter_demonstration
from batchlfd.demo.recognition import Recognition, recognise
from batchlfd.demo.recording import Demonstration
from batchlfd.symbols import PredicateTables


@dataclass(frozen=True)
class DemoAnalysis:
    """A recording as the recogniser saw it.

    ``demo`` is the filtered recording (:mod:`batchlfd.demo.filtering`) that ``tables`` and
    ``recognition`` were computed from; ``raw`` the recording as loaded.
    """

    demo: Demonstration
    tables: PredicateTables
    recognition: Recognition
    raw: Demonstration | None = None
    filtered: Filtered | None = None


def demo_tables(
    demo: Demonstration,
    thresholds: Thresholds = DEFAULT_THRESHOLDS,
    device: str = "cpu",
    robot_base_m=(0.0, 0.0, 0.0),
) -> PredicateTables:
    """Predicates of every frame of a recording, in one kernel launch."""
    from batchlfd.kernels.evaluator import PredicateEvaluator

    ev = PredicateEvaluator(demo.edges_m, robot_base_m, thresholds, device)
    return ev.evaluate(
        demo.cube_pos_m,
        demo.cube_quat_xyzw,
        demo.hand_pos_m,
        demo.hand_closed.astype("int32"),
        demo.held,
    )


def analyse(
    demo: Demonstration, thresholds: Thresholds = DEFAULT_THRESHOLDS, device: str = "cpu"
) -> DemoAnalysis:
    """Filter a recording, evaluate its predicates (Algorithm 1's at
    ``thresholds.tracked()`` and the recogniser's conditions at ``thresholds.recognition()``,
    one launch each) and recognise its skills."""
    filtered = filter_demonstration(demo, thresholds)
    seen = filtered.demo
    tables = demo_tables(seen, thresholds.tracked(), device)
    conditions = demo_tables(seen, thresholds.recognition(), device)
    rec = recognise(seen, tables, thresholds, conditions, filtered.grasps)
    return DemoAnalysis(seen, tables, rec, demo, filtered)
