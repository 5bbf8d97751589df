"""Compiled tracking controllers: the laws of :mod:`catjump_opt.track.controller` as CasADi
Functions, so the simulator integrates whole batches of steps per call.

* :class:`CompiledTracker`: the same law as :class:`~catjump_opt.track.controller.PhaseTracker`
  (feed-forward + TVLQR per phase in the phase's view coordinates, contact safeguard,
  saturation, event-driven phase switching).  Per phase one Function ``(s, x) -> (u, info)``
  of the phase time ``s`` and the redundant simulator state ``x`` (24): the redundant -> view
  map, the grid lookup (index ``k = floor(s / dt + 1e-9)`` and linear interpolation of the
  reference, gain ``K[k]``; table rows fetched by exact-lookup interpolants), the law,
  the least-norm safeguard (the contact force is affine in ``tau``; same Newton-law formula as
  :class:`~catjump_opt.track.controller.ContactForce`, with a symbolic Cholesky solve; floor,
  friction cone and toe guards as in the Python tracker, the small QPs by the same candidates
  chosen with ``if_else``) and the saturation.  Where toe guards act, the QP over the guard
  rows is evaluated only when a row is violated, and a flight's release guards only in its
  first ``release_guard_time`` (short-circuit conditionals; :func:`_guarded_core`,
  :func:`_switch_on_time`).  A stance followed by a flight carries the
  flight's law for ``s > duration`` (short-circuit ``if_else``), as the Python tracker does.
  The phase logic stays in Python
  (:class:`~catjump_opt.sim.control.SwitchedController`): at its first call after an event the
  tracker advances the phase exactly like ``PhaseTracker`` and hands the engine that phase's
  Function with the clock origin ``t_switch``; the engine batches the steps until the next
  event and reports the calls it made.  Logs (grid index, state error, feedback torque,
  saturation and safeguard flags) are outputs of the same Function: evaluated at the call for
  Python calls, and afterwards (one vectorised ``map`` per batch) for batched calls.
* :class:`CompiledOpenLoop`: the clock replay of
  :class:`~catjump_opt.track.controller.OpenLoopController` (``numpy.interp`` semantics).

With sensor noise (drawn in Python, per call) the tracker does not batch; it is still the
compiled law, called once per step.
"""

from __future__ import annotations

import itertools
import math
import os
import tempfile
from dataclasses import dataclass

import casadi as ca
import numpy as np

from catjump_opt.control.tvlqr import TVLQRPolicy
from catjump_opt.model.contact import surface_normal, surface_tangent
from catjump_opt.model.coordinates import redundant_to_minimal
from catjump_opt.sim.control import CompiledController, SwitchedController
from catjump_opt.sim.fast_dynamics import chol, chol_solve
from catjump_opt.sim.hybrid import batch_law_function, batch_lengths
from catjump_opt.sim.integrators import FastCall
from catjump_opt.track.controller import (
    CONE_TOL,
    GUARD_TOL,
    ROW_EPS,
    SensorNoise,
    ToeGuard,
    TrackerOptions,
    advance_phase,
    cone_normals,
    guard_motions,
    phase_guards,
)
from catjump_opt.track.reference import PhaseReference, Reference, view_indices

#: Padded length of the logged state error (the minimal view has 2 x 9 states).
NDX = 18
#: ``info`` layout: phase offset (0, or 1 for the next flight's law), grid index k,
#: state error dx (padded to NDX), reference torque u_ref (6), saturated flag, safeguard flag.
INFO = 2 + NDX + 6 + 2
#: gcc flags of the compiled laws (built on the machine that runs them, so ``-march=native``
#: is safe; ~15 % faster than ``-O2`` alone).
LAW_FLAGS = ("-O3", "-march=native")


def _jit_options(build: str) -> dict:
    return {"jit": True, "compiler": "shell", "jit_temp_suffix": True, "jit_cleanup": True,
            "jit_name": "jit_law",
            "jit_options": {"flags": list(LAW_FLAGS), "verbose": False,
                            "directory": os.path.join(build, "")}}


def _compiled(fn: ca.Function, sym, jit_dir: str | None, opts: dict) -> ca.Function:
    """``fn`` rebuilt with gcc JIT (CasADi ``shell`` compiler).  The generated files get unique
    names (``jit_temp_suffix``) in ``jit_dir`` or the system temporary folder, never the working
    directory, and CasADi removes them when the Function is released."""
    build = jit_dir if jit_dir is not None else tempfile.gettempdir()
    ins = [sym(f"i{k}", fn.sparsity_in(k)) for k in range(fn.n_in())]
    return ca.Function(f"jit_{fn.name()}", ins, fn.call(ins), {**opts, **_jit_options(build)})


def _jit(fn: ca.Function, jit_dir: str | None) -> ca.Function:
    """An SX Function (or an MX one, as a whole: :func:`_switch_on_time`) rebuilt
    JIT-compiled."""
    if fn.is_a("MXFunction"):
        return _jit_mx(fn, jit_dir)
    return _compiled(fn, ca.SX.sym, jit_dir, {"cse": True})


