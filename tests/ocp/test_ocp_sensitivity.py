"""The tangential predictor of a warm start after a bound change (``ocp.sensitivity``).

References independent of the predictor: for a linear-quadratic OCP with a fixed active set
the predicted point is the new optimum (a cold solve of the changed problem); for a
nonlinear one (brachistochrone) the predicted step is the derivative of the optimum with
respect to the bound, compared with a finite difference of two tight solves.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from ocp_problems import brachistochrone, double_integrator

from catjump_opt.ocp import HermiteSimpson, ProblemSpec, from_result, solve
from catjump_opt.ocp.assembly import structured_derivatives
from catjump_opt.ocp.build import build
from catjump_opt.ocp.sensitivity import NLPBounds, _kkt, _solve_symmetric, predict
from catjump_opt.ocp.solve import PREDICTED_MU_INIT


def _transfer(d: float, n: int = 20) -> ProblemSpec:
    """min 1/2 int u^2, x'' = u, from rest at 0 to rest at d in 1 s (a QP once T is fixed)."""
    return ProblemSpec((double_integrator("go", n, (1.0, 1.0), x0=([0, 0], [0, 0]),
                                          xf=([d, 0], [d, 0])),))


def _predict(problem: ProblemSpec, previous, **kw):
    nlp = build(problem, HermiteSimpson())
    der = structured_derivatives(nlp, codegen="off")
    new = NLPBounds(nlp.lbx, nlp.ubx, nlp.lbg, nlp.ubg)
    return nlp, predict(der.jac_g, der.hess_lag, previous.x_nlp, previous.lam_x,
                        previous.lam_g, new, **kw)


def test_linear_quadratic_prediction_is_the_new_optimum():
    opts = {"tol": 1e-12}
    old = solve(_transfer(1.0), HermiteSimpson(), options=opts)
    new = solve(_transfer(1.2), HermiteSimpson(), options=opts)
    assert old.success and new.success
    # the closed form: J = 6 d^2 (cubic x(t)); the transcription is exact for cubics
    assert new.objective == pytest.approx(6 * 1.2**2, rel=1e-9)
    _, exact = _predict(_transfer(1.2), old, primal_reg=0.0, dual_reg=0.0, max_step=np.inf)
    assert not exact.shortened
    np.testing.assert_allclose(exact.x, new.x_nlp, atol=1e-8)
    np.testing.assert_allclose(exact.lam_g, new.lam_g, atol=1e-6)
    # the default regularisation perturbs it only slightly
    _, damped = _predict(_transfer(1.2), old, max_step=np.inf)
    assert np.abs(damped.x - new.x_nlp).max() < 1e-2 * np.abs(new.x_nlp - old.x_nlp).max()


def test_nonlinear_prediction_is_the_derivative_of_the_optimum():
    """Brachistochrone: the end point's x bound moves by h; dx/h against a finite difference."""
    opts = {"tol": 1e-12}
    base = brachistochrone(20)
    old = solve(base, HermiteSimpson(), options=opts)
    assert old.success
    h = 1e-3
    ph = base.phases[0]
    lo, hi = (np.array(b, dtype=float) for b in ph.xf_bounds)
    moved = ProblemSpec((ph.__class__(**{**ph.__dict__, "xf_bounds": (lo + [h, 0, 0],
                                                                      hi + [h, 0, 0])}),))
    assert np.isfinite(lo[0]) and lo[0] == hi[0]  # the end x is fixed: a bound change
    fd = solve(moved, HermiteSimpson(), options=opts)
    assert fd.success
    _, p = _predict(moved, old, primal_reg=0.0, dual_reg=0.0, max_step=np.inf)
    want = fd.x_nlp - old.x_nlp
    got = p.x - old.x_nlp
    assert np.abs(want).max() > 10 * h * 1e-3  # the optimum does move
    assert np.abs(got - want).max() < 0.02 * np.abs(want).max()


