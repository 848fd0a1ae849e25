"""Why did a rollout fail? Every perturbation kind, run on Newton, is named as the cause of
each world it made fail; the cause rules on hand-made logs; compact results; pose replays."""

import json
from importlib import resources
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from batchlfd.demo.recording import load_demonstration
from batchlfd.errors import BatchLfdError
from batchlfd.execute.execution import WorldLog
from batchlfd.execute.explain import cause_counts, explain
from batchlfd.execute.replay import PoseRecorder, Replay, ReplayChoice, save_replay
from batchlfd.execute.results import load_results
from batchlfd.execute.stats import ModeResult

DEMOS = sorted(
    Path(str(resources.files("batchlfd.scenarios").joinpath("demos"))).glob("thesis-goal*.jsonl")
)

# Each kind alone at rate 1, in the mode where it shows: open-loop, the physical ones break
# the goal; with error handling, observation noise makes the monitor see a wrong state.
KINDS = [
    ("grasp_failure=1", "open-loop"),
    ("drop=1", "open-loop"),
    ("placement_error=1:0.04", "open-loop"),
    ("displace=1:0.08", "open-loop"),
    ("out_of_reach=1:0.1", "open-loop"),
    ("observation_noise=1:0.02", "error-handling"),
]


@pytest.fixture(scope="module")
def every_kind(tmp_path_factory):
    """A results file with one rollout of goal1 per perturbation kind (one world, 4 ms steps)."""
    from batchlfd.execute.sim.perturbations import PerturbationSpec
    from batchlfd.execute.sim.worlds import ArmWorlds, SimConfig
    from batchlfd.execute.stats import run_goal
    from batchlfd.learn.domain import build_domain
    from batchlfd.pipeline import learn_from_files
    from batchlfd.plan.planner import Planner
    from batchlfd.scenario import load_scenario

    scenario = load_scenario("thesis")
    schemas = learn_from_files(DEMOS)[0].schemas
    planner = Planner(build_domain(schemas), scenario.cube_names, "pyperplan")
    sim = ArmWorlds(scenario.edges_m, 1, device="cpu", config=SimConfig.with_step(0.004))
    goals = {}
    for text, mode in KINDS:
        r = run_goal(scenario, "goal1", schemas, 1, PerturbationSpec.parse(text), 0, "cpu", 2,
                     planner, sim_worlds=sim, modes=(mode,))[mode]  # fmt: skip
        goals[text.split("=")[0]] = {mode: r.to_json(events="failed")}
    path = tmp_path_factory.mktemp("explain") / "results.json"
    path.write_text(json.dumps({"scenario": "thesis", "goals": goals}))
    return path


def test_each_perturbation_kind_is_named_as_the_cause_of_the_worlds_it_failed(every_kind):
    data = load_results(every_kind)  # the file passes the results schema
    for kind, modes in data["goals"].items():
        (result,) = modes.values()
        failed = [w for w in result["per_world"] if w["outcome"] != "success"]
        assert failed, f"{kind}: no world failed"
        for w in failed:
            assert w["cause"]["kind"] == kind, w["cause"]
            assert explain(w).kind == kind  # read again from the events alone
            fired = [e for e in w["events"] if e["kind"] == "perturbation"]
            assert fired and all(
                e["perturbation"] == kind and "t_s" in e and e["cube"] for e in fired
            )
        assert result["causes"] == {kind: len(failed)}


def test_perturbation_events_say_where_the_cube_went(every_kind):
    data = json.loads(every_kind.read_text())
    events = {k: [e for w in next(iter(m.values()))["per_world"] for e in w.get("events", [])
                  if e["kind"] == "perturbation"] for k, m in data["goals"].items()}  # fmt: skip
    for kind in ("grasp_failure", "drop", "placement_error"):
        assert all(len(e["to"]) == 3 and e["action"] for e in events[kind]), kind
    assert all(e["magnitude_m"] == pytest.approx(0.04, abs=1e-4) for e in events["placement_error"])
    for kind in ("displace", "out_of_reach"):
        assert all(
            len(e["from"]) == 3 and len(e["to"]) == 3 and e["magnitude_m"] > 0 for e in events[kind]
        )
    reach = events["out_of_reach"][0]
    assert np.hypot(*reach["to"][:2]) > 0.9  # beyond the arm's reach from its base
    noise = events["observation_noise"][0]
    assert noise["wrong"] and all(t[0] in "+-" for t in noise["wrong"])


