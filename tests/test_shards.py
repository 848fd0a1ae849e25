"""Shards of a statistics run: the same answer however a run is split, written as it goes,
resumable, and refused when the parameters differ."""

import json
import re
from importlib import resources
from itertools import pairwise
from pathlib import Path

import numpy as np
import pytest

from batchlfd.cli import main
from batchlfd.errors import UsageError
from batchlfd.execute.execution import BatchExecutor, WorldLog
from batchlfd.execute.shards import Shard, ShardResult, ShardStore, merge, plan_shards, shard_ranges
from batchlfd.execute.sim.worlds import Observation
from batchlfd.execute.stats import ModeResult, start_poses, summarise
from batchlfd.kernels.evaluator import PredicateEvaluator
from batchlfd.kernels.skills import SkillKind, SkillStatus
from batchlfd.learn.domain import build_domain
from batchlfd.pipeline import learn_from_files
from batchlfd.plan.planner import Planner
from batchlfd.plan.problem import scenario_goal
from batchlfd.scenario import load_scenario

DEMOS = sorted(Path(str(resources.files("batchlfd.scenarios").joinpath("demos"))).glob("thesis-goal*.jsonl"))
CARRY = np.array([0.17, 0.0, 0.2])

# The run every Newton test here (and tests/test_ray.py) compares with: 4 rollouts of goal1
# with the default perturbations, all 4 worlds at once, one shard per mode.
REFERENCE = ["stats", "--goal", "goal1", "--worlds", "4", "--perturb", "default", "--events", "all",
             "--planner", "pyperplan", "--dt-ms", "4", "--format", "json"]  # fmt: skip


def reference_result(tmp_path_factory) -> dict:
    """The reference run's results, computed once per test session (tests/test_ray.py reads
    the same file)."""
    path = tmp_path_factory.getbasetemp() / "reference-goal1" / "results.json"
    if not path.exists():
        assert main([*REFERENCE, "--out", str(path.parent) + "/"]) == 0
    return json.loads(path.read_text())


def comparable(result: dict) -> dict:
    """What must not depend on how a run was split: per (goal, mode) the statistics and
    every rollout's outcome, replans, actions and events. An event's `cached` flag is left
    out: whether a state was already planned depends on which rollouts ran before it."""
    out = {}
    for goal, modes in result["goals"].items():
        for mode, r in modes.items():
            worlds = [{**w, "events": [{k: v for k, v in e.items() if k != "cached"} for e in w["events"]]}
                      for w in r["per_world"]]  # fmt: skip
            keys = ("worlds", "successes", "success_rate", "wilson95", "mean_replans", "failures", "world_steps")
            out[f"{goal} {mode}"] = {k: r[k] for k in keys} | {"per_world": worlds}
    return out


# --- the shard plan, files and merge ------------------------------------------------------


def test_shard_ranges_cover_the_rollouts_in_even_ranges_of_at_least_the_size():
    for worlds in range(1, 40):
        for size in range(1, 12):
            ranges = shard_ranges(worlds, size)
            assert ranges[0][0] == 0 and ranges[-1][1] == worlds
            assert all(a[1] == b[0] for a, b in pairwise(ranges))
            sizes = [b - a for a, b in ranges]
            assert max(sizes) - min(sizes) <= 1
            assert min(sizes) >= min(size, worlds)
    names = [s.name for s in plan_shards(["goal 1/x", "goal2"], 4, 2)]
    assert len(names) == 8 and names[-1] == "goal2.error-handling.0000002-0000004"
    assert re.fullmatch(r"goal_1_x-[0-9a-f]{8}\.open-loop\.0000000-0000002", names[0])  # a safe file name


def fake_logs(first: int, outcomes: list[str]) -> list[WorldLog]:
    return [WorldLog(r, [{"kind": "stop", "outcome": o}], o, replans=r % 3, actions=4, steps=100 + 7 * r)
            for r, o in enumerate(outcomes, start=first)]  # fmt: skip


def fake_result(mode: str, logs: list[WorldLog], wall_s: float = 2.0) -> ModeResult:
    return ModeResult(mode=mode, **summarise(logs), planner_calls=2, cache_hits=3, wall_s=wall_s,
                      logs=logs, timing={"simulate": 1.5, "plan": 0.25}, slots=2)  # fmt: skip


