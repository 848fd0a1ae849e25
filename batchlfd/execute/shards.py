"""Shards of a statistics run: the plan that splits it, the files that keep it, the merge.

Each (goal, mode) of a run's rollouts 0 .. worlds-1 is split into consecutive ranges
(`shard_ranges`); a shard is one range of one goal and mode. A rollout's start pose and
perturbations depend on (seed, rollout) alone and every simulated world keeps its own time
(`BatchExecutor.run`), so a shard's per-rollout results are those the whole run gives for
its rollouts, whichever process, device slot or host ran it, and merging the shards of a
(goal, mode) in rollout order gives the unsharded statistics (`merge`).

A run's directory holds ``run.json`` (the parameters that decide the results, and the shard
size) and one ``*.shard.json`` per finished shard, each written atomically as soon as the
shard ends, with the digest of those parameters (`ShardStore`). A resumed run skips the
shards already there and refuses a directory written with other parameters.
"""

from __future__ import annotations

import hashlib
import json
import re
import socket
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field, replace
from itertools import pairwise
from pathlib import Path

from batchlfd.errors import BatchLfdError, UsageError
from batchlfd.execute.execution import REPLAN_BUDGET
from batchlfd.execute.stats import ModeResult, summarise
from batchlfd.files import atomic_write_text

MODES = ("open-loop", "error-handling")
RUN_FILE = "run.json"
SHARD_SUFFIX = ".shard.json"
FORMAT = "batchlfd-stats-shards"
VERSION = 1


@dataclass(frozen=True)
class Shard:
    """Rollouts `start` .. `stop - 1` of one goal and mode."""

    goal: str
    mode: str
    start: int
    stop: int

    @property
    def rollouts(self) -> int:
        return self.stop - self.start

    @property
    def name(self) -> str:
        """A file name for the shard: the goal as given where it is a safe file name, else
        made safe and told apart by a digest of it."""
        slug = re.sub(r"[^A-Za-z0-9_-]", "_", self.goal)[:40]
        if slug != self.goal:
            slug += "-" + hashlib.sha256(self.goal.encode()).hexdigest()[:8]
        return f"{slug}.{self.mode}.{self.start:07d}-{self.stop:07d}"

    def to_json(self) -> dict:
        return {"goal": self.goal, "mode": self.mode, "start": self.start, "stop": self.stop}


