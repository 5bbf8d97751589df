"""End-to-end: ``catjump paper stance|air|ilc --out DIR`` and the properties of results.json."""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest

from catjump_opt.cli import main
from catjump_opt.errors import ConfigError
from catjump_opt.paper.air import AirExperiment
from catjump_opt.paper.ilc import Disturbance, ILCExperiment, run_ilc_experiment
from catjump_opt.paper.stance import StanceExperiment, run_stance


def _cli(tmp_path, *args):
    out = tmp_path / args[0]
    assert main(["paper", *args, "--out", str(out)]) == 0
    return out, json.loads((out / "results.json").read_text())


def _header(path):
    with open(path) as fh:
        return next(csv.reader(fh))


def test_stance_command(tmp_path):
    out, res = _cli(tmp_path, "stance")
    err = res["final_posture_error"]
    assert res["fell"] == {"with_control": False, "without_control": True}
    assert err["with_control"] < 0.05 < 0.5 < err["without_control"]
    # eq. 31 makes x_p follow xdot_p = -20 (x_p - x_pf) exactly: closed-form exponential
    assert res["x_p_error_with_control"] == pytest.approx(0.33 * math.exp(-20 * 0.2), rel=1e-5)
    data = np.loadtxt(out / "stance_with_control.csv", delimiter=",", skiprows=1)
    np.testing.assert_allclose(data[:, 1] - 1.75, -0.33 * np.exp(-20 * data[:, 0]), atol=1e-7)
    for name in ("stance_with_control.csv", "stance_without_control.csv"):
        assert _header(out / name)[:5] == ["t_s", "psi_H1_rad", "psi_H2_rad", "psi_F2_rad",
                                           "L_kgm2_per_s"]
    assert (out / "fig7_stance.png").stat().st_size > 1000


def test_stance_momentum_follows_gravity():
    """Uncontrolled run: L(t) - L0 = -∫ G dt (eq. 28), checked by quadrature of the output."""
    res = run_stance(StanceExperiment(n_samples=2001, fall_horizon=0.5))
    run = res.uncontrolled
    model = res.config.model()
    G = np.array([model.gravity_moment(x) for x in run.x])
    integral = np.concatenate([[0.0], np.cumsum(0.5 * (G[1:] + G[:-1]) * np.diff(run.t))])
    np.testing.assert_allclose(run.L - res.L0, -integral, atol=1e-6)


def test_air_command(tmp_path):
    out, res = _cli(tmp_path, "air")
    assert res["landing_time"] == pytest.approx(0.35959, abs=1e-4)
    assert res["body_angle_at_landing"] == pytest.approx(-math.pi / 2, abs=0.02)
    assert max(abs(v) for v in res["xi_at_landing"]) < 0.05
    assert res["landed"] is True
    eig = res["closed_loop_eigenvalues"]
    assert len(eig) == 3 and all(len(p) == 2 and p[0] < -3.0 for p in eig)
    assert res["paper_literal_momentum"]["landed"] is False
    assert _header(out / "air.csv")[:4] == ["t_s", "psi_F2_rad", "psi_H2_rad", "theta_b_rad"]
    for f in ("fig9_air_motion.png", "fig10_body_angle.png", "fig11_xi.png"):
        assert (out / f).stat().st_size > 1000


def test_ilc_command(tmp_path):
    out, res = _cli(tmp_path, "ilc")
    J = res["criterion"]
    assert len(J) == 16
    assert res["reduction"] == pytest.approx(1 - J[-1] / J[0])
    assert res["reduction"] >= 0.30
    assert res["landed"] is True
    assert res["landed_without_learning"] is False
    assert (out / "fig14_criterion.png").stat().st_size > 1000
    assert _header(out / "ilc_criterion.csv") == ["iteration", "criterion_rad2_s"]


@pytest.mark.parametrize("seed", [1, 2])
def test_ilc_other_seeds_reduce_by_30_percent(seed):
    res = run_ilc_experiment(ILCExperiment(seed=seed, iterations=8))
    assert res.reduction >= 0.30
    assert res.landed(res.last)


def test_disturbance_bound_and_bad_config():
    d = Disturbance(t_f=0.36, amplitude=4.5, seed=3)
    vals = d(np.linspace(0, 0.36, 3001))
    assert np.linalg.norm(vals, axis=1).max() == pytest.approx(4.5, rel=1e-3)
    assert np.linalg.norm(vals, axis=1).max() < 5.0
    np.testing.assert_allclose(d(np.array([0.1])), d(np.array([0.1])))  # repeating
    with pytest.raises(ConfigError, match="amplitude"):
        Disturbance(t_f=0.36, amplitude=5.0)
    with pytest.raises(ConfigError, match="momentum"):
        AirExperiment(momentum="nope")
    with pytest.raises(ConfigError, match="channel"):
        ILCExperiment(channel="nope")


def test_no_plots_flag(tmp_path):
    out = tmp_path / "np"
    assert main(["paper", "air", "--out", str(out), "--no-plots"]) == 0
    assert not list(out.glob("*.png"))


def test_core_modules_do_not_import_matplotlib():
    import subprocess
    import sys

    code = ("import sys, catjump_opt.paper.stance, catjump_opt.paper.air, catjump_opt.paper.ilc, "
            "catjump_opt.plots.paper, catjump_opt.commands.paper; "
            "print('matplotlib' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