def test_merged_shards_give_the_unsharded_statistics():
    outcomes = ["success", "unsolvable", "success", "goal-not-reached", "success", "physics", "success"]
    whole = summarise(fake_logs(0, outcomes))
    parts = [ShardResult(Shard("g", "error-handling", a, b), fake_result("error-handling", fake_logs(a, outcomes[a:b])),
                         started_at=100.0 + a, ended_at=103.0 + a)
             for a, b in shard_ranges(7, 2)]  # fmt: skip
    merged = merge(parts[::-1])  # any order
    assert {k: getattr(merged, k) for k in whole} == whole
    assert list(merged.failures) == list(whole["failures"])  # in the order the whole run meets them
    assert [log.world for log in merged.logs] == list(range(7))
    assert merged.planner_calls == 6 and merged.cache_hits == 9
    assert merged.timing == {"simulate": 4.5, "plan": 0.75}
    assert merged.wall_s == pytest.approx(8.0)  # 100..103, 103..106 and 105..108: 100..108
    one = parts[0]
    assert merge([one]) is one.result


def test_the_busy_fraction_is_the_share_of_simulated_world_steps_that_ran_a_rollout(tmp_path):
    """Two shards on 2 worlds: 100 + 107 and 114 + 121 rollout steps against 2 x 200 and
    2 x 150 world-steps simulated; merged, and read back from a shard file, it stays exact."""
    a = fake_result("open-loop", fake_logs(0, ["success", "success"]))
    b = fake_result("open-loop", fake_logs(2, ["success", "success"]))
    a.batch_steps, a.slot_steps = 200, 400
    b.batch_steps, b.slot_steps = 150, 300
    assert a.busy_fraction == pytest.approx((100 + 107) / 400)
    assert a.to_json()["busy_fraction"] == pytest.approx((100 + 107) / 400, abs=1e-4)
    parts = [ShardResult(Shard("g", "open-loop", 0, 2), a, 1.0, 2.0),
             ShardResult(Shard("g", "open-loop", 2, 4), b, 2.0, 3.0)]  # fmt: skip
    assert merge(parts).busy_fraction == pytest.approx((100 + 107 + 114 + 121) / 700)
    store = ShardStore(tmp_path, {"seed": 1})
    store.open(resume=False, shard_rollouts=2, explicit=False)
    store.write(parts[1])
    assert store.get(parts[1].shard).result.busy_fraction == pytest.approx(b.busy_fraction)
    # A result that does not know what was simulated says nothing.
    assert "busy_fraction" not in fake_result("open-loop", fake_logs(0, ["success"])).to_json()


def test_a_shard_file_reads_back_as_written(tmp_path):
    store = ShardStore(tmp_path, {"seed": 1})
    store.open(resume=False, shard_rollouts=2, explicit=False)
    done = ShardResult(Shard("goal1", "open-loop", 2, 4), fake_result("open-loop", fake_logs(2, ["success", "drop"])),
                       10.0, 12.5, "host:1:cpu")  # fmt: skip
    store.write(done)
    again = ShardStore(tmp_path, {"seed": 1})
    assert again.open(resume=True, shard_rollouts=5, explicit=False) == 2  # the directory's size
    back = again.get(done.shard)
    assert back.result.to_json() == done.result.to_json()
    assert [log.steps for log in back.result.logs] == [114, 121]
    assert (back.started_at, back.ended_at, back.worker) == (10.0, 12.5, "host:1:cpu")
    assert not list(tmp_path.glob("*.part"))  # written through a temporary file, renamed


def test_resume_refuses_a_directory_of_other_parameters_with_one_line(tmp_path):
    ShardStore(tmp_path, {"seed": 1, "worlds": 4}).open(resume=False, shard_rollouts=2, explicit=False)
    with pytest.raises(UsageError) as err:
        ShardStore(tmp_path, {"seed": 2, "worlds": 4}).open(resume=True, shard_rollouts=2, explicit=False)
    assert "\n" not in str(err.value) and "other parameters (seed: 1 there, 2 now)" in str(err.value)
    with pytest.raises(UsageError, match="--shard-rollouts 2, not 3"):
        ShardStore(tmp_path, {"seed": 1, "worlds": 4}).open(resume=True, shard_rollouts=3, explicit=True)
    # A shard file of another run's parameters among this run's: refused too.
    other = ShardStore(tmp_path / "other", {"seed": 9})
    other.open(resume=False, shard_rollouts=2, explicit=False)
    done = ShardResult(Shard("goal1", "open-loop", 0, 1), fake_result("open-loop", fake_logs(0, ["success"])))
    other.write(done)
    (tmp_path / "other" / (done.shard.name + ".shard.json")).rename(tmp_path / (done.shard.name + ".shard.json"))
    with pytest.raises(UsageError, match="was written by a run with other parameters"):
        ShardStore(tmp_path, {"seed": 1, "worlds": 4}).open(resume=True, shard_rollouts=2, explicit=False)
    # Shards without their run.json are not taken for anything, nor removed, by a resume.
    (tmp_path / "run.json").rename(tmp_path / "run.json.bak")
    with pytest.raises(UsageError, match=r"holds shard files but no run\.json"):
        ShardStore(tmp_path, {"seed": 1, "worlds": 4}).open(resume=True, shard_rollouts=2, explicit=False)
    # A fresh run (no --resume) starts over: the old shards go.
    ShardStore(tmp_path, {"seed": 2}).open(resume=False, shard_rollouts=2, explicit=False)
    assert not list(tmp_path.glob("*.shard.json"))


