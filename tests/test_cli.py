"""The command line as a user meets it: outputs, exit codes and one-line errors."""

import json
from importlib import resources
from pathlib import Path

import pytest

from batchlfd.cli import main

DEMOS = sorted(str(p) for p in Path(str(resources.files("batchlfd.scenarios").joinpath("demos"))).glob("thesis-goal*.jsonl"))


@pytest.fixture(scope="module")
def domain_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("learned")
    assert main(["learn", *DEMOS, "-o", str(out), "--format", "json"]) == 0
    return out


def one_line_error(capsys, code, argv, pattern):
    assert main(argv) == code
    err = capsys.readouterr().err.strip()
    assert "Traceback" not in err
    assert len(err.splitlines()) == 1, err
    assert pattern in err, err


def test_learn_writes_domain_and_actions(domain_dir):
    actions = json.loads((domain_dir / "actions.json").read_text())["actions"]
    assert sorted(a["name"] for a in actions) == ["pick", "release", "stack", "unstack"]
    assert all(a["support"] == len(a["episodes"]) for a in actions)
    assert "(:action unstack" in (domain_dir / "domain.pddl").read_text()


def test_plan_json_and_problem_file(domain_dir, capsys):
    capsys.readouterr()
    code = main(["plan", "--domain", str(domain_dir / "domain.pddl"), "--goal", "goal1",
                 "--planner", "pyperplan", "--format", "json"])
    out = json.loads(capsys.readouterr().out)
    assert code == 0
    assert out["status"] == "solved" and out["planner"] == "pyperplan"
    assert out["plan"][0] == {"action": "unstack", "args": ["blue", "red"]}
    assert set(out) == {"status", "plan", "planner", "time_s", "reason"}
    assert "(:goal" in (domain_dir / "problem.pddl").read_text()


def test_plan_unsolvable_exit_code(tmp_path, capsys):
    from batchlfd.learn.domain import load_actions, write_domain

    learned = tmp_path / "full"
    assert main(["learn", *DEMOS, "-o", str(learned), "--format", "json"]) == 0
    schemas = [s for s in load_actions(learned / "actions.json") if s.name != "unstack"]
    write_domain(schemas, tmp_path / "no-unstack")
    capsys.readouterr()
    code = main(["plan", "--domain", str(tmp_path / "no-unstack" / "domain.pddl"), "--goal", "goal1",
                 "--format", "json"])
    out = json.loads(capsys.readouterr().out)
    assert code == 2 and out["status"] == "unsolvable"
    assert "unstack" in out["reason"]


def test_synth_writes_a_loadable_recording(tmp_path, capsys):
    out = tmp_path / "d.jsonl"
    assert main(["synth", "thesis", "--goal", "goal2", "-o", str(out), "--seed", "5", "--rate", "30"]) == 0
    assert main(["learn", str(out), "-o", str(tmp_path / "dom")]) == 0
    assert "unstack" in capsys.readouterr().out


def test_bad_inputs_give_one_line_errors(tmp_path, capsys, domain_dir):
    """Bad files exit 1, bad argument values 2 (README, exit codes); one line each."""
    bad = tmp_path / "bad.jsonl"
    bad.write_text(Path(DEMOS[0]).read_text().replace('"t":', '"time":', 1))
    one_line_error(capsys, 1, ["learn", str(bad), "-o", str(tmp_path)], "bad.jsonl:2: t: missing field")
    one_line_error(capsys, 2, ["synth", "thesis", "--goal", "goal9", "-o", str(tmp_path / "x.jsonl")],
                   "unknown goal 'goal9'")
    one_line_error(capsys, 2, ["plan", "--domain", str(domain_dir / "domain.pddl"), "--goal", "nope"],
                   "goals.nope: unknown goal")
    notpddl = tmp_path / "domain.pddl"
    notpddl.write_text("(define (domain")
    one_line_error(capsys, 1, ["plan", "--domain", str(notpddl), "--goal", "goal1"], "not a readable PDDL domain")
    one_line_error(capsys, 2, ["stats", "--goal", "goal1", "--worlds", "0"], "--worlds must be at least 1")
    one_line_error(capsys, 2, ["stats", "--goal", "goal7", "--worlds", "2"], "unknown goal 'goal7'")
    one_line_error(capsys, 2, ["stats", "--goal", "goal1", "--worlds", "2", "--batch", "0"],
                   "--batch must be at least 1")
    one_line_error(capsys, 2, ["stats", "--goal", "goal1", "--worlds", "2", "--dt-ms", "3"],
                   "--dt-ms: physics step 3 ms must divide the 20 ms control frame")
    one_line_error(capsys, 2, ["bench", "rollouts", "--preset", "gentle"],
                   "unknown perturbation preset 'gentle'")
    one_line_error(capsys, 2, ["bench", "rollouts", "--rollouts-per-world", "0"],
                   "rollouts per world must be at least 1")
    one_line_error(capsys, 2, ["stats", "--goal", "goal1", "--worlds", "2", "--perturb", "drop=1.5"],
                   "outside [0, 1]")
    one_line_error(capsys, 2, ["stats", "--goal", "goal1", "--worlds", "2", "--perturb", "wobble=0.1"],
                   "unknown perturbation 'wobble'")
    one_line_error(capsys, 2, ["stats", "--goal", "goal1", "--worlds", "2", "--perturb", "gentle"],
                   "neither a preset")
    one_line_error(capsys, 2, ["stats", "--goal", "goal1", "--worlds", "2", "--device", "cuda:7"],
                   "device 'cuda:7' is not available")


