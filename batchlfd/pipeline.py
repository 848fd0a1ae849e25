"""The library calls behind the CLI: demonstrations -> predicates -> episodes -> domain -> plans."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

from batchlfd.config import DEFAULT_THRESHOLDS, Thresholds
from batchlfd.demo.analysis import DemoAnalysis, analyse
from batchlfd.demo.recording import Demonstration, load_demonstration
from batchlfd.errors import RecognitionError
from batchlfd.learn.learning import LearnedDomain, learn
from batchlfd.scene import Scenario
from batchlfd.symbols import State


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
    from batchlfd.plan.problem import arrangement_state

    return arrangement_state(scenario, scenario.robot_start, "robot", device)