def test_a_stop_says_which_goal_atoms_hold_and_which_do_not(every_kind):
    data = json.loads(every_kind.read_text())
    for modes in data["goals"].values():
        for w in next(iter(modes.values()))["per_world"]:
            stop = w["events"][-1]
            assert stop["kind"] == "stop"
            assert stop["goal_met"] == len(stop["goal_held"])
            assert stop["goal_unmet"] and not set(stop["goal_held"]) & set(stop["goal_unmet"])


# --- the rules, on hand-made logs ---------------------------------------------------------


def ev(kind, **data):
    return {"kind": kind, **data}


def world(events, outcome="replan-budget"):
    return {"world": 0, "outcome": outcome, "events": events}


def test_a_check_that_failed_on_a_misperceived_literal_is_observation_noise():
    events = [
        ev("perturbation", perturbation="displace", cube="red", t_s=1.0),
        ev(
            "perturbation",
            perturbation="observation_noise",
            cube="blue",
            magnitude_m=0.01,
            wrong=["-is_on_table(blue, table)"],
            t_s=2.0,
        ),
        ev(
            "check",
            check="pre",
            action="pick(blue)",
            ok=False,
            failed=["is_on_table(blue, table) expected true"],
            t_s=2.0,
        ),
        ev("stop", outcome="replan-budget"),
    ]
    cause = explain(world(events))
    assert cause.kind == "observation_noise"
    assert "pre-check pick(blue) failed" in cause.text and cause.text.endswith("stop replan-budget")


def test_a_failed_post_check_blames_its_own_actions_fault_over_an_earlier_one():
    events = [
        ev("perturbation", perturbation="displace", cube="blue", t_s=1.0),
        ev(
            "perturbation",
            perturbation="drop",
            action="stack(blue, green)",
            cube="blue",
            to=[0.3, 0.1, 0.025],
        ),
        ev(
            "check",
            check="post",
            action="stack(blue, green)",
            ok=False,
            failed=["is_above(blue, green) expected true"],
        ),
        ev("stop", outcome="replan-budget"),
    ]
    assert explain(world(events)).kind == "drop"


def test_open_loop_blames_the_earliest_fault_of_an_action_meant_for_an_unmet_atom():
    events = [
        ev("perturbation", perturbation="drop", action="release(blue)", cube="blue"),  # harmless
        ev(
            "perturbation",
            perturbation="placement_error",
            action="stack(green, red)",
            cube="green",
            magnitude_m=0.04,
        ),
        ev("perturbation", perturbation="drop", action="stack(blue, green)", cube="blue"),
        ev(
            "stop",
            outcome="goal-not-reached",
            goal_unmet=["is_above(blue, green)", "is_above(green, red)"],
        ),
    ]
    cause = explain(world(events, "goal-not-reached"))
    assert cause.kind == "placement_error" and "stack(green, red)" in cause.text


def test_without_a_perturbation_a_failed_skill_or_the_stop_is_the_cause():
    skill = [ev("action", action="pick(red)", status="failed"), ev("stop", outcome="replan-budget")]
    assert explain(world(skill)).kind == "skill"
    planner = [ev("stop", outcome="planner", reason="planner timed out after 10 s")]
    cause = explain(world(planner, "planner"))
    assert cause.kind == "planner" and "timed out" in cause.text
    assert explain({"world": 1, "outcome": "success", "events": []}).kind == "success"
    assert cause_counts([world(skill), world(planner, "planner"), world(skill)]) == {
        "skill": 2,
        "planner": 1,
    }


# --- compact results ----------------------------------------------------------------------


def mode_result(logs):
    return ModeResult(
        "error-handling", len(logs), sum(g.success for g in logs), 0.0, 0, 0, {}, 1.0, 0, logs
    )


def test_successful_worlds_are_summarised_and_failed_ones_kept_in_full():
    ok = WorldLog(0, [ev("plan", status="solved", plan=["pick(a)"]),
                      ev("perturbation", perturbation="displace", cube="a"),
                      ev("stop", outcome="success")], "success")  # fmt: skip
    bad = WorldLog(1, [ev("check", check="post", action="pick(a)", ok=False, failed=["x(a) expected true"]),
                       ev("stop", outcome="replan-budget")], "replan-budget")  # fmt: skip
    compact = mode_result([ok, bad]).to_json(events="failed")
    first, second = compact["per_world"]
    assert "events" not in first and first["summary"] == {
        "events": 3, "perturbations": {"displace": 1}, "failed_checks": 0, "plans": 1}  # fmt: skip
    assert second["events"] == bad.events and second["cause"]["kind"] == "replan-budget"
    assert compact["events_kept"] == "failed"
    assert "events" in mode_result([ok, bad]).to_json(events="all")["per_world"][0]