def _jit_mx(fn: ca.Function, jit_dir: str | None) -> ca.Function:
    """An MX Function rebuilt JIT-compiled as a whole (constants become C arrays)."""
    return _compiled(fn, ca.MX.sym, jit_dir, {})


def _table(rows: np.ndarray, name: str) -> ca.Function:
    """Row fetcher ``k -> rows[k]`` of a constant (N, m) table, ``k`` an integer-valued MX.

    A CasADi linear interpolant on the grid ``0..N-1`` with exact (direct) index lookup,
    evaluated at integers: it returns the row itself.  (An MX ``get_nz`` with a symbolic
    index does the same but costs ~4 us per call in the MX virtual machine; the interpolant
    ~0.2 us, and both compile.)
    """
    rows = np.atleast_2d(np.asarray(rows, dtype=float))
    N = rows.shape[0]
    if N == 1:  # an interpolant needs two grid points
        rows = np.vstack([rows, rows])
        N = 2
    return ca.interpolant(name, "linear", [np.arange(N, dtype=float)], rows.ravel(),
                          {"lookup_mode": ["exact"]})


def _row(table: ca.Function, k: ca.MX) -> ca.MX:
    return table(k)


def view_state_sx(ph: PhaseReference, x: ca.SX) -> tuple[ca.SX, ca.SX]:
    """``(x_v, p)`` of the phase's view from the redundant state (same map as ``ViewMap``)."""
    q, dq = x[:12], x[12:]
    if ph.view.pinned is not None:
        iq, ip = view_indices(ph.view.name)
        return ca.vertcat(q[iq.tolist()], dq[iq.tolist()]), q[ip.tolist()]
    qm = redundant_to_minimal(q, ph.view.params)
    return ca.vertcat(qm, ca.jtimes(qm, q, dq)), ca.SX(0, 1)


def contact_force_sx(ph: PhaseReference, xv: ca.SX, p: ca.SX) -> tuple[ca.SX, ca.SX]:
    """``(f0 (2), Bf (2 x 6))``: predicted contact force ``f0 + Bf tau`` [N] on the pinned toe
    (normal and tangential rows, nominal model).

    The formula of :class:`~catjump_opt.track.controller.ContactForce`
    (``f = m (a_com + g e_y)``, ``ddq_v = M^-1 (B tau + h)``) with a symbolic Cholesky solve.
    """
    view = ph.view
    n = view.n
    q, dq = xv[:n], xv[n:]
    a = ca.SX.sym("a", n)
    bias = view.com_acc(q, dq, ca.SX.zeros(n), p)
    Jc = ca.jacobian(view.com_acc(q, dq, a, p), a)  # constant in a (affine map)
    M, b = view.mass_bias(q, dq, p)
    h = view.friction(ph.mode)(q, dq, p) - b
    sol = chol_solve(chol(M), ca.horzcat(h, view.B(q, p)))
    surface = ph.mode.contacts[0][1]
    frame = ca.DM(np.array([surface_normal(surface), surface_tangent(surface)], dtype=float))
    mass = view.params.mass
    nJ = mass * ca.mtimes(frame, Jc)
    g = ca.DM([0.0, view.params.g])
    f0 = ca.mtimes(nJ, sol[:, 0]) + mass * ca.mtimes(frame, bias + g)
    return f0, ca.mtimes(nJ, sol[:, 1:])


def _inside_sx(fn: ca.SX, ft: ca.SX, f_min: float, mu: float | None, tol: float) -> ca.SX:
    ok = fn >= f_min - tol
    return ok if mu is None else ca.logic_and(ok, ca.fabs(ft) <= mu * fn + tol)


def cone_correction_sx(f: ca.SX, Bf: ca.SX, f_min: float, mu: float | None
                       ) -> tuple[ca.SX, ca.SX]:
    """``(du (6), active)``: :func:`~catjump_opt.track.controller.cone_correction` in SX
    (the same candidates in the same order, chosen by ``if_else``; ``du = 0`` when inside)."""
    G = ca.mtimes(Bf, Bf.T)
    tol = CONE_TOL * (1.0 + abs(f_min))
    fn, ft = f[0], f[1]
    inside = _inside_sx(fn, ft, f_min, mu, tol)
    best, w_best, found = ca.SX(math.inf), ca.SX.zeros(2), ca.SX(0)
    lines = [((1.0, 0.0), f_min)]
    if mu is not None:
        lines += [((mu, -1.0), 0.0), ((mu, 1.0), 0.0)]
    cands = []
    for c, e in lines:
        c = ca.DM(c)
        cGc = ca.mtimes([c.T, G, c])
        lam = (e - ca.dot(c, f)) / ca.if_else(cGc > 0, cGc, 1.0)
        y = f + lam * ca.mtimes(G, c)
        ok = ca.logic_and(cGc > 0, _inside_sx(y[0], y[1], f_min, mu, tol))
        cands.append((ok, lam * lam * cGc, lam * c))
    if mu is not None:
        det = G[0, 0] * G[1, 1] - G[0, 1] * G[1, 0]
        Gi = ca.vertcat(ca.horzcat(G[1, 1], -G[0, 1]), ca.horzcat(-G[1, 0], G[0, 0])) \
            / ca.if_else(det > 0, det, 1.0)
        for sgn in (1.0, -1.0):
            d = ca.vertcat(f_min, sgn * mu * f_min) - f
            w = ca.mtimes(Gi, d)
            cands.append((det > 0, ca.dot(d, w), w))
    for ok, cost, w in cands:
        take = ca.logic_and(ok, cost < best)
        best = ca.if_else(take, cost, best)
        w_best = ca.if_else(take, w, w_best)
        found = ca.logic_or(found, take)
    active = ca.logic_and(ca.logic_not(inside), found)
    return ca.if_else(active, ca.mtimes(Bf.T, w_best), ca.SX.zeros(6)), active


