"""The library calls behind the CLI: demonstrations -> predicates -> episodes -> domain -> plans."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from batchlfd.config import DEFAULT_THRESHOLDS, Thresholds
from batchlfd.errors import RecognitionError
from batchlfd.learning import LearnedDomain, learn
from batchlfd.recognition import Recognition, recognise
from batchlfd.recording import Demonstration, load_demonstration
from batchlfd.scene import Scenario
from batchlfd.symbols import PredicateTables, State


@dataclass(frozen=True)
class DemoAnalysis:
    demo: Demonstration
    tables: PredicateTables
    recognition: Recognition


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
    tables = demo_tables(demo, thresholds, device)
    return DemoAnalysis(demo, tables, recognise(demo, tables, thresholds))


def learn_from_files(
    paths: Sequence[str | Path],
    mode: str = "default",
    thresholds: Thresholds = DEFAULT_THRESHOLDS,
    device: str = "cpu",
) -> tuple[LearnedDomain, list[DemoAnalysis]]:
    analyses = [analyse(load_demonstration(p), thresholds, device) for p in paths]
    return learn_from_analyses(analyses, mode, thresholds)


def learn_from_analyses(
    analyses: Sequence[DemoAnalysis],
    mode: str = "default",
    thresholds: Thresholds = DEFAULT_THRESHOLDS,
) -> tuple[LearnedDomain, list[DemoAnalysis]]:
    for a in analyses:
        if not a.recognition.episodes:
            why = (
                "; ".join(s.reason for s in a.recognition.unrecognised)
                or "the hand never grasped a cube"
            )
            raise RecognitionError(f"{a.demo.path}: no complete skill recognised ({why})")
    names = {a.demo.cube_names for a in analyses}
    if len(names) > 1:
        raise RecognitionError(
            "demonstrations use different cube sets: " + " vs ".join(", ".join(n) for n in names)
        )
    learned = learn(
        [(a.demo, a.tables, a.recognition.episodes) for a in analyses], mode, thresholds
    )
    return learned, list(analyses)


def check_demo_cubes(scenario: Scenario, demo: Demonstration) -> None:
    unknown = [c for c in demo.cube_names if c not in scenario.cube_names]
    if unknown:
        raise RecognitionError(
            f"{demo.path}: cube {unknown[0]!r} is not in scenario {scenario.name} "
            f"(known: {', '.join(scenario.cube_names)})"
        )


def robot_init_state(scenario: Scenario, device: str = "cpu") -> State:
    from batchlfd.problem import arrangement_state

    return arrangement_state(scenario, scenario.robot_start, "robot", device)