def test_mujoco_warps_deterministic_mode_is_a_run_parameter_only_when_on():
    from batchlfd.execute.shards import parameters_digest, run_parameters

    scenario = load_scenario("thesis")
    common = {"scenario": scenario, "domain_digest": "d", "planner": "pyperplan", "perturbations": {},
              "seed": 0, "worlds": 4, "max_replans": 5, "start_jitter_m": 0.0, "dt_ms": 4.0,
              "solver": "mujoco_warp"}  # fmt: skip
    plain, det = run_parameters(**common), run_parameters(**common, deterministic=True)
    assert "deterministic" not in plain and det == {**plain, "deterministic": True}
    assert parameters_digest(plain) != parameters_digest(det)  # a resume across the two is refused


def test_the_status_read_period_is_a_run_parameter_above_one_frame():
    # On CUDA the skill status is read every 10 frames, and an action's end is seen at the
    # first read after it: a directory written with another period must not be resumed.
    from batchlfd.execute.shards import run_parameters
    from batchlfd.execute.sim.config import SimConfig

    config = SimConfig()
    assert (config.status_read_frames(cuda=False), config.status_read_frames(cuda=True)) == (1, 10)
    common = {"scenario": load_scenario("thesis"), "domain_digest": "d", "planner": "pyperplan",
              "perturbations": {}, "seed": 0, "worlds": 4, "max_replans": 5,
              "start_jitter_m": 0.0, "dt_ms": 4.0, "solver": "mujoco_warp"}  # fmt: skip
    assert "status_read_frames" not in run_parameters(**common, status_read_frames=1)
    cuda = run_parameters(**common, status_read_frames=config.status_read_frames(cuda=True))
    assert cuda == {**run_parameters(**common), "status_read_frames": 10}
    # ... and there each command comes one status period after its look.
    assert (config.decides_while_stepping(cuda=False), config.decides_while_stepping(cuda=True)) == (False, True)
    assert "decide_while_stepping" not in run_parameters(**common, decide_while_stepping=False)
    assert run_parameters(**common, decide_while_stepping=True)["decide_while_stepping"] is True
    # ... and a world waits on its own planner call while the others step (never without
    # deciding while stepping).
    assert (config.plans_while_stepping(cuda=False), config.plans_while_stepping(cuda=True)) == (False, True)
    assert not SimConfig(plan_while_stepping=1).plans_while_stepping(cuda=False)
    assert not SimConfig(plan_while_stepping=0).plans_while_stepping(cuda=True)
    assert SimConfig(decide_while_stepping=1, plan_while_stepping=1).plans_while_stepping(cuda=False)
    assert "plan_while_stepping" not in run_parameters(**common, plan_while_stepping=False)
    assert run_parameters(**common, plan_while_stepping=True)["plan_while_stepping"] is True


def test_the_cli_refuses_to_resume_another_runs_directory_with_one_line(tmp_path, capsys):
    ShardStore(tmp_path, {"seed": 1}).open(resume=False, shard_rollouts=2, explicit=False)
    code = main(["stats", "--goal", "goal1", "--worlds", "2", "--planner", "pyperplan",
                 "--out", str(tmp_path), "--resume"])  # fmt: skip
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len([line for line in err if "error" in line]) == 1
    assert err[-1].startswith(f"batchlfd stats: error: --resume: {tmp_path} was written by a run with other parameters")
    assert main(["stats", "--goal", "goal1", "--worlds", "2", "--resume"]) == 2
    assert capsys.readouterr().err.strip().endswith("--resume needs --out: the run's directory, or the FILE.json beside its FILE.shards/")