def _halfspace_residuals_sx(A: ca.SX, b: ca.SX, u: ca.SX) -> tuple[ca.SX, ca.SX, ca.SX]:
    """``(row norms, normalised residuals (A u - b) / norms, feasible)`` of
    :func:`halfspace_correction_sx` (``feasible``: every row met to ``GUARD_TOL``, where the
    correction is zero)."""
    m = A.shape[0]
    nrm = ca.vertcat(*[ca.fmax(ca.norm_2(A[i, :]), ROW_EPS) for i in range(m)])
    r = (ca.mtimes(A, u) - b) / nrm
    feasible = ca.SX(1)
    for i in range(m):
        feasible = ca.logic_and(feasible, r[i] >= -GUARD_TOL)
    return nrm, r, feasible


def halfspace_correction_sx(A: ca.SX, b: ca.SX, u: ca.SX) -> tuple[ca.SX, ca.SX]:
    """``(du (6), active)``: :func:`~catjump_opt.track.controller.halfspace_correction` in SX
    (the same subsets in the same order, symbolic Cholesky solves, chosen by ``if_else``; a
    rank-deficient subset gives NaN, which no comparison accepts)."""
    m = A.shape[0]
    nrm, r, feasible = _halfspace_residuals_sx(A, b, u)
    An = ca.vertcat(*[A[i, :] / nrm[i] for i in range(m)])
    best, d_best, found = ca.SX(math.inf), ca.SX.zeros(6), ca.SX(0)
    for k in range(1, min(m, 6) + 1):
        for S in itertools.combinations(range(m), k):
            AS = ca.vertcat(*[An[i, :] for i in S])
            lam = chol_solve(chol(ca.mtimes(AS, AS.T)), -ca.vertcat(*[r[i] for i in S]))
            d = ca.mtimes(AS.T, lam)
            res = ca.mtimes(An, d) + r
            ok = ca.SX(1)
            for i in range(m):
                ok = ca.logic_and(ok, res[i] >= -GUARD_TOL)
            cost = ca.dot(d, d)
            take = ca.logic_and(ok, cost < best)
            best = ca.if_else(take, cost, best)
            d_best = ca.if_else(take, d, d_best)
            found = ca.logic_or(found, take)
    active = ca.logic_and(ca.logic_not(feasible), found)
    return ca.if_else(active, d_best, ca.SX.zeros(6)), active


def _guard_row_sx(g: ToeGuard, pos, vel, a0, A) -> tuple[ca.SX, ca.SX]:
    """:meth:`~catjump_opt.track.controller.ToeGuard.row` in SX: ``(a (1 x 6), b)``."""
    n = ca.DM(np.asarray(g.normal, dtype=float))
    a = ca.mtimes(n.T, A)
    if g.rate is None:
        return a, g.accel - ca.dot(n, a0)
    h = ca.dot(n, pos) - g.offset - g.margin
    return a, -(ca.dot(n, a0) + 2.0 * g.rate * ca.dot(n, vel) + g.rate ** 2 * h)


def _guard_rows_sx(ph: PhaseReference, xv: ca.SX, p: ca.SX, s: ca.SX,
                   options: TrackerOptions, mu: float | None, guards: tuple,
                   safeguard: bool, xr: ca.SX, ur: ca.SX) -> tuple[ca.SX, ca.SX, ca.SX]:
    """``(A (m x 6), b (m), on)``: the half-spaces ``A u >= b`` of a phase with toe guards,
    solved as one :func:`halfspace_correction_sx` — the guard rows (relaxed by the
    reference's own violation at ``xr, ur``, ``controller.relaxed_bound``; and, in the
    landing, the contact-force rows) — and whether they act at phase time ``s``."""
    n = ph.view.n
    fns = guard_motions(ph, guards)
    motion = {key: m.fn(xv[:n], xv[n:], p) for key, m in fns.items()}
    at_ref = {key: m.fn(xr[:n], xr[n:], p) for key, m in fns.items()}
    rows = []
    for g in guards:
        a, bx = _guard_row_sx(g, *motion[(g.chain, g.point)])
        ar, br = _guard_row_sx(g, *at_ref[(g.chain, g.point)])
        rows.append((a, bx + ca.fmin(ca.mtimes(ar, ur) - br, 0.0)))
    A = ca.vertcat(*[r[0] for r in rows])
    b = ca.vertcat(*[r[1] for r in rows])
    if safeguard:  # the landing: floor and cone throughout
        f0, Bf = contact_force_sx(ph, xv, p)
        C = ca.DM(cone_normals(mu))
        e = ca.DM([float(options.min_normal_force)] + ([0.0, 0.0] if mu is not None else []))
        A, b = ca.vertcat(ca.mtimes(C, Bf), A), ca.vertcat(e - ca.mtimes(C, f0), b)
    on = ca.SX(1) if not ph.is_flight else s < options.release_guard_time
    return A, b, on


