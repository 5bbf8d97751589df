"""The friction-cone safeguard of the tracker (``cone_correction``, ``TrackerOptions``).

The reference for the contact force is an independent dense KKT solve of the redundant
constrained dynamics written here (12 coordinates, body constraint and the pinned toe with
Lagrange multipliers, numpy ``solve``); the reference for the correction is an independent
active-set solution of the 6-D QP ``min |du|^2`` subject to the three cone rows.
"""

from __future__ import annotations

import itertools

import casadi as ca
import numpy as np
import pytest

from catjump_opt.control.tvlqr import TVLQRWeights, stage_weights
from catjump_opt.errors import ConfigError
from catjump_opt.model.robot import CHAIN_OFFSET, build_robot_model
from catjump_opt.track.compiled import cone_correction_sx, phase_core
from catjump_opt.track.controller import (
    ContactForce,
    TrackerOptions,
    cone_correction,
)
from catjump_opt.track.reference import load_reference

TAU_INDEX = (3, 4, 5, 9, 10, 11)  # motorised joints of F then R (paper, Table 1)


@pytest.fixture(scope="module")
def land(synthetic_run):
    ref = load_reference(synthetic_run)
    return ref, ref.phases[-1]


def kkt_force(model, q, dq, tau, chain="F"):
    """World contact force (2,) on the pinned toe ``chain`` by the dense KKT system
    ``[M J^T; J 0] [ddq; lam] = [B tau - V dq - C dq - G; -dJ dq]``, ``f = -lam_v``."""
    M = np.array(model.M(q))
    h = -np.array(model.Cdq(q, dq)).ravel() - np.array(model.G(q)).ravel()
    from catjump_opt.model.contact import ContactMode

    h -= model.friction_vector(ContactMode(**{chain: "roof"})) * dq
    B = np.zeros((12, 6))
    B[list(TAU_INDEX), range(6)] = 1.0
    Jb = np.array(model.Jb(q))
    Jv = np.zeros((2, 12))
    o = CHAIN_OFFSET[chain]
    Jv[0, o], Jv[1, o + 1] = 1.0, 1.0
    J = np.vstack([Jb, Jv])
    K = np.block([[M, J.T], [J, np.zeros((5, 5))]])
    rhs = np.r_[B @ tau + h, -np.array(model.dJb_dq(q, dq)).ravel(), 0.0, 0.0]
    sol = np.linalg.solve(K, rhs)
    return -sol[15:17]


def affine_kkt_force(model, q, dq):
    """``(f0, Bf)`` in (normal, tangential) roof components from the KKT force at unit torques."""
    frame = np.array([[0.0, 1.0], [1.0, 0.0]])  # roof: normal +y, tangent +x
    f0 = frame @ kkt_force(model, q, dq, np.zeros(6))
    Bf = np.column_stack([frame @ kkt_force(model, q, dq, e) - f0 for e in np.eye(6)])
    return f0, Bf


def active_set_qp(A, b):
    """``argmin |d|^2 s.t. A d >= b`` by enumerating active sets (KKT: feasible, lam >= 0)."""
    m = A.shape[0]
    best = None
    for r in range(m + 1):
        for S in itertools.combinations(range(m), r):
            S = list(S)
            if S:
                AS = A[S]
                G = AS @ AS.T
                if np.linalg.matrix_rank(G) < len(S):
                    continue
                lam = np.linalg.solve(G, b[S])
                d = AS.T @ lam
                if np.any(lam < -1e-10):
                    continue
            else:
                d = np.zeros(A.shape[1])
            if np.all(A @ d >= b - 1e-9) and (best is None or d @ d < best @ best - 1e-15):
                best = d
    return best


def cone_rows(f_min, mu):
    """Rows ``C`` and bounds ``e`` of ``C f >= e``: f_n >= f_min, mu f_n -+ f_t >= 0."""
    return np.array([[1.0, 0.0], [mu, -1.0], [mu, 1.0]]), np.array([f_min, 0.0, 0.0])


