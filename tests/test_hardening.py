"""Bad and hostile input: no traceback, a documented exit code, one line naming the file.

A seeded fuzzer mutates the shipped recordings, the scenario, a learned domain and its
actions.json, and draws argument lists; every run must end with an exit code of the README's
set and, on error, one line on stderr (naming the file when a file was at fault). It runs
small here; ``BATCHLFD_FUZZ_CASES=N`` runs N cases of each kind. After it, one regression test
for each problem found by hand.
"""

from __future__ import annotations

import json
import os
import random
from importlib import resources
from pathlib import Path

import pytest

from batchlfd.cli import main
from batchlfd.execute import stats as stats_module

DEMOS = Path(str(resources.files("batchlfd.scenarios").joinpath("demos")))
THESIS = Path(str(resources.files("batchlfd.scenarios").joinpath("thesis.toml"))).read_text()
CASES = int(os.environ.get("BATCHLFD_FUZZ_CASES", "25"))
DOCUMENTED = {0, 1, 2, 3, 4, 5, 130}


class WouldRun(BaseException):
    """Raised instead of running a batch: the arguments were accepted."""


@pytest.fixture(autouse=True)
def no_batches(monkeypatch):
    """Accepted arguments stop where the simulation would be built or run."""
    import batchlfd.execute.sim.worlds as worlds

    def refuse(*args, **kwargs):
        raise WouldRun

    monkeypatch.setattr(stats_module, "run_goal", refuse)
    monkeypatch.setattr(worlds, "ArmWorlds", refuse)
    from batchlfd.bench import learn as bench_learn
    from batchlfd.bench import planner as bench_planner
    from batchlfd.bench import predicates as bench_predicates
    from batchlfd.bench import recognition as bench_recognition
    from batchlfd.bench import rollouts as bench_rollouts

    for module, name in ((bench_predicates, "run_predicate_bench"), (bench_rollouts, "run_rollout_bench"),
                         (bench_rollouts, "step_sweep"), (bench_planner, "fig7"),
                         (bench_learn, "run_learn_bench"), (bench_recognition, "run_recognition_bench")):  # fmt: skip
        monkeypatch.setattr(module, name, refuse)


@pytest.fixture(scope="module")
def short_demo(tmp_path_factory) -> Path:
    """The first 420 frames of goal1 (an Unstack and a Release): quick to learn from."""
    lines = (DEMOS / "thesis-goal1.jsonl").read_text().splitlines()
    path = tmp_path_factory.mktemp("demo") / "short.jsonl"
    path.write_text("\n".join(lines[:421]) + "\n")
    return path


