import math

import pytest

from catjump_opt.errors import CatjumpError
from catjump_opt.sweep.table import ResultsTable, columns_for, read_results


def test_round_trip_of_types(tmp_path):
    cols = columns_for(["environment.roof_y", "robot.m"])
    t = ResultsTable(tmp_path / "results.csv", cols)
    row = {"key": "00ff", "variant": "", "environment.roof_y": 0.35, "robot.m": [0.1, 0.2],
           "success": True, "status": "Solve_Succeeded", "objective": 1.0 / 3.0,
           "iterations": 12, "iterations_cold": None, "warm_used": False,
           "peak_friction_ratio": math.inf, "run_dir": "runs/00ff", "error": None}
    t.append(row)
    t.append(dict(row, key="0100", success=False, objective=float("nan")))
    rows = read_results(tmp_path / "results.csv")
    assert rows[0]["objective"] == 1.0 / 3.0  # exact: shortest repr round-trips
    assert rows[0]["robot.m"] == [0.1, 0.2]
    assert rows[0]["success"] is True and rows[1]["success"] is False
    assert rows[0]["iterations"] == 12 and rows[0]["iterations_cold"] is None
    assert rows[0]["peak_friction_ratio"] == math.inf and math.isnan(rows[1]["objective"])
    assert rows[0]["key"] == "00ff" and rows[0]["error"] is None


def test_a_cut_last_line_is_dropped_and_repaired(tmp_path):
    cols = columns_for(["x"])
    t = ResultsTable(tmp_path / "r.csv", cols)
    t.append({"key": "a", "x": 1.0, "success": True})
    with (tmp_path / "r.csv").open("a") as fh:
        fh.write("b,,2.0,tr")  # a crash in the middle of a row
    assert [r["key"] for r in t.read()] == ["a"]
    t.append({"key": "c", "x": 3.0, "success": True})
    assert [r["key"] for r in t.read()] == ["a", "c"]


def test_header_mismatch_and_clashing_names(tmp_path):
    ResultsTable(tmp_path / "r.csv", columns_for(["x"])).append({"key": "a"})
    with pytest.raises(CatjumpError, match="different sweep"):
        ResultsTable(tmp_path / "r.csv", columns_for(["y"])).read()
    with pytest.raises(CatjumpError, match="clash"):
        columns_for(["status"])


def test_progress_counts_and_plain_lines():
    import io

    from catjump_opt.sweep.progress import Progress

    buf = io.StringIO()
    p = Progress(3, stream=buf)
    p._bar = None  # the plain-line fallback, whether tqdm is installed or not
    p.update(failed=False)
    p.update(failed=True)
    assert (p.done, p.failed, p.remaining) == (2, 1, 1)
    assert buf.getvalue().splitlines() == ["sweep: 1/3 done, 0 failed, 2 remaining",
                                           "sweep: 2/3 done, 1 failed, 1 remaining"]