def shard_ranges(worlds: int, shard_rollouts: int) -> list[tuple[int, int]]:
    """Rollouts 0 .. worlds-1 in consecutive (start, stop) ranges of at least
    `shard_rollouts` each (all of them if fewer), as even as can be: 10 by 4 is 5, 5."""
    if worlds < 1 or shard_rollouts < 1:
        raise ValueError(f"need at least one rollout and one per shard, got {worlds} and {shard_rollouts}")
    count = max(1, worlds // shard_rollouts)
    base, extra = divmod(worlds, count)
    ranges, start = [], 0
    for k in range(count):
        stop = start + base + (1 if k < extra else 0)
        ranges.append((start, stop))
        start = stop
    return ranges


def plan_shards(goals: Sequence[str], worlds: int, shard_rollouts: int,
                modes: Sequence[str] = MODES) -> list[Shard]:  # fmt: skip
    """Every shard of a run, goal by goal, mode by mode, in rollout order (the order in
    which a single process runs them)."""
    ranges = shard_ranges(worlds, shard_rollouts)
    return [Shard(g, m, a, b) for g in goals for m in modes for a, b in ranges]


def smallest_shard(worlds: int, shard_rollouts: int) -> int:
    return min(b - a for a, b in shard_ranges(worlds, shard_rollouts))


def scenario_digest(scenario) -> str:
    """A digest of what a scenario says (cubes, table, robot, sides, arrangements, goals,
    presets), not of where it was read from."""
    return hashlib.sha256(repr(replace(scenario, source="", description="")).encode()).hexdigest()[:16]


def run_parameters(*, scenario, domain_digest: str, planner: str, perturbations: dict, seed: int,
                   worlds: int, max_replans: int, start_jitter_m: float, dt_ms: float,
                   solver: str, deterministic: bool = False,
                   status_read_frames: int = 1, decide_while_stepping: bool = False,
                   plan_while_stepping: bool = False) -> dict:  # fmt: skip
    """The parameters that decide a run's results (as JSON values). How the run is split
    (batch, shards, actors, devices of one kind) does not change them, so it is not here.
    `deterministic` (mujoco-warp's deterministic mode) and `decide_while_stepping` (each
    command one status period after its look, on CUDA) and `plan_while_stepping` (a world
    waits on its own planner call while the others step, so a rollout's timeline depends on
    how long its calls took) are named only when on, and
    `status_read_frames` (frames between skill status reads, 10 on CUDA) only when above
    1, so that the directories of runs without them keep their digest."""
    params = {
        "scenario": scenario.name, "scenario_digest": scenario_digest(scenario),
        "domain_digest": domain_digest, "planner": planner, "perturbations": perturbations,
        "seed": seed, "worlds": worlds, "max_replans": max_replans, "replan_budget": REPLAN_BUDGET,
        "start_jitter_m": start_jitter_m, "dt_ms": dt_ms, "solver": solver,
    }  # fmt: skip
    if deterministic:
        params["deterministic"] = True
    if status_read_frames > 1:
        params["status_read_frames"] = status_read_frames
    if decide_while_stepping:
        params["decide_while_stepping"] = True
    if plan_while_stepping:
        params["plan_while_stepping"] = True
    return json.loads(json.dumps(params))


def parameters_digest(params: dict) -> str:
    return hashlib.sha256(json.dumps(params, sort_keys=True).encode()).hexdigest()[:16]


@dataclass
class ShardResult:
    """A finished shard: its statistics (per-rollout logs included), when it ran (Unix
    seconds) and where."""

    shard: Shard
    result: ModeResult
    started_at: float = 0.0
    ended_at: float = 0.0
    worker: str = ""

    def to_json(self, params_digest: str) -> dict:
        return {
            "format": FORMAT + "/shard",
            "version": VERSION,
            "parameters_digest": params_digest,
            **self.shard.to_json(),
            "started_at": self.started_at,
            "ended_at": self.ended_at,
            "worker": self.worker,
            "result": self.result.to_json(with_worlds=True),
            "rollout_steps": [int(log.steps) for log in self.result.logs],
            "batch_steps": int(self.result.batch_steps),
            "slot_steps": int(self.result.slot_steps),
        }

    @classmethod
    def from_json(cls, data: dict) -> ShardResult:
        shard = Shard(data["goal"], data["mode"], int(data["start"]), int(data["stop"]))
        result = ModeResult.from_json(data["result"], data["rollout_steps"])
        result.batch_steps = int(data.get("batch_steps", 0))
        result.slot_steps = int(data.get("slot_steps", 0))
        return cls(shard, result, float(data["started_at"]), float(data["ended_at"]), data["worker"])


def worker_name(device: str) -> str:
    import os

    return f"{socket.gethostname()}:{os.getpid()}:{device}"


class ShardStore:
    """The shard files of one run under `directory`, for the parameters `params`."""

    def __init__(self, directory: str | Path, params: dict) -> None:
        self.directory = Path(directory)
        self.params = json.loads(json.dumps(params))  # as run.json will give them back
        self.digest = parameters_digest(self.params)
        self.done: dict[Shard, ShardResult] = {}

    def open(self, resume: bool, shard_rollouts: int, explicit: bool) -> int:
        """Start the run here. Fresh (`resume` False): the shard files and ``run.json`` of
        an earlier run are removed. Resumed: the directory's parameters must be these (a
        UsageError names the first that differs) and its finished shards are loaded (a
        directory with nothing in it starts afresh). Returns
        the shard size to use: a resumed run keeps the directory's unless `explicit`ly
        given, and then it must be the same."""
        self.directory.mkdir(parents=True, exist_ok=True)
        run_file = self.directory / RUN_FILE
        if resume and run_file.exists():
            stored = self._read(run_file)
            if stored.get("format") != FORMAT or stored.get("version") != VERSION:
                raise UsageError(f"--resume: {run_file} is not a batchlfd stats run file")
            old = stored.get("parameters", {})
            for key in sorted(set(old) | set(self.params)):
                if old.get(key) != self.params.get(key):
                    raise UsageError(
                        f"--resume: {self.directory} was written by a run with other parameters "
                        f"({key}: {_short(old.get(key))} there, {_short(self.params.get(key))} now)"
                    )
            stored_size = int(stored.get("shard_rollouts", shard_rollouts))
            if explicit and stored_size != shard_rollouts:
                raise UsageError(
                    f"--resume: {self.directory} was written with --shard-rollouts {stored_size}, "
                    f"not {shard_rollouts}"
                )
            shard_rollouts = stored_size
            self._load_shards()
        elif resume and self.shard_files():
            raise UsageError(f"--resume: {self.directory} holds shard files but no {RUN_FILE}")
        else:
            for path in self.shard_files():
                path.unlink()
        run = {"format": FORMAT, "version": VERSION, "parameters": self.params,
               "parameters_digest": self.digest, "shard_rollouts": shard_rollouts}  # fmt: skip
        atomic_write_text(run_file, json.dumps(run, indent=1) + "\n")
        return shard_rollouts

    def shard_files(self) -> list[Path]:
        return sorted(self.directory.glob("*" + SHARD_SUFFIX))

    def path(self, shard: Shard) -> Path:
        return self.directory / (shard.name + SHARD_SUFFIX)

    def _read(self, path: Path) -> dict:
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, ValueError) as exc:
            raise BatchLfdError(f"{path}: cannot read a shard run's file ({exc})") from None
        if not isinstance(data, dict):
            raise BatchLfdError(f"{path}: not a batchlfd stats run file")
        return data

    def _load_shards(self) -> None:
        for path in self.shard_files():
            data = self._read(path)
            if data.get("parameters_digest") != self.digest:
                raise UsageError(
                    f"--resume: {path} was written by a run with other parameters "
                    f"(digest {_short(data.get('parameters_digest'))}, this run's {self.digest})"
                )
            try:
                done = ShardResult.from_json(data)
            except (KeyError, TypeError, ValueError) as exc:
                raise BatchLfdError(f"{path}: not a complete shard file ({type(exc).__name__}: {exc})") from None
            if path.name != done.shard.name + SHARD_SUFFIX:
                raise BatchLfdError(f"{path}: holds shard {done.shard.name}, not the one its name says")
            self.done[done.shard] = done

    def get(self, shard: Shard) -> ShardResult | None:
        return self.done.get(shard)

    def write(self, done: ShardResult) -> None:
        """Keep a finished shard, written at once (atomically: a crash leaves the old file or
        none, never half of one)."""
        atomic_write_text(self.path(done.shard), json.dumps(done.to_json(self.digest)) + "\n")
        self.done[done.shard] = done


