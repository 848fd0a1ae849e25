"""What the subcommands share: the consoles, checks that turn a bad output path, device or
step into a usage error (exit code 2), the goal arguments of plan, run and stats, and the
inputs of a simulated world (run and stats)."""

from __future__ import annotations

import argparse
from pathlib import Path

from rich.console import Console

from batchlfd.arguments import nonneg_float, nonneg_int
from batchlfd.errors import BatchLfdError, UsageError

console = Console(highlight=False)
err_console = Console(stderr=True, highlight=False)


def output_file(path, flag: str, replace: bool = True) -> Path:
    """`check_output_file` as a usage error (exit 2); `replace` False refuses an existing
    file (the command's --force sets it)."""
    from batchlfd.files import check_output_file

    try:
        return check_output_file(path, flag, replace)
    except BatchLfdError as exc:
        raise UsageError(str(exc)) from None


def output_dir(path, flag: str) -> Path:
    from batchlfd.files import check_output_dir

    try:
        return check_output_dir(path, flag)
    except BatchLfdError as exc:
        raise UsageError(str(exc)) from None


def checked_device(name: str) -> str:
    from batchlfd.errors import DeviceError
    from batchlfd.kernels.evaluator import resolve_device

    try:
        return resolve_device(name)
    except DeviceError as exc:
        raise UsageError(f"--device: {exc}") from None


def sim_config(dt_ms: float, **changes):
    from batchlfd.execute.sim.worlds import SimConfig, SimError

    try:
        return SimConfig.with_step(dt_ms / 1e3, **changes)
    except SimError as exc:
        raise UsageError(f"--dt-ms: {exc}") from None


# --- goals (plan, run, stats) --------------------------------------------------------------


def goal_arguments(s: argparse.ArgumentParser, several: bool = False) -> None:
    """--goal NAME (a goal of the scenario) or --goal-from RECORDING [--goal-at S] (the
    human's arrangement at the end of a recording or bag, or at a time, as in the thesis)."""
    g = s.add_mutually_exclusive_group(required=True)
    g.add_argument("--goal", help="goal name" + ("s, comma-separated" if several else ""))
    g.add_argument("--goal-from", metavar="RECORDING",
                   help="the goal is the human's scene at the end of this recording or bag")  # fmt: skip
    s.add_argument("--goal-at", type=nonneg_float, metavar="S",
                   help="with --goal-from: the scene at this time (s) instead of the end")  # fmt: skip


def robot_argument(s: argparse.ArgumentParser) -> None:
    s.add_argument(
        "--robot",
        help="a shipped robot (a0509, panda) or a robot table (robot.toml); default: the "
        "scenario's [robot] description",
    )


def scenario_with_goal(args, scenario):
    """The scenario with the --robot of `args` (if any) in place of its own, and the
    --goal-from scene added as goal ``scene`` (args.goal set)."""
    from batchlfd.scenario import with_robot

    scenario = with_robot(scenario, getattr(args, "robot", None))
    if args.goal_from:
        from batchlfd.plan.goal_scene import goal_from_file, with_goal

        args.goal = "scene"
        return with_goal(
            scenario, args.goal, goal_from_file(args.goal_from, args.goal_at, scenario)
        )
    if args.goal_at is not None:
        raise UsageError("--goal-at needs --goal-from")
    return scenario


def goal_names(text: str, scenario) -> list[str]:
    """The comma-separated goals of --goal, each a goal of the scenario."""
    goals = [g.strip() for g in text.split(",") if g.strip()]
    for g in goals:
        if g not in scenario.goals:
            raise UsageError(
                f"--goal: unknown goal {g!r} in {scenario.source or scenario.name} "
                f"(known: {', '.join(scenario.goals)})"
            )
    if not goals:
        raise UsageError("--goal: no goal given")
    return goals


# --- a simulated world's inputs (run, stats) ---------------------------------------------


def world_arguments(s: argparse.ArgumentParser, *, several_goals: bool, device_default,
                    device_help: str) -> None:  # fmt: skip
    """The arguments run and stats share: scenario, goal, domain, perturbations, seed,
    device, replans and planner (each command adds its own after these)."""
    from batchlfd.plan.solve import DEFAULT_PLANNER, PLANNERS

    s.add_argument("--scenario", default="thesis")
    robot_argument(s)
    goal_arguments(s, several=several_goals)
    s.add_argument(
        "--domain", help="domain.pddl or actions.json (default: learn from the shipped demos)"
    )
    s.add_argument(
        "--perturb", default="default", help="a scenario preset or name=rate[:magnitude],..."
    )
    s.add_argument("--seed", type=nonneg_int, default=0)
    s.add_argument("--device", default=device_default, help=device_help)
    s.add_argument("--max-replans", type=nonneg_int, default=5)
    s.add_argument("--planner", choices=list(PLANNERS), default=DEFAULT_PLANNER)


def perturbation_spec(text: str, scenario):
    """--perturb: a preset of the scenario, or name=rate[:magnitude],..."""
    from batchlfd.execute.batch import BatchError
    from batchlfd.execute.batch import perturbation_spec as spec_of

    try:
        return spec_of(text, scenario, label="--perturb")
    except BatchError as exc:
        raise UsageError(str(exc)) from None


def load_schemas(args, scenario):
    """Schemas from --domain (PDDL or actions.json) or learned from the shipped demos."""
    from importlib import resources

    from batchlfd.learn.domain import build_domain, load_actions, read_domain, schemas_from_domain
    from batchlfd.pipeline import learn_from_files

    if args.domain:
        path = Path(args.domain)
        if path.suffix == ".json":
            schemas = load_actions(path)
        else:
            schemas = schemas_from_domain(read_domain(path))
    else:
        demos_dir = Path(str(resources.files("batchlfd.scenarios").joinpath("demos")))
        demos = sorted(demos_dir.glob(f"{scenario.name}-*.jsonl"))
        if not demos:
            raise BatchLfdError(
                f"no --domain given and no shipped demonstrations for scenario {scenario.name}"
            )
        schemas = learn_from_files(demos)[0].schemas
    return schemas, build_domain(schemas)


def replay_arguments(s: argparse.ArgumentParser, *, into: str) -> None:
    """--replay (which rollouts' poses to record) and how often (run and stats)."""
    from batchlfd.arguments import positive_float, whole

    if into == "dir":
        s.add_argument("--replay", metavar="DIR",
                       help="record each mode's world (cube and gripper poses, events) as a replay in DIR")  # fmt: skip
    else:
        s.add_argument("--replay", nargs="?", const="failed", metavar="WHICH",
                       help="with --out, record pose replays of failed rollouts (or: all, or rollout "
                       "numbers like 3,17) beside the results")  # fmt: skip
        s.add_argument("--replay-limit", type=whole, default=20,
                       help="replays kept per shard of a goal and mode, failed or all (default 20)")  # fmt: skip
    s.add_argument("--replay-every-ms", type=positive_float, default=20.0,
                   help="record a replay frame this often (ms, a multiple of the 20 ms control frame)")  # fmt: skip


def replay_frames(every_ms: float, config) -> int:
    """Control frames between replay frames, from --replay-every-ms."""
    frame_ms = config.frame_dt_s * 1e3
    frames = round(every_ms / frame_ms)
    if frames < 1 or abs(frames * frame_ms - every_ms) > 1e-6:
        raise UsageError(
            f"--replay-every-ms {every_ms:g}: must be a multiple of the {frame_ms:g} ms control frame"
        )
    return frames
