"""``batchlfd run``: one simulated world of a goal, open loop and with error handling, its
event log printed as it runs; exit code 5 when error handling did not reach the goal."""

from __future__ import annotations

from rich.markup import escape

from batchlfd.commands.common import (
    checked_device,
    console,
    goal_names,
    load_schemas,
    output_dir,
    perturbation_spec,
    replay_arguments,
    replay_frames,
    scenario_with_goal,
    world_arguments,
)


def cmd_run(args) -> int:
    from pathlib import Path

    from batchlfd.execute.replay import ReplayChoice, write_replays
    from batchlfd.execute.sim.config import SimConfig
    from batchlfd.execute.sim.robot import check_robot
    from batchlfd.execute.stats import run_goal
    from batchlfd.plan.planner import Planner
    from batchlfd.report import event_line
    from batchlfd.scenario import load_scenario

    replay_dir = output_dir(Path(args.replay), "--replay") if args.replay else None
    every = replay_frames(args.replay_every_ms, SimConfig())
    scenario = scenario_with_goal(args, load_scenario(args.scenario))
    goal = goal_names(args.goal, scenario)[0]
    check_robot(scenario, [goal], SimConfig())  # per robot, before anything is planned
    spec = perturbation_spec(args.perturb, scenario)
    device = checked_device(args.device)
    schemas, domain = load_schemas(args, scenario)
    planner = Planner(domain, scenario.cube_names, args.planner)
    shown: list[str] = []

    def show(mode: str, world: int, ev: dict) -> None:
        if not shown or shown[-1] != mode:
            shown.append(mode)
            console.rule(escape(f"{goal}: {mode}"))
        console.print("  " + event_line(ev), markup=False)

    console.print("building the simulation (the first run compiles kernels)...")
    result = run_goal(
        scenario, goal, schemas, 1, spec, args.seed, device, args.max_replans, planner,
        on_event=show, replay=ReplayChoice("all") if replay_dir else None, replay_every=every,
    )  # fmt: skip
    for mode, m in result.items():
        log = m.logs[0]
        console.print(
            f"{mode}: {log.outcome} after {log.actions} actions, {log.replans} replans",
            markup=False,
        )
        if replay_dir is not None:
            for path in write_replays(
                m, replay_dir, replay_dir, goal, mode, scenario, {"seed": args.seed}
            ):
                console.print(f"  replay: {path}", markup=False)
    return 0 if result["error-handling"].logs[0].success else 5


def add_parsers(sub) -> None:
    """Add ``run`` to an argparse subparsers object: the world arguments it shares with
    ``stats`` (:func:`~batchlfd.commands.common.world_arguments`), then its own."""
    s = sub.add_parser("run", help="execute one world with error handling, printing its event log")
    world_arguments(s, several_goals=False, device_default="cpu", device_help="cpu or cuda[:N]")
    replay_arguments(s, into="dir")
    s.set_defaults(func=cmd_run)