def _safeguard_sx(ph: PhaseReference, xv: ca.SX, p: ca.SX, u: ca.SX, s: ca.SX, last: bool,
                  options: TrackerOptions, mu: float | None) -> tuple[ca.SX, ca.SX]:
    """``(u corrected, active)``: the contact safeguard of a stance at phase time ``s``, with
    the floor and cone windows of ``TrackerOptions.bounds`` (selected by ``if_else``)."""
    f0, Bf = contact_force_sx(ph, xv, p)
    f = f0 + ca.mtimes(Bf, u)
    fmin = float(options.min_normal_force)
    if last:
        du, active = cone_correction_sx(f, Bf, fmin, mu)
        return ca.if_else(active, u + du, u), active
    floor_on = s < ph.duration - options.release_time
    variants = [(floor_on, *cone_correction_sx(f, Bf, fmin, None))]
    if mu is not None:
        cone_on = s < ph.duration - options.cone_release_time
        both = ca.logic_and(floor_on, cone_on)
        variants = [(both, *cone_correction_sx(f, Bf, fmin, mu)),
                    (ca.logic_and(floor_on, ca.logic_not(cone_on)),
                     *cone_correction_sx(f, Bf, fmin, None)),
                    (ca.logic_and(ca.logic_not(floor_on), cone_on),
                     *cone_correction_sx(f, Bf, 0.0, mu))]
    du, sg = ca.SX.zeros(6), ca.SX(0)
    for on, d, active in variants:
        take = ca.logic_and(on, active)
        du = ca.if_else(take, d, du)
        sg = ca.logic_or(sg, take)
    return ca.if_else(sg, u + du, u), sg


def phase_core(ph: PhaseReference, feedback: bool, safeguard: bool, last: bool,
               options: TrackerOptions, tau_max: float, mu: float | None = None,
               guards: tuple = ()) -> ca.Function:
    """The law of one phase given the two grid rows around ``s`` (an SX Function; with toe
    guards an MX one joining SX pieces, see :func:`_guarded_core`, :func:`_switch_on_time`).

    ``(s, x, x_k, x_k1, u_k, u_k1, s_k, s_k1, K_k) -> (u, dx (NDX), u_ref, saturated,
    safeguard)`` with ``K_k`` the gain (6, 2n) column-major (ignored without feedback).
    ``mu``: the cone's friction coefficient (``TrackerOptions.cone_mu`` of the surface; None:
    floor only); ``guards``: the phase's toe guards (``controller.phase_guards``), solved with
    the contact-force rows as one QP.
    """
    n2 = 2 * ph.n
    s = ca.SX.sym("s")
    x = ca.SX.sym("x", 24)
    xk, xk1 = ca.SX.sym("xk", n2), ca.SX.sym("xk1", n2)
    uk, uk1 = ca.SX.sym("uk", 6), ca.SX.sym("uk1", 6)
    sk, sk1 = ca.SX.sym("sk"), ca.SX.sym("sk1")
    Kk = ca.SX.sym("Kk", 6 * n2)
    xv, p = view_state_sx(ph, x)
    inside = sk1 > sk  # k + 1 < N
    w = ca.if_else(inside, ca.fmin(ca.fmax((s - sk) / ca.if_else(inside, sk1 - sk, 1.0), 0.0),
                                   1.0), 0.0)
    xr = (1 - w) * xk + w * xk1
    ur = (1 - w) * uk + w * uk1
    dx = xv - xr
    u = ur - ca.mtimes(ca.reshape(Kk, 6, n2), dx) if feedback else ur
    ins = [s, x, xk, xk1, uk, uk1, sk, sk1, Kk]
    dxp = ca.vertcat(dx, ca.SX.zeros(NDX - n2))
    if guards:
        core = _guarded_core(ph, ins, u, ur, dxp, tau_max,
                             *_guard_rows_sx(ph, xv, p, s, options, mu, guards, safeguard,
                                             xr, ur))
    else:
        sg = ca.SX(0)
        if safeguard:
            u, sg = _safeguard_sx(ph, xv, p, u, s, last, options, mu)
        core = ca.Function(f"core_{ph.name}", ins, _core_outputs(u, dxp, ur, sg, tau_max),
                           {"cse": True})
    if guards and ph.is_flight:
        # a flight's release guards act only for its first ``release_guard_time``: after it
        # the law without them (no toe-motion predictions, no QP) gives the same outputs
        # (:func:`_guarded_core` returns ``u`` itself when off; bit for bit in CasADi's
        # virtual machine, to rounding when compiled: gcc contracts multiply-adds per
        # function), chosen by a short-circuiting conditional: only one is evaluated
        plain = phase_core(ph, feedback, safeguard, last, options, tau_max, mu, ())
        return _switch_on_time(core, plain, options.release_guard_time)
    return core