def test_a_summarised_successful_world_is_small_enough_for_65536_worlds():
    events = [ev("plan", status="solved", plan=["unstack(blue, red)"] * 6)]
    events += [ev("check", check="pre", action="pick(a)", ok=True, t_s=1.0)] * 12
    events += [ev("action", action="pick(a)", status="done", steps=1500, t_s=2.0)] * 6
    log = WorldLog(
        123456, [*events, ev("stop", outcome="success", goal_met=6)], "success", 0, 6, 9000
    )
    full = len(json.dumps(log.to_json()))
    small = len(json.dumps(log.to_json(events=False)))
    assert small < 200 and small * 8 < full
    assert 65536 * small < 16e6  # the successful worlds of a 65,536-world mode: under 16 MB


# --- pose replays -------------------------------------------------------------------------


def obs(w, n, z):
    return SimpleNamespace(
        cube_pos_m=np.full((w, n, 3), z), cube_quat_xyzw=np.tile([0, 0, 0, 1.0], (w, n, 1)),
        hand_pos_m=np.full((w, 3), z), hand_closed=np.zeros(w, bool), held=np.full(w, -1),
    )  # fmt: skip


def test_the_recorder_keeps_failed_rollouts_up_to_its_limit():
    rec = PoseRecorder(2, 3, 0.002, every_frames=5, choice=ReplayChoice("failed", limit=1),
                       frame_steps=1)
    rec.start(np.array([0, 1]), np.array([10, 11]), 1000)
    for k in range(1, 100):  # past the first buffer size (64 frames)
        rec.frame(obs(2, 3, 0.01 * k), np.array([True, True]), 1000 + 50 * k)
    rec.stop(0, WorldLog(10, outcome="success"))
    rec.stop(1, WorldLog(11, outcome="replan-budget"))
    rec.start(np.array([1]), np.array([12]), 6000)
    rec.frame(obs(2, 3, 0.5), np.array([False, True]), 6050)
    rec.stop(1, WorldLog(12, outcome="replan-budget"))  # over the limit
    (kept,) = rec.kept
    assert kept.rollout == 11 and len(kept.t_s) == 99
    assert kept.t_s[0] == pytest.approx(0.1) and kept.t_s[-1] == pytest.approx(9.9)
    assert kept.cube_pos_m[-1, 0, 2] == pytest.approx(0.99)


def test_a_replay_samples_its_own_rollout_time_whenever_its_world_began_it():
    # Frames of 10 steps, every third one kept: world 1 begins its rollout two frames after
    # world 0 (as a refilled world does), and still keeps frames 3, 6, 9, ... of its own.
    rec = PoseRecorder(2, 1, 0.002, every_frames=3, choice=ReplayChoice("all"), frame_steps=10)
    rec.start(np.array([0]), np.array([0]), 0)
    rec.start(np.array([1]), np.array([1]), 20)
    for step in range(10, 400, 10):
        active = np.array([True, step > 20])
        if len(rec.due(active, step)):
            rec.frame(obs(2, 1, step / 1000), active, step)
    rec.stop(0, WorldLog(0, outcome="physics"))
    rec.stop(1, WorldLog(1, outcome="physics"))
    a, b = rec.kept
    assert a.t_s.tolist() == pytest.approx([0.06 * k for k in range(1, 14)])
    assert b.t_s.tolist() == pytest.approx([0.06 * k for k in range(1, 13)])
    assert b.cube_pos_m[0, 0, 2] == pytest.approx(0.05)  # step 50: 30 steps into its rollout


def test_named_rollouts_are_kept_whatever_their_outcome():
    choice = ReplayChoice.parse("3,7")
    assert choice.wants(WorldLog(3, outcome="success"), kept=99)
    assert not choice.wants(WorldLog(4, outcome="physics"), kept=0)
    with pytest.raises(BatchLfdError, match="expected failed, all, or rollout numbers"):
        ReplayChoice.parse("some")


def test_a_replay_is_a_recording_with_its_events(tmp_path):
    log = WorldLog(5, [ev("stop", outcome="goal-not-reached", t_s=0.3)], "goal-not-reached")
    t = np.array([0.1, 0.2, 0.3])
    pos = np.random.default_rng(0).uniform(0, 0.5, (3, 2, 3))
    replay = Replay(5, t, pos, np.tile([0, 0, 0, 1.0], (3, 2, 1)), pos[:, 0], np.array([False, True, True]),
                    np.array([-1, 1, 1]), log)  # fmt: skip
    path = tmp_path / "goal1-open-loop-5.jsonl"
    save_replay(replay, path, ("red", "blue"), (0.05, 0.05), {"goal": "goal1", "mode": "open-loop"})
    demo = load_demonstration(path)
    assert demo.side == "robot" and demo.rate_hz == pytest.approx(10.0)
    assert np.allclose(demo.cube_pos_m, pos, atol=1e-4) and demo.held.tolist() == [-1, 1, 1]
    meta = demo.meta["replay"]
    assert meta["goal"] == "goal1" and meta["rollout"] == 5 and meta["events"] == log.events


