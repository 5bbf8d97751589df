"""The sweep engine with the analytic FakeSolver, serially (fast, deterministic)."""

import json

import pytest
import sweep_helpers as h

from catjump_opt.sweep.engine import run_sweep
from catjump_opt.sweep.spec import parse_sweep
from catjump_opt.sweep.table import read_results

YS = [0.3, 0.4, 0.5, 0.6, 0.7, 0.8]


def _spec(folder, warm=True, variants=True):
    h.write_base(folder)
    table = {"sweep": {"base": "base.toml", "warm_start": warm},
             "parameters": [{"path": "environment.roof_y", "values": YS}]}
    if variants:
        table["variants"] = [{"name": "floor"}, {"name": "roof", "phases_from": "roof.toml"}]
    return parse_sweep(table, folder=folder)


def test_every_point_once_and_rows_equal_one_by_one(tmp_path):
    spec = _spec(tmp_path)
    fake = h.FakeSolver(str(tmp_path / "fake"))
    rep = run_sweep(spec, tmp_path / "out", solve_point=fake, progress=False)
    rows = read_results(tmp_path / "out" / "results.csv")
    assert len(rows) == len(spec.points) == 12
    assert {r["key"] for r in rows} == {p.key for p in spec.points}
    assert h.count_calls(tmp_path / "fake", "done") == {p.key: 1 for p in spec.points}
    assert rep.solved == 12 and rep.skipped == 0 and rep.errors == 0
    assert rep.failed == sum(1 for y in YS if y >= 0.7) * 2
    by_key = {r["key"]: r for r in rows}
    for p in spec.points:
        r = by_key[p.key]
        ref = h.expected(p.config)
        assert r["objective"] == pytest.approx(ref["objective"], rel=1e-14)
        assert r["success"] is ref["success"]
        assert r["variant"] == p.variant
        assert r["environment.roof_y"] == dict(p.values)["environment.roof_y"]
        # the same point solved on its own, from the same warm-start source
        src = by_key[r["warm_from"]]["run_dir"] if r["warm_from"] else None
        alone = h.FakeSolver(str(tmp_path / "alone"))(
            p.config, str(tmp_path / "out" / src) if src else None)
        for k in ("objective", "iterations", "success", "status", "peak_torque_Nm"):
            assert r[k] == alone[k], k


def test_warm_starts_come_from_the_nearest_solved_point_of_the_same_variant(tmp_path):
    spec = _spec(tmp_path)
    fake = h.FakeSolver(str(tmp_path / "fake"))
    run_sweep(spec, tmp_path / "out", solve_point=fake, progress=False)
    rows = read_results(tmp_path / "out" / "results.csv")
    by_key = {r["key"]: r for r in rows}
    cold = [r for r in rows if not r["warm_from"]]
    assert len(cold) == 2  # one seed per phase sequence, everything else warm
    assert {r["variant"] for r in cold} == {"floor", "roof"}
    for r in rows:
        if r["warm_from"]:
            src = by_key[r["warm_from"]]
            assert src["variant"] == r["variant"] and src["success"]
            y = r["environment.roof_y"]
            d = abs(src["environment.roof_y"] - y)
            # the nearest converged point (0.8 skips the infeasible 0.7: warm from 0.6)
            nearest = min(abs(o["environment.roof_y"] - y) for o in rows
                          if o is not r and o["success"] and o["variant"] == r["variant"])
            assert d == pytest.approx(nearest)
            assert d == pytest.approx(0.2 if y == 0.8 else 0.1)
            assert r["warm_used"] is True
            assert r["iterations"] == 10 + int(100 * abs(r["environment.roof_y"] -
                                                         src["environment.roof_y"]))
        else:
            assert r["iterations"] == 40 and r["warm_used"] is False


def test_no_warm_gives_cold_points_in_order(tmp_path):
    spec = _spec(tmp_path, warm=True)
    fake = h.FakeSolver(str(tmp_path / "fake"))
    rep = run_sweep(spec, tmp_path / "out", solve_point=fake, progress=False, warm=False)
    assert [r["warm_from"] for r in rep.rows] == [None] * 12
    assert [r["iterations"] for r in rep.rows] == [40] * 12
    summary = rep.iteration_summary()
    assert summary["warm_points"] == 0 and summary["cold_mean"] == 40