def _core_outputs(u: ca.SX, dxp: ca.SX, u_base: ca.SX, sg: ca.SX, tau_max: float) -> list:
    """``[u saturated, dx (NDX), u_base, saturated, safeguard]``: the outputs of a core
    (``u_base`` is logged as u_ref: the feedback u_fb = u - u_ref is measured from it)."""
    sat = ca.mmax(ca.fabs(u)) > tau_max
    return [ca.fmin(ca.fmax(u, -tau_max), tau_max), dxp, u_base, sat, sg]


def _guarded_core(ph: PhaseReference, ins: list, u: ca.SX, ur: ca.SX, dxp: ca.SX,
                  tau_max: float, A: ca.SX, b: ca.SX, on: ca.SX) -> ca.Function:
    """The core of a phase with toe guards, as three SX Functions joined in MX: the law and
    its half-spaces ``A u >= b``; the QP (:func:`halfspace_correction_sx`, 2^m - 1 subsets),
    evaluated only when some row is violated (a short-circuiting conditional: otherwise its
    correction is zero; the outputs equal the single SX Function's bit for bit in CasADi's
    virtual machine, to ~1e-13 compiled); and the correction applied (``u_base``: a guard
    correction is not learned by ILC)."""
    m = A.shape[0]
    feasible = _halfspace_residuals_sx(A, b, u)[2]
    pre = ca.Function(f"pre_{ph.name}", ins, [u, ca.vec(A), b, ca.logic_or(
        feasible, ca.logic_not(on)), dxp, ur], {"cse": True})
    As, bs, us = ca.SX.sym("A", 6 * m), ca.SX.sym("b", m), ca.SX.sym("u", 6)
    qp = ca.Function(f"qp_{ph.name}", [As, bs, us],
                     [ca.vertcat(*halfspace_correction_sx(ca.reshape(As, m, 6), bs, us))],
                     {"cse": True})
    ul, du, act, urs, dxs = (ca.SX.sym("ul", 6), ca.SX.sym("du", 6), ca.SX.sym("act"),
                             ca.SX.sym("ur", 6), ca.SX.sym("dx", NDX))
    uc = ca.if_else(act, ul + du, ul)
    post = ca.Function(f"post_{ph.name}", [ul, du, act, urs, dxs],
                       _core_outputs(uc, dxs, urs + (uc - ul), act, tau_max), {"cse": True})
    mins = [ca.MX.sym(f"i{k}", ins[k].sparsity()) for k in range(len(ins))]
    u_m, A_m, b_m, skip, dx_m, ur_m = pre(*mins)
    corr = ca.if_else(skip, ca.MX.zeros(7), qp(A_m, b_m, u_m), True)
    return ca.Function(f"core_{ph.name}", mins, post(u_m, corr[:6], corr[6], ur_m, dx_m))


def _switch_on_time(early: ca.Function, late: ca.Function, t_switch: float) -> ca.Function:
    """MX Function with the signature of ``early``: ``early`` while its first input ``s`` <
    ``t_switch`` [s], else ``late``; only the chosen one is evaluated."""
    ins = [ca.MX.sym(early.name_in(k), early.sparsity_in(k)) for k in range(early.n_in())]
    sizes = [early.nnz_out(k) for k in range(early.n_out())]
    packed = ca.if_else(ins[0] < t_switch, ca.vertcat(*early(*ins)), ca.vertcat(*late(*ins)),
                        True)
    offsets = np.cumsum([0, *sizes]).tolist()
    outs = ca.vertsplit(packed, offsets)
    return ca.Function(early.name(), ins, outs)


def _phase_out(ph: PhaseReference, core: ca.Function, K: np.ndarray | None, s: ca.MX,
               x: ca.MX, offset: float) -> ca.MX:
    """MX ``[u (6); info (INFO)]`` of one phase at phase time ``s``."""
    N = ph.n_grid
    n2 = 2 * ph.n
    k = ca.fmin(ca.fmax(ca.floor(s / ph.dt + 1e-9), 0), N - 1)
    k1 = ca.fmin(k + 1, N - 1)
    ref = _table(np.hstack([ph.x, ph.u, ph.s[:, None]]), f"ref_{ph.name}")
    a, b = _row(ref, k), _row(ref, k1)
    if K is not None:
        Kk = _row(_table(K.transpose(0, 2, 1).reshape(N, -1), f"gain_{ph.name}"), k)
    else:
        Kk = ca.MX.zeros(6 * n2)
    u, dxp, ur, sat, sg = core(s, x, a[:n2], b[:n2], a[n2:n2 + 6], b[n2:n2 + 6], a[n2 + 6],
                               b[n2 + 6], Kk)
    return ca.vertcat(u, offset, k, dxp, ur, sat, sg)


