"""Cost-to-go across lift-off and impact, and the phase linearisation, by finite differences."""

import numpy as np
import pytest

from catjump_opt.control.tvlqr import (
    Linearisation,
    TVLQRWeights,
    design_tvlqr,
    transition_jacobian,
)
from catjump_opt.model.contact import ContactMode
from catjump_opt.model.robot import build_robot_model
from catjump_opt.track.reference import ViewMap, load_reference


@pytest.fixture(scope="module")
def ref(synthetic_run):
    return load_reference(synthetic_run)


def _impact_nonlinear(ref, xm):
    """Pre-impact minimal state -> post-impact pinned_F state, through the redundant model's
    own impact map (KKT with the body constraint: a different derivation)."""
    flight, land = ref.phases
    model = build_robot_model(ref.params, ref.env)
    q, dq = flight.view.state_to_redundant(xm[:9], xm[9:])
    dq_plus = np.array(model.impact(ContactMode(F="roof"))(q, dq)[0]).ravel()
    return ViewMap.build(land.view)(q, dq_plus)[0]


def _spd(n, seed):
    G = np.random.default_rng(seed).standard_normal((n, n))
    return G @ G.T + n * np.eye(n)


def test_impact_jacobian_matches_nonlinear_impact_map(ref):
    flight, land = ref.phases
    Phi = transition_jacobian(flight, land)
    assert Phi.shape == (14, 18)
    xm = flight.x[-1]
    rng = np.random.default_rng(0)
    for _ in range(3):
        d = rng.standard_normal(18)
        eps = 1e-6
        fd = (_impact_nonlinear(ref, xm + eps * d)
              - _impact_nonlinear(ref, xm - eps * d)) / (2 * eps)
        np.testing.assert_allclose(Phi @ d, fd, rtol=1e-6, atol=1e-7 * np.abs(fd).max())


def test_cost_to_go_across_impact_is_the_quadratic_form_of_the_post_impact_error(ref):
    """δx⁻ᵀ (Φᵀ P⁺ Φ) δx⁻ equals δx⁺ᵀ P⁺ δx⁺ with δx⁺ from the nonlinear impact map."""
    flight, land = ref.phases
    Phi = transition_jacobian(flight, land)
    P_plus = _spd(14, 1)
    P_minus = Phi.T @ P_plus @ Phi
    xm = flight.x[-1]
    x_plus = _impact_nonlinear(ref, xm)
    rng = np.random.default_rng(2)
    for _ in range(3):
        d = 1e-5 * rng.standard_normal(18)
        dxp = _impact_nonlinear(ref, xm + d) - x_plus
        lhs, rhs = d @ P_minus @ d, dxp @ P_plus @ dxp
        assert abs(lhs - rhs) <= 1e-4 * rhs


def test_design_carries_the_cost_to_go_through_the_impact(ref):
    w = TVLQRWeights(q_pos=50.0, q_vel=0.5, r=2.0)
    pol = design_tvlqr(ref, w)
    g_f, g_l = pol.phases
    np.testing.assert_allclose(g_f.P[-1], g_l.Phi_in.T @ g_l.P[0] @ g_l.Phi_in, rtol=1e-12)
    np.testing.assert_allclose(g_l.P[-1], w.Qf(7), rtol=0)
    assert g_f.K.shape == (ref.phases[0].n_grid, 6, 18)
    assert np.all(np.isfinite(g_f.K)) and np.abs(g_f.K).max() > 0


def test_liftoff_jacobian_matches_coordinate_map():
    """Lift-off (pinned_R -> minimal) Jacobian against central differences of the map."""
    from catjump_opt.model.coordinates import build_view
    from catjump_opt.track.reference import PhaseReference

    pinned, minimal = build_view("pinned_R"), build_view("minimal")
    rng = np.random.default_rng(4)
    xp = np.r_[2.1, 0.7, -2.3, 2.6, -1.9, 1.5, -2.6, rng.standard_normal(7)]
    anchor = np.array([0.15, 0.0])
    mk = lambda v, x, a: PhaseReference("p", v, ContactMode(R="floor") if v.pinned else  # noqa
                                        ContactMode(), a, 0.0, 0.1, 0.1, np.array([0.0]),
                                        x[None, :], np.zeros((1, 6)))
    Phi = transition_jacobian(mk(pinned, xp, anchor), mk(minimal, np.zeros(18), np.zeros(0)))
    to_min = ViewMap.build(minimal)

    def f(x):
        q, dq = pinned.state_to_redundant(x[:7], x[7:], p=anchor)
        return to_min(q, dq)[0]

    for _ in range(3):
        d = rng.standard_normal(14)
        fd = (f(xp + 1e-6 * d) - f(xp - 1e-6 * d)) / 2e-6
        np.testing.assert_allclose(Phi @ d, fd, rtol=1e-6, atol=1e-8 * np.abs(fd).max())


def test_linearisation_matches_finite_differences_of_forward_dynamics(ref):
    for ph in ref.phases:
        lin = Linearisation(ph.view, ph.mode)
        k = ph.n_grid // 2
        x, u, p = ph.x[k], ph.u[k] + 0.3, ph.anchor
        A, B = lin(x, u, p)
        fd_fun = ph.view.forward_dynamics(ph.mode)
        n = ph.n

        def f(x, u, n=n, fd_fun=fd_fun, p=p):
            return np.r_[x[n:], np.array(fd_fun(x[:n], x[n:], u, p)[0]).ravel()]

        h = 1e-6
        A_fd = np.column_stack([(f(x + h * e, u) - f(x - h * e, u)) / (2 * h)
                                for e in np.eye(2 * n)])
        B_fd = np.column_stack([(f(x, u + h * e) - f(x, u - h * e)) / (2 * h)
                                for e in np.eye(6)])
        np.testing.assert_allclose(A, A_fd, rtol=1e-5, atol=1e-6 * np.abs(A_fd).max())
        np.testing.assert_allclose(B, B_fd, rtol=1e-5, atol=1e-6 * np.abs(B_fd).max())
