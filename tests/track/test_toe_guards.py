"""Toe guards of the tracker: the release guard of a flight after a stance and the clearance
guard of the landing's free toe, solved with the contact-force rows as one small QP.

References: the toe acceleration of an independent dense KKT solve of the redundant dynamics
written here (in redundant coordinates the toe position *is* ``q[o:o+2]``, so its
acceleration is ``ddq[o:o+2]``), and an independent active-set QP with a dual-sign check.
"""

from __future__ import annotations

import dataclasses
import itertools

import casadi as ca
import numpy as np
import pytest
from test_compiled_tracker import assert_same_run

from catjump_opt.control.tvlqr import design_tvlqr
from catjump_opt.errors import ConfigError
from catjump_opt.model.contact import ContactMode
from catjump_opt.model.robot import CHAIN_OFFSET, build_robot_model
from catjump_opt.track.compiled import halfspace_correction_sx, phase_core
from catjump_opt.track.controller import (
    PhaseTracker,
    ToeGuard,
    ToeMotion,
    TrackerOptions,
    halfspace_correction,
    phase_guards,
)
from catjump_opt.track.plant import PlantSpec
from catjump_opt.track.reference import load_reference
from catjump_opt.track.runner import RunSettings, run_tracking

TAU_INDEX = (3, 4, 5, 9, 10, 11)


@pytest.fixture(scope="module")
def synthetic(synthetic_run):
    ref = load_reference(synthetic_run)
    return ref, design_tvlqr(ref)


def kkt_ddq(model, q, dq, tau, pinned: tuple[str, ...]):
    """``ddq`` (12,) of ``[M J^T; J 0] [ddq; lam] = [B tau - V dq - C dq - G; -dJ dq]`` with the
    body constraint and the toes ``pinned`` (selection rows, constant)."""
    M = np.array(model.M(q))
    mode = ContactMode(**{c: "roof" for c in pinned})
    h = -np.array(model.Cdq(q, dq)).ravel() - np.array(model.G(q)).ravel() \
        - model.friction_vector(mode) * dq
    B = np.zeros((12, 6))
    B[list(TAU_INDEX), range(6)] = 1.0
    rows = [np.array(model.Jb(q))]
    for c in pinned:
        Jv = np.zeros((2, 12))
        o = CHAIN_OFFSET[c]
        Jv[0, o], Jv[1, o + 1] = 1.0, 1.0
        rows.append(Jv)
    J = np.vstack(rows)
    k = J.shape[0]
    K = np.block([[M, J.T], [J, np.zeros((k, k))]])
    rhs = np.r_[B @ tau + h, -np.array(model.dJb_dq(q, dq)).ravel(), np.zeros(k - 3)]
    return np.linalg.solve(K, rhs)[:12]


def qp_with_duals(A, b, u):
    """Independent ``argmin |d|^2 s.t. A (u + d) >= b``: active sets with ``lam >= 0``."""
    m = A.shape[0]
    for r in range(m + 1):
        for S in itertools.combinations(range(m), r):
            S = list(S)
            d = np.zeros(6)
            if S:
                AS = A[S]
                if np.linalg.matrix_rank(AS) < len(S):
                    continue
                lam = np.linalg.solve(AS @ AS.T, b[S] - AS @ u)
                if np.any(lam < -1e-9):
                    continue
                d = AS.T @ lam
            if np.all(A @ (u + d) >= b - 1e-8):
                return d
    raise AssertionError("no KKT point")