@dataclass(frozen=True)
class TrackerLaws:
    """The compiled laws of one reference + policy (reusable across runs of that pair).

    Attributes
    ----------
    laws : tuple of casadi.Function
        Per phase ``(s, x) -> (u (6), info (INFO))``.
    controllers : tuple of CompiledController
        The same, as engine laws.
    fast : tuple of FastCall
        For single calls.
    cores : tuple of casadi.Function
        The SX cores (:func:`phase_core`); they do not depend on the tables, so laws of the
        same phases with another feed-forward (ILC trials) can reuse them.
    """

    laws: tuple
    controllers: tuple
    fast: tuple
    cores: tuple

    def info(self, i: int, s: np.ndarray, X: np.ndarray) -> np.ndarray:
        """``(u, info)`` rows (M, 6 + INFO) of phase ``i``'s law at ``s`` (M,), ``X`` (M, 24)."""
        f = self.laws[i].map(s.size)
        u, info = f(s[None, :], X.T)
        return np.vstack([np.array(u), np.array(info)]).T


def build_tracker_laws(reference: Reference, policy: TVLQRPolicy | None,
                       options: TrackerOptions | None = None, jit: bool = False,
                       jit_dir: str | None = None, cores: tuple | None = None,
                       jit_tables: bool | None = None) -> TrackerLaws:
    """One compiled law per phase (see module docstring).

    Parameters
    ----------
    jit : bool
        Compile with gcc.  With ``jit_tables`` (default: ``jit`` when no ``cores`` are given)
        the whole law, tables included, is one compiled Function (fastest; ~0.3-1.5 s per
        phase); otherwise only the SX cores are compiled and the tables stay constants of
        the MX wrapper (rebuilt in milliseconds for another feed-forward).
    cores : tuple, optional
        Cores of an earlier build on the same phases (``TrackerLaws.cores``).
    """
    opts = options or TrackerOptions()
    phases = reference.phases
    feedback = policy is not None and opts.feedback
    if jit_tables is None:
        jit_tables = jit and cores is None
    if cores is None:
        built = []
        for i, ph in enumerate(phases):
            safeguard = not ph.is_flight and opts.min_normal_force is not None
            mu = None if ph.is_flight else opts.cone_mu(reference.env.mu(
                ph.mode.contacts[0][1]))
            core = phase_core(ph, feedback, safeguard, i == len(phases) - 1, opts,
                              reference.tau_max, mu, phase_guards(reference, i, opts))
            built.append(_jit(core, jit_dir) if jit and not jit_tables else core)
        cores = tuple(built)
    gains = [policy.gains(ph.name).K if feedback else None for ph in phases]
    laws = []
    for i, ph in enumerate(phases):
        s = ca.MX.sym("s")
        x = ca.MX.sym("x", 24)
        out = _phase_out(ph, cores[i], gains[i], s, x, 0.0)
        if not ph.is_flight and i + 1 < len(phases) and phases[i + 1].is_flight:
            nxt = _phase_out(phases[i + 1], cores[i + 1], gains[i + 1], s - ph.duration, x,
                             1.0)
            sw = ca.Function(f"sw_{ph.name}", [s, x], [ca.if_else(s > ph.duration, nxt, out,
                                                                  True)])
            out = sw(s, x)
        law = ca.Function(f"law_{ph.name}", [s, x], [out[:6], out[6:]])
        if jit and jit_tables:
            law = _jit_mx(law, jit_dir)
        laws.append(law)
    return TrackerLaws(tuple(laws), tuple(CompiledController(f) for f in laws),
                       tuple(FastCall(f) for f in laws), cores)