def test_pose_buffers_beyond_the_memory_bound_are_refused_in_one_line():
    with pytest.raises(BatchLfdError, match="replay recording: 4000000 worlds need more than"):
        PoseRecorder(4_000_000, 8, 0.002, every_frames=1, choice=ReplayChoice(), frame_steps=1)


# --- the command line ---------------------------------------------------------------------


def test_stats_replay_writes_a_replay_of_each_failed_world_beside_the_results(tmp_path, capsys):
    from batchlfd.cli import main

    out = tmp_path / "run"
    args = ["stats", "--goal", "goal1", "--worlds", "1", "--perturb", "drop=1", "--dt-ms", "4",
            "--planner", "pyperplan", "--out", f"{out}/", "--replay", "--replay-every-ms", "100"]  # fmt: skip
    assert main(args) == 0
    assert "caused by drop 1" in capsys.readouterr().out
    data = load_results(out / "results.json")
    for mode, result in data["goals"]["goal1"].items():
        for w in result["per_world"]:
            if w["outcome"] == "success":
                assert "replay" not in w and "events" not in w
                continue
            demo = load_demonstration(out / w["replay"])
            meta = demo.meta["replay"]
            assert (meta["goal"], meta["mode"], meta["rollout"]) == ("goal1", mode, w["world"])
            assert meta["events"] == w["events"] and meta["outcome"] == w["outcome"]
            assert demo.rate_hz == pytest.approx(10.0)
            assert demo.t_s[-1] == pytest.approx(w["steps"] * 0.004, abs=0.1)


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--replay"], "--replay needs --out"),
        (
            ["--replay", "--out", "{tmp}/r/", "--replay-every-ms", "30"],
            "multiple of the 20 ms control frame",
        ),
        (["--replay", "x", "--out", "{tmp}/r/"], "expected failed, all, or rollout numbers"),
    ],
)
def test_bad_replay_options_are_one_line_errors(tmp_path, capsys, extra, message):
    from batchlfd.cli import main

    args = ["stats", "--goal", "goal1", "--worlds", "1", *[a.format(tmp=tmp_path) for a in extra]]
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1


# --- any file the loader accepts can be explained ------------------------------------------


def random_event(rng):
    kinds = ["plan", "check", "action", "perturbation", "stop"]
    values = [None, True, 3, -1.5, "x", "is_above(a, b) expected true", [], ["+is_on(a)"], [0.1, "y"],
              [0.1, 0.2, 0.3], {"a": 1}, {"a": [0.4, 0.1, 0.025, 0.0, 0.0, 0.0, 1.0]}]  # fmt: skip
    kind = rng.choice(kinds)
    required = {"plan": {"status": "solved", "plan": []}, "check": {"check": "pre", "action": "pick(a)", "ok": False},
                "action": {"action": "pick(a)"}, "perturbation": {"perturbation": rng.choice(
                    ["drop", "displace", "observation_noise", "grasp_failure", "placement_error", "?"]), "cube": "a"},
                "stop": {"outcome": rng.choice(["unsolvable", "planner", "success"])}}[kind]  # fmt: skip
    extra = {k: rng.choice(values) for k in rng.sample(
        ["failed", "to", "from", "magnitude_m", "t_s", "wrong", "goal_unmet", "seen", "action", "status", "reason",
         "poses", "held"],
        rng.randint(0, 5))}  # fmt: skip
    return {"kind": kind, **extra, **required}


def test_any_results_file_the_loader_accepts_is_explained_without_an_error(tmp_path):
    import os
    import random

    from batchlfd.report import event_line

    rng = random.Random(11)
    for case in range(int(os.environ.get("BATCHLFD_FUZZ_CASES", "25")) * 8):
        events = [random_event(rng) for _ in range(rng.randint(0, 8))]
        world_entry = {"world": case, "outcome": rng.choice(["success", "replan-budget", "physics"]),
                       "replans": 0, "actions": 0, "events": events}  # fmt: skip
        path = tmp_path / "r.json"
        path.write_text(json.dumps({"goals": {"g": {"open-loop": {"success_rate": 0.5, "per_world": [world_entry]}}}}))
        try:
            load_results(path)
        except BatchLfdError:
            continue
        cause = explain(world_entry)
        assert isinstance(cause.kind, str) and isinstance(cause.text, str)
        for e in events:
            if e["kind"] == "perturbation":
                assert isinstance(event_line(e), str)
