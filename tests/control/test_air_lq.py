"""Air LQ (eq. 39-44): ballistics, linearisation, coordinate change, nonlinear closed loop."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from catjump_opt.control.air_lq import (
    AirSimulator,
    Ballistic,
    design_air_lq,
    eta,
    feasible_momentum,
)
from catjump_opt.errors import ConfigError
from catjump_opt.model.reduced import AirModel

X0 = np.array([-math.pi / 12, math.pi / 12, -5 * math.pi / 12])
XF = np.array([-0.1, 0.1, -math.pi / 2])


def test_landing_time_is_the_descending_root():
    b = Ballistic(speed=3.0, angle_deg=60.0, y0=0.2, y_land=0.5)
    t = b.landing_time()
    vy = 3.0 * math.sin(math.radians(60))
    assert b.y0 + vy * t - 0.5 * 9.81 * t**2 == pytest.approx(0.5, abs=1e-12)
    assert vy - 9.81 * t < 0  # coming down
    assert b.com(np.array([t]))[0, 1] == pytest.approx(0.5, abs=1e-12)
    with pytest.raises(ConfigError, match="y_land"):
        Ballistic(y0=0.0, y_land=1.0).landing_time()


def _ctrl(L=None):
    m = AirModel.table1()
    tf = Ballistic().landing_time()
    L = feasible_momentum(m, X0, XF, tf) if L is None else L
    return design_air_lq(m, XF, L, tf)


def test_linearisation_matches_finite_differences():
    c = _ctrl(-0.4)
    eps = 1e-6
    mu0 = np.zeros(2)
    A_fd = np.column_stack([(c.xi_rhs(eps * e, mu0) - c.xi_rhs(-eps * e, mu0)) / (2 * eps)
                            for e in np.eye(3)])
    B_fd = np.column_stack([(c.xi_rhs(np.zeros(3), eps * e) - c.xi_rhs(np.zeros(3), -eps * e))
                            / (2 * eps) for e in np.eye(2)])
    np.testing.assert_allclose(c.A, A_fd, atol=1e-8)
    np.testing.assert_allclose(c.B, B_fd, atol=1e-8)
    np.testing.assert_allclose(c.xi_rhs(np.zeros(3), mu0), 0.0, atol=1e-14)  # f(0) = 0


def test_paper_weights_give_every_pole_left_of_minus_3():
    c = _ctrl()
    assert np.all(c.lq.eigenvalues.real < -3.0)


def test_rk4_in_xi_matches_solve_ivp_in_x():
    """Second derivation: integrate eq. 35 in the original x with scipy, feedback via eq. 40."""
    c = _ctrl()
    run = AirSimulator.build(c, n_intervals=200, substeps=8).run(X0)

    def rhs(t, x):
        xi = c.xi_from_x(np.array(t), x.copy())
        return c.model.rhs(x, c.L, -c.K @ xi)

    sol = solve_ivp(rhs, (0, c.t_f), X0, t_eval=run.t, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(run.x, sol.y.T, atol=1e-6)
    # angular momentum conserved along the flight: H · xdot = L
    for k in range(0, 200, 37):
        xd = c.model.rhs(run.x[k], c.L, run.u[k])
        assert c.model.momentum_row(run.x[k]) @ xd == pytest.approx(c.L, rel=1e-10)


def test_feasible_momentum_lands_and_literal_one_cannot():
    c = _ctrl()
    xi0 = c.xi_from_x(np.array(0.0), X0.copy())
    assert eta(c, xi0) == pytest.approx(0.0, abs=1e-12)
    run = AirSimulator.build(c).run(X0)
    assert np.abs(run.xi[-1]).max() < 0.05
    assert run.x[-1, 2] == pytest.approx(-math.pi / 2, abs=0.02)
    # xi(t_f) = x(t_f) - x_f by construction of eq. 40
    np.testing.assert_allclose(run.xi[-1], run.x[-1] - XF, atol=1e-12)
    lit = _ctrl(-0.4)
    assert abs(eta(lit, lit.xi_from_x(np.array(0.0), X0.copy()))) > 1.0
    assert np.abs(AirSimulator.build(lit).run(X0).xi[-1]).max() > 1.0


def test_input_disturbance_changes_nothing_when_cancelled():
    c = _ctrl()
    sim = AirSimulator.build(c, n_intervals=50, substeps=4)
    const = np.array([1.0, -2.0])
    a = sim.run(X0, d=lambda t: np.tile(const, (len(t), 1)))
    b = sim.run(X0, v=np.tile(-const, (50, 1)), d=lambda t: np.tile(const, (len(t), 1)))
    ref = sim.run(X0)
    np.testing.assert_allclose(b.xi, ref.xi, atol=1e-12)
    assert np.abs(a.xi - ref.xi).max() > 1e-2
