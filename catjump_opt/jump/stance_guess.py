"""Dynamically consistent stance guesses (``[initial] stance_guess = "momentum"``).

The default cold-start stance (:mod:`catjump_opt.jump.guess`, step 3) is a cubic Hermite
interpolation of the seven pinned coordinates between the touchdown and the lift-off state.
It is kinematic: with one toe pinned, only gravity (and the toe joint's viscous friction)
has a moment about the toe, so the first, unactuated row of the stance's equations of motion
(the angular-momentum balance about the toe, ``dL_toe/dt = ((r_com - r_toe) x m g)_z``) does
not hold for it, nor does the toe force ``f = m (a_com + g e_y)`` lie in its friction cone.
Torques cannot repair either.

This module reshapes each single-toe stance guess so that it (nearly) does::

    q(s) = H(s; q_a, q_b, v_a, v_b, T) + sum_k c_k phi_k(s),   s = t / T in [0, 1],
    phi_k(s) = s^2 (1 - s)^2 P_k(2 s - 1)         (P_k: Legendre polynomials),

``H`` the Hermite cubic of the default guess.  The corrections keep the end positions and
velocities (so the impact and lift-off links of the neighbouring flights are unchanged) but
change the accelerations everywhere.  The coefficients ``c`` (7 x K) and the duration ``T``
(within the phase's bounds) are the least-squares solution (a small bounded
Levenberg-Marquardt iteration, :func:`_levenberg_marquardt`, exact Jacobian from CasADi; scipy's
``least_squares`` spent most of its time in threaded SVDs on two cores) of

* the unactuated equation-of-motion row at ``N`` points (in units of ``m g`` x 0.1 m),
* the violation of the normal-force and friction-cone rows (units of ``m g``),
* at lift-off (not in the last phase) the toe force itself (the NLP's ``lift_off`` row wants
  ``f_n = 0``, the cone then ``f_t = 0``),
* the violation of the joint and torque limits,
* a small regularisation of ``c`` and of ``T`` toward the default duration.

The boundary velocities may move too, penalised by :data:`VELOCITY_WEIGHT` (the start
velocity of a stance that does not begin with an impact is kept: the push starts at rest in
the fixed crouch): with them fixed the balance cannot be met (the angular momenta at touchdown
and lift-off, set by the flights, do not differ by the gravity impulse of any admissible
duration), and the violation then sits in the lift-off and impact links instead (a few rows).
The accelerations are the analytic second derivatives.  The torques of the actuated rows
(``B`` of a pinned view is a permutation on rows 1..6) are computed and kept inside the torque
limits by the fit, but the guess starts them at zero like the Hermite guess (measured: with
the fitted torques, 633 instead of 158 iterations on the wall jump).

Measured (docs/performance.md, "sixth round"): it does not reach the cold-start target and
is not the default.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

#: Correction polynomials per coordinate.
N_MODES = 5
#: Residual points per stance (uniform in s, ends included).
N_POINTS = 31
#: Least-squares weights: regularisation of the coefficients [1/rad] and of T (relative).
REG_COEFF = 1e-2
REG_DURATION = 1e-2
#: Weight of the lift-off force rows (relative to the cone rows).
LIFT_OFF_WEIGHT = 3.0
#: Moment arm [m] that turns the unactuated row [N m] into units of the weight.
MOMENT_ARM = 0.1
#: Weight [s/rad] of a change of the boundary velocities (``inf``: kept exactly).
VELOCITY_WEIGHT = 0.3


@dataclass(frozen=True)
class StanceFit:
    """The fitted stance guess.

    Attributes
    ----------
    T : float
        Duration [s].
    coeffs : (n, K) ndarray
        Correction coefficients [rad].
    evaluate : callable
        ``s -> (q, dq, ddq, tau)`` (pinned coordinates [rad], [rad/s], [rad/s²]; torques
        [N m]) at normalised time ``s``.
    residual_before, residual_after : float
        Largest |unactuated row| over the points [N m] for the Hermite guess and the fit.
    cone_before, cone_after : float
        Largest violation of the normal-force and cone rows over the points [N].
    dq_start, dq_end : (n,) ndarray
        Boundary velocities of the fit [rad/s].
    """

    T: float
    coeffs: np.ndarray
    evaluate: object
    residual_before: float
    residual_after: float
    cone_before: float
    cone_after: float
    dq_start: np.ndarray
    dq_end: np.ndarray


def _legendre(k: int, x):
    p0, p1 = 1, x
    if k == 0:
        return p0
    for j in range(1, k):
        p0, p1 = p1, ((2 * j + 1) * x * p1 - j * p0) / (j + 1)
    return p1


def _hermite_sx(s, T, a, b, va, vb):
    h00, h10 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s
    h01, h11 = -2 * s**3 + 3 * s**2, s**3 - s**2
    return h00 * a + h10 * T * va + h01 * b + h11 * T * vb


def build_stance_functions(pm, n_modes: int = N_MODES):
    """CasADi function of a single stance's corrected guess.

    Returns ``traj(s, T, c, a, b, va, vb, anchor) -> (q, dq, ddq, tau, r0, f)`` with ``c``
    the (n x n_modes) coefficients flattened column-major, ``r0`` the unactuated row [N m] and
    ``f`` the world toe force [N].
    """
    view, mode = pm.view, pm.mode
    n = view.n
    s, T = ca.SX.sym("s"), ca.SX.sym("T")
    c = ca.SX.sym("c", n * n_modes)
    a, b, va, vb = (ca.SX.sym(nm, n) for nm in ("a", "b", "va", "vb"))
    anchor = ca.SX.sym("anchor", view.n_params)
    C = ca.reshape(c, n, n_modes)
    bump = s**2 * (1 - s) ** 2
    phis = ca.vertcat(*[bump * _legendre(k, 2 * s - 1) for k in range(n_modes)])
    q = _hermite_sx(s, T, a, b, va, vb) + C @ phis
    dq_ds = ca.jacobian(q, s)
    ddq_ds = ca.jacobian(dq_ds, s)
    dq, ddq = dq_ds / T, ddq_ds / T**2
    r = view.implicit_dynamics(mode)(q, dq, ddq, ca.SX.zeros(6), ca.SX(0, 1), anchor)
    Bm = view.B(q, anchor)
    tau = Bm[1:, :].T @ r[1:]  # B is a permutation on the actuated rows 1..n-1
    f = pm.toe_force()(q, dq, ddq, anchor)
    return ca.Function("stance_traj", [s, T, c, a, b, va, vb, anchor],
                       [q, dq, ddq, tau, r[0], f])


def _levenberg_marquardt(fun, jac, w0, lb, ub, max_iter: int = 60):
    """Bounded Levenberg-Marquardt (bounds by projection) for a small dense problem."""
    w = np.clip(np.asarray(w0, dtype=float), lb, ub)
    r = fun(w)
    cost = 0.5 * float(r @ r)
    lam = 1e-3
    for _ in range(max_iter):
        J = jac(w)
        A = J.T @ J
        g = J.T @ r
        D = np.diag(np.diag(A)) + 1e-12 * np.eye(len(w))
        improved = False
        for _ in range(20):
            step = np.linalg.solve(A + lam * D, -g)
            w_new = np.clip(w + step, lb, ub)
            r_new = fun(w_new)
            cost_new = 0.5 * float(r_new @ r_new)
            if cost_new < cost:
                improved = True
                break
            lam *= 10.0
        if not improved:
            break
        done = cost - cost_new < 1e-12 * max(cost, 1e-30) or np.max(np.abs(w_new - w)) < 1e-12
        w, r, cost = w_new, r_new, cost_new
        lam = max(lam / 10.0, 1e-9)
        if done:
            break
    return w


def fit_stance(pm, cfg, qp_a, dq_a, qp_b, dq_b, anchor, T0: float, *, last: bool,
               fixed_start: bool = True, velocity_weight: float | None = None,
               n_modes: int = N_MODES, n_points: int = N_POINTS) -> StanceFit:
    """Least-squares dynamically consistent guess of one single-toe stance.

    Parameters
    ----------
    pm : PhaseModel
        A single stance (not the double stance).
    cfg : ProblemConfig
    qp_a, dq_a, qp_b, dq_b : (n,) arrays
        Touchdown and lift-off pinned coordinates [rad] and velocities [rad/s].  The
        positions are kept exactly; the velocities may move (penalised by
        ``velocity_weight``) unless ``fixed_start`` (the start velocity) or
        ``velocity_weight = inf``.
    anchor : (2,) array
        Toe anchor [m].
    T0 : float
        Default duration [s]; the fit moves it within ``pm.config.duration``.
    last : bool
        The last phase: no lift-off force row, the end velocity is free.
    fixed_start : bool
        Keep the start velocity (the first stance starts at rest in a fixed crouch).
    velocity_weight : float, optional
        Weight [s/rad] of a change of the boundary velocities against the unactuated row in
        units of ``m g`` x 0.1 m (default :data:`VELOCITY_WEIGHT`; in the last phase the end
        velocity has a tenth of it).

    Returns
    -------
    StanceFit
    """
    from catjump_opt.jump.phases import state_bounds

    if velocity_weight is None:
        velocity_weight = VELOCITY_WEIGHT
    n = pm.n
    traj = build_stance_functions(pm, n_modes)
    weight = cfg.robot.mass * cfg.robot.g
    mu = cfg.plan_mu(pm.config.surface)
    nrm, tan = ca.DM(pm.normal), ca.DM(pm.tangent)
    lb, ub = state_bounds(pm, cfg)
    qlb, qub = lb[:n], ub[:n]
    fin = [j for j in range(n) if np.isfinite(qlb[j])]
    nc = n * n_modes
    w = ca.SX.sym("w", 1 + nc + 2 * n)
    T, c, dva, dvb = w[0], w[1:1 + nc], w[1 + nc:1 + nc + n], w[1 + nc + n:]
    qa, qb, va, vb, an = (ca.DM(np.asarray(v, dtype=float)) for v in
                          (qp_a, qp_b, dq_a, dq_b, anchor))
    sp = ca.SX.sym("s")
    q, _, _, tau, r0, f = traj(sp, T, c, qa, qb, va + dva, vb + dvb, an)
    fn, ft = ca.dot(nrm, f), ca.dot(tan, f)
    wv_end = 0.1 * velocity_weight if last else velocity_weight
    point = ca.vertcat(
        r0 / (weight * MOMENT_ARM),
        ca.fmin(0, ca.vertcat(fn, mu * fn - ft, mu * fn + ft)) / weight,
        ca.fmax(0, q[fin] - qub[fin]) + ca.fmin(0, q[fin] - qlb[fin]),
        ca.fmax(0, ca.fabs(tau) - cfg.tau_max) / cfg.tau_max)
    if not last:  # the toe force at lift-off, appended to the last point's rows
        point = ca.vertcat(point, LIFT_OFF_WEIGHT * f / weight)
    # residual and Jacobian per point as SX, evaluated over the points by a map (no MX AD)
    point_f = ca.Function("stance_point", [sp, w], [point, ca.jacobian(point, w)])
    n_row = point.numel() - (0 if last else 2)
    mapped = point_f.map(n_points)
    S = ca.DM(np.linspace(0.0, 1.0, n_points)).T
    reg_rows = np.concatenate([
        np.zeros(1), np.full(nc, REG_COEFF),
        np.full(n, velocity_weight if np.isfinite(velocity_weight) else 0.0),
        np.full(n, wv_end if np.isfinite(velocity_weight) else 0.0)])

    def evaluate_all(v):
        P, JP = mapped(S, ca.repmat(ca.DM(v), 1, n_points))
        P = np.array(P)
        # JP is [J(s_0), J(s_1), ...] side by side: (point, row, variable)
        JP = np.array(JP).reshape(P.shape[0], len(v), n_points, order="F").transpose(2, 0, 1)
        rows = [P[:n_row, :].T.ravel()]
        jrows = [JP[:, :n_row, :].reshape(-1, len(v))]
        if not last:
            rows.append(P[n_row:, -1])
            jrows.append(JP[-1, n_row:, :])
        rT = REG_DURATION * (v[0] - T0) / T0
        jT = np.zeros((1, len(v)))
        jT[0, 0] = REG_DURATION / T0
        rows += [reg_rows * v, [rT]]
        jrows += [np.diag(reg_rows), jT]
        return np.concatenate(rows), np.vstack(jrows)

    lo_T, hi_T = pm.config.duration
    if hi_T - lo_T < 1e-12:  # fixed duration: fit the shape only
        lo_T = hi_T = T0
    free_start = np.isfinite(velocity_weight) and not fixed_start
    free_end = np.isfinite(velocity_weight) or last
    inf, zero = np.full(n, np.inf), np.zeros(n)
    lb_w = np.concatenate([[lo_T], np.full(nc, -np.inf), -inf if free_start else zero,
                           -inf if free_end else zero])
    ub_w = np.concatenate([[hi_T], np.full(nc, np.inf), inf if free_start else zero,
                           inf if free_end else zero])
    w0 = np.concatenate([[T0], np.zeros(nc + 2 * n)])
    memo: dict = {}

    def cached(v):
        key = v.tobytes()
        if key not in memo:
            memo.clear()
            memo[key] = evaluate_all(v)
        return memo[key]

    wopt = _levenberg_marquardt(lambda v: cached(v)[0], lambda v: cached(v)[1], w0, lb_w, ub_w)

    def stats(wv):
        r0s, cones = [], []
        for si in np.linspace(0.0, 1.0, n_points):
            out = traj(si, wv[0], wv[1:1 + nc], qa, qb, va + wv[1 + nc:1 + nc + n],
                       vb + wv[1 + nc + n:], an)
            fv = np.array(out[5]).ravel()
            fnv, ftv = float(pm.normal @ fv), float(pm.tangent @ fv)
            r0s.append(abs(float(out[4])))
            cones.append(max(0.0, -fnv, -(mu * fnv - ftv), -(mu * fnv + ftv)))
        return max(r0s), max(cones)

    rb, cb = stats(np.clip(w0, lb_w, ub_w))
    ra, cA = stats(wopt)
    T_opt = float(wopt[0])
    c_opt = wopt[1:1 + nc].copy()
    va_opt = np.asarray(dq_a, dtype=float) + wopt[1 + nc:1 + nc + n]
    vb_opt = np.asarray(dq_b, dtype=float) + wopt[1 + nc + n:]

    def evaluate(s, T_opt=T_opt, c_opt=c_opt, va_opt=va_opt, vb_opt=vb_opt):
        out = traj(float(s), T_opt, c_opt, qa, qb, va_opt, vb_opt, an)
        return tuple(np.array(o, dtype=float).ravel() for o in out[:4])

    return StanceFit(T=T_opt, coeffs=c_opt.reshape(n_modes, n).T, evaluate=evaluate,
                     residual_before=rb, residual_after=ra, cone_before=cb, cone_after=cA,
                     dq_start=va_opt, dq_end=vb_opt)