def test_a_rollouts_start_pose_depends_on_the_rollout_alone():
    scenario = load_scenario("thesis")
    whole, _ = start_poses(scenario, 10, 0.02, seed=3)
    part, _ = start_poses(scenario, 4, 0.02, seed=3, first_rollout=5)
    more, _ = start_poses(scenario, 20, 0.02, seed=3)
    assert np.array_equal(part, whole[5:9]) and np.array_equal(more[:10], whole)
    assert not np.array_equal(whole[0], whole[1])
    assert np.abs(whole - start_poses(scenario, 10, 0.0, seed=3)[0]).max() <= 0.02


# --- the executor: a rollout's events do not depend on who runs beside it -------------------


class RolloutWorlds:
    """Cubes teleport when an action ends; each action of rollout r takes `durations[r]`
    steps (`run` advances like `ArmWorlds.run`). Which rollout a world runs comes from the
    perturber (`RolloutPerturber.restart`)."""

    def __init__(self, scenario, world_count, durations):
        self.edge = 0.05
        self.world_count, self.cube_count = world_count, len(scenario.cube_names)
        self.pos = np.repeat(scenario.robot_start.positions(scenario.cube_names)[None], world_count, 0)
        self.held = np.full(world_count, -1)
        self.durations = durations
        self.rollout = np.arange(world_count)
        self.remaining = np.zeros(world_count)
        self.current = [None] * world_count
        self.step_count = 0
        self.born = np.zeros(world_count, int)  # step count at each world's rollout's start
        self.timeline: dict[int, list[int]] = {}  # rollout -> its commands' steps since its start

    def command(self, kind, a, b, xy):
        for w in np.flatnonzero(kind):
            self.timeline.setdefault(int(self.rollout[w]), []).append(self.step_count - int(self.born[w]))
            self.remaining[w] = self.durations[self.rollout[w]]
            self.current[w] = (kind[w], a[w], b[w], xy[w].copy())

    def run(self, max_steps, until="all"):
        running = self.remaining > 0
        steps = min(max_steps, self.remaining[running].min()) if until == "any" else max_steps
        self.step_count += int(steps)
        self.remaining[running] -= steps
        for w in np.flatnonzero(running & (self.remaining <= 0)):
            self.apply(w, *self.current[w])
        status = np.where(self.remaining > 0, SkillStatus.RUNNING, SkillStatus.DONE)
        return np.where([c is not None for c in self.current], status, SkillStatus.IDLE)

    def apply(self, w, kind, a, b, xy):
        k = SkillKind(int(kind))
        if k in (SkillKind.PICK, SkillKind.UNSTACK):
            self.pos[w, a], self.held[w] = CARRY, a
        elif k == SkillKind.STACK:
            self.pos[w, a], self.held[w] = self.pos[w, b] + [0, 0, self.edge], -1
        else:
            self.pos[w, a], self.held[w] = [xy[0], xy[1], self.edge / 2], -1

    def reset_worlds(self, worlds, pos, quat):
        self.pos[worlds], self.held[worlds], self.remaining[worlds] = pos, -1, 0
        self.born[worlds] = self.step_count
        for w in worlds:
            self.current[w] = None

    def observe(self):
        w = self.world_count
        return Observation(self.pos.copy(), np.tile([0, 0, 0, 1.0], (w, self.cube_count, 1)),
                           np.tile(CARRY, (w, 1)), self.held >= 0, self.held.copy(),
                           np.isfinite(self.pos).all(axis=(1, 2)))  # fmt: skip


class GridRolloutWorlds(RolloutWorlds):
    """`RolloutWorlds` that, like `ArmWorlds` on CUDA, read the skill status only every
    `period` steps of the grid `start_status_grid` starts (and at the end of a call)."""

    def __init__(self, scenario, world_count, durations, period):
        super().__init__(scenario, world_count, durations)
        self.status_period_steps, self.origin = period, 0

    def start_status_grid(self):
        self.origin = self.step_count
        return self.status_period_steps

    def run(self, max_steps, until="all"):
        running = self.remaining > 0
        for step in range(max_steps):
            self.step_count += 1
            self.remaining[running] -= 1
            for w in np.flatnonzero(running & (self.remaining == 0)):
                self.apply(w, *self.current[w])
            read = (self.step_count - self.origin) % self.status_period_steps == 0 or step == max_steps - 1
            still = self.remaining[running] > 0
            if until != "steps" and read and (not still.any() or (until == "any" and not still.all())):
                break
        status = np.where(self.remaining > 0, SkillStatus.RUNNING, SkillStatus.DONE)
        return np.where([c is not None for c in self.current], status, SkillStatus.IDLE)


