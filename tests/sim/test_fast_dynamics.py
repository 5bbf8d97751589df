"""The simulator's SX Schur-complement dynamics against the model's KKT solves (all modes)."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from catjump_opt.model.coordinates import build_view
from catjump_opt.model.robot import build_robot_model
from catjump_opt.params import ChainParams, RobotParams
from catjump_opt.sim.fast_dynamics import (
    bias_sx,
    chol,
    chol_solve,
    forward_dynamics_sx,
    impact_sx,
    mass_sx,
)
from catjump_opt.sim.robot import all_contact_modes


def max_abs_difference(f1: ca.Function, f2: ca.Function, args: list) -> float:
    """Largest absolute difference of all outputs of two Functions at ``args``."""
    a, b = f1.call(args), f2.call(args)
    return max(float(np.max(np.abs(np.array(u) - np.array(v)), initial=0.0))
               for u, v in zip(a, b, strict=True))


def test_symbolic_cholesky_solves_spd_systems():
    rng = np.random.default_rng(1)
    A = rng.normal(size=(5, 5))
    A = A @ A.T + 5 * np.eye(5)
    B = rng.normal(size=(5, 2))
    S = ca.SX.sym("A", 5, 5)
    R = ca.SX.sym("B", 5, 2)
    L = chol(S)
    f = ca.Function("f", [S, R], [L, chol_solve(L, R)])
    Lnum, Y = (np.array(v) for v in f(A, B))
    np.testing.assert_allclose(Lnum, np.linalg.cholesky(A), atol=1e-12)
    np.testing.assert_allclose(Y, np.linalg.solve(A, B), atol=1e-12)


def _random_chain(rng) -> ChainParams:
    m = tuple(rng.uniform(0.05, 0.5, 4))
    l = tuple(rng.uniform(0.05, 0.2, 4))
    a = tuple(li * rng.uniform(0.1, 0.9) for li in l)
    return ChainParams(m=m, l=l, a=a, J=tuple(rng.uniform(1e-4, 1e-2, 4)))


def test_closed_form_mass_and_bias_equal_the_lagrangian_derivation():
    # chain_mass / chain_bias (closed forms) against the model's symbolic Lagrangian terms
    # (J^T J sums and d/dt dT/ddq - dT/dq by automatic differentiation), random chains with
    # distinct links, random states far from the crouch
    rng = np.random.default_rng(11)
    q, dq = ca.SX.sym("q", 12), ca.SX.sym("dq", 12)
    for _ in range(3):
        model = build_robot_model(RobotParams(fore=_random_chain(rng), rear=_random_chain(rng)))
        fast = ca.Function("fast", [q, dq], [mass_sx(model, q), bias_sx(model, q, dq)])
        for _ in range(4):
            qn, dqn = rng.uniform(-3, 3, 12), rng.normal(0, 5, 12)
            M, b = (np.array(v) for v in fast(qn, dqn))
            np.testing.assert_allclose(M, np.array(model.M(qn)), rtol=0, atol=1e-14)
            np.testing.assert_allclose(b.ravel(), np.array(model.Cdq(qn, dqn)).ravel(),
                                       rtol=1e-12, atol=1e-13)
    # and they are the cheaper expressions (what they are for)
    n_fast = ca.Function("f", [q, dq], [mass_sx(model, q), bias_sx(model, q, dq)],
                         {"cse": True}).n_instructions()
    n_model = ca.Function("m", [q, dq], [model.M(q), model.Cdq(q, dq)],
                          {"cse": True}).n_instructions()
    assert n_fast < n_model / 3


@pytest.mark.parametrize("mode", all_contact_modes(), ids=lambda m: m.label)
def test_schur_dynamics_and_impacts_equal_model_kkt(mode):
    model = build_robot_model()
    view = build_view("minimal", model.params)
    rng = np.random.default_rng(7)
    fd_sx, fd_kkt = forward_dynamics_sx(model, mode), model.forward_dynamics(mode)
    im_sx, im_kkt = impact_sx(model, mode), model.impact(mode)
    for _ in range(4):
        qm = rng.uniform(-1.0, 1.0, 9)
        qm[2] += np.pi
        q, dq = view.state_to_redundant(qm, rng.normal(size=9))
        q, dq = np.array(q).ravel(), np.array(dq).ravel()
        tau = rng.normal(size=6)
        scale = 1.0 + float(np.abs(np.array(fd_kkt(q, dq, tau)[0])).max())
        assert max_abs_difference(fd_sx, fd_kkt, [q, dq, tau]) < 1e-10 * scale
        assert max_abs_difference(im_sx, im_kkt, [q, dq]) < 1e-10 * (1 + np.abs(dq).max())
