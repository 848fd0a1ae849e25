"""The library calls behind the CLI: demonstrations -> predicates -> episodes -> domain -> plans."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path

from batchlfd.config import DEFAULT_THRESHOLDS, Thresholds
from batchlfd.errors import RecognitionError
from batchlfd.filtering import Filtered, filter_demonstration
from batchlfd.learning import LearnedDomain, learn
from batchlfd.recognition import Recognition, recognise
from batchlfd.recording import Demonstration, load_demonstration
from batchlfd.scene import Scenario
from batchlfd.symbols import PredicateTables, State


@dataclass(frozen=True)
class DemoAnalysis:
    """A recording as the recogniser saw it.

    ``demo`` is the filtered recording (:mod:`batchlfd.filtering`) that ``tables`` and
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
    """Learn from every recording with a recognised skill; a recording with none is reported
    (file, frames, reason) among the warnings and skipped. Recordings may list their cubes in
    any order and use different cubes: the learned actions are lifted and name no cube.
    Raises RecognitionError only when no recording has a recognised skill."""
    empty = [f"{a.demo.path}: no complete skill recognised ({nothing_recognised(a)})"
             for a in analyses if not a.recognition.episodes]  # fmt: skip
    usable = [a for a in analyses if a.recognition.episodes]
    if not usable:
        raise RecognitionError("; ".join(empty) if empty else "no demonstrations given")
    skipped = [w for a in analyses for w in (a.raw or a.demo).warnings]
    skipped += [f"{why}; skipped" for why in empty]
    learned = learn([(a.demo, a.tables, a.recognition.episodes) for a in usable], mode, thresholds)
    learned = replace(learned, warnings=(*skipped, *learned.warnings))
    return learned, list(analyses)


def nothing_recognised(a: DemoAnalysis) -> str:
    """Why a recording taught nothing, with its frames."""
    rec = a.recognition
    if rec.unrecognised:
        return "; ".join(
            f"frames {s.start_frame}-{s.end_frame}: {s.reason}" for s in rec.unrecognised
        )
    last = a.demo.frame_count - 1
    if not any(g.cube >= 0 for g in (a.filtered.grasps if a.filtered else ())) and not (
        rec.held >= 0
    ).any():
        return f"frames 0-{last}: the hand never grasped a cube"
    return f"frames 0-{last}: every grasp was let go where it started"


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
