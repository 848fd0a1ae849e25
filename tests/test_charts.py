"""batchlfd chart: Fig. 6 (success per goal and mode with Wilson intervals) as a PNG."""

from __future__ import annotations

import argparse
import json
import sys

import pytest

from batchlfd.errors import UsageError
from batchlfd.execute.charts import add_chart_parser, fig6_rows, run_details
from batchlfd.execute.stats import wilson_interval


def results(tmp_path):
    data = {
        "scenario": "thesis", "perturb": "default", "seed": 3, "device": "cpu",
        "goals": {
            "goal1": {
                "error-handling": {"worlds": 4, "successes": 4, "success_rate": 1.0,
                                   "wilson95": [0.51, 1.0]},
                "open-loop": {"worlds": 4, "successes": 2, "success_rate": 0.5},
            },
            "goal2": {"open-loop": {"worlds": 4, "successes": 3, "success_rate": 0.75,
                                    "wilson95": [0.3, 0.95]}},
        },
    }  # fmt: skip
    path = tmp_path / "stats.json"
    path.write_text(json.dumps(data))
    return path, data


def chart_args(argv):
    parser = argparse.ArgumentParser(prog="batchlfd")
    add_chart_parser(parser.add_subparsers(dest="command", required=True))
    return parser.parse_args(["chart", *argv])


def test_fig6_rows_put_open_loop_first_and_fill_in_missing_intervals(tmp_path):
    _, data = results(tmp_path)
    rows = fig6_rows(data)
    assert [(r.goal, r.mode) for r in rows] == [
        ("goal1", "open-loop"), ("goal1", "error-handling"), ("goal2", "open-loop")
    ]  # fmt: skip
    assert rows[0].interval == pytest.approx(wilson_interval(2, 4))  # from the counts
    assert rows[1].interval == (0.51, 1.0) and rows[1].worlds == 4
    assert run_details(data) == "thesis, perturbations default, seed 3, device cpu"


def test_chart_writes_a_png(tmp_path, capsys):
    pytest.importorskip("matplotlib")
    path, _ = results(tmp_path)
    out = tmp_path / "figs" / "fig6.png"
    args = chart_args([str(path), "-o", str(out)])
    assert args.func(args) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert f"wrote {out}" in capsys.readouterr().out


def test_two_results_files_are_drawn_side_by_side_by_domain(tmp_path):
    from batchlfd.execute.charts import beside

    path, data = results(tmp_path)
    after = json.loads(json.dumps(data)) | {"domain": "refined"}
    combined = beside([("before", data), ("after", after)])
    rows = fig6_rows(combined)
    assert [(r.goal, r.mode) for r in rows][:4] == [
        ("goal1", "open-loop, before"), ("goal1", "open-loop, refined"),
        ("goal1", "error-handling, before"), ("goal1", "error-handling, refined"),
    ]  # fmt: skip
    assert beside([("only", data)]) is data
    pytest.importorskip("matplotlib")
    other = tmp_path / "after.json"
    other.write_text(json.dumps(after))
    out = tmp_path / "fig6.png"
    args = chart_args([str(path), str(other), "-o", str(out)])
    assert args.func(args) == 0 and out.read_bytes()[:4] == b"\x89PNG"


def test_chart_refuses_without_matplotlib_before_any_work(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "matplotlib", None)  # import matplotlib: ImportError
    out = tmp_path / "fig6.png"
    args = chart_args([str(tmp_path / "no-such-results.json"), "-o", str(out)])
    with pytest.raises(UsageError, match=r"^chart needs matplotlib: pip install 'batchlfd\[bench\]'$"):
        args.func(args)
    assert not out.exists()


def test_chart_of_a_bad_results_file_is_one_line(tmp_path):
    pytest.importorskip("matplotlib")
    from batchlfd.execute.results import ResultsError

    bad = tmp_path / "bad.json"
    bad.write_text('{"goals": {"goal1": {"open-loop": {"success_rate": 2}}}}')
    args = chart_args([str(bad), "-o", str(tmp_path / "fig6.png")])
    with pytest.raises(ResultsError, match="success_rate: 2 is not a fraction") as info:
        args.func(args)
    assert "\n" not in str(info.value) and not (tmp_path / "fig6.png").exists()