def test_kkt_assembly_and_solve_against_dense_numpy():
    """The numpy triplet assembly of the regularised KKT matrix, its symmetric product and
    the MUMPS solve, against the same matrix written densely (random sparse H and J)."""
    import casadi as ca

    rng = np.random.default_rng(3)
    n, m_all = 9, 7
    H = rng.normal(size=(n, n)) * (rng.random((n, n)) < 0.4)
    H = H + H.T + 4 * np.eye(n)
    J = rng.normal(size=(m_all, n)) * (rng.random((m_all, n)) < 0.5)
    J[:, 0] += 1.0  # no empty row
    ig, ib = np.array([1, 2, 5]), np.array([0, 4])
    dp, dd = 0.3, 0.01
    K = _kkt(ca.sparsify(ca.DM(J)), ca.sparsify(ca.triu(ca.DM(H))), ig, ib, dp, dd)
    A = np.vstack([J[ig], np.eye(n)[ib]])
    m = A.shape[0]
    want = np.block([[H + dp * np.eye(n), A.T], [A, -dd * np.eye(m)]])
    got = np.zeros((n + m, n + m))
    got[K.row, K.col] = K.val
    assert np.all(K.row <= K.col)  # the upper triangle only
    np.testing.assert_allclose(np.triu(want), got, atol=1e-14)
    v = rng.normal(size=n + m)
    np.testing.assert_allclose(K.matvec(v), want @ v, atol=1e-12)
    np.testing.assert_allclose(_solve_symmetric(K, v), np.linalg.solve(want, v), atol=1e-10)


def test_warm_barrier_starts_small_after_a_full_predicted_step():
    """A full predicted step starts Ipopt's barrier at PREDICTED_MU_INIT, a shortened one at
    the warm default (1e-5), and a user's mu_init wins."""
    old = solve(_transfer(1.0), HermiteSimpson())
    full = solve(_transfer(1.05), HermiteSimpson(), guess=from_result(old))
    short = solve(_transfer(1.05), HermiteSimpson(), guess=from_result(old),
                  predictor={"max_step": 1e-3})
    mine = solve(_transfer(1.05), HermiteSimpson(), guess=from_result(old),
                 options={"mu_init": 1e-3})
    assert full.success and short.success and mine.success
    assert not full.predictor["shortened"] and full.predictor["mu_init"] == PREDICTED_MU_INIT
    assert short.predictor["shortened"] and short.predictor["mu_init"] == 1e-5
    assert short.predictor["max_step"] == 1e-3
    assert mine.predictor["mu_init"] == 1e-3
    for r in (full, short, mine):
        assert r.objective == pytest.approx(6 * 1.05**2, rel=1e-6)


def test_long_steps_are_shortened():
    old = solve(_transfer(1.0), HermiteSimpson())
    nlp, p = _predict(_transfer(3.0), old, max_step=1e-3)
    assert p.shortened and p.step > 1e-3
    fixed = nlp.lbx == nlp.ubx
    # free variables move by at most max_step; fixed ones sit on their new bounds
    assert np.abs(p.x - old.x_nlp)[~fixed].max() <= 1e-3 + 1e-12
    np.testing.assert_array_equal(p.x[fixed], nlp.lbx[fixed])


def test_warm_solve_runs_the_predictor_only_when_bounds_changed():
    opts = {"tol": 1e-10}
    old = solve(_transfer(1.0), HermiteSimpson(), options=opts)
    same = solve(_transfer(1.0), HermiteSimpson(), guess=from_result(old), options=opts)
    assert same.predictor is None
    moved = solve(_transfer(1.2), HermiteSimpson(), guess=from_result(old), options=opts)
    assert moved.success and moved.predictor is not None
    assert moved.predictor["active_rows"] > 0
    assert moved.objective == pytest.approx(6 * 1.2**2, rel=1e-8)
    plain = solve(_transfer(1.2), HermiteSimpson(), guess=from_result(old), options=opts,
                  predictor=False)
    assert plain.predictor is None


def test_predictor_saves_iterations_on_a_nonlinear_problem():
    """Brachistochrone, end point moved 0.1 m: from the predicted point Ipopt needs fewer
    iterations than from the old optimum, to the same optimum (7 against 13 when written;
    for moves of 0.3 m and more both take 12-14)."""
    base = brachistochrone(30)
    old = solve(base, HermiteSimpson())
    ph = base.phases[0]
    lo, hi = (np.array(b, dtype=float) for b in ph.xf_bounds)
    moved = ProblemSpec((ph.__class__(**{**ph.__dict__, "xf_bounds": (lo + [0.1, 0, 0],
                                                                      hi + [0.1, 0, 0])}),))
    cold = solve(moved, HermiteSimpson())
    pred = solve(moved, HermiteSimpson(), guess=from_result(old))
    plain = solve(moved, HermiteSimpson(), guess=from_result(old), predictor=False)
    assert cold.success and pred.success and plain.success
    assert pred.objective == pytest.approx(cold.objective, abs=1e-8)
    assert plain.objective == pytest.approx(cold.objective, abs=1e-8)
    assert pred.predictor is not None and not pred.predictor["shortened"]
    assert pred.iterations < plain.iterations, (pred.iterations, plain.iterations)


