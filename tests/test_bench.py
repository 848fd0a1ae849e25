"""Smoke tests of the benchmark helpers (tiny sizes; speed itself is never asserted)."""

import json
from types import SimpleNamespace

import numpy as np

from batchlfd.bench.learn import long_recording
from batchlfd.bench.planner import cache_effect, learned_schemas, padded
from batchlfd.bench.predicates import (
    ALL_WARP_VARIANTS,
    config_bytes,
    random_configs,
    run_predicate_bench,
)
from batchlfd.demo.analysis import analyse
from batchlfd.kernels.evaluator import evaluate


def test_predicate_bench_rows_and_bytes():
    rows = run_predicate_bench("cpu", [200], [4], repeat=1, include_python=True)
    assert {r["method"] for r in rows} == {
        "warp-packed-config", "warp-packed-cube", "warp-bytes-cube", "numpy", "python"
    }
    rows = run_predicate_bench("cpu", [200], [4], 1, False, variants=ALL_WARP_VARIANTS)
    assert {"warp-packed-tile", "warp-packed-rows"} <= {r["method"] for r in rows}
    assert all(r["configs_per_s"] > 0 for r in rows)
    assert config_bytes(4, "packed") < config_bytes(4, "bytes")


def test_packed_and_byte_layouts_and_both_kernels_agree():
    c = random_configs(500, 16, seed=2)
    bytes_ = evaluate(**c, layout="bytes")
    assert evaluate(**c, layout="packed", threads="cube").equal(bytes_)
    assert evaluate(**c, layout="packed", threads="config").equal(bytes_)


def test_padding_adds_only_redundant_actions():
    from batchlfd.learn.domain import build_domain
    from batchlfd.pipeline import robot_init_state
    from batchlfd.plan.problem import scenario_goal
    from batchlfd.plan.solve import solve
    from batchlfd.scenario import load_scenario

    base = learned_schemas()
    big = padded(base, 12)
    assert len(big) == 12
    assert len({s.name for s in big}) == 12
    for extra in big[len(base):]:
        original = next(s for s in base if s.name == extra.name.split("_v")[0])
        assert extra.effects == original.effects
        assert extra.preconditions - original.preconditions == {("is_reachable", ("?z",), True)}
    scenario = load_scenario("thesis")
    out = solve(build_domain(big), scenario.cube_names, robot_init_state(scenario),
                scenario_goal(scenario, "goal3"), planner="pyperplan")
    assert out.status == "solved"
    assert len(out.plan) == 6  # the redundant actions make no plan shorter


def test_cache_effect_counts_one_call_per_distinct_state():
    res = cache_effect(worlds=300)
    assert res["planner_calls"] <= res["distinct_states"]
    assert res["solved"] == 300


def test_long_recordings_learn_the_same_four_actions():
    demo = long_recording(0.5, extra_cubes=2)
    assert demo.frame_count == int(0.5 * 60 * demo.rate_hz)
    assert len(demo.cube_names) == 6
    a = analyse(demo)
    assert a.recognition.episodes
    assert np.all(np.diff(demo.t_s) > 0)


def test_predicate_table_fits_80_columns_with_notes_as_footnotes():
    from rich.console import Console

    from batchlfd.bench.predicates import print_table

    note = "2 launches, AABB scratch not counted; 24 regs, local 0 B + 48 regs, local 0 B"
    rows = [
        {"method": "warp-packed-config", "device": "cuda:0", "batch": 4_000_000, "cube_count": 16,
         "seconds": 0.01815, "configs_per_s": 2.2e8, "gb_per_s": 1617.2, "note": ""},
        {"method": "warp-packed-rows", "device": "cuda:0", "batch": 4_000_000, "cube_count": 16,
         "seconds": 0.00971, "configs_per_s": 4.1e8, "gb_per_s": 252.5, "note": note},
        {"method": "numpy", "device": "host", "batch": 4_000_000, "cube_count": 16,
         "seconds": 183.0, "configs_per_s": 2.19e4, "gb_per_s": 0.0229, "note": ""},
    ]  # fmt: skip
    console = Console(width=80, record=True)
    print_table(rows, "NVIDIA H100 80GB HBM3", console)
    text = console.export_text()
    table = text.split("method: ")[0]
    assert "…" not in table
    assert "packed-config" in table and "4,000,000" in table and "1,617" in table
    assert "18721.46x" in table  # 4.1e8 / 2.19e4 configs/s: against NumPy's row
    rows_line = next(line for line in table.splitlines() if line.startswith("packed-rows"))
    assert rows_line.rstrip().endswith("[1]")
    assert " ".join(text.split("\n[1] ", 1)[1].split()) == note