class CompiledTracker(SwitchedController):
    """:class:`~catjump_opt.track.controller.PhaseTracker` with compiled phase laws (one run).

    Same parameters and the same read-outs (``saturation_fraction``, ``off_nominal_calls``,
    ``safeguard_calls``, ``switch_times``, :meth:`phase_errors`); ``laws`` reuses compiled
    laws of the same reference and policy.
    """

    def __init__(self, reference: Reference, policy: TVLQRPolicy | None,
                 options: TrackerOptions | None = None, noise: SensorNoise | None = None,
                 laws: TrackerLaws | None = None, jit: bool = False):
        self.ref = reference
        self.policy = policy
        self.opts = options or TrackerOptions()
        self.noise = noise or SensorNoise()
        self._rng = self.noise.generator()
        self.tau_max = reference.tau_max
        self.laws = laws or build_tracker_laws(reference, policy, self.opts, jit)
        self.idx = 0
        self.t_switch: float | None = None
        self.hopping = False  # a lift-off taken for a hop (next_phase)
        self.switch_times: list[tuple[str, float]] = []
        self._off = False  # the last call's mode is off-nominal
        # chronological chunks: ("call", phase, off, row) or ("batch", phase, off, t_org, T, X)
        self._chunks: list[tuple] = []
        self._logs: dict | None = None
        self.t_last = 0.0  # time of the last evaluation [s]

    # -- engine interface ------------------------------------------------------------------

    def _advance(self, t: float, mode: str) -> bool:
        """``PhaseTracker._advance`` (:func:`~catjump_opt.track.controller.advance_phase`);
        returns whether this call is off-nominal."""
        return advance_phase(self, t, mode)

    def __call__(self, t: float, x: np.ndarray, mode: str) -> np.ndarray:
        self._logs = None
        self._off = self._advance(t, mode)
        xm = x + self.noise.sample(self._rng, x.size) if self.noise.std > 0 else x
        u, info = self.laws.fast[self.idx](t - self.t_switch, xm)
        self._chunks.append(("call", self.idx, self._off, np.concatenate((u, info))))
        self.t_last = t
        return u

    def compiled_law(self) -> tuple[CompiledController, float] | None:
        if self.noise.std > 0 or self.t_switch is None:
            return None
        return self.laws.controllers[self.idx], self.t_switch

    def batch_horizon(self) -> float:
        """The end of the current phase on its clock (its reference lift-off or touchdown,
        a little later than that: 1 ms); ``inf`` in the last phase or off-nominal."""
        if self.t_switch is None or self._off or self.idx + 1 >= len(self.ref.phases):
            return math.inf
        return self.t_switch + self.ref.phases[self.idx].duration + 1e-3

    def record_batch(self, t: np.ndarray, x: np.ndarray) -> None:
        self._logs = None
        self._chunks.append(("batch", self.idx, self._off, self.t_switch, t, x))
        self.t_last = float(t[-1])

    # -- read-outs -------------------------------------------------------------------------

    def _materialise(self) -> dict:
        if self._logs is not None:
            return self._logs
        rows, phase, off = [], [], []
        for c in self._chunks:
            if c[0] == "call":
                rows.append(c[3][None, :])
                phase.append(np.array([c[1]]))
                off.append(np.array([c[2]]))
            else:
                _, i, o, t_org, T, X = c
                rows.append(self.laws.info(i, T - t_org, X))
                phase.append(np.full(T.size, i))
                off.append(np.full(T.size, o))
        R = np.vstack(rows) if rows else np.zeros((0, 6 + INFO))
        base = np.concatenate(phase) if phase else np.zeros(0, dtype=int)
        self._logs = {
            "u": R[:, :6], "phase": (base + np.rint(R[:, 6])).astype(int),
            "k": np.rint(R[:, 7]).astype(int), "dx": R[:, 8:8 + NDX],
            "u_ref": R[:, 8 + NDX:14 + NDX], "sat": R[:, 14 + NDX] > 0.5,
            "sg": R[:, 15 + NDX] > 0.5,
            "off": np.concatenate(off).astype(bool) if off else np.zeros(0, dtype=bool),
        }
        return self._logs

    @property
    def n_calls(self) -> int:
        return int(self._materialise()["u"].shape[0])

    @property
    def n_saturated(self) -> int:
        return int(np.sum(self._materialise()["sat"]))

    @property
    def safeguard_calls(self) -> int:
        return int(np.sum(self._materialise()["sg"]))

    @property
    def off_nominal_calls(self) -> int:
        return int(np.sum(self._materialise()["off"]))

    @property
    def saturation_fraction(self) -> float:
        return self.n_saturated / max(self.n_calls, 1)

    @property
    def log_phase(self) -> list[int]:
        return self._materialise()["phase"].tolist()

    @property
    def log_k(self) -> list[int]:
        return self._materialise()["k"].tolist()

    def phase_errors(self) -> dict[str, dict[str, np.ndarray]]:
        """As ``PhaseTracker.phase_errors``: per phase ``k``, ``dx`` (M, 2n), ``u_fb`` (M, 6)."""
        lg = self._materialise()
        out = {}
        for i, ph in enumerate(self.ref.phases):
            sel = lg["phase"] == i
            out[ph.name] = {"k": lg["k"][sel], "dx": lg["dx"][sel, :2 * ph.n],
                            "u_fb": lg["u"][sel] - lg["u_ref"][sel]}
        return out