def test_no_complete_skill(tmp_path, capsys):
    lines = Path(DEMOS[0]).read_text().splitlines()
    short = tmp_path / "short.jsonl"
    short.write_text("\n".join(lines[:40]) + "\n")  # the idle start only
    one_line_error(capsys, 1, ["learn", str(short), "-o", str(tmp_path)], "no complete skill recognised")


def test_learn_skips_a_recording_with_nothing_recognised_and_reports_each(tmp_path, capsys):
    lines = Path(DEMOS[0]).read_text().splitlines()
    short = tmp_path / "short.jsonl"
    short.write_text("\n".join(lines[:40]) + "\n")
    capsys.readouterr()
    assert main(["learn", DEMOS[0], str(short), "-o", str(tmp_path), "--format", "json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert sorted(a["name"] for a in out["actions"]) == ["pick", "release", "stack", "unstack"]
    assert any(w.startswith(f"{short}: no complete skill recognised (frames 0-38") and
               w.endswith("skipped") for w in out["warnings"])  # fmt: skip
    reports = {Path(r["path"]).name: r for r in out["recordings"]}
    assert reports["short.jsonl"]["episodes"] == []
    assert [e["skill"] for e in reports[Path(DEMOS[0]).name]["episodes"]][:2] == ["unstack", "release"]
    assert all({"frame", "decision", "margin"} <= set(d) for r in reports.values()
               for d in r["close_decisions"])  # fmt: skip


def test_interrupted_bench_rollouts_prints_what_it_has(capsys, monkeypatch):
    """Ctrl-C (or timeout's SIGTERM) during `bench rollouts`: the finished rows and the
    latest progress row are still printed, and the exit code is 130."""
    import batchlfd.bench.rollouts as br

    def cut_short(device, worlds, rows=None, **kw):
        br._emit({"part": "rollouts", "mode": "open-loop", "successes": 4}, rows)
        br._emit({"part": "progress", "mode": "error-handling", "done": 2, "total": 4}, rows)
        raise KeyboardInterrupt

    monkeypatch.setattr(br, "run_rollout_bench", cut_short)
    assert main(["bench", "rollouts", "--format", "json"]) == 130
    out, err = capsys.readouterr()
    result = json.loads(out)
    assert result["interrupted"] is True
    assert [r["part"] for r in result["rows"]] == ["rollouts", "progress"]
    assert result["rows"][1]["done"] == 2
    assert err.strip().splitlines()[-1].startswith("batchlfd bench: interrupted")
    assert "Traceback" not in err
    assert main(["bench", "rollouts"]) == 130  # the human tables, with the flag as a line
    out = capsys.readouterr().out
    assert "interrupted: True" in out and "error-handling" in out


def test_bench_rollouts_ray_passes_its_options_to_the_scaling_run(capsys, monkeypatch):
    """`bench rollouts --ray`: the command hands its options to `ray_scaling` and prints the
    rows with the cluster; a cluster that is too small is a one-line error."""
    import batchlfd.bench.ray_scaling as rs

    seen = {}

    def scaling(address, worlds_per_actor, rollouts_per_world, rows=None, **kw):
        seen.update(address=address, worlds=worlds_per_actor, per_world=rollouts_per_world, **kw)
        if kw["max_actors"] == 9:
            raise ValueError("--ray-actors 9: the Ray cluster has 2 CPUs")
        rows.append({"part": "ray", "actors": 1, "rollouts_per_min": 10.0, "efficiency": 1.0})
        return "Ray cluster of 0 GPUs and 2 CPUs, actors on cpu", rows

    monkeypatch.setattr(rs, "ray_scaling", scaling)
    argv = ["bench", "rollouts", "--ray", "--worlds", "3", "--rollouts-per-world", "2",
            "--ray-actors", "2", "--planner", "pyperplan", "--dt-ms", "4", "--format", "json"]  # fmt: skip
    assert main(argv) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["machine"].startswith("Ray cluster of 0 GPUs and 2 CPUs")
    assert result["rows"][0]["rollouts_per_min"] == 10.0
    assert seen["address"] is None and (seen["worlds"], seen["per_world"]) == (3, 2)
    assert seen["max_actors"] == 2 and seen["planner_name"] == "pyperplan" and seen["dt_s"] == 0.004
    one_line_error(capsys, 2, [*argv[:-6], "--ray-actors", "9"], "the Ray cluster has 2 CPUs")


def test_interrupted_stats_reports_the_goals_that_finished(tmp_path, capsys, monkeypatch):
    """Ctrl-C (or timeout's SIGTERM) during `stats`: the goals already finished are printed
    and kept in --out, marked interrupted, the goal under way is named, and the exit is 130."""
    import batchlfd.execute.sim.worlds as worlds
    import batchlfd.execute.stats as stats

    def one_goal_then_interrupt(scenario, goal, *args, **kwargs):
        if goal != "goal1":
            raise KeyboardInterrupt
        return {m: stats.ModeResult(m, 2, ok, 0.0, 1, 1, {} if ok == 2 else {"goal-not-reached": 1},
                                    1.0, 100, [])
                for m, ok in (("open-loop", 1), ("error-handling", 2))}  # fmt: skip

    monkeypatch.setattr(stats, "run_goal", one_goal_then_interrupt)
    monkeypatch.setattr(worlds, "ArmWorlds", lambda *a, **k: object())
    monkeypatch.setattr(stats, "warm_up", lambda *a, **k: None)  # nothing to compile
    out_file = tmp_path / "r.json"
    argv = ["stats", "--goal", "goal1,goal2,goal3", "--worlds", "2"]
    assert main([*argv, "--format", "json", "--out", str(out_file)]) == 130
    out, err = capsys.readouterr()
    for result in (json.loads(out), json.loads(out_file.read_text())):
        assert result["interrupted"] is True
        assert result["unfinished_goals"] == ["goal2", "goal3"]
        assert result["goals"]["goal1"]["error-handling"]["successes"] == 2
    assert err.strip().splitlines()[-1] == ("batchlfd stats: interrupted during goal2; "
                                            "goals finished: goal1")  # fmt: skip
    assert "Traceback" not in err
    assert main(argv) == 130  # the human table of goal1, its header naming what did not run
    out = capsys.readouterr().out
    assert "interrupted, not run: goal2, goal3" in out and "goal1" in out


def test_stats_says_it_is_building_and_compiling_before_the_first_rollout(tmp_path, capsys, monkeypatch):
    """A fresh GPU machine spent minutes compiling before the first rollout, silently:
    stats says it builds the worlds and compiles (or loads) the kernels, and how long each
    took, before the rollouts start."""
    import batchlfd.execute.sim.worlds as worlds
    import batchlfd.execute.stats as stats

    monkeypatch.setattr(worlds, "ArmWorlds", lambda *a, **k: object())
    monkeypatch.setattr(stats, "warm_up", lambda *a, **k: None)
    monkeypatch.setattr(stats, "run_goal", lambda *a, **k: {m: stats.ModeResult(m, 1, 1, 0.0, 1, 0, {}, 1.0, 10, [])
                                                            for m in ("open-loop", "error-handling")})  # fmt: skip
    assert main(["stats", "--goal", "goal1", "--worlds", "1", "--format", "json"]) == 0
    err = capsys.readouterr().err
    assert "building 1 worlds on cpu; a first run on a machine compiles the kernels" in " ".join(err.split())
    assert "kernels compiled or loaded in" in err