def test_bench_sections_are_tables_that_fit_80_columns():
    from rich.console import Console

    from batchlfd.bench.tables import cell_text, print_result

    sweep_row = {"part": "steps", "worlds": 16384, "graph": True, "dt_ms": 4.0,
                 "overrides": {"noslip_iterations": 0}, "build_s": 6.85, "frames": 20,
                 "ms_per_step": 12.803224819999741, "world_steps_per_s": 1279677.5992253749,
                 "frame_split_ms": {"skills": 0.158, "ik": 5.914, "physics": 163.431}}  # fmt: skip
    goal_rows = [{"planner": "pyperplan", "cubes": n, "status": "solved", "time_s": t}
                 for n, t in ((4, 0.0476), (20, 16.2))]  # fmt: skip
    console = Console(width=80, record=True)
    print_result({"machine": "M", "rows": [sweep_row], "goal_sizes": goal_rows,
                  "cache": {"worlds": 10000, "cache_hits": 8998}}, console)  # fmt: skip
    text = console.export_text()
    assert "…" not in text and max(len(line) for line in text.splitlines()) <= 80
    lines = text.splitlines()
    # Ten fields do not fit in a line: one line per field.
    assert any(line.split()[:2] == ["ms_per_step", "12.8"] for line in lines)
    assert any(line.split()[:2] == ["world_steps_per_s", "1,279,678"] for line in lines)
    assert any("overrides" in line and "noslip_iterations=0" in line for line in lines)
    # Four fields fit: one column per field, one line per row.
    assert ["planner", "cubes", "status", "time_s"] in [line.split() for line in lines]
    assert ["pyperplan", "20", "solved", "16.2"] in [line.split() for line in lines]
    assert ["10,000", "8,998"] in [line.split() for line in lines]
    assert [cell_text(v) for v in (0.00583, 210426.1, 3, None, [], {}, 999.7)] == [
        "0.00583", "210,426", "3", "None", "-", "-", "1,000"
    ]


class _Counts:
    def __init__(self, values):
        self.values = np.asarray(values, np.int32)

    def numpy(self):
        return self.values


class _FakeSim:
    """Stands for ArmWorlds with mujoco-warp data: each run() sets the next sample."""

    def __init__(self, samples, with_data=True):
        self.samples = list(samples)
        data = SimpleNamespace(solver_niter=None, nefc=None, nacon=None, njmax=90)
        self.solver = SimpleNamespace(mjw_data=data) if with_data else None
        self.runs = 0

    def run(self, max_steps, until="all"):
        self.runs += 1
        return self.read_status()  # as ArmWorlds.run ends

    def read_status(self):
        if self.solver is not None and self.samples:
            niter, nefc, nacon = self.samples.pop(0)
            data = self.solver.mjw_data
            data.solver_niter, data.nefc, data.nacon = _Counts(niter), _Counts(nefc), _Counts([nacon])
        return np.zeros(2, np.int32)


def test_solver_load_samples_at_each_status_read_and_keeps_the_slowest_world():
    from batchlfd.bench.rollouts import SolverLoad

    sim = _FakeSim([([3, 5], [50, 70], 40), ([4, 10], [60, 100], 80), ([9, 9], [1, 1], 2)])
    with SolverLoad(sim) as load:
        sim.run(10)
        sim.read_status()  # deciding while stepping: the read after the queued steps
    assert load.summary() == {
        "samples": 2,
        "iterations_mean": 5.5,
        "slowest_world_iterations_mean": 7.5,  # (5 + 10) / 2: the batch pays the slowest
        "iterations_max": 10,
        "iterations_histogram": {3: 1, 4: 1, 5: 1, 10: 1},
        "constraint_rows_mean": 70.0,
        "constraint_rows_max": 100,
        "constraint_rows_allowed": 90,
        "worlds_over_constraint_rows": 1,  # the world that wanted 100 rows lost 10
        "contacts_per_world_mean": 30.0,  # (40 + 80) / 2 contacts over 2 worlds
        "contacts_per_world_max": 40.0,
    }
    sim.run(10)  # outside the block: the plain method again, no sample
    assert sim.runs == 2 and load.summary()["samples"] == 2