def test_resume_skips_done_points_and_retries_errors(tmp_path):
    spec = _spec(tmp_path, variants=False)
    out = tmp_path / "out"
    fake = h.FakeSolver(str(tmp_path / "fake"))
    # a first run that raises on y = 0.5 (not a worker crash: an exception)
    bad_key = [p.key for p in spec.points if dict(p.values)["environment.roof_y"] == 0.5][0]

    def flaky(config, warm_dir):
        from catjump_opt.sweep.spec import config_key

        if config_key(config) == bad_key:
            raise RuntimeError("solver exploded")
        return fake(config, warm_dir)

    rep = run_sweep(spec, out, solve_point=flaky, progress=False)
    assert rep.errors == 1
    rows = read_results(out / "results.csv")
    err = [r for r in rows if r["status"] == "error"]
    assert len(err) == 1 and "RuntimeError: solver exploded" in err[0]["error"]
    first = h.count_calls(tmp_path / "fake", "start")
    assert bad_key not in first and len(first) == 5

    rep2 = run_sweep(spec, out, solve_point=fake, progress=False)
    assert rep2.solved == 1 and rep2.skipped == 5 and rep2.errors == 0
    second = h.count_calls(tmp_path / "fake", "start")
    assert second == dict(first, **{bad_key: 1})  # only the errored point was solved again
    rows = read_results(out / "results.csv")
    assert len(rows) == 6 and all(r["status"] != "error" for r in rows)

    rep3 = run_sweep(spec, out, solve_point=fake, progress=False)
    assert rep3.solved == 0 and rep3.skipped == 6
    assert h.count_calls(tmp_path / "fake", "start") == second


def test_rows_cached_by_a_worker_but_not_in_the_table_are_recovered(tmp_path):
    spec = _spec(tmp_path, variants=False)
    out = tmp_path / "out"
    fake = h.FakeSolver(str(tmp_path / "fake"))
    run_sweep(spec, out, solve_point=fake, progress=False)
    lines = (out / "results.csv").read_text().splitlines(keepends=True)
    # a crash of the driver after the worker cached two points, and mid-way through a line
    (out / "results.csv").write_text("".join(lines[:-2]) + lines[-2][:7])
    rep = run_sweep(spec, out, solve_point=fake, progress=False)
    assert rep.solved == 0
    assert h.count_calls(tmp_path / "fake", "start") == {p.key: 1 for p in spec.points}
    rows = read_results(out / "results.csv")
    assert sorted(r["key"] for r in rows) == sorted(p.key for p in spec.points)
    text = (out / "results.csv").read_text()
    assert text.count("\n") == len(spec.points) + 1  # the cut line is gone from the file
    cached = json.loads((out / "points" / f"{spec.points[0].key}.json").read_text())
    assert cached["objective"] == pytest.approx(h.expected(spec.points[0].config)["objective"])


def test_a_different_sweep_in_the_same_folder_is_refused(tmp_path):
    from catjump_opt.errors import CatjumpError

    spec = _spec(tmp_path, variants=False)
    fake = h.FakeSolver(str(tmp_path / "fake"))
    run_sweep(spec, tmp_path / "out", solve_point=fake, progress=False, plot=False)
    other = parse_sweep({"sweep": {"base": "base.toml"},
                         "parameters": [{"path": "limits.tau_max", "values": [9.0]}]},
                        folder=tmp_path)
    with pytest.raises(CatjumpError, match="different sweep"):
        run_sweep(other, tmp_path / "out", solve_point=fake, progress=False)


def test_unknown_row_keys_are_an_error_row(tmp_path):
    spec = _spec(tmp_path, variants=False)

    def wrong(config, warm_dir):
        return {"success": True, "speed": 3.0}

    rep = run_sweep(spec, tmp_path / "out", solve_point=wrong, progress=False, plot=False)
    assert rep.errors == 6
    assert "unknown keys ['speed']" in rep.rows[0]["error"]


def test_feasibility_figures(tmp_path):
    spec = _spec(tmp_path)
    fake = h.FakeSolver(str(tmp_path / "fake"))
    rep = run_sweep(spec, tmp_path / "one", solve_point=fake, progress=False)
    assert rep.figure is not None and rep.figure.read_bytes()[:4] == b"\x89PNG"
    two = parse_sweep({"sweep": {"base": "base.toml"},
                       "parameters": [{"path": "environment.roof_y", "values": [0.4, 0.8]},
                                      {"path": "limits.tau_max", "values": [8.0, 12.0]}]},
                      folder=tmp_path)
    rep2 = run_sweep(two, tmp_path / "two", solve_point=fake, progress=False)
    assert rep2.figure.name == "feasibility_map.png" and rep2.figure.stat().st_size > 1000
    import matplotlib.pyplot as plt

    from catjump_opt.sweep.plot import draw_feasibility

    fig = draw_feasibility(two, rep2.rows)
    good, bad = fig.axes[0].collections[:2]
    # roof_y 0.4 converges (2 points), 0.8 does not (2 crosses), at the right places
    assert sorted(map(tuple, good.get_offsets().tolist())) == [(0.4, 8.0), (0.4, 12.0)]
    assert sorted(map(tuple, bad.get_offsets().tolist())) == [(0.8, 8.0), (0.8, 12.0)]
    colours = sorted(good.get_array().tolist())
    assert colours == pytest.approx(sorted(1.0 / t for t in (8.0, 12.0)))  # objective
    plt.close(fig)
    lists = parse_sweep({"sweep": {"base": "base.toml"},
                         "parameters": [{"path": "phases[*].duration",
                                         "values": [{"min": 0.05, "max": 0.6}]}]},
                        folder=tmp_path)

    def any_y(config, warm_dir):
        return {"success": True, "objective": 1.0}

    rep3 = run_sweep(lists, tmp_path / "three", solve_point=any_y, progress=False)
    assert rep3.figure is None  # nothing numeric to plot against
