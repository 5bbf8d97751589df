"""End-to-end: solve the paper's wall-and-roof jump from its config and audit the files.

The trajectory is verified with references that share no code with the solver: pinocchio's
mass matrix and bias forces, the body constraint written with numpy and differentiated by
finite differences, and momentum balance at the impacts.
"""

from __future__ import annotations

import csv
import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from reference import body_jacobian, pinocchio_chain, pinocchio_terms

from catjump_opt.check import check_run
from catjump_opt.cli import main
from catjump_opt.io import CSV_COLUMNS, read_json, read_trajectory_csv

ROOT = Path(__file__).resolve().parents[2]
pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("jump") / "run"
    code = main(["solve", str(ROOT / "problems/wall_roof_jump.toml"), "--out", str(out),
                 "--quiet"])
    return out, code


def test_solve_succeeds_and_writes_the_files(run):
    out, code = run
    assert code == 0
    for f in ("trajectory.csv", "solution.json", "summary.png"):
        assert (out / f).exists(), f
    sol = read_json(out / "solution.json")
    assert sol["solver"]["success"] is True
    assert sol["solver"]["status"] == "Solve_Succeeded"
    assert sol["solver"]["max_violation"]["value"] < 1e-6
    assert [p["contact"] for p in sol["phases"]] == ["R:floor", "flight", "R:wall", "flight",
                                                      "F:roof"]
    for key in ("m", "l", "a", "J", "V", "g"):
        assert key in sol["parameters"]
    assert set(sol["environment"]) >= {"wall_x", "roof_y", "floor_y", "mu"}
    assert sol["limits"]["tau_max"] == 10.0
    assert len(sol["impacts"]) == 2
    # the mesh resolution is reported per phase; the default push is known to be unresolved
    # (README, "Resolution between collocation points") while the kick is resolved
    res = sol["resolution"]["max_position_defect"]
    assert set(res) == {p["name"] for p in sol["phases"]}
    assert all(v >= 0 for v in res.values())
    assert res["push"] > 1e-2 and res["kick"] < 1e-2
    # and the angular-momentum balance: the unresolved push invents some (docs/ocp.md,
    # "Resolving the wall jump's push"), the resolved kick obeys it
    drift = sol["resolution"]["max_momentum_drift"]
    assert set(drift) == set(res)
    assert drift["push"] > 0.1 and drift["kick"] < 1e-2


def test_csv_contract(run):
    out, _ = run
    with (out / "trajectory.csv").open() as fh:
        header = next(csv.reader(fh))
    assert tuple(header[: len(CSV_COLUMNS)]) == CSV_COLUMNS
    tab = read_trajectory_csv(out / "trajectory.csv")
    t = tab["t"]
    assert np.all(np.diff(t) >= 0)
    assert set(np.unique(tab["knot"])) == {0.0, 1.0}
    # at every impact the same t appears twice, with different velocities
    sol = read_json(out / "solution.json")
    for imp in sol["impacts"]:
        rows = np.nonzero(np.abs(t - imp["t"]) < 1e-12)[0]
        assert len(rows) == 2
        assert tab.phase[rows[0]] != tab.phase[rows[1]]
    # the landing toe is on the roof beyond the edge
    land = [i for i, p in enumerate(tab.phase) if p == "land"]
    assert np.allclose(tab["y_F"][land], 0.5, atol=1e-9)
    assert np.all(tab["x_F"][land] <= -0.4)
    assert all(tab.contact_F[i] == "roof" and tab.contact_R[i] == "" for i in land)


