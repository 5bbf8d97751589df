"""Structured derivatives: checked against finite differences and against CasADi's own AD of
the whole MX graph (a second derivation that shares no code with the assembly)."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from ocp_problems import (
    brachistochrone,
    bryson_denham,
    bryson_denham_3,
    jump_problem,
    pendulum_dae,
)

from catjump_opt.errors import CatjumpError, ConfigError
from catjump_opt.ocp import HermiteSimpson, PhaseSpec, ProblemSpec, Radau, build, solve
from catjump_opt.ocp.assembly import structured_derivatives


def _scaled_problem() -> ProblemSpec:
    """Parameters, scales, an objective scale and a terminal cost all at once."""
    ph = PhaseSpec(
        name="drag", x_names=("x", "v"), u_names=("u",), p_names=("c",),
        dynamics=lambda x, u, z, p: ca.vertcat(x[1], u[0] - p[0] * x[1] * ca.fabs(x[1])
                                               + ca.sin(x[0])),
        n_intervals=4, duration=(0.5, 2.0), x_scale=[2.0, 0.5], u_scale=[3.0],
        x0_bounds=([0, 0], [0, 0]), xf_bounds=([1, 0], [1, 0]), p_bounds=([0.1], [0.5]),
        running_cost=lambda x, u, z, p: u[0] ** 2 * (1 + x[0] ** 2),
        terminal_cost=lambda x0, xf, p, T: T ** 2 + p[0] * xf[0] ** 3)
    return ProblemSpec((ph,), objective_scale=0.3)


PROBLEMS = {
    "bryson_denham_3 (links, total duration)": lambda: bryson_denham_3(3),
    "brachistochrone (nonlinear, terminal cost)": lambda: brachistochrone(4),
    "pendulum_dae (algebraic z, path equalities)": lambda: pendulum_dae(3, 0.5, 1.0),
    "jump_problem (link variable)": lambda: jump_problem(1.0),
    "scaled (p, scales, objective scale)": _scaled_problem,
}
TRANSCRIPTIONS = [HermiteSimpson(), Radau(3), Radau(1)]


def _point(nlp, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    x = rng.uniform(0.2, 1.2, nlp.n_var)  # away from |v| = 0 and other kinks
    lam = rng.normal(size=nlp.n_con)
    return x, lam


@pytest.mark.parametrize("tr", TRANSCRIPTIONS, ids=lambda t: repr(t))
@pytest.mark.parametrize("make", PROBLEMS.values(), ids=PROBLEMS.keys())
def test_first_derivatives_match_finite_differences(make, tr):
    nlp = build(make(), tr)
    d = structured_derivatives(nlp)
    x, _ = _point(nlp, 1)
    fg = ca.Function("fg", [nlp.x], [nlp.f, nlp.g])
    f0, g0 = (np.asarray(v, dtype=float).ravel() for v in fg(x))
    fs, grad = d.grad_f(x, [])
    gs, jac = d.jac_g(x, [])
    np.testing.assert_allclose(np.asarray(fs).ravel(), f0, rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(np.asarray(gs).ravel(), g0, rtol=1e-13, atol=1e-13)
    # the constraint values handed to nlpsol are jac_g's, from the same mapped value functions
    np.testing.assert_array_equal(np.asarray(d.g(x)).ravel(), np.asarray(gs).ravel())
    grad = np.asarray(ca.densify(grad)).ravel()
    jac = np.asarray(ca.densify(jac))
    eps = 1e-6
    jac_fd = np.zeros((nlp.n_con, nlp.n_var))
    grad_fd = np.zeros(nlp.n_var)
    for i in range(nlp.n_var):
        e = np.zeros(nlp.n_var)
        e[i] = eps
        fp, gp = (np.asarray(v, dtype=float).ravel() for v in fg(x + e))
        fm, gm = (np.asarray(v, dtype=float).ravel() for v in fg(x - e))
        jac_fd[:, i] = (gp - gm) / (2 * eps)
        grad_fd[i] = (fp - fm)[0] / (2 * eps)
    np.testing.assert_allclose(jac, jac_fd, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(grad, grad_fd, rtol=1e-6, atol=1e-6)


@pytest.mark.parametrize("tr", TRANSCRIPTIONS, ids=lambda t: repr(t))
@pytest.mark.parametrize("make", PROBLEMS.values(), ids=PROBLEMS.keys())
def test_hessian_matches_casadi_and_finite_differences(make, tr):
    nlp = build(make(), tr)
    d = structured_derivatives(nlp)
    x, lam = _point(nlp, 2)
    sigma = 0.7
    H = np.asarray(ca.densify(d.hess_lag(x, [], sigma, lam)))
    assert np.allclose(np.tril(H, -1), 0.0)  # upper triangle only
    Hfull = H + np.triu(H, 1).T
    # reference 1: CasADi's AD of the whole MX graph
    lf, lg = ca.MX.sym("lf"), ca.MX.sym("lg", nlp.n_con)
    lag = lf * nlp.f + ca.dot(lg, nlp.g)
    ref = ca.Function("h", [nlp.x, lf, lg], [ca.hessian(lag, nlp.x)[0]])
    np.testing.assert_allclose(Hfull, np.asarray(ca.densify(ref(x, sigma, lam))),
                               rtol=1e-10, atol=1e-10)
    # reference 2: central differences of the MX gradient of the Lagrangian
    gl = ca.Function("gl", [nlp.x, lf, lg], [ca.gradient(lag, nlp.x)])
    eps = 1e-5
    H_fd = np.zeros_like(Hfull)
    for i in range(nlp.n_var):
        e = np.zeros(nlp.n_var)
        e[i] = eps
        H_fd[:, i] = (np.asarray(gl(x + e, sigma, lam)).ravel()
                      - np.asarray(gl(x - e, sigma, lam)).ravel()) / (2 * eps)
    np.testing.assert_allclose(Hfull, H_fd, rtol=1e-5, atol=1e-5)


def test_jump_problem_derivatives_match_casadi():
    """The robot-jump NLP (the case the speed-up is for), on a coarse mesh."""
    from pathlib import Path

    from catjump_opt.bench import with_intervals
    from catjump_opt.config import load_config
    from catjump_opt.jump.guess import initial_guess
    from catjump_opt.jump.problem import build_jump_problem
    from catjump_opt.ocp.guess import initial_point

    cfg = load_config(Path(__file__).resolve().parents[2] / "problems/wall_roof_jump.toml")
    jp = build_jump_problem(with_intervals(cfg, divisor=6))
    nlp = build(jp.spec, HermiteSimpson())
    d = structured_derivatives(nlp)
    x0, _, _ = initial_point(nlp, initial_guess(jp))
    rng = np.random.default_rng(3)
    x = x0 + 0.01 * rng.normal(size=x0.size)
    lam = rng.normal(size=nlp.n_con)
    lf, lg = ca.MX.sym("lf"), ca.MX.sym("lg", nlp.n_con)
    ref = ca.Function("r", [nlp.x, lf, lg],
                      [ca.jacobian(nlp.g, nlp.x),
                       ca.triu(ca.hessian(lf * nlp.f + ca.dot(lg, nlp.g), nlp.x)[0]),
                       ca.gradient(nlp.f, nlp.x)])
    J_ref, H_ref, g_ref = ref(x, 1.3, lam)
    J = d.jac_g(x, [])[1]
    H = d.hess_lag(x, [], 1.3, lam)
    G = d.grad_f(x, [])[1]
    for a, b in ((J, J_ref), (H, H_ref), (G, g_ref)):
        a, b = np.asarray(ca.densify(a)), np.asarray(ca.densify(b))
        np.testing.assert_allclose(a, b, rtol=1e-11, atol=1e-11 * max(1.0, np.abs(b).max()))


@pytest.mark.parametrize("tr", [HermiteSimpson(), Radau(3)], ids=lambda t: t.name)
def test_solutions_agree_between_derivative_modes(tr):
    a = solve(brachistochrone(12), tr, derivatives="structured")
    b = solve(brachistochrone(12), tr, derivatives="casadi")
    assert a.success and b.success
    assert a.objective == pytest.approx(b.objective, rel=1e-8)
    assert a.objective == pytest.approx(1.8016, abs=2e-3)  # dymos' reference t_f
    np.testing.assert_allclose(a.x_nlp, b.x_nlp, atol=1e-5)


def test_thread_map_gives_the_same_derivatives():
    nlp = build(bryson_denham_3(3), HermiteSimpson())
    x, lam = _point(nlp, 4)
    s, t = structured_derivatives(nlp), structured_derivatives(nlp, parallel="thread")
    for fa, fb, args in ((s.jac_g, t.jac_g, (x, [])),
                         (s.hess_lag, t.hess_lag, (x, [], 1.0, lam))):
        ra, rb = fa(*args), fb(*args)
        ra = ra[-1] if isinstance(ra, (list, tuple)) else ra
        rb = rb[-1] if isinstance(rb, (list, tuple)) else rb
        np.testing.assert_array_equal(np.asarray(ca.densify(ra)), np.asarray(ca.densify(rb)))


def test_mx_only_functions_fall_back_to_casadi_derivatives():
    """A LAPACK linear solve (MX-only) in the dynamics: no SX interval Function, same
    solution (``x'' = u`` written as a 2x2 linear solve depending on the state)."""
    xs, us = ca.MX.sym("x", 2), ca.MX.sym("u", 1)
    zs, ps = ca.MX.sym("z", 0), ca.MX.sym("p", 0)
    A = ca.vertcat(ca.horzcat(2, xs[0]), ca.horzcat(0, 1))
    acc = ca.solve(A, ca.vertcat(2 * us, 0), "lapacklu")[0]
    dyn = ca.Function("dyn", [xs, us, zs, ps], [ca.vertcat(xs[1], acc)])
    ph = bryson_denham(6).phases[0]
    fields = {k: getattr(ph, k) for k in ph.__dataclass_fields__}
    fields["dynamics"] = dyn
    pb = ProblemSpec((PhaseSpec(**fields),))
    nlp = build(pb, HermiteSimpson())
    assert not nlp.blocks[0].is_sx
    with pytest.raises(CatjumpError, match="SX"):
        structured_derivatives(nlp)
    r = solve(pb, HermiteSimpson())  # default "structured" falls back silently
    ref = solve(bryson_denham(6), HermiteSimpson())
    assert r.success and r.objective == pytest.approx(ref.objective, rel=1e-8)


def test_bad_derivatives_mode_is_a_config_error():
    with pytest.raises(ConfigError) as info:
        solve(bryson_denham(3), HermiteSimpson(), derivatives="symbolic")
    assert info.value.path == "derivatives"
    with pytest.raises(CatjumpError, match="parallel"):
        structured_derivatives(build(bryson_denham(3), HermiteSimpson()), parallel="gpu")


def test_solver_cache_reuses_the_build_and_gives_the_same_solution():
    from catjump_opt.ocp import SolverCache

    pb = brachistochrone(10)
    cache = SolverCache()
    a = solve(pb, HermiteSimpson(), cache=cache)
    b = solve(pb, HermiteSimpson(), cache=cache)
    assert len(cache) == 1
    assert a.success and b.success
    assert b.objective == pytest.approx(a.objective, rel=1e-12)
    assert b.iterations == a.iterations  # the same solver from the same guess
    assert b.build_time_s < a.build_time_s
    c = solve(brachistochrone(10), HermiteSimpson(), cache=cache)  # another spec object
    assert len(cache) == 2 and c.objective == pytest.approx(a.objective, rel=1e-8)
    with pytest.raises(ConfigError):
        SolverCache(0)
    with pytest.raises(ConfigError) as info:
        solve(pb, HermiteSimpson(), cache={})
    assert info.value.path == "cache"


def _brachistochrone_to(x_end: float, n: int = 10) -> ProblemSpec:
    """The brachistochrone of ocp_problems ending at ``x = x_end`` (a bound, not a function)."""
    import dataclasses

    pb = brachistochrone(n)
    ph = dataclasses.replace(pb.phases[0], xf_bounds=([x_end, 5, -np.inf], [x_end, 5, np.inf]))
    return ProblemSpec((ph,))


def test_solver_cache_reuses_a_twin_that_differs_only_in_bounds():
    from catjump_opt.ocp import SolverCache
    from catjump_opt.ocp.solve import nlp_fingerprint

    a_spec, b_spec = _brachistochrone_to(10.0), _brachistochrone_to(9.0)
    fa = nlp_fingerprint(build(a_spec, HermiteSimpson()))
    assert fa == nlp_fingerprint(build(b_spec, HermiteSimpson()))  # bounds are not in it
    assert fa != nlp_fingerprint(build(brachistochrone(12), HermiteSimpson()))  # the mesh is
    cache = SolverCache()
    a = solve(a_spec, HermiteSimpson(), cache=cache)
    b = solve(b_spec, HermiteSimpson(), cache=cache)
    ea, eb = (e for _, e in cache._entries)
    assert eb.derivatives is ea.derivatives and eb.solvers is ea.solvers
    fresh = solve(b_spec, HermiteSimpson())  # an independent build and solver
    assert a.success and b.success and fresh.success
    assert b.objective == pytest.approx(fresh.objective, rel=1e-9)
    assert b.objective != pytest.approx(a.objective, rel=1e-3)  # the new bounds were used
    xf = b.phases["slide"].values.X[:, -1]
    assert xf[0] == pytest.approx(9.0, abs=1e-8)