@pytest.mark.parametrize("phase, pinned", [(0, ()), (1, ("F",))])
def test_toe_motion_equals_the_dense_kkt_acceleration(synthetic, phase, pinned):
    """Flight (minimal view) and landing (pinned_F view): the rear toe's position, velocity
    and ``a0 + A tau`` against ``q``, ``dq`` and the KKT ``ddq`` of its coordinates."""
    ref, _ = synthetic
    ph = ref.phases[phase]
    model = build_robot_model(ref.params, ref.env)
    tm = ToeMotion(ph, "R")
    o = CHAIN_OFFSET["R"]
    rng = np.random.default_rng(2)
    for k in (0, ph.n_grid // 2, ph.n_grid - 1):
        xv = ph.x[k]
        q, dq = ref.maps[ph.view.name].to_redundant(xv, ph.anchor)
        pos, vel, a0, A = tm(xv, ph.anchor)
        np.testing.assert_allclose(pos, q[o: o + 2], atol=1e-12)
        np.testing.assert_allclose(vel, dq[o: o + 2], atol=1e-10)
        tau = ph.u[k] + rng.uniform(-5, 5, 6)
        want = kkt_ddq(model, q, dq, tau, pinned)[o: o + 2]
        np.testing.assert_allclose(a0 + A @ tau, want, rtol=1e-8, atol=1e-7)


def test_halfspace_correction_is_the_qp_solution_and_sx_equals_numpy():
    rng = np.random.default_rng(4)
    A_s, b_s, u_s = ca.SX.sym("A", 5, 6), ca.SX.sym("b", 5), ca.SX.sym("u", 6)
    du_s, act_s = halfspace_correction_sx(A_s, b_s, u_s)
    f = ca.Function("h", [A_s, b_s, u_s], [du_s, act_s])
    n_active = 0
    for _ in range(200):
        A = rng.normal(size=(5, 6)) * rng.uniform(0.1, 10.0, (5, 1))
        A[1] = 0.7 * A[0] + 0.3 * A[2]  # a dependent row, as the cone rows are
        u = rng.normal(size=6)
        b = A @ u + rng.normal(size=5) * np.linalg.norm(A, axis=1)
        du = halfspace_correction(A, b, u)
        want = qp_with_duals(A, b, u)
        got, act = (np.array(v).ravel() for v in f(A, b, u))
        if du is None:
            assert np.allclose(want, 0.0) and act[0] == 0.0
            continue
        n_active += 1
        np.testing.assert_allclose(du, want, atol=1e-8 * (1 + np.abs(want).max()))
        np.testing.assert_allclose(got, du, atol=1e-9)
        assert act[0] == 1.0
        assert np.all(A @ (u + du) >= b - 1e-7)
    assert n_active > 100


def test_guarded_torques_satisfy_the_guards_in_the_kkt_dynamics(synthetic):
    """The landing's guard rows with a 80 mm clearance (violated: the rear toe is 12-62 mm
    above the floor) solved by ``halfspace_correction``: the corrected torque's KKT
    accelerations of the toe and the ankle meet every barrier; a release row on the flight is
    met with equality."""
    ref, _ = synthetic
    model = build_robot_model(ref.params, ref.env)
    opts = TrackerOptions(clearance_margin=0.08, clearance_rate=60.0)
    land = ref.phases[1]
    guards = phase_guards(ref, 1, opts)
    assert [(g.point, g.normal) for g in guards] == [
        ("toe", (0.0, 1.0)), ("toe", (1.0, 0.0)), ("ankle", (0.0, 1.0))]
    motions = {pt: ToeMotion(land, "R", pt) for pt in ("toe", "ankle")}
    n_corrected = 0
    for k in range(0, land.n_grid, 5):
        xv, u = land.x[k], land.u[k]
        rows = [g.row(*motions[g.point](xv, land.anchor)) for g in guards]
        A, b = np.array([r[0] for r in rows]), np.array([r[1] for r in rows])
        du = halfspace_correction(A, b, u)
        if du is None:
            continue
        n_corrected += 1
        q, dq = ref.maps[land.view.name].to_redundant(xv, land.anchor)
        ddq = kkt_ddq(model, q, dq, u + du, ("F",))
        for g in guards:
            pos, vel, acc = point_motion_fd(ref, g.point, q, dq, ddq)
            n = np.array(g.normal)
            h = n @ pos - g.offset - g.margin
            assert n @ acc + 2 * g.rate * (n @ vel) + g.rate ** 2 * h >= -1e-2  # FD accuracy
    assert n_corrected >= 5
    flight = ref.phases[0]
    o = CHAIN_OFFSET["R"]
    g = ToeGuard("R", (0.0, 1.0), accel=30.0)
    pos, vel, a0, A = ToeMotion(flight, "R")(flight.x[-1], flight.anchor)
    row, bnd = g.row(pos, vel, a0, A)
    du = halfspace_correction(row[None, :], np.array([bnd]), flight.u[-1])
    q, dq = ref.maps["minimal"].to_redundant(flight.x[-1], flight.anchor)
    assert kkt_ddq(model, q, dq, flight.u[-1] + du, ())[o + 1] == pytest.approx(30.0, abs=1e-6)


def point_motion_fd(ref, point, q, dq, ddq, h=1e-4):
    """Position, velocity and acceleration of the rear toe or ankle along
    ``q(t) = q + dq t + ddq t^2 / 2`` by central differences of the robot's named points."""
    from catjump_opt.track.runner import points_function

    P = points_function(ref)
    j = 1 if point == "toe" else 5  # robot_points: F toe, R toe, F joints 1-3, R joints 1-3

    def at(t):
        return np.array(P(q + dq * t + 0.5 * ddq * t * t))[:, j]

    p0, pp, pm = at(0.0), at(h), at(-h)
    return p0, (pp - pm) / (2 * h), (pp - 2 * p0 + pm) / h**2


def test_ankle_motion_equals_finite_differences_of_the_kkt_motion(synthetic):
    ref, _ = synthetic
    model = build_robot_model(ref.params, ref.env)
    land = ref.phases[1]
    tm = ToeMotion(land, "R", "ankle")
    for k in (0, land.n_grid - 1):
        q, dq = ref.maps[land.view.name].to_redundant(land.x[k], land.anchor)
        ddq = kkt_ddq(model, q, dq, land.u[k], ("F",))
        pos, vel, a0, A = tm(land.x[k], land.anchor)
        p_fd, v_fd, a_fd = point_motion_fd(ref, "ankle", q, dq, ddq)
        np.testing.assert_allclose(pos, p_fd, atol=1e-12)
        np.testing.assert_allclose(vel, v_fd, rtol=1e-6, atol=1e-7)
        np.testing.assert_allclose(a0 + A @ land.u[k], a_fd, rtol=1e-4, atol=1e-3)
    with pytest.raises(ConfigError, match="point"):
        ToeMotion(land, "R", "knee")


def test_guards_relax_to_the_reference_and_leave_the_nominal_run_alone(synthetic):
    """At the reference state and torque a guard the reference violates gives no correction;
    off the reference the corrected torque meets the relaxed bound ``b + min(g_ref, 0)``."""
    ref, _ = synthetic
    opts = TrackerOptions(clearance_margin=0.08, clearance_rate=60.0)
    land = ref.phases[1]
    tr = PhaseTracker(ref, None, opts)
    rng = np.random.default_rng(1)
    n_checked = 0
    for k in range(0, land.n_grid, 4):
        xr, ur = land.x[k], land.u[k]
        assert tr._correction(1, land.s[k], xr, land.anchor, ur, True, xr, ur) is None
        xv = xr + np.r_[rng.uniform(-0.05, 0.05, land.n), np.zeros(land.n)]
        du = tr._correction(1, land.s[k], xv, land.anchor, ur, True, xr, ur)
        if du is None:
            continue
        n_checked += 1
        for g in tr.guards[1]:
            a, b = g.row(*tr.motion[1][(g.chain, g.point)](xv, land.anchor))
            ar, br = g.row(*tr.motion[1][(g.chain, g.point)](xr, land.anchor))
            assert a @ (ur + du) >= b + min(ar @ ur - br, 0.0) - 1e-6
    assert n_checked >= 3


def test_compiled_guard_cores_equal_python(synthetic):
    """Flight core with a release row (given explicitly: the synthetic run has no stance
    before its flight) and landing core with clearance + cone rows, at states off the
    reference: SX == numpy to 1e-9."""
    ref, _ = synthetic
    opts = TrackerOptions(clearance_margin=0.08, clearance_rate=60.0, cone_fraction=0.5,
                          release_guard_time=0.02)
    rng = np.random.default_rng(9)
    cases = [(0, (ToeGuard("R", (0.0, 1.0), accel=40.0),), False, None),
             (1, phase_guards(ref, 1, opts), True, opts.cone_mu(1.0))]
    tr = PhaseTracker(ref, None, opts)
    for i, guards, safeguard, mu in cases:
        ph = ref.phases[i]
        core = phase_core(ph, False, safeguard, i == 1, opts, 1e3, mu, guards)
        tr.guards[i] = guards
        tr.motion[i] = {(g.chain, g.point): ToeMotion(ph, g.chain, g.point) for g in guards}
        hits = 0
        for s in np.linspace(0.0, min(ph.duration, 0.04), 13):
            k = ph.index(s)
            xr, ur = ph.x[k], ph.u[k]
            xv = xr + np.r_[rng.uniform(-0.05, 0.05, ph.n), rng.uniform(-0.5, 0.5, ph.n)]
            q, dq = ref.maps[ph.view.name].to_redundant(xv, ph.anchor)
            out = core(s, np.r_[q, dq], xr, xr, ur, ur, ph.s[k], ph.s[k],
                       np.zeros(6 * 2 * ph.n))
            xv_sim = ref.maps[ph.view.name](q, dq)[0]  # the view state the core sees
            du = tr._correction(i, s, xv_sim, ph.anchor, ur, i == 1, xr, ur)
            want = ur if du is None else ur + du
            np.testing.assert_allclose(np.array(out[0]).ravel(), want, atol=1e-9)
            assert float(out[4]) == (du is not None)
            hits += du is not None
        assert hits >= 2


def test_compiled_run_with_an_active_clearance_guard_equals_python(synthetic):
    ref, policy = synthetic
    opts = TrackerOptions(clearance_margin=0.03, clearance_rate=80.0, cone_fraction=0.6)
    plant = PlantSpec(mass_error=0.1, disturbance=0.3, seed=2)
    runs = {c: run_tracking(ref, "tvlqr", plant, policy, RunSettings(compiled=c, tracker=opts))
            for c in (False, True)}
    assert runs[False].controller.safeguard_calls > 10
    assert_same_run(runs[False], runs[True])


def test_guards_of_the_phases_and_options():
    """Which phases get guards, and option errors naming their key."""
    o = TrackerOptions()
    assert o.release_accel == 5.0 and o.clearance_margin == 0.01
    off = dataclasses.replace(o, release_accel=None, clearance_margin=None)
    assert off.release_accel is None
    for key, value in (("release_accel", -1.0), ("clearance_margin", float("nan")),
                       ("clearance_rate", 0.0), ("release_guard_time", -1.0),
                       ("clearance_margin", "3mm")):
        with pytest.raises(ConfigError, match=f"tracker.{key}"):
            TrackerOptions(**{key: value})


def test_phase_guards_follow_the_phase_sequence(synthetic):
    ref, _ = synthetic
    o = TrackerOptions()
    assert phase_guards(ref, 0, o) == ()  # the first flight follows no stance
    land = phase_guards(ref, 1, o)
    assert {g.chain for g in land} == {"R"} and all(g.rate == o.clearance_rate for g in land)
    assert phase_guards(ref, 1, TrackerOptions(clearance_margin=None)) == ()
    # a flight after a stance: the released toe and its surface's normal
    stance = ref.phases[1]
    fake = dataclasses.replace(ref, phases=(stance, ref.phases[0]))
    (g,) = phase_guards(fake, 1, o)
    assert g.chain == "F" and g.normal == (0.0, 1.0) and g.rate is None and g.accel == 5.0