class SteppingRolloutWorlds(GridRolloutWorlds):
    """`GridRolloutWorlds` whose executor decides while they step (as `ArmWorlds` on CUDA):
    `advance` queues steps, and commands given meanwhile take effect after them."""

    decides_while_stepping = True

    def advance(self, max_steps, on_frame=None):
        self.run(max_steps, until="steps")

    def read_status(self):
        status = np.where(self.remaining > 0, SkillStatus.RUNNING, SkillStatus.DONE)
        return np.where([c is not None for c in self.current], status, SkillStatus.IDLE)


class RolloutPerturber:
    """Faults of each rollout, as `Perturber` draws them, by the rollout and its own counts:
    `knocks[(r, k)]` takes blue off red after rollout r's k-th action (the next action's
    precondition check fails); `glitches[r]` is how many of rollout r's first looks show
    blue hovering 8 mm above red (a dead end, waited out)."""

    def __init__(self, worlds, knocks=(), glitches=None):
        from batchlfd.execute.sim.perturbations import PerturbationSpec

        self.spec = PerturbationSpec()  # no controller faults: before_action draws nothing
        self.worlds, self.knocks, self.glitches = worlds, set(knocks), glitches or {}
        self.actions = np.zeros(worlds.world_count, int)
        self.looks = np.zeros(worlds.world_count, int)

    def restart(self, worlds, rollouts):
        self.worlds.rollout[worlds] = rollouts
        self.actions[worlds] = 0
        self.looks[worlds] = 0

    def before_action(self, kind):
        pass

    def between_actions(self, acted, held=None):
        moved = np.full(len(acted), -1)
        for w in np.flatnonzero(acted):
            self.actions[w] += 1
            if (self.worlds.rollout[w], self.actions[w]) in self.knocks:
                self.worlds.pos[w, 2] = [0.6, 0.3, 0.025]  # blue, from red to the table
                moved[w] = 2
        return moved, np.full(len(acted), -1)

    def noisy(self, obs, which=None):
        pos = obs.cube_pos_m.copy()
        for w in range(len(pos)) if which is None else which:
            if self.looks[w] < self.glitches.get(int(self.worlds.rollout[w]), 0):
                pos[w, 2, 2] += 0.008
            self.looks[w] += 1
        return Observation(pos, *(getattr(obs, f) for f in ("cube_quat_xyzw", "hand_pos_m", "hand_closed", "held", "finite")))


@pytest.fixture(scope="module")
def setup():
    scenario = load_scenario("thesis")
    schemas = learn_from_files(DEMOS)[0].schemas
    planner = Planner(build_domain(schemas), scenario.cube_names, "pyperplan")
    return scenario, schemas, planner, PredicateEvaluator(scenario.edges_m)


class PlanningSteppingRolloutWorlds(SteppingRolloutWorlds):
    """`SteppingRolloutWorlds` whose executor lets a world wait on its planner call while
    the others step (`SimConfig.plan_while_stepping`)."""

    plans_while_stepping = True


class LatePlanner:
    """A planner whose calls come in `delay` collects after they were asked (0: at the
    first), as worker processes slower than a status period would answer."""

    workers = 2

    def __init__(self, planner, delay):
        self.inner, self.delay = planner, delay
        self.open, self.answered, self.asked = {}, set(), []

    def __getattr__(self, name):
        return getattr(self.inner, name)

    def request(self, states, goal):
        goal, outs = frozenset(goal), []
        for state in states:
            key = (frozenset(state), goal)
            if key in self.answered or goal <= key[0]:
                outs.append(self.inner.plan(state, goal))
                continue
            if key not in self.open:
                self.open[key] = self.delay
                self.asked.append(key)
            outs.append(None)
        return outs

    def collect(self, until=None):
        for key, left in list(self.open.items()):
            if left == 0:
                del self.open[key]
                self.answered.add(key)
            else:
                self.open[key] = left - 1


