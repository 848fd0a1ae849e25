"""Regenerate the shipped synthetic demonstrations (scenarios/demos/thesis-goal*.jsonl).

    .venv/bin/python scripts/make_demos.py [--out DIR]

Each goal of the thesis scenario is demonstrated once on the human side at 90 Hz with
1 mm tracking noise, seeds 1, 2, 3 for goal1, goal2, goal3.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from batchlfd.demo.recording import save_demonstration
from batchlfd.scenario import load_scenario
from batchlfd.demo.synth import synthesise

DEMOS = (("goal1", 1), ("goal2", 2), ("goal3", 3))
RATE_HZ = 90.0
NOISE_MM = 1.0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    default = Path(__file__).resolve().parent.parent / "scenarios" / "demos"
    parser.add_argument("--out", type=Path, default=default, help="output folder")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    scenario = load_scenario("thesis")
    for goal, seed in DEMOS:
        demo = synthesise(scenario, goal, seed=seed, rate_hz=RATE_HZ, noise_mm=NOISE_MM)
        path = args.out / f"thesis-{goal}.jsonl"
        save_demonstration(demo, path)
        size = path.stat().st_size / 1e6
        print(
            f"{path}: {demo.duration_s:.1f} s, {demo.frame_count} frames, {size:.2f} MB; "
            f"skills: {', '.join(demo.meta['skills'])}"
        )


if __name__ == "__main__":
    main()