def test_no_prediction_from_a_failed_solve_or_a_broken_system():
    failed = solve(_transfer(1.0), HermiteSimpson(), options={"max_iter": 0})
    assert not failed.success
    assert from_result(failed).warm.bounds is None  # no tangent at a point that is no optimum
    moved = solve(_transfer(1.2), HermiteSimpson(), guess=from_result(failed))
    assert moved.success and moved.predictor is None
    old = solve(_transfer(1.0), HermiteSimpson())
    broken = dataclasses.replace(old, lam_g=np.full_like(old.lam_g, np.nan))
    _, p = _predict(_transfer(1.2), broken)
    assert not p.used and np.isnan(p.step)
    np.testing.assert_array_equal(p.x, old.x_nlp)  # the old point, untouched


def test_mumps_banner_does_not_reach_stdout(capfd):
    """Freeing CasADi's MUMPS instance prints a banner on the process's stdout (gfortran
    buffers it); the predictor's solve swallows it.  The control shows the banner is there to
    be swallowed."""
    import casadi as ca

    from catjump_opt.ocp.sensitivity import _flush_native_stdout, _SymmetricTriplets

    K = _SymmetricTriplets.summed(2, np.array([0, 0, 1]), np.array([0, 1, 1]),
                                  np.array([2.0, 1.0, 3.0]))
    np.testing.assert_allclose(_solve_symmetric(K, np.array([1.0, 2.0])), [0.2, 0.6])
    _flush_native_stdout()
    assert "DMUMPS" not in capfd.readouterr().out
    raw = ca.Linsol("control", "mumps", ca.Sparsity.dense(2, 2), {"symmetric": True})
    del raw
    _flush_native_stdout()
    assert "DMUMPS" in capfd.readouterr().out


def test_warm_start_is_carried_over_to_another_scaling():
    """The same Bryson-Denham problem with its states and control scaled otherwise (and the
    objective): the warm start keeps the physical point and multipliers (against a cold solve
    of the rescaled problem), so the re-solve needs next to no iterations; a moved bound in
    physical units is predicted like on the same scaling."""
    from ocp_problems import bryson_denham

    from catjump_opt.ocp.guess import rescaled

    opts = {"tol": 1e-10}
    old = solve(bryson_denham(20), HermiteSimpson(), options=opts)
    other = dataclasses.replace(bryson_denham(20, x_scale=[0.5, 2.0], u_scale=[4.0]),
                                objective_scale=3.0)
    nlp = build(other, HermiteSimpson())
    assert old.signature != nlp.mesh_signature()  # another scaling: not reused as it was
    w = rescaled(from_result(old).warm, nlp)
    assert w.signature == nlp.mesh_signature()
    np.testing.assert_allclose(w.x * nlp.scale, old.x_nlp * old.scaling.var, rtol=1e-14)
    ref = solve(other, HermiteSimpson(), options=opts)
    assert ref.objective == pytest.approx(old.objective, rel=1e-6)
    np.testing.assert_allclose(w.lam_g, ref.lam_g, atol=1e-5 * np.abs(ref.lam_g).max())
    np.testing.assert_allclose(w.lam_x, ref.lam_x, atol=1e-5 * np.abs(ref.lam_x).max() + 1e-9)
    warm = solve(other, HermiteSimpson(), guess=from_result(old), options=opts)
    assert warm.success and warm.objective == pytest.approx(ref.objective, rel=1e-6)
    assert warm.predictor is None  # the same bounds in physical units: nothing to predict
    assert warm.iterations <= 3 < ref.iterations
    # the bound x <= l moved: predicted across the scalings as on one
    ph = other.phases[0]
    lo, hi = ph.x_bounds
    moved = dataclasses.replace(other, phases=(dataclasses.replace(
        ph, x_bounds=(lo, [hi[0] + 0.005, hi[1]])),))
    pred = solve(moved, HermiteSimpson(), guess=from_result(old), options=opts)
    assert pred.success and pred.predictor is not None and pred.predictor["used"]
    assert pred.objective == pytest.approx(solve(moved, HermiteSimpson(),
                                                 options=opts).objective, rel=1e-7)