def test_predicted_force_equals_the_dense_kkt_force(land):
    ref, ph = land
    model = build_robot_model(ref.params, ref.env)
    cf = ContactForce(ph)
    for k in (0, ph.n_grid // 2, ph.n_grid - 1):
        q, dq = ref.maps[ph.view.name].to_redundant(ph.x[k], ph.anchor)
        f0, Bf = cf(ph.x[k], ph.anchor)
        g0, Gf = affine_kkt_force(model, q, dq)
        scale = 1.0 + np.abs(g0).max()
        np.testing.assert_allclose(f0, g0, atol=1e-8 * scale)
        np.testing.assert_allclose(Bf, Gf, atol=1e-7 * scale)


@pytest.mark.parametrize("f_min, mu", [(1.0, 0.8), (5.0, 0.5), (0.0, 0.7)])
def test_corrected_torque_puts_the_kkt_force_in_the_cone_by_the_least_change(land, f_min, mu):
    """Torques far from the reference (outside the cone, pulling, or on each side): the
    correction equals the independent QP and the dense-KKT force of the corrected torque is in
    the cone; torques already inside are left alone."""
    ref, ph = land
    model = build_robot_model(ref.params, ref.env)
    cf = ContactForce(ph)
    rng = np.random.default_rng(11)
    C, e = cone_rows(f_min, mu)
    n_out = n_in = 0
    for k in (2, ph.n_grid // 3, ph.n_grid - 3):
        q, dq = ref.maps[ph.view.name].to_redundant(ph.x[k], ph.anchor)
        f0, Bf = cf(ph.x[k], ph.anchor)
        for _ in range(12):
            u = ph.u[k] + rng.uniform(-8.0, 8.0, 6)
            du = cone_correction(f0 + Bf @ u, Bf, f_min, mu)
            g0, Gf = affine_kkt_force(model, q, dq)
            f_kkt = C @ (g0 + Gf @ u)
            if np.all(f_kkt >= e + 1e-6):  # inside: unchanged
                assert du is None
                n_in += 1
                continue
            n_out += 1
            assert du is not None
            want = active_set_qp(C @ Gf, e - f_kkt)
            np.testing.assert_allclose(du, want, atol=1e-7 * (1 + np.abs(want).max()))
            fn, ft = g0 + Gf @ (u + du)
            assert fn >= f_min - 1e-6 and abs(ft) <= mu * fn + 1e-6
    assert n_out >= 5 and n_in >= 3


def test_cone_correction_sx_equals_numpy_on_every_candidate_kind():
    f, B = ca.SX.sym("f", 2), ca.SX.sym("B", 2, 6)
    rng = np.random.default_rng(3)
    for f_min, mu in ((1.0, 0.8), (0.0, 0.6), (2.0, None)):
        du, act = cone_correction_sx(f, B, f_min, mu)
        fn = ca.Function("c", [f, B], [du, act])
        kinds = set()
        for _ in range(400):
            Bf = rng.normal(size=(2, 6)) * rng.uniform(0.1, 5.0)
            fv = rng.normal(size=2) * 30.0
            want = cone_correction(fv, Bf, f_min, mu)
            got, a = (np.array(v).ravel() for v in fn(fv, Bf))
            assert bool(a[0]) == (want is not None)
            np.testing.assert_allclose(got, np.zeros(6) if want is None else want, atol=1e-9)
            if want is not None:
                fc = fv + Bf @ want
                on_vertex = abs(fc[0] - f_min) < 1e-7 and mu is not None \
                    and abs(abs(fc[1]) - mu * f_min) < 1e-7
                kinds.add("vertex" if on_vertex else "edge")
            else:
                kinds.add("inside")
        assert kinds >= ({"inside", "edge", "vertex"} if mu else {"inside", "edge"})


def test_compiled_core_follows_the_python_release_windows(land):
    """A stance law (not the last phase) with the floor released 20 ms and the cone 5 ms before
    the lift-off: the SX core equals ``TrackerOptions.bounds`` + ``cone_correction``."""
    ref, ph = land
    opts = TrackerOptions(min_normal_force=30.0, release_time=0.02, cone_fraction=0.3,
                          cone_release_time=0.005)
    mu = opts.cone_mu(ref.env.mu("roof"))
    core = phase_core(ph, False, True, False, opts, 1e3, mu)
    cf = ContactForce(ph)
    rng = np.random.default_rng(5)
    seen = set()
    for s in np.linspace(0.0, ph.duration, 26):
        k = ph.index(s)
        xv = ph.x[k]
        q, dq = ref.maps[ph.view.name].to_redundant(xv, ph.anchor)
        x = np.r_[q, dq]
        u0 = ph.u[k] + rng.uniform(-3, 3, 6)
        out = core(s, x, xv, xv, u0, u0, ph.s[k], ph.s[k], np.zeros(6 * 2 * ph.n))
        u_c, sg = np.array(out[0]).ravel(), float(out[4])
        b = opts.bounds(s, ph.duration, False, mu)
        seen.add(b if b is None else (b[0] > 0, b[1] is not None))
        f0, Bf = cf(xv, ph.anchor)
        du = None if b is None else cone_correction(f0 + Bf @ u0, Bf, *b)
        np.testing.assert_allclose(u_c, u0 if du is None else u0 + du, atol=1e-9)
        assert sg == (du is not None)
    assert seen == {(True, True), (False, True), None}


def test_bounds_windows_and_last_phase():
    o = TrackerOptions(min_normal_force=2.0, release_time=0.01, cone_fraction=0.5,
                       cone_release_time=0.002)
    assert o.bounds(0.0, 0.03, False, 0.5) == (2.0, 0.5)
    assert o.bounds(0.025, 0.03, False, 0.5) == (0.0, 0.5)
    assert o.bounds(0.029, 0.03, False, 0.5) is None
    assert o.bounds(0.05, 0.03, True, 0.5) == (2.0, 0.5)
    assert o.cone_mu(0.8) == pytest.approx(0.4)
    plain = TrackerOptions()
    assert plain.cone_mu(1.0) is None
    assert plain.bounds(0.0, 0.03, False, None) == (1.0, None)
    assert plain.bounds(0.025, 0.03, False, None) is None
    assert TrackerOptions(min_normal_force=None).bounds(0.0, 0.03, True, 0.5) is None


@pytest.mark.parametrize("key, value", [
    ("cone_fraction", 0.0), ("cone_fraction", 1.5), ("cone_fraction", "0.8"),
    ("cone_fraction", True), ("min_normal_force", -1.0), ("min_normal_force", float("nan")),
    ("release_time", -0.01), ("cone_release_time", float("inf")),
])
def test_bad_tracker_options_name_their_key(key, value):
    with pytest.raises(ConfigError, match=f"tracker.{key}"):
        TrackerOptions(**{key: value})


def test_swing_toe_weight_adds_the_toe_jacobian_by_finite_differences(land):
    ref, ph = land
    w = TVLQRWeights(swing_toe_weight=1e4)
    Q = stage_weights(ph, w)
    assert Q.shape == (ph.n_grid, 2 * ph.n, 2 * ph.n)
    n = ph.n
    o = CHAIN_OFFSET["R"]
    for k in (0, ph.n_grid - 1):
        qv = ph.x[k][:n]

        def toe(v):
            return np.array(ph.view.to_redundant(v, ph.anchor)).ravel()[o: o + 2]

        J = np.column_stack([(toe(qv + h) - toe(qv - h)) / 2e-6 for h in np.eye(n) * 1e-6])
        want = w.Q(n).copy()
        want[:n, :n] += 1e4 * J.T @ J
        np.testing.assert_allclose(Q[k], want, rtol=1e-6, atol=1e-3)
    assert stage_weights(ph, TVLQRWeights()).shape == (2 * n, 2 * n)
    with pytest.raises(ConfigError, match="swing_toe_weight"):
        TVLQRWeights(swing_toe_weight=-1.0)