def _short(value, limit: int = 60) -> str:
    text = json.dumps(value, sort_keys=True)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def busy_seconds(spans: Iterable[tuple[float, float]]) -> float:
    """The length of the union of (start, end) intervals: the time some shard was running."""
    total, end = 0.0, None
    for a, b in sorted(spans):
        if end is None or a > end:
            total += b - a
            end = b
        elif b > end:
            total += b - end
            end = b
    return total


def merge(parts: Sequence[ShardResult]) -> ModeResult:
    """One (goal, mode)'s statistics from its shards (any order): rates, intervals,
    replans, causes and world-steps from the per-rollout logs in rollout order, as the
    unsharded run computes them; planner calls, cache hits and time split summed; the wall
    time is the time during which some shard ran. A single shard is returned as it is."""
    if not parts:
        raise ValueError("no shard to merge")
    parts = sorted(parts, key=lambda p: p.shard.start)
    modes = {p.result.mode for p in parts}
    if len(modes) != 1:
        raise ValueError(f"shards of different modes: {sorted(modes)}")
    for a, b in pairwise(parts):
        if a.shard.stop != b.shard.start:
            raise ValueError(f"shards {a.shard.name} and {b.shard.name} do not meet")
    if len(parts) == 1:
        return parts[0].result
    results = [p.result for p in parts]
    if all(len(r.logs) == r.worlds for r in results):
        summary = summarise([log for r in results for log in r.logs])
    else:  # results without their logs: what their totals give
        worlds = sum(r.worlds for r in results)
        failures: dict = {}
        for r in results:
            for k, v in r.failures.items():
                failures[k] = failures.get(k, 0) + v
        summary = {
            "worlds": worlds,
            "successes": sum(r.successes for r in results),
            "mean_replans": sum(r.mean_replans * r.worlds for r in results) / worlds if worlds else 0.0,
            "failures": failures,
            "world_steps": sum(r.world_steps for r in results),
        }
    timing: dict = {}
    for r in results:
        for k, v in r.timing.items():
            timing[k] = round(timing.get(k, 0.0) + v, 3)
    timed = all(p.ended_at > p.started_at > 0 for p in parts)
    wall = busy_seconds((p.started_at, p.ended_at) for p in parts) if timed else sum(r.wall_s for r in results)
    return replace(
        results[0],
        **summary,
        planner_calls=sum(r.planner_calls for r in results),
        cache_hits=sum(r.cache_hits for r in results),
        wall_s=wall,
        logs=[log for r in results for log in r.logs],
        timing=timing,
        slots=max(r.slots or r.worlds for r in results),
        slot_rollout=[],
        batch_steps=sum(r.batch_steps for r in results),
        slot_steps=sum(r.slot_steps for r in results),
    )


@dataclass
class RunResults:
    """The shards of a run as they finish, and each goal's merged statistics once all of its
    shards are in."""

    goals: Sequence[str]
    plan: Sequence[Shard]
    done: dict = field(default_factory=dict)  # Shard -> ShardResult

    def add(self, done: ShardResult) -> None:
        self.done[done.shard] = done

    def goal_done(self, goal: str) -> bool:
        return all(s in self.done for s in self.plan if s.goal == goal)

    def per_goal(self) -> dict:
        """{goal: {mode: ModeResult}} of the goals whose shards are all in, in goal order."""
        out = {}
        for goal in self.goals:
            if not self.goal_done(goal):
                continue
            modes = {}
            for mode in dict.fromkeys(s.mode for s in self.plan if s.goal == goal):
                modes[mode] = merge([self.done[s] for s in self.plan if s.goal == goal and s.mode == mode])
            out[goal] = modes
        return out