def rollouts(setup, slots, first, count, period=None, stepping=False, planner=None):
    """(rollout, outcome, replans, actions, world-steps, events, its commands' steps since its
    start) of rollouts first..first+count-1 run on `slots` worlds, refilled; with `period`,
    worlds that read the skill status every `period` steps (and, `stepping`, step on while
    the executor decides; `stepping="plans"`, while it plans too, with `planner`)."""
    scenario, schemas, default_planner, evaluator = setup
    planner = planner or default_planner
    durations = [100, 300, 170, 230, 90, 410]
    if period is None:
        worlds = RolloutWorlds(scenario, slots, durations)
    else:
        kind = {False: GridRolloutWorlds, True: SteppingRolloutWorlds,
                "plans": PlanningSteppingRolloutWorlds}[stepping]  # fmt: skip
        worlds = kind(scenario, slots, durations, period)
    # Rollout 0 loses blue while rollout 1 is mid-action; rollout 3 starts on a dead end.
    perturber = RolloutPerturber(worlds, knocks={(0, 2), (2, 2), (4, 2)}, glitches={3: 4, 5: 2})
    pos = np.repeat(scenario.robot_start.positions(scenario.cube_names)[None], count, 0)
    quat = np.tile([0, 0, 0, 1.0], (count, len(scenario.cube_names), 1))
    ex = BatchExecutor(worlds, planner, schemas, evaluator, perturber, settle_steps=1000)
    logs = ex.run(scenario_goal(scenario, "goal3"), starts=(pos, quat), first_rollout=first)
    strip = lambda events: [{k: v for k, v in e.items() if k != "cached"} for e in events]  # noqa: E731
    return [(log.world, log.outcome, log.replans, log.actions, log.steps, strip(log.events),
             worlds.timeline[log.world]) for log in logs]  # fmt: skip


def test_a_rollouts_events_and_steps_do_not_depend_on_the_worlds_beside_it(setup):
    """Before, a world whose precondition check failed waited for another world's action to
    end before it replanned, a world waiting on a dead end looked again whenever another
    world's action ended, and a displacement in one world made every world that had just
    acted look again (drawing new observation noise): a rollout's steps and events depended
    on the batch it ran in (here rollout 0's third action started 300 steps into it among 3
    worlds, 200 alone; rollout 3's first at 210 among 3, 400 alone)."""
    alone = [r for k in range(6) for r in rollouts(setup, 1, k, 1)]
    assert [r[1] for r in alone] == ["success"] * 6
    assert [r[2] for r in alone] == [1, 0, 1, 0, 1, 0]  # each knock: one replan
    first_plans = [next(e for e in r[5] if e["kind"] == "plan") for r in alone]
    assert [e["status"] for e in first_plans] == ["solved", "solved", "solved", "unsolvable", "solved", "unsolvable"]
    kinds = [{e["perturbation"] for e in r[5] if e["kind"] == "perturbation"} for r in alone]
    # The knocks, and the glitches as observation noise the monitor saw wrong.
    assert kinds == [{"displace"}, set(), {"displace"}, {"observation_noise"}, {"displace"}, {"observation_noise"}]
    # Rollout 0's blue is knocked off after its second action: the precondition check of the
    # third fails on two looks, 100 steps apart (a tenth of the settle time), before it replans.
    assert alone[0][6][:3] == [0, 100, 300] and alone[3][6][0] == 400
    for slots in (1, 2, 3, 6):
        assert rollouts(setup, slots, 0, 6) == alone, f"{slots} worlds"
    assert rollouts(setup, 2, 0, 3) + rollouts(setup, 1, 3, 3) == alone  # two shards


def test_with_the_status_read_every_few_steps_a_rollout_still_does_not_depend_on_its_neighbours(setup):
    """On CUDA the skill status is read every 10 frames. Before, those reads were counted from
    the start of each simulate call, which other worlds' events set: a world learnt of its
    action's end at a point of its own timeline that depended on the batch (with 16 rollouts
    of goal1 on MuJoCo C, 12 of 16 equal in two shards and 8 refilled). Now every call starts
    and ends on one grid counted from the run's start, so each command falls on that grid of
    its own rollout's time."""
    alone = [r for k in range(6) for r in rollouts(setup, 1, k, 1, period=40)]
    assert [r[1] for r in alone] == ["success"] * 6
    assert all(t % 40 == 0 for r in alone for t in r[6])  # every command on the grid
    # 100-step actions, seen at the next read; the third after the second look at the knock
    assert alone[0][6][:3] == [0, 120, 360]
    for slots in (2, 3, 6):
        assert rollouts(setup, slots, 0, 6, period=40) == alone, f"{slots} worlds"
    assert rollouts(setup, 2, 0, 3, period=40) + rollouts(setup, 1, 3, 3, period=40) == alone


