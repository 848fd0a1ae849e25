"""What a ``stats`` run reports: the table and chart (or JSON) on stdout, and the results
file of ``--out``, rewritten as each goal finishes and kept when the run is interrupted."""

from __future__ import annotations

import json

from batchlfd.commands.common import console


def report_stats(args, scenario, device, slots, per_goal, unfinished=(), results_path=None) -> None:
    """The statistics of the goals in `per_goal`: a table and chart, or JSON; `unfinished`
    names the goals an interrupt left out."""
    from batchlfd.execute.stats import print_stats

    if args.format == "json":
        print(json.dumps(results_json(args, scenario, device, per_goal, False, unfinished, slots)))
        return
    at_once = f" ({slots} at once)" if slots < args.worlds else ""
    header = (
        f"{scenario.name}: {args.worlds} worlds per goal{at_once}, perturbations {args.perturb!r}, "
        f"seed {args.seed}, device {device}"
    )
    if unfinished:
        header += f"; interrupted, not run: {', '.join(unfinished)}"
    if per_goal:
        print_stats(console, per_goal, header)
    else:
        console.print(header, markup=False)
    if results_path is not None and per_goal:
        console.print(f"wrote {results_path}", markup=False)


def results_json(args, scenario, device, per_goal, with_worlds=True, unfinished=(), slots=None,
                 extra=None) -> dict:  # fmt: skip
    """The statistics as JSON (`batchlfd.execute.batch.results_json` with the options of
    ``stats``); `unfinished` names the goals an interrupt left out."""
    from batchlfd.execute.batch import BatchParameters
    from batchlfd.execute.batch import results_json as batch_json

    params = BatchParameters(
        goals=tuple(per_goal), worlds=args.worlds, perturb=args.perturb, seed=args.seed,
        device=device, planner=args.planner, max_replans=args.max_replans,
        start_jitter_m=args.start_jitter_m, dt_ms=args.dt_ms, batch=args.batch, extra=extra or {},
    )  # fmt: skip
    return batch_json(params, scenario, device, per_goal, unfinished, with_worlds,
                      events=getattr(args, "events", "failed"), slots=slots)  # fmt: skip


def write_results(args, scenario, device, per_goal, unfinished=(), path=None, slots=None,
                  extra=None) -> None:  # fmt: skip
    """Written after every goal (to a temporary file, then renamed): an interrupted batch
    keeps every goal already finished, and says which it left out (`unfinished_goals`)."""
    from batchlfd.files import atomic_write_text

    result = results_json(
        args, scenario, device, per_goal, unfinished=unfinished, slots=slots, extra=extra
    )
    atomic_write_text(path or args.out, json.dumps(result) + "\n")