def open_loop_law(reference: Reference, jit: bool = False,
                  jit_dir: str | None = None) -> ca.Function:
    """``(t, x) -> (u (6), saturated (1))``: ``numpy.interp`` of the reference torques by the
    clock over all phases (duplicate boundary times included), clipped at ``±tau_max``;
    ``jit=True`` compiles it with gcc."""
    T = np.concatenate([p.t_start + p.s for p in reference.phases])
    U = np.vstack([p.u for p in reference.phases])
    M = T.size
    t = ca.MX.sym("t")
    x = ca.MX.sym("x", 24)
    tab = _table(np.hstack([U, T[:, None]]), "open_loop_table")
    # largest j with T[j] <= t (numpy's search), limited to an interval
    j = ca.fmin(ca.fmax(ca.sum1(ca.le(ca.DM(T), t)) - 1, 0), M - 2)
    rj, rj1 = _row(tab, j), _row(tab, j + 1)
    uj, uj1, tj, tj1 = rj[:6], rj1[:6], rj[6], rj1[6]
    ts, us = ca.SX.sym("t"), ca.SX.sym("u", 6 * 2 + 2)
    a, b = us[12], us[13]
    u0, u1 = us[:6], us[6:12]
    slope = (u1 - u0) / ca.if_else(b != a, b - a, 1.0)
    val = ca.if_else(ts == a, u0, slope * (ts - a) + u0)
    val = ca.if_else(ts < float(T[0]), ca.DM(U[0]), val)
    val = ca.if_else(ts >= float(T[-1]), ca.DM(U[-1]), val)
    tau = float(reference.tau_max)
    sat = ca.mmax(ca.fabs(val)) > tau
    core = ca.Function("open_loop_core", [ts, us],
                       [ca.fmin(ca.fmax(val, -tau), tau), sat], {"cse": True})
    u, sat = core(t, ca.vertcat(uj, uj1, tj, tj1))
    law = ca.Function("open_loop", [t, x], [u, sat])
    return _jit_mx(law, jit_dir) if jit else law


class CompiledOpenLoop(SwitchedController):
    """:class:`~catjump_opt.track.controller.OpenLoopController` as a compiled clock law."""

    def __init__(self, reference: Reference, law: ca.Function | None = None):
        self.law = law if law is not None else open_loop_law(reference)
        self.controller = CompiledController(self.law)
        self._fast = FastCall(self.law)
        self.tau_max = reference.tau_max
        self._chunks: list[tuple] = []
        self.t_last = 0.0  # time of the last evaluation [s]
        self._ends = np.array([p.t_start + p.duration for p in reference.phases[:-1]])

    def __call__(self, t: float, x: np.ndarray, mode: str) -> np.ndarray:
        u, sat = self._fast(t, x)
        self._chunks.append(("call", sat))
        self.t_last = t
        return u

    def compiled_law(self) -> tuple[CompiledController, float]:
        return self.controller, 0.0

    def batch_horizon(self) -> float:
        """The next phase end of the reference after the last evaluation, plus 1 ms (the
        events happen near them); ``inf`` after the last one."""
        i = int(np.searchsorted(self._ends, self.t_last, side="right"))
        return float(self._ends[i]) + 1e-3 if i < self._ends.size else math.inf

    def record_batch(self, t: np.ndarray, x: np.ndarray) -> None:
        self._chunks.append(("batch", t, x))
        self.t_last = float(t[-1])

    def _sat(self) -> np.ndarray:
        out = []
        for c in self._chunks:
            if c[0] == "call":
                out.append(np.asarray(c[1]).reshape(-1))
            else:
                _, sat = self.law.map(c[1].size)(c[1][None, :], c[2].T)
                out.append(np.array(sat).reshape(-1))
        return np.concatenate(out) > 0.5 if out else np.zeros(0, dtype=bool)

    @property
    def n_calls(self) -> int:
        return int(self._sat().size)

    @property
    def n_saturated(self) -> int:
        return int(np.sum(self._sat()))

    @property
    def saturation_fraction(self) -> float:
        s = self._sat()
        return float(np.sum(s)) / max(s.size, 1)


def batch_sizes(batch: int) -> list[int]:
    """The batch lengths the simulator uses (:func:`catjump_opt.sim.hybrid.batch_lengths`)."""
    return batch_lengths(batch) if batch > 1 else []


def warm_up(sim, controller, reference: Reference, batch: int, h: float = 5e-4) -> None:
    """Build and call once the simulator's batch Functions of every (phase mode, phase law)
    pair, so the timed run pays neither their construction (~1-2 ms each) nor the first-call
    cost of compiled code.  Off-nominal modes are built on first use.
    """
    if isinstance(controller, CompiledOpenLoop):
        pairs = [(ph.label, controller.controller) for ph in reference.phases]
    elif isinstance(controller, CompiledTracker):
        pairs = [(ph.label, controller.laws.controllers[i])
                 for i, ph in enumerate(reference.phases)]
    else:
        return
    for (label, law), ph in zip(pairs, reference.phases, strict=True):
        rt = sim.runtime(label)
        q, dq = reference.maps[ph.view.name].to_redundant(ph.x[0], ph.anchor)
        x = np.concatenate([q, dq])
        law.dense.call([0.0, x])
        rt.stepper.step(x, ph.u[0], h)
        for n in batch_sizes(batch):
            try:
                rt.stepper.batch(batch_law_function(law), n)(np.r_[x, 0.0], h,
                                                             np.zeros(6 * n))
            except RuntimeError:  # pragma: no cover - only a warm-up
                pass