def test_deciding_while_the_worlds_step_each_command_comes_one_period_after_its_look(setup):
    """On CUDA the worlds step through the next status period while the host observes,
    checks and plans, and the commands decided take effect at its end: each rollout's
    command comes exactly one period after the look it was decided on, whatever the host
    took, so a rollout's events still do not depend on the worlds beside it."""
    alone = [r for k in range(6) for r in rollouts(setup, 1, k, 1, period=40, stepping=True)]
    assert [r[1] for r in alone] == ["success"] * 6
    assert all(t % 40 == 0 for r in alone for t in r[6])  # every command on the grid
    # The first plan is decided on the look at 0 and commanded at 40; the 100-step action
    # ends at 140, is seen at 160 and the next command comes at 200. The second ends at 300,
    # blue is knocked off, the third's check fails on the look at 320 and again on the one
    # at 440 (the first grid step 100 steps on: the period stepped meanwhile does not delay
    # it); the world replans on its next look, at 480, and the new plan's action comes at
    # 520 (waiting, it replans on a new look at once: 360 in all, against 520).
    assert alone[0][6][:3] == [40, 200, 520]
    waited = [r for k in range(6) for r in rollouts(setup, 1, k, 1, period=40)]
    assert [r[1:4] for r in alone] == [r[1:4] for r in waited]  # the same decisions
    for slots in (2, 3, 6):
        assert rollouts(setup, slots, 0, 6, period=40, stepping=True) == alone, f"{slots} worlds"
    assert rollouts(setup, 2, 0, 3, period=40, stepping=True) + rollouts(
        setup, 1, 3, 3, period=40, stepping=True) == alone


def test_a_planner_call_that_comes_within_the_period_changes_nothing(setup):
    """Planning while stepping, a call answered before the period the worlds step through
    has run is taken up in the same round: every rollout's events and steps are those of
    a run whose rounds wait for their calls."""
    waited = [r for k in range(6) for r in rollouts(setup, 1, k, 1, period=40, stepping=True)]
    for slots in (1, 3):
        late = LatePlanner(setup[2], delay=0)
        got = rollouts(setup, slots, 0, 6, period=40, stepping="plans", planner=late)
        assert got == waited, f"{slots} worlds"
        assert len(late.asked) == len(set(late.asked))  # each state asked once


def test_a_world_waits_on_its_slow_planner_call_while_the_others_step(setup):
    """A call answered two periods late holds its world still (no command) and the other
    worlds step on; it then goes on as if the call had come at once, two periods later,
    with the replan counted once and the same decisions."""
    waited = [r for k in range(6) for r in rollouts(setup, 1, k, 1, period=40, stepping=True)]
    late = LatePlanner(setup[2], delay=2)
    got = rollouts(setup, 3, 0, 6, period=40, stepping="plans", planner=late)
    assert [r[1:4] for r in got] == [r[1:4] for r in waited]  # outcome, replans, actions
    assert all(r[1] == "success" for r in got)
    # The first plan, asked at the look at 0, comes in at the round of 80: commanded at 120,
    # two periods after the 40 of a round that waits, and every later command of rollouts
    # 1 and 2 comes those 80 steps later. Rollout 0's replan after its knock is a new state,
    # another 80; rollout 4 meets only states asked before it began, and waits on none.
    later = lambda r, d: [t + d for t in waited[r][6]]  # noqa: E731
    assert got[1][6] == later(1, 80) and got[2][6] == later(2, 80)
    assert got[0][6] == later(0, 80)[:2] + later(0, 160)[2:]
    assert got[4][6] == waited[4][6]
    assert all(t % 40 == 0 for r in got for t in r[6])
    assert len(late.asked) == len(set(late.asked))


# --- Newton: a sharded, interrupted and resumed run equals the reference -------------------