def test_solver_load_is_empty_without_mujoco_warp_data():
    from batchlfd.bench.rollouts import SolverLoad

    sim = _FakeSim([], with_data=False)
    with SolverLoad(sim) as load:
        sim.run(10)
    assert load.summary() == {} and sim.runs == 1


def test_rows_keep_finished_rows_and_only_the_latest_progress_row(capsys):
    from batchlfd.bench.rollouts import Rows, _emit

    rows = Rows()
    _emit({"part": "progress", "done": 1}, rows)
    _emit({"part": "progress", "done": 2}, rows)
    assert rows.kept() == [{"part": "progress", "done": 2}]
    _emit({"part": "rollouts", "successes": 3}, rows)  # a finished mode: its progress is done
    assert rows.kept() == [{"part": "rollouts", "successes": 3}]
    _emit({"part": "progress", "done": 5}, rows)
    assert rows.kept() == [{"part": "rollouts", "successes": 3}, {"part": "progress", "done": 5}]
    assert list(rows) == [{"part": "rollouts", "successes": 3}]
    assert len(capsys.readouterr().err.splitlines()) == 4  # every row also went to stderr


def test_sigterm_interrupts_inside_the_block_only():
    import os
    import signal
    import time

    import pytest

    from batchlfd.interrupts import sigterm_interrupts

    before = signal.getsignal(signal.SIGTERM)
    def term_then_wait():
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(5)  # the handler raises at the next bytecode: never slept out

    with sigterm_interrupts():
        pass
    assert signal.getsignal(signal.SIGTERM) is before
    try:
        with pytest.raises(KeyboardInterrupt), sigterm_interrupts():
            term_then_wait()
        # Repeats stay ignored while the caller reports what finished (next test).
        assert signal.getsignal(signal.SIGTERM) is signal.SIG_IGN
    finally:
        signal.signal(signal.SIGTERM, before)


def test_a_second_sigterm_does_not_cut_the_report_short():
    """`kill` of a process group reaches `timeout` too, which passes SIGTERM on: the second
    one comes while the first one's report is being written (three GPU runs once ended so with
    no JSON written; their progress rows on stderr remained)."""
    import subprocess
    import sys

    script = (
        "import os, signal, time\n"
        "from batchlfd.interrupts import sigterm_interrupts\n"
        "try:\n"
        "    with sigterm_interrupts():\n"
        "        os.kill(os.getpid(), signal.SIGTERM); time.sleep(5)\n"
        "except KeyboardInterrupt:\n"
        "    os.kill(os.getpid(), signal.SIGTERM); time.sleep(0.2)\n"
        "    print('reported')\n"
    )
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0 and out.stdout.strip() == "reported", (out.returncode, out.stderr[-300:])


def test_recognition_bench_counts_exact_demonstrations_per_cell(capsys):
    from batchlfd.cli import main

    assert main(["bench", "recognition", "--jitter-mm", "0", "12", "--rates-hz", "30",
                 "--demos", "3", "--format", "json"]) == 0  # fmt: skip
    result = json.loads(capsys.readouterr().out)
    assert [(r["jitter_mm"], r["held"]) for r in result["rows"]] == [
        (0.0, "known"), (0.0, "inferred"), (12.0, "known"), (12.0, "inferred")]
    for r in result["rows"]:
        assert 0 <= r["exact"] <= r["demos"] == 3
        assert r["wilson_low"] <= r["exact"] / 3 <= r["wilson_high"]
    assert result["exact_recognition"][0]["30 Hz"].endswith("%")


def test_bench_predicates_leaves_numpy_out_above_its_limit_and_reports_each_row(capsys):
    """bench predicates --batches 4000000 printed nothing for minutes: the NumPy reference
    ran at every size. The CLI has --numpy-max-batch (default 1,000,000) and says each row
    on stderr as it is measured."""
    from batchlfd.cli import main

    assert main(["bench", "predicates", "--batches", "500", "3000", "--cubes", "4", "--repeat", "1",
                 "--no-python", "--numpy-max-batch", "1000", "--format", "json"]) == 0  # fmt: skip
    out = capsys.readouterr()
    rows = json.loads(out.out)["rows"]
    numpy = [r["batch"] for r in rows if r["method"] == "numpy"]
    assert numpy == [500]
    progress = [ln for ln in out.err.splitlines() if "configurations x 4 cubes in" in ln]
    assert len(progress) == len(rows) and "--numpy-max-batch" in out.err
