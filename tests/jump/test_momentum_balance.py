"""``jump.accuracy.momentum_balance``: angular momentum about a stance toe / the flight COM.

A push segment integrated with CVODES from the crouch under arbitrary (ramped) torques obeys
``dL/dt = M_ext`` (gravity and toe-joint friction only; the motors are internal), so the drift
is at the quadrature level.  A velocity jump planted half-way (what an unresolved collocation
interval amounts to) shows up as a drift of the size of the jump in ``L``.
"""

from __future__ import annotations

import numpy as np
import pytest
from jump_helpers import integrate_under_ramp

from catjump_opt.jump.accuracy import _momentum_functions, momentum_balance, momentum_function
from catjump_opt.model.coordinates import redundant_to_minimal, redundant_to_pinned
from catjump_opt.ocp.assembly import compiler


@pytest.fixture(scope="module")
def push(wall_jump):
    pm = wall_jump.phase("push")
    n = pm.n
    qp, anchor = redundant_to_pinned("R", wall_jump.q0)
    qp, anchor = np.array(qp).ravel(), np.array(anchor).ravel()
    a = np.array([0.2, -0.3, 0.1, 1.0, 0.5, -0.8])
    b = np.array([5.0, -4.0, 2.0, 30.0, -20.0, 15.0])  # N m / s: the torques ramp
    grid = np.linspace(0.0, 0.05, 401)
    X = integrate_under_ramp(pm, np.concatenate([qp, np.zeros(n)]), grid, a, b, anchor)
    return pm, anchor, grid, X


def test_motor_torques_do_not_change_the_momentum(push):
    pm, anchor, grid, X = push
    f = momentum_function(pm.view, pm.mode)
    L0, M0 = (float(v) for v in f(X[0, : pm.n], X[0, pm.n:], anchor))
    assert L0 == 0.0  # at rest
    assert M0 > 1.0  # the crouch's centre of mass is ahead of the hind toe: gravity tips it


def test_true_motion_balances(push):
    pm, anchor, grid, X = push
    L, Lb = momentum_balance(pm.view, pm.mode, grid, X, anchor)
    assert np.abs(L).max() > 0.05  # the motion is not trivial
    assert np.abs(L - Lb).max() < 1e-5


def test_planted_velocity_jump_is_a_drift(push):
    pm, anchor, grid, X = push
    n = pm.n
    k = len(grid) // 2
    X2 = X.copy()
    X2[k:, n + n - 1] += 1.0  # 1 rad/s more on the last coordinate from the middle on
    L, Lb = momentum_balance(pm.view, pm.mode, grid, X, anchor)
    L2, Lb2 = momentum_balance(pm.view, pm.mode, grid, X2, anchor)
    jump = L2[k] - L[k]
    assert abs(jump) > 1e-3
    assert (L2 - Lb2)[-1] == pytest.approx(jump, rel=0.05)


def test_flight_conserves_momentum_about_the_com_and_a_jump_breaks_it(wall_jump):
    pm = wall_jump.phase("flight1")
    n = pm.n
    q0 = np.array(redundant_to_minimal(wall_jump.q0, wall_jump.config.robot)).ravel()
    dq0 = np.array([-1.0, 2.0, 0.5, 1.0, -2.0, 0.5, -1.0, 1.5, 0.3])
    grid = np.linspace(0.0, 0.1, 101)
    X = integrate_under_ramp(pm, np.concatenate([q0, dq0]), grid,
                             [1.0, -0.5, 0.2, 2.0, 1.0, -1.0], [-5.0, 3.0, 1.0, 4.0, -2.0, 2.0])
    L, Lb = momentum_balance(pm.view, pm.mode, grid, X, [])
    assert abs(L[0]) > 1e-3
    np.testing.assert_allclose(Lb, L[0])  # nothing to integrate in flight
    assert np.abs(L - L[0]).max() < 1e-8  # friction and motors are internal
    X2 = X.copy()
    X2[50:, n + 2] += 1.0  # the body angle's rate jumps by 1 rad/s half-way
    L2, Lb2 = momentum_balance(pm.view, pm.mode, grid, X2, [])
    assert np.abs(L2 - Lb2).max() > 1e-3


@pytest.mark.skipif(compiler() is None, reason="no C compiler")
def test_compiled_momentum_functions_equal_the_sx_ones(push, wall_jump, tmp_path, monkeypatch):
    """``codegen='on'`` compiles the momentum Functions into the cache, ``'auto'`` takes them;
    the balance along the integrated push equals the SX one to rounding."""
    monkeypatch.setenv("CATJUMP_CACHE_DIR", str(tmp_path))
    pm, anchor, grid, X = push
    phases = [pm, wall_jump.phase("flight1"), wall_jump.phase("flight2")]
    assert _momentum_functions(phases, "auto")["push"].is_a("SXFunction")  # empty cache
    on = _momentum_functions(phases, "on")
    auto = _momentum_functions(phases, "auto")
    assert not auto["push"].is_a("SXFunction")  # the compiled library
    assert auto["flight1"] is auto["flight2"]  # one Function per view and contact mode
    ref = momentum_balance(pm.view, pm.mode, grid, X, anchor)
    for fs in (on, auto):
        got = momentum_balance(pm.view, pm.mode, grid, X, anchor, fs["push"])
        for g, r in zip(got, ref, strict=True):
            np.testing.assert_allclose(g, r, rtol=1e-12, atol=1e-14)