def test_equations_of_motion_hold_by_pinocchio(run):
    out, _ = run
    sol = read_json(out / "solution.json")
    p = sol["parameters"]
    models = [pinocchio_chain(p["m"], p["l"], p["a"], p["J"], p["g"])] * 2
    tab = read_trajectory_csv(out / "trajectory.csv")
    names = [c for c in CSV_COLUMNS[4:16]]
    Q = tab.matrix(names)
    DQ = tab.matrix([f"d_{n}" for n in names])
    DDQ = tab.matrix([f"dd_{n}" for n in names])
    TAU = tab.matrix(["tau_F2", "tau_F3", "tau_F4", "tau_R2", "tau_R3", "tau_R4"])
    F = tab.matrix(["f_F_x", "f_F_y", "f_R_x", "f_R_y"])
    V = np.asarray(p["V"])
    worst = 0.0
    for i in np.nonzero(tab["knot"] > 0.5)[0]:
        M, h = pinocchio_terms(models, Q[i], DQ[i])
        gen = np.zeros(12)
        gen[[3, 4, 5, 9, 10, 11]] = TAU[i]
        fric = np.zeros(12)
        for k, c in enumerate((tab.contact_F[i], tab.contact_R[i])):
            o = 6 * k
            fric[o + 3 : o + 6] = -V[1:] * DQ[i, o + 3 : o + 6]
            if c:
                fric[o + 2] = -V[0] * DQ[i, o + 2]
                gen[o : o + 2] += F[i, 2 * k : 2 * k + 2]  # the toe force acts on (x_c, y_c)
        r = M @ DDQ[i] + h - gen - fric
        Jb = body_jacobian(Q[i], p["l"], p["l"])
        lam_b = np.linalg.lstsq(Jb.T, -r, rcond=None)[0]
        worst = max(worst, np.abs(r + Jb.T @ lam_b).max())
    assert worst < 1e-5


def test_catjump_check_passes_and_catches_corruption(run, tmp_path, capsys):
    out, _ = run
    rep = check_run(out)
    assert rep.passed, rep.format()
    assert main(["check", str(out)]) == 0
    bad = tmp_path / "bad"
    shutil.copytree(out, bad)
    rows = list(csv.reader((bad / "trajectory.csv").open()))
    k = rows[0].index("tau_R3")
    knot_rows = [i for i in range(1, len(rows)) if rows[i][3] == "1"]
    rows[knot_rows[3]][k] = str(float(rows[knot_rows[3]][k]) + 0.01)
    with (bad / "trajectory.csv").open("w", newline="") as fh:
        csv.writer(fh).writerows(rows)
    rep = check_run(bad)
    assert not rep.items["equations_of_motion"].passed
    assert main(["check", str(bad)]) == 1
    assert "FAIL" in capsys.readouterr().out


def test_check_audits_the_plans_cone_fraction(run, tmp_path):
    """``catjump check`` tests the friction cone at the run's ``problem.cone_fraction``: the
    same files with a tiny fraction written into solution.json must fail there (the plan's
    toe forces are not vertical), and only there."""
    out, _ = run
    worst = 0.0
    for row in csv.DictReader((out / "trajectory.csv").open()):
        if row["knot"] == "1" and row["contact_R"] == "floor":
            worst = max(worst, abs(float(row["f_R_x"])) / max(float(row["f_R_y"]), 1e-9))
    assert worst > 0.05  # the push leans: a fraction of 0.01 cannot hold
    bad = tmp_path / "narrow"
    shutil.copytree(out, bad)
    sol = read_json(bad / "solution.json")
    sol["config"].setdefault("problem", {})["cone_fraction"] = 0.01
    (bad / "solution.json").write_text(json.dumps(sol))
    rep = check_run(bad)
    assert not rep.items["friction_cone"].passed
    assert all(it.passed for k, it in rep.items.items() if k != "friction_cone"), rep.format()


