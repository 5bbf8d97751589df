"""The default JumpPointSolver on a tiny real jump: the row agrees with the run folder's files
(solution.json; peaks recomputed from trajectory.csv with the csv module), and the second
point is warm-started from the first."""

import csv
import json

import pytest
import sweep_helpers as h

from catjump_opt.sweep.engine import run_sweep
from catjump_opt.sweep.spec import parse_sweep


def _csv_peaks(path):
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    tau = max(abs(float(r[c])) for r in rows for c in r if c.startswith("tau_"))
    ratio = 0.0
    for r in rows:
        if r["knot"] != "1":
            continue
        for toe in ("F", "R"):
            surface = r[f"contact_{toe}"]
            if not surface:
                continue
            fx, fy = float(r[f"f_{toe}_x"]), float(r[f"f_{toe}_y"])
            fn, ft = (fx, fy) if surface == "wall" else (fy, fx)
            if fn > 1e-3:
                ratio = max(ratio, abs(ft) / fn)
    return tau, ratio


@pytest.mark.slow
def test_two_tiny_jumps_through_the_default_solver(tmp_path):
    h.write_base(tmp_path)
    spec = parse_sweep({"sweep": {"base": "base.toml", "set": {"phases[*].intervals": 2}},
                        "parameters": [{"path": "initial.rear_toe_x", "values": [0.15, 0.16]}]},
                       folder=tmp_path)
    out = tmp_path / "out"
    rep = run_sweep(spec, out, progress=False, plot=False)
    first, second = rep.rows
    assert first["success"] and second["success"]
    assert first["warm_from"] is None and first["iterations_cold"] == first["iterations"]
    assert second["warm_from"] == first["key"] and second["warm_used"] is True
    for row in rep.rows:
        run = out / row["run_dir"]
        sol = json.loads((run / "solution.json").read_text())
        assert sol["solver"]["objective"] == pytest.approx(row["objective"], rel=1e-12)
        assert sol["solver"]["iterations"] == row["iterations"]
        assert sol["config"]["initial"]["rear_toe_x"] == row["initial.rear_toe_x"]
        tau, ratio = _csv_peaks(run / "trajectory.csv")
        assert row["peak_torque_Nm"] == pytest.approx(tau, rel=1e-12)
        assert row["peak_torque_Nm"] <= 10.0 + 1e-6  # limits.tau_max
        assert row["peak_friction_ratio"] == pytest.approx(ratio, rel=1e-12)
        assert 0.0 < row["peak_friction_ratio"] <= 1.0 + 1e-4  # mu = 1 on the floor (cone active)
    print("iterations cold / warm:", first["iterations"], second["iterations"])


@pytest.mark.slow
def test_points_that_move_the_roof_share_the_solvers_cache(tmp_path):
    """Serial sweep over the roof: one posture search, one derivative build, the same
    results as solves without any reuse; the cache is not pickled."""
    import pickle

    from catjump_opt.config import parse_config
    from catjump_opt.jump.solve import load_warm_start, solve_jump
    from catjump_opt.sweep.executor import SerialExecutor
    from catjump_opt.sweep.solver import JumpPointSolver

    h.write_base(tmp_path)
    spec = parse_sweep({"sweep": {"base": "base.toml", "set": {"phases[*].intervals": 2}},
                        "parameters": [{"path": "environment.roof_y", "values": [0.5, 0.52]}]},
                       folder=tmp_path)
    solver = JumpPointSolver(str(tmp_path / "runs"))
    out = tmp_path / "out"
    rep = run_sweep(spec, out, solve_point=solver, progress=False, plot=False,
                    executor=SerialExecutor())
    first, second = rep.rows
    cache = solver._cache()
    assert len(cache.postures) == 1 and len(cache.views) == 1
    a, b = (e for _, e in cache.solver._entries)
    assert b.derivatives is a.derivatives  # the moved roof reused the first point's
    assert "_jump_cache" not in pickle.loads(pickle.dumps(solver)).__dict__
    # an independent solve of the second point, no cache, the same warm start
    raw2 = json.loads((out / second["run_dir"] / "solution.json").read_text())["config"]
    fresh = solve_jump(parse_config(raw2), warm_start=load_warm_start(out / first["run_dir"]))
    assert fresh.result.objective == pytest.approx(second["objective"], rel=1e-8)
    assert fresh.result.iterations == second["iterations"]