@pytest.mark.slow
def test_a_sharded_refilled_interrupted_and_resumed_run_equals_the_unsharded_one(tmp_path_factory, monkeypatch, capsys):
    """Shards of 2 rollouts on 1 world at a time (refilled), stopped after three shards and
    resumed: every rollout's outcome, replans and events, and the merged statistics
    (rates, Wilson intervals, causes, world-steps), equal those of all 4 worlds at once."""
    import batchlfd.execute.stats as stats

    reference = reference_result(tmp_path_factory)
    out = tmp_path_factory.mktemp("sharded") / "r.json"
    real = stats.run_goal
    calls = []

    def stop_after_three(*args, **kwargs):
        if len(calls) == 3:
            raise KeyboardInterrupt
        calls.append(kwargs["rollouts"])
        return real(*args, **kwargs)

    monkeypatch.setattr(stats, "run_goal", stop_after_three)
    argv = [*REFERENCE, "--batch", "1", "--shard-rollouts", "2", "--out", str(out)]
    assert main(argv) == 130
    shards = sorted(p.name for p in out.with_suffix(".shards").glob("*.shard.json"))
    assert shards == ["goal1.error-handling.0000000-0000002.shard.json",
                      "goal1.open-loop.0000000-0000002.shard.json",
                      "goal1.open-loop.0000002-0000004.shard.json"]  # fmt: skip
    # A CPU run's parameters name neither of the CUDA-only ones, so its digest is as before.
    params = json.loads((out.with_suffix(".shards") / "run.json").read_text())["parameters"]
    assert params["solver"] == "mujoco_cpu" and not {"status_read_frames", "deterministic"} & set(params)
    assert json.loads(out.read_text())["interrupted"] is True if out.exists() else True
    monkeypatch.setattr(stats, "run_goal", real)
    capsys.readouterr()
    assert main([*REFERENCE, "--batch", "1", "--out", str(out), "--resume"]) == 0
    printed = json.loads(capsys.readouterr().out)
    result = json.loads(out.read_text())
    assert result["batch"] == 1 and result["shards"]["rollouts_per_shard"] == 2
    assert comparable(result) == comparable(reference)
    assert printed["goals"]["goal1"]["error-handling"]["world_steps"] == \
        reference["goals"]["goal1"]["error-handling"]["world_steps"]  # fmt: skip


def test_planners_sharing_a_cache_plan_a_state_once(setup):
    """What the Ray actors do through their shared plan-cache actor: a state one planner
    has planned is a cache hit for another, not a planner call."""
    from batchlfd.execute.ray_stats import SharedPlanCache
    from batchlfd.pipeline import robot_init_state

    scenario, schemas, _, _ = setup
    shared = SharedPlanCache()
    one, two = (Planner(build_domain(schemas), scenario.cube_names, "pyperplan", workers=1) for _ in range(2))
    one.cache.shared = two.cache.shared = shared
    init, goal = robot_init_state(scenario), scenario_goal(scenario, "goal3")
    first = one.plan_many([init, init], goal)
    again = two.plan_many([init], goal)
    assert (one.calls, two.calls, two.cache.hits) == (1, 0, 1)
    assert again[0].plan == first[0].plan and again[0].cached
    assert shared.stats() == {"entries": 1, "asked": 2, "found": 1}


def test_compare_results_finds_a_changed_event_and_refuses_summarised_worlds(tmp_path_factory, tmp_path, capsys):
    """benchmarks/compare_results.py, the check run between a single-process and a Ray run
    on a GPU: equal files compare equal; one moved event and a changed count are found."""
    import copy
    import runpy

    compare = runpy.run_path(str(Path(__file__).parents[1] / "benchmarks" / "compare_results.py"))["main"]
    reference = reference_result(tmp_path_factory)
    a, b, c = tmp_path / "a.json", tmp_path / "b.json", tmp_path / "c.json"
    a.write_text(json.dumps(reference))
    changed = copy.deepcopy(reference)
    world = changed["goals"]["goal1"]["error-handling"]["per_world"][1]
    world["events"][-1]["t_s"] += 0.02
    changed["goals"]["goal1"]["error-handling"]["world_steps"] += 1
    b.write_text(json.dumps(changed))
    summarised = copy.deepcopy(reference)
    del summarised["goals"]["goal1"]["open-loop"]["per_world"][0]["events"]
    c.write_text(json.dumps(summarised))
    assert compare([str(a), str(a)]) == 0
    capsys.readouterr()
    assert compare([str(a), str(b)]) == 1
    got = json.loads(capsys.readouterr().out)["goals"]["goal1 error-handling"]
    assert (got["rollouts"], got["same_outcome"], got["same_everything"]) == (4, 4, 3)
    assert got["first_differing"] == [world["world"]] and got["statistics_equal"]["world_steps"] is False
    parting = got["parting"][str(world["world"])]
    last = len(world["events"]) - 1
    assert parting["event"] == last and parting["outcome"] == [world["outcome"]] * 2
    before = reference["goals"]["goal1"]["error-handling"]["per_world"][1]["events"][-1]
    assert parting["events"] == [before, world["events"][-1]]
    assert compare([str(a), str(c)]) == 2
    assert "--events all" in capsys.readouterr().err
    fewer = copy.deepcopy(reference)
    del fewer["goals"]["goal1"]["open-loop"]
    c.write_text(json.dumps(fewer))
    assert compare([str(c), str(a)]) == 2
    assert "goal1 open-loop in one only" in capsys.readouterr().err