def test_warm_start_after_raising_the_roof(run, tmp_path):
    out, _ = run
    cfg_text = (ROOT / "problems/wall_roof_jump.toml").read_text().replace(
        "roof_y = 0.5", "roof_y = 0.52")
    cfg = tmp_path / "higher.toml"
    cfg.write_text(cfg_text)
    out2 = tmp_path / "warm"
    assert main(["solve", str(cfg), "--out", str(out2), "--warm-start", str(out), "--quiet",
                 "--no-plots"]) == 0
    cold = read_json(out / "solution.json")["solver"]["iterations"]
    warm = read_json(out2 / "solution.json")["solver"]
    assert warm["success"]
    assert warm["iterations"] < cold / 2
    # the moved roof changed bounds only: the warm start was moved along the tangent first
    assert warm["predictor"]["used"] and warm["predictor"]["active_rows"] > 0
    tab = read_trajectory_csv(out2 / "trajectory.csv")
    land = [i for i, p in enumerate(tab.phase) if p == "land"]
    assert np.allclose(tab["y_F"][land], 0.52, atol=1e-9)
    assert check_run(out2).passed


def test_vertical_jump(tmp_path):
    out = tmp_path / "vertical"
    assert main(["solve", str(ROOT / "problems/vertical_jump.toml"), "--out", str(out),
                 "--quiet", "--no-plots"]) == 0
    assert check_run(out).passed


def test_failed_solve_writes_files_marked_failed(tmp_path, capsys):
    text = (ROOT / "problems/vertical_jump.toml").read_text() + "\n[solver.ipopt]\nmax_iter = 3\n"
    cfg = tmp_path / "short.toml"
    cfg.write_text(text)
    out = tmp_path / "failed"
    assert main(["solve", str(cfg), "--out", str(out), "--quiet", "--no-plots"]) == 1
    sol = read_json(out / "solution.json")
    assert sol["solver"]["success"] is False
    assert sol["solver"]["status"] == "Maximum_Iterations_Exceeded"
    assert sol["solver"]["max_violation"]["value"] > 1e-6
    assert sol["solver"]["max_violation"]["phase"]
    assert (out / "trajectory.csv").exists()
    captured = capsys.readouterr()
    assert "FAILED" in captured.err


def test_torque_rate_option_starts_consistently_from_the_crouch(tmp_path):
    """With torques as states (problem.torque_rate_weight > 0) the start is consistent: at
    t = 0 the hind toe presses on the floor with at least initial.min_normal_force m g and the
    released fore toe accelerates upward at >= initial.release_accel — checked on the exported
    first row with the redundant model (not the pinned view the constraint was built in).

    (An earlier version asserted a push force >= 0 on every interpolated row; that held at one
    local optimum only and is not a property of the formulation.)"""
    import casadi as ca

    from catjump_opt.model.robot import POINT_NAMES, Q_NAMES, build_robot_model

    text = (ROOT / "problems/wall_roof_jump.toml").read_text().replace(
        'objective = "effort"', 'objective = "effort"\ntorque_rate_weight = 1e-4')
    cfg = tmp_path / "smooth.toml"
    cfg.write_text(text)
    out = tmp_path / "smooth"
    assert main(["solve", str(cfg), "--out", str(out), "--quiet", "--no-plots"]) == 0
    assert check_run(out).passed
    tab = read_trajectory_csv(out / "trajectory.csv")
    assert tab["t"][0] == 0.0
    weight = 9.81 * 2 * (0.15 + 0.15 + 0.195 + 0.32)
    assert tab["f_R_y"][0] >= 0.1 * weight - 1e-6
    q = tab.matrix(Q_NAMES)[0]
    dq = tab.matrix(tuple(f"d_{n}" for n in Q_NAMES))[0]
    ddq = tab.matrix(tuple(f"dd_{n}" for n in Q_NAMES))[0]
    assert np.abs(dq).max() < 1e-9
    model = build_robot_model()
    qs = ca.SX.sym("q", 12)
    k = POINT_NAMES.index("F_toe")
    jac = np.array(ca.Function("j", [qs], [ca.jacobian(model.points(qs)[1, k], qs)])(q))
    assert float((jac @ ddq).item()) >= 2.0 - 1e-6