@pytest.fixture(scope="module")
def learned(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("learned")
    assert main(["learn", *map(str, sorted(DEMOS.glob("thesis-goal*.jsonl"))), "-o", str(out),
                 "--format", "json"]) == 0  # fmt: skip
    return out


def run(capsys, argv) -> tuple[int, str]:
    capsys.readouterr()
    try:
        code = main(argv)
    except WouldRun:
        code = 0
    except SystemExit as exc:  # argparse
        code = exc.code
    return code, capsys.readouterr().err


def assert_clean(code: int, err: str, argv, file: Path | None = None) -> None:
    assert code in DOCUMENTED, (code, err, argv)
    assert "Traceback" not in err and "internal error" not in err, (err, argv)
    if code != 0:
        lines = [ln for ln in err.splitlines() if ln.strip()]
        assert len(lines) == 1, (err, argv)
        if file is not None and code == 1:
            assert file.name in lines[0], (lines[0], argv)


# --- the fuzzer ----------------------------------------------------------------------------

NASTY = ["NaN", "Infinity", "-1e999", "9" * 5000, "9" * 400, '"x"', "null", "true", "[]", "{}",
         '"\u2028"', '"[/]"', '"table"', "-0", "1e-300"]  # fmt: skip


def mutate_text(rng: random.Random, text: str) -> bytes:
    """One random corruption of a text file: bytes, tokens, lines, structure or encoding."""
    kind = rng.randrange(9)
    pos = rng.randrange(max(1, len(text)))
    if kind == 0:  # cut anywhere
        return text[:pos].encode()
    if kind == 1:  # random bytes in the middle
        return text[:pos].encode() + bytes(rng.randrange(256) for _ in range(rng.randint(1, 8))) + text[pos:].encode()
    if kind == 2:  # a number replaced by something nasty
        import re

        numbers = list(re.finditer(r"-?\d+(\.\d+)?(e-?\d+)?", text))
        if numbers:
            m = rng.choice(numbers)
            return (text[: m.start()] + rng.choice(NASTY) + text[m.end() :]).encode()
        return text.encode()
    if kind == 3:  # a key renamed
        import re

        keys = list(re.finditer(r'"([a-z_]+)"\s*:|^([a-z_]+)\s*=', text, re.M))
        if keys:
            m = rng.choice(keys)
            return (text[: m.start()] + text[m.start() : m.end()].replace("_", "X", 1) + text[m.end() :]).encode()
        return text.encode()
    if kind == 4:  # lines shuffled or dropped
        lines = text.splitlines()
        i, j = rng.randrange(len(lines)), rng.randrange(len(lines))
        lines[i], lines[j] = lines[j], lines[i]
        if rng.random() < 0.5:
            del lines[rng.randrange(len(lines))]
        return "\n".join(lines).encode()
    if kind == 5:  # deep nesting
        return (text[:pos] + "[" * 50_000 + text[pos:]).encode()
    if kind == 6:  # another encoding
        return text.encode(rng.choice(["utf-16", "utf-32", "latin-1"]), errors="replace")
    if kind == 7:  # a character deleted
        return (text[:pos] + text[pos + 1 :]).encode()
    return (text[:pos] + rng.choice(NASTY) + text[pos:]).encode()


def test_fuzz_recordings(tmp_path, capsys, short_demo):
    rng = random.Random(1)
    text = short_demo.read_text()
    for k in range(CASES):
        path = tmp_path / f"rec{k}.jsonl"
        path.write_bytes(mutate_text(rng, text))
        argv = ["learn", str(path), "-o", str(tmp_path / "out")]
        assert_clean(*run(capsys, argv), argv, path)


def test_fuzz_scenarios(tmp_path, capsys, learned):
    rng = random.Random(2)
    for k in range(CASES):
        path = tmp_path / f"sc{k}.toml"
        path.write_bytes(mutate_text(rng, THESIS))
        argv = ["plan", "--domain", str(learned / "domain.pddl"), "--scenario", str(path),
                "--goal", "goal1", "--planner", "pyperplan", "-o", str(tmp_path / "p")]  # fmt: skip
        assert_clean(*run(capsys, argv), argv, path)


def test_fuzz_domains_and_actions(tmp_path, capsys, learned):
    rng = random.Random(3)
    sources = {"pddl": (learned / "domain.pddl").read_text(),
               "json": (learned / "actions.json").read_text()}  # fmt: skip
    for k in range(CASES):
        ext = rng.choice(["pddl", "json"])
        path = tmp_path / f"dom{k}.{ext}"
        path.write_bytes(mutate_text(rng, sources[ext]))
        if ext == "pddl":
            argv = ["plan", "--domain", str(path), "--goal", "goal1", "--planner", "pyperplan",
                    "-o", str(tmp_path / "p")]  # fmt: skip
        else:
            argv = ["stats", "--domain", str(path), "--goal", "goal1", "--worlds", "1"]
        assert_clean(*run(capsys, argv), argv, path)


FLAGS = {
    "stats": {"--worlds": "n", "--batch": "n", "--seed": "n", "--max-replans": "n",
              "--dt-ms": "f", "--start-jitter-m": "f", "--perturb": "p", "--goal": "g",
              "--device": "d", "--out": "o", "--planner": "pl"},
    "synth": {"--rate": "f", "--noise-mm": "f", "--seed": "n", "--goal": "g", "-o": "o"},
    "bench": {"--batches": "n", "--cubes": "n", "--repeat": "n", "--runs": "n",
              "--rollouts-per-world": "n", "--demos": "n", "--jitter-mm": "f", "--dt-ms": "f"},
    "plan": {"--timeout": "f", "--goal": "g", "--planner": "pl", "-o": "o"},
}
VALUES = {
    "n": ["0", "-1", "1", "2", "10" * 30, "1e3", "x", "9" * 5000, "1000000000000"],
    "f": ["0", "-1", "inf", "nan", "1e-300", "0.0001", "3", "2", "1e9", "x", "1e999"],
    "p": ["default", "gentle", "drop=2.0", "placement_error=1.0:inf", "drop=0.1:x", "=", "a=b=c"],
    "g": ["goal1", "goal7", "", ",", "[/]"],
    "d": ["cpu", "cuda", "cuda:7", "tpu", "[bold]"],
    "o": ["/proc/x/s.json", "/dev/null", ".", "[/]/out.json", "out/x.json"],
    "pl": ["pyperplan", "ff", ""],
}


def test_fuzz_arguments(tmp_path, capsys, learned, monkeypatch):
    monkeypatch.chdir(tmp_path)
    rng = random.Random(4)
    for _ in range(CASES * 2):
        command = rng.choice(list(FLAGS))
        argv = [command]
        if command == "synth":
            argv.append("thesis")
        if command == "bench":
            argv.append(rng.choice(["predicates", "rollouts", "planner", "learn", "recognition"]))
        if command == "plan":
            argv += ["--domain", str(learned / "domain.pddl")]
        for flag in rng.sample(list(FLAGS[command]), rng.randint(1, 4)):
            argv += [flag, rng.choice(VALUES[FLAGS[command][flag]])]
        if command == "synth" and "-o" not in argv:
            argv += ["-o", "synth.jsonl"]
        code, err = run(capsys, argv)
        assert_clean(code, err, argv)


# --- regressions ---------------------------------------------------------------------------


def test_outputs_are_checked_before_any_work(tmp_path, capsys):
    a_file = tmp_path / "afile"
    a_file.write_text("x")
    for out, message in (("/proc/x/s.json", "--out: cannot write in /proc/x"),
                         (f"{a_file}/s.json", "--out: cannot write in")):  # fmt: skip
        code, err = run(capsys, ["stats", "--goal", "goal1", "--worlds", "1", "--out", out])
        assert code == 2 and message in err, err  # WouldRun was never reached


def test_output_paths(tmp_path, capsys, short_demo, learned):
    a_file = tmp_path / "f.txt"
    a_file.write_text("x")
    code, err = run(capsys, ["learn", str(short_demo), "-o", str(a_file)])
    assert code == 2 and "exists and is not a directory" in err
    code, err = run(capsys, ["learn", str(short_demo), "-o", "/dev/null"])
    assert code == 2 and "not a directory" in err
    code, err = run(capsys, ["synth", "thesis", "--goal", "goal1", "-o", "/dev/null"])
    assert code == 2 and "not a regular file" in err
    code, err = run(capsys, ["synth", "thesis", "--goal", "goal1", "-o", str(tmp_path)])
    assert code == 2 and "is a directory" in err
    deep = tmp_path / "new" / "dir" / "d.jsonl"  # a missing parent is created
    assert run(capsys, ["synth", "thesis", "--goal", "goal1", "-o", str(deep), "--rate", "30"])[0] == 0
    assert deep.is_file()
    code, err = run(capsys, ["plan", "--domain", str(learned / "domain.pddl"), "--goal", "goal1",
                             "--scenario", str(tmp_path), "-o", str(tmp_path)])  # fmt: skip
    assert code == 1 and "is a directory" in err


def test_markup_in_names_and_paths_is_printed_as_is(tmp_path, capsys, short_demo):
    out = tmp_path / "[/]out[bold]"
    code = main(["learn", str(short_demo), "-o", str(out)])
    printed = capsys.readouterr().out
    assert code == 0
    assert "[/]out[bold]" in printed.replace("\n", "")
    scenario = tmp_path / "odd.toml"
    scenario.write_text(THESIS.replace('name = "thesis"', 'name = "[/]odd[link=x]"', 1))
    code = main(["plan", "--domain", str(out / "domain.pddl"), "--scenario", str(scenario),
                 "--goal", "goal1", "--planner", "pyperplan"])  # fmt: skip
    assert "[/]odd[link=x]" in capsys.readouterr().out


def test_numbers_that_do_not_fit(capsys):
    for argv, message in (
        (["stats", "--goal", "goal1", "--worlds", str(10**12)], "would need about"),
        (["stats", "--goal", "goal1", "--worlds", "2", "--start-jitter-m", "inf"], "finite"),
        (["stats", "--goal", "goal1", "--worlds", "2", "--seed", "-1"], "must be zero or more"),
        (["stats", "--goal", "goal1", "--worlds", "2", "--max-replans", "-1"], "must be zero or more"),
        (["stats", "--goal", "goal1", "--worlds", "2", "--dt-ms", "0.0001"], "too short"),
        (["stats", "--goal", "goal1", "--worlds", "2", "--dt-ms", "1e-300"], "too short"),
        (["stats", "--goal", "goal1", "--worlds", "2", "--perturb", "placement_error=1.0:inf"], "outside"),
        (["stats", "--goal", "goal1", "--worlds", "9" * 5000], "expected a whole number"),
        (["synth", "thesis", "--goal", "goal1", "-o", "x.jsonl", "--rate", "1e9"], "at most 1000 Hz"),
        (["synth", "thesis", "--goal", "goal1", "-o", "x.jsonl", "--noise-mm", "inf"], "finite"),
        (["bench", "predicates", "--batches", "0"], "must be positive"),
        (["bench", "rollouts", "--worlds", "-3"], "must be positive"),
        (["stats", "--goal", "goal1", "--worlds", "2", "--device", "cuda"], "--device"),
    ):
        code, err = run(capsys, argv)
        assert code == 2 and message in err and len(err.strip().splitlines()) == 1, (argv, err)


def test_deterministic_on_the_cpu_says_it_has_no_effect(capsys):
    # Stopped by the memory check right after the note: the note comes before any work.
    code, err = run(capsys, ["stats", "--goal", "goal1", "--worlds", str(10**12), "--deterministic"])
    assert code == 2 and err.splitlines()[0] == (
        "batchlfd stats: --deterministic has no effect on the CPU (MuJoCo C repeats exactly already)"
    )


def test_actions_files_and_domains_outside_the_vocabulary(tmp_path, capsys, learned):
    actions = json.loads((learned / "actions.json").read_text())
    cases = {
        "empty.json": ({"actions": []}, "has no actions"),
        "pred.json": ("predicate", "unknown predicate"),
        "type.json": ("type", "unknown type"),
        "param.json": ("param", "neither a parameter"),
    }
    for name, (change, message) in cases.items():
        data = json.loads(json.dumps(actions))
        if change == "predicate":
            data["actions"][0]["preconditions"][0]["predicate"] = "is_flying"
        elif change == "type":
            data["actions"][0]["parameters"][0]["type"] = "ball"
        elif change == "param":
            data["actions"][0]["effects"][0]["args"] = ["?z"]
        elif isinstance(change, dict):
            data = change
        (tmp_path / name).write_text(json.dumps(data))
        code, err = run(capsys, ["stats", "--domain", str(tmp_path / name), "--goal", "goal1", "--worlds", "1"])
        assert code == 1 and message in err and name in err, (name, err)
    nocube = tmp_path / "nocube.pddl"
    nocube.write_text("(define (domain x-domain) (:requirements :strips :typing) (:types hand)"
                      " (:constants gripper - hand) (:predicates (is_gripper_empty ?h - hand))"
                      " (:action wave :parameters (?h - hand) :precondition (is_gripper_empty ?h)"
                      " :effect (not (is_gripper_empty ?h))))")  # fmt: skip
    code, err = run(capsys, ["plan", "--domain", str(nocube), "--goal", "goal1", "--planner", "pyperplan",
                             "-o", str(tmp_path / "p")])  # fmt: skip
    assert code == 2 and not err  # unsolvable with that domain, and said so on stdout


def test_chart_without_matplotlib_is_refused_before_benchmarking(capsys, monkeypatch, tmp_path):
    import builtins

    real = builtins.__import__

    def no_matplotlib(name, *args, **kwargs):
        if name.startswith("matplotlib"):
            raise ImportError(name)
        return real(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_matplotlib)
    code, err = run(capsys, ["bench", "planner", "--chart", str(tmp_path / "c.png")])
    assert code == 2 and "needs matplotlib" in err


def test_an_error_about_an_unprintable_name_is_still_one_line(capsys):
    name = os.fsdecode(b"/tmp/bad\xff.jsonl")  # a lone surrogate in the name
    code, err = run(capsys, ["learn", name, "-o", "/tmp/x-out"])
    assert code == 1 and len(err.strip().splitlines()) == 1 and "bad" in err


def test_plan_timeout_bounds_the_whole_call(tmp_path, capsys, learned, monkeypatch):
    import time

    import batchlfd.pipeline as pipeline

    real = pipeline.robot_init_state

    def slow(*args, **kwargs):
        time.sleep(0.6)
        return real(*args, **kwargs)

    monkeypatch.setattr(pipeline, "robot_init_state", slow)
    code = main(["plan", "--domain", str(learned / "domain.pddl"), "--goal", "goal3",
                 "--planner", "pyperplan", "--timeout", "0.5", "-o", str(tmp_path), "--format", "json"])  # fmt: skip
    out = json.loads(capsys.readouterr().out)
    assert code == 3 and out["status"] == "timeout" and "no time left" in out["reason"]


def test_the_written_problem_and_domain_load_in_fast_downward(tmp_path, capsys, learned):
    import subprocess
    import sys

    fd = pytest.importorskip("up_fast_downward")
    driver = Path(fd.__file__).parent / "downward" / "fast-downward.py"
    assert main(["plan", "--domain", str(learned / "domain.pddl"), "--goal", "goal3",
                 "--planner", "pyperplan", "-o", str(tmp_path)]) == 0  # fmt: skip
    domain_line = (learned / "domain.pddl").read_text().splitlines()[0]
    problem = (tmp_path / "problem.pddl").read_text()
    name = domain_line.split("(domain ")[1].rstrip(")").strip()
    assert f"(:domain {name})" in problem
    done = subprocess.run(
        [sys.executable, str(driver), str(learned / "domain.pddl"), str(tmp_path / "problem.pddl"),
         "--search", "astar(blind())"], cwd=tmp_path, capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert done.returncode == 0 and "Solution found" in done.stdout, done.stdout[-2000:]


def test_planner_workers_import_nothing_from_the_working_directory(tmp_path, monkeypatch, learned):
    from batchlfd.learn.domain import build_domain, load_actions
    from batchlfd.pipeline import robot_init_state
    from batchlfd.plan.planner import Planner
    from batchlfd.plan.problem import scenario_goal
    from batchlfd.scenario import load_scenario

    marker = tmp_path / "imported"
    for module in ("unified_planning", "up_pyperplan", "batchlfd"):
        (tmp_path / module).mkdir()
        (tmp_path / module / "__init__.py").write_text(
            f"open({str(marker)!r}, 'a').write({module!r})\nraise ImportError('planted')\n"
        )
    monkeypatch.chdir(tmp_path)
    monkeypatch.syspath_prepend(str(tmp_path))  # as `python -m` from here would have it
    scenario = load_scenario("thesis")
    schemas = load_actions(learned / "actions.json")
    planner = Planner(build_domain(schemas), scenario.cube_names, "pyperplan", workers=2)
    try:
        init = robot_init_state(scenario)
        goal = scenario_goal(scenario, "goal1")
        outcomes = planner.plan_many([init, init - {sorted(init)[0]}], goal)
        assert planner._pool is not None and len(planner._pool) == 2
        assert {o.status for o in outcomes} <= {"solved", "unsolvable"}
    finally:
        planner.close()
    assert not marker.exists(), marker.read_text()


def test_results_files_are_checked_before_the_ui_starts(tmp_path, capsys):
    good = {"goals": {"goal1": {"open-loop": {"success_rate": 0.5, "per_world": [
        {"world": 0, "outcome": "success", "events": [{"kind": "plan", "status": "solved", "plan": []}]}]}}}}
    cases = {
        "missing.json": None,
        "noplan.json": ("events", {"kind": "plan", "status": "solved"}),
        "percent.json": ("rate", 50),
        "kind.json": ("events", {"kind": "teleport"}),
    }
    for name, change in cases.items():
        path = tmp_path / name
        if change is not None:
            data = json.loads(json.dumps(good))
            mode = data["goals"]["goal1"]["open-loop"]
            if change[0] == "rate":
                mode["success_rate"] = change[1]
            else:
                mode["per_world"][0]["events"] = [change[1]]
            path.write_text(json.dumps(data))
        code, err = run(capsys, ["tui", "--results", str(path)])
        assert code == 1 and name in err and len(err.strip().splitlines()) == 1, (name, err)
    from batchlfd.execute.results import load_results

    path = tmp_path / "good.json"
    path.write_text(json.dumps(good))
    assert load_results(path)["goals"]["goal1"]["open-loop"]["success_rate"] == 0.5


def test_recordings_read_as_their_format_says(tmp_path, short_demo):
    from batchlfd.demo.recording import load_demonstration
    from batchlfd.errors import RecordingError

    text = short_demo.read_text()
    header, *frames = text.splitlines()

    def write(name: str, content: str | bytes) -> Path:
        path = tmp_path / name
        path.write_bytes(content if isinstance(content, bytes) else content.encode())
        return path

    refused = {
        "utf16.jsonl": (text.encode("utf-16"), "not UTF-8 text"),
        "latin1.jsonl": (text.replace('"red"', '"r\u00e9d"').encode("latin-1"), "not UTF-8 text"),
        "binary.jsonl": (bytes(range(256)) * 4, "not UTF-8 text|binary data"),
        "nul.jsonl": (text.replace("\n", "\x00\n", 1), "binary data"),
        "heldknown.jsonl": (text.replace('"held_known": true', '"held_known": "false"', 1), "held_known: expected true or false"),
        "version.jsonl": (text.replace('"version": 1', '"version": true', 1), "version: unsupported version True"),
        "table.jsonl": (text.replace('"red"', '"table"'), "'table' is reserved"),
        "gripper.jsonl": (text.replace('"red"', '"gripper"'), "'gripper' is reserved"),
        "deep.jsonl": (header + "\n" + "[" * 100_000 + "\n", ":2: nested too deeply|:2: not valid JSON"),
        "bigint.jsonl": (header + "\n" + frames[0].replace('"t":0.0', '"t":' + "9" * 5000) + "\n", ":2: not valid JSON"),
        "hugeint.jsonl": (header + "\n" + frames[0].replace('"t":0.0', '"t":' + "9" * 400) + "\n", ":2: t: not a finite number"),
        "holdslist.jsonl": (header + "\n" + frames[0].replace('"holds":null', '"holds":[1]') + "\n", ":2: hand.holds: unknown cube"),
    }
    assert '"held_known": true' in header and '"version": 1' in header and '"t":0.0' in frames[0]
    for name, (content, pattern) in refused.items():
        with pytest.raises(RecordingError, match=pattern) as info:
            load_demonstration(write(name, content))
        assert name in str(info.value) and "\n" not in str(info.value), name
    # A line separator inside a JSON string is not a line break.
    sep = write("sep.jsonl", text.replace('"side": "human"', '"side": "human", "note": "a\u2028b\u0085c"', 1))
    assert load_demonstration(sep).meta["note"] == "a\u2028b\u0085c"
    # A cut-off last line (the crash JSON Lines was chosen for) loses that line only.
    cut = write("cut.jsonl", text.rstrip("\n")[:-25])
    demo = load_demonstration(cut)
    assert demo.frame_count == len(frames) - 1
    assert demo.warnings == (f"{cut}:{len(frames) + 1}: the last line is cut off; dropped",)
    # ... but a complete bad last line is still an error.
    with pytest.raises(RecordingError, match=rf":{len(frames) + 1}: not valid JSON"):
        load_demonstration(write("bad.jsonl", text.rstrip("\n")[:-25] + "\n"))


def test_a_header_with_200000_cubes_is_checked_in_linear_time(tmp_path):
    """(A quadratic name check took hours here; linear, it is part of the suite's seconds.)"""
    from batchlfd.demo.recording import load_demonstration
    from batchlfd.errors import RecordingError

    cubes = [{"name": f"c{i}", "edge_m": 0.05} for i in range(200_000)]
    header = {"format": "batchlfd-demo", "version": 1, "units": {"length": "m", "time": "s"},
              "rate_hz": 30.0, "side": "human", "frame": {"origin_m": [0, 0, 0], "yaw_deg": 0},
              "cubes": cubes, "held_known": True}  # fmt: skip
    frame = {"t": 0.0, "hand": {"pos": [0, 0, 0], "closed": False, "holds": None}, "cubes": {}}
    path = tmp_path / "many.jsonl"
    path.write_text(json.dumps(header) + "\n" + json.dumps(frame) + "\n")
    with pytest.raises(RecordingError, match=r"many\.jsonl:2: cubes\.c0: missing field"):
        load_demonstration(path)


def test_no_file_named_on_the_command_line_is_replaced_unasked(tmp_path, capsys):
    """One rule for every command that writes a file (or bag) it is given: an existing one is
    refused in one line that names it and --force, and stays as it was; --force replaces
    it. (import -o replaced, record and export refused.)"""
    from batchlfd.cli import main

    demo = str(DEMOS / "thesis-goal1.jsonl")
    bag = tmp_path / "bag"
    assert main(["export", demo, "-o", str(bag)]) == 0
    cases = {
        "synth": (["synth", "thesis", "--goal", "goal1", "-o"], tmp_path / "s.jsonl", 2),
        "import": (["import", str(bag), "-o"], tmp_path / "i.jsonl", 2),
        "export": (["export", demo, "-o"], bag, 1),
        "stats": (["stats", "--goal", "goal1", "--worlds", "1", "--out"], tmp_path / "r.json", 2),
    }
    for name, (argv, path, code) in cases.items():
        if not path.exists():
            path.write_text("kept")
        before = sorted(p.name for p in path.iterdir()) if path.is_dir() else path.read_text()
        capsys.readouterr()
        assert main([*argv, str(path)]) == code, name
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and str(path) in err[0] and "--force" in err[0], (name, err)
        after = sorted(p.name for p in path.iterdir()) if path.is_dir() else path.read_text()
        assert after == before, name
    for name in ("synth", "import", "export"):
        argv, path, _ = cases[name]
        assert main([*argv, str(path), "--force"]) == 0, name
    assert (tmp_path / "s.jsonl").read_text().startswith('{"format": "batchlfd-demo"')


def test_what_the_domain_tab_shows_loads_in_fast_downward_and_names_stay_put(tmp_path, learned):
    """The Domain & problem tab showed "(domain batchlfd-domain)" beside a problem naming
    "thesis-goal1-domain" (Fast Downward: exit 31), and a domain read back was written as
    "batchlfd-domain-domain". Now one rule names them: the tab's pair, from the learned or
    from a read domain, solves in Fast Downward; pipeline writes its problems beside the
    domain under the same rule."""
    import subprocess
    import sys

    from batchlfd.learn.domain import domain_text, read_domain
    from batchlfd.tui.session import load_session

    fd = pytest.importorskip("up_fast_downward")
    driver = Path(fd.__file__).parent / "downward" / "fast-downward.py"
    assert domain_text(read_domain(learned / "domain.pddl")).splitlines()[0] == \
        (learned / "domain.pddl").read_text().splitlines()[0]  # fmt: skip
    for s in (load_session(planner="pyperplan"), load_session(domain=learned / "domain.pddl")):
        (tmp_path / "d.pddl").write_text(s.domain_text())
        (tmp_path / "p.pddl").write_text(s.problem_text("goal1"))
        done = subprocess.run([sys.executable, str(driver), "d.pddl", "p.pddl", "--search",
                               "astar(blind())"], cwd=tmp_path, capture_output=True, text=True,
                              timeout=120)  # fmt: skip
        assert done.returncode == 0 and "Solution found" in done.stdout, done.stdout[-1500:]
    assert main(["pipeline", "-o", str(tmp_path / "p"), "--planner", "pyperplan"]) == 0
    name = (tmp_path / "p" / "domain.pddl").read_text().splitlines()[0].split("(domain ")[1].rstrip(")")
    for goal in ("goal1", "goal2", "goal3"):
        assert f"(:domain {name})" in (tmp_path / "p" / f"problem-{goal}.pddl").read_text()


def test_a_pipe_is_refused_at_once_not_read_forever(tmp_path, capsys):
    """learn on a FIFO with no writer blocked forever; every file a command reads (a
    recording, a scenario, a domain, a results or actions file) refuses a pipe in one line."""
    import threading

    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    argvs = (
        ["learn", str(fifo), "-o", str(tmp_path / "o")],
        ["plan", "--domain", str(fifo), "--goal", "goal1"],
        ["tui", "--results", str(fifo)],
        ["stats", "--scenario", str(fifo), "--goal", "goal1", "--worlds", "1"],
    )
    for argv in argvs:
        codes = []
        t = threading.Thread(target=lambda argv=argv, codes=codes: codes.append(main(argv)), daemon=True)
        t.start()
        t.join(30)
        assert not t.is_alive(), f"{argv[0]} blocked on a pipe"
        err = capsys.readouterr().err.strip().splitlines()
        assert codes == [1] and len(err) == 1 and "not a regular file" in err[0], (argv, err)


def test_synth_refuses_a_rate_below_a_frame_a_second(tmp_path, capsys):
    assert main(["synth", "thesis", "--goal", "goal1", "--rate", "1e-300", "-o", str(tmp_path / "s.jsonl")]) == 2
    assert "at least 1 Hz" in capsys.readouterr().err and not (tmp_path / "s.jsonl").exists()
