"""How well a solved jump obeys the true dynamics *between* collocation points.

The collocation enforces the equations of motion only at its points.  Whether a reference can
be followed depends on what happens in between: this module re-integrates every mesh interval
of every phase with the exact (explicit, KKT) dynamics of the phase's view, starting from the
solution's state at the interval start and applying the solution's torques (interpolated
linearly between its rows, as the tracker does), and compares the result with the solution.

The error of an interval is its *local* defect: each interval restarts on the solution, so the
figures do not accumulate the instability of the stance (an inverted pendulum).  Rule of
thumb for following the jump in :mod:`catjump_opt.track`: position errors below about 1e-3
rad per interval; errors of 1e-2 and more mean the mesh is too coarse for the motion (the
light distal links with joint friction have ~1 ms time constants).

Integration: classical RK4 with ``substeps`` steps per interval (default 40; the stiff links
need steps well below 3 ms, which every mesh here gives).  The dynamics are the view's KKT
system solved by symbolic Cholesky factorisations (:func:`view_forward_dynamics_sx`, equal to
the model's MX QR solve to rounding), compiled from the derivatives' on-disk cache when it
holds them (``codegen``, :func:`catjump_opt.ocp.assembly.compiled_functions`), with the RK4
steps around them in SX: the wall jump's check then takes ~0.2 s instead of 0.65-0.9 s on the
model's MX dynamics (the fallback when the cache lacks them; measured 2026-12-23).
"""

from __future__ import annotations

import functools
import inspect
from dataclasses import dataclass

import casadi as ca
import numpy as np

from catjump_opt.jump.phases import n_torque_states
from catjump_opt.jump.problem import JumpProblem
from catjump_opt.jump.problem_cache import source_digest
from catjump_opt.ocp.assembly import compiled_functions
from catjump_opt.rk4 import linear_input_rk4
from catjump_opt.sim.fast_dynamics import chol, chol_solve


@dataclass(frozen=True)
class IntervalErrors:
    """Local integration defects of one phase.

    Attributes
    ----------
    phase : str
    t_start, t_end : ndarray, shape (N,)
        Interval bounds [s] (global time).
    position : ndarray, shape (N,)
        Max-norm of the position error at the interval end [rad, m].
    velocity : ndarray, shape (N,)
        Max-norm of the velocity error at the interval end [rad/s, m/s].
    """

    phase: str
    t_start: np.ndarray
    t_end: np.ndarray
    position: np.ndarray
    velocity: np.ndarray

    def to_dict(self) -> dict:
        return {"phase": self.phase, "t_start": self.t_start.tolist(),
                "t_end": self.t_end.tolist(), "position": self.position.tolist(),
                "velocity": self.velocity.tolist(),
                "max_position": float(self.position.max(initial=0.0)),
                "max_velocity": float(self.velocity.max(initial=0.0))}


def view_forward_dynamics_sx(view, mode) -> ca.Function:
    """SX ``(q_v (n), dq_v (n), tau (6), p) -> ddq_v (n)`` of a coordinate view in ``mode``.

    The same equations as ``view.forward_dynamics(mode)`` (``[M J^T; J 0] [ddq; lam] =
    [f; -dJ dq]``, ``f = B tau + Q_fric - C dq - G``), solved by the Schur complement with
    symbolic Cholesky factorisations of the SPD ``M`` and ``X = J M^-1 J^T`` (no rows: a
    pinned stance or a flight) instead of an MX QR node: a plain SX expression that compiles.
    Units: rad, m, s, N·m.
    """
    qv = ca.SX.sym("qv", view.n)
    dqv = ca.SX.sym("dqv", view.n)
    tau = ca.SX.sym("tau", 6)
    p = ca.SX.sym("p", view.n_params)
    Jf, dJf, _ = view.contact(mode)
    J = Jf(qv, p)
    f = view.applied_force(mode, qv, dqv, tau, p)
    L = chol(view.M(qv, p))
    ddq = chol_solve(L, f)
    if J.shape[0]:
        MiJt = chol_solve(L, J.T)
        lam = chol_solve(chol(J @ MiJt), J @ ddq + dJf(qv, dqv, p))
        ddq = ddq - MiJt @ lam
    return ca.Function(f"fd_sx_{view.name}_{mode.ident}", [qv, dqv, tau, p], [ddq],
                       ["qv", "dqv", "tau", "p"], ["ddqv"])


def _rk4_step(fd: ca.Function, n: int, n_p: int) -> ca.Function:
    """One RK4 step ``(x, tau0, tau1, h, p) -> x(h)`` of ``[q, dq]' = [dq, ddq]`` with
    ``ddq`` the first output of ``fd(q, dq, tau, p)`` and tau linear over the step.

    SX around a compiled ``fd`` (calls into it; MX steps around it left the wall jump's check
    at 0.28 s instead of 0.2 s: the MX virtual machine's own arithmetic), MX around the model's
    MX dynamics.
    """
    sym = ca.MX if fd.is_a("MXFunction") else ca.SX
    return linear_input_rk4(
        lambda x, tau, p: ca.vertcat(x[n:], fd.call([x[:n], x[n:], tau, p])[0]),
        2 * n, 6, n_p=n_p, sym=sym)


@functools.lru_cache(maxsize=1)
def _dynamics_code() -> str:
    """The source of the functions that build the compiled dynamics (part of its cache key)."""
    return "".join(inspect.getsource(f) for f in (view_forward_dynamics_sx, chol, chol_solve))


def _steps(todo, codegen: str | None) -> dict[str, ca.Function]:
    """Per phase, its RK4 step ``(x, tau0, tau1, h, p) -> x(h)``, on the compiled dynamics
    (:func:`view_forward_dynamics_sx`) when the cache has them, else on the model's MX KKT
    solve (faster in the virtual machines than the SX expression).

    The cache is looked up by what builds the dynamics: the view's name and robot
    parameters (a view is a deterministic function of them), the contact mode, the source of
    the model's modules and of the code that builds the SX dynamics; so a hit builds no
    expression.  (Keyed by the serialized MX dynamics instead, the key took 45 ms to compute
    and differed for views read back from the problem cache.  A whole compiled RK4 step
    measured no faster, 0.19 s for the wall jump's check, and its 27k instructions per view
    take ~30 s of gcc -O1 instead of ~5 s.)
    """
    phases = [pm for pm, _ in todo]
    fds = _compiled_or(phases, "view_forward_dynamics", view_forward_dynamics_sx,
                       _dynamics_code(), lambda pm: pm.view.forward_dynamics(pm.mode), codegen)
    steps = {k: _rk4_step(fd, pm.n, pm.view.n_params) for k, (pm, fd) in fds.items()}
    return {pm.name: steps[_view_mode(pm)] for pm in phases}


def _view_mode(pm) -> str:
    """The key ``"<view>.<mode>"`` of a phase: phases that share it share their Functions."""
    return f"{pm.view.name}.{pm.mode.ident}"


def _compiled_or(phases, kind: str, make_sx, code: str, fallback, codegen: str | None
                 ) -> dict[str, tuple]:
    """Per ``"<view>.<mode>"`` of ``phases``: ``(a phase, make_sx(view, mode) compiled from
    the cache)`` when the cache holds it, else ``(a phase, fallback(phase))``.

    The cache (:func:`catjump_opt.ocp.assembly.compiled_functions`) is looked up by what
    builds the Function: ``kind``, the view's name and robot parameters (a view is a
    deterministic function of them), the contact mode, the source of the model's modules and
    ``code``; so a hit builds no expression.
    """
    first = {_view_mode(pm): pm for pm in reversed(phases)}
    model = source_digest("model", "params.py").hex()
    got = compiled_functions(
        {k: functools.partial(make_sx, pm.view, pm.mode) for k, pm in first.items()},
        {k: [kind, pm.view.name, repr(pm.view.params), pm.mode.ident, model, code]
         for k, pm in first.items()}, codegen)
    return {k: (pm, got[k] if k in got else fallback(pm)) for k, pm in first.items()}


def _view_params(result, pm, spec) -> np.ndarray:
    """The phase's view parameters (the stance anchor ``(X, Y)`` [m]; empty in flight)."""
    return np.array([result.params[pm.name][k] for k in spec.p_names[: pm.view.n_params]],
                    dtype=float)


def _chained(step: ca.Function, nx: int, substeps: int, p: np.ndarray) -> ca.Function:
    """``(x0 (nx), taus (6, substeps + 1), h) -> x`` after ``substeps`` RK4 steps of ``step``
    with the parameters ``p``: a ``mapaccum`` of the step (the same arithmetic as unrolling
    the steps into one expression, which took ~16 ms per phase to build, 0.08 s of the wall
    jump's check)."""
    acc = step.mapaccum("rk4_steps", substeps)
    x0 = ca.MX.sym("x0", nx)
    taus = ca.MX.sym("taus", 6, substeps + 1)
    h = ca.MX.sym("h")
    xs = acc(x0, taus[:, :substeps], taus[:, 1:], ca.repmat(h, 1, substeps),
             ca.repmat(ca.DM(p), 1, substeps))
    return ca.Function("rk4_chain", [x0, taus, h], [xs[:, -1]])


def integration_errors(problem: JumpProblem, result, substeps: int = 40,
                       phases=None, codegen: str | None = None) -> dict[str, IntervalErrors]:
    """Per phase, the local defect of every mesh interval (see the module docstring).

    Parameters
    ----------
    problem : JumpProblem
    result : catjump_opt.ocp.SolveResult
        A solve of ``problem.spec`` (view coordinates; torques as states or controls).
    substeps : int
        RK4 steps per interval.
    phases : sequence of str, optional
        Only these phases (default all).
    codegen : {"off", "auto", "on"}, optional
        Compiled dynamics (:func:`catjump_opt.ocp.assembly.compiled_functions`); default
        ``$CATJUMP_CODEGEN``, else ``"auto"`` (the cache's libraries, never compiling).
    """
    nt = n_torque_states(problem.config)
    out: dict[str, IntervalErrors] = {}
    todo = [(pm, spec) for pm, spec in zip(problem.phases, problem.spec.phases, strict=True)
            if phases is None or pm.name in phases]
    steps = _steps(todo, codegen)
    for pm, spec in todo:
        seg = result.trajectory.segment(pm.name)
        n = pm.n
        p = _view_params(result, pm, spec)
        step = steps[pm.name]
        frac = np.asarray(spec.mesh_fractions(), dtype=float)
        T = seg.tf - seg.t0
        edges = seg.t0 + T * np.concatenate([[0.0], np.cumsum(frac)])
        edges[-1] = seg.tf

        def torque(t, seg=seg, n=n):
            x, u, _ = seg.sample(t)
            return x[:, 2 * n: 2 * n + 6] if nt else u

        # all intervals and sub-steps in one call: the RK4 steps chained in one Function,
        # mapped over the intervals (identical arithmetic to stepping each interval alone)
        a, b = edges[:-1], edges[1:]
        xa = seg.sample(a)[0][:, : 2 * n]
        xb = seg.sample(b)[0][:, : 2 * n]
        s = np.linspace(0.0, 1.0, substeps + 1)
        ts = a[:, None] + (b - a)[:, None] * s[None, :]
        taus = torque(ts.ravel()).reshape(len(a), substeps + 1, 6)
        h = (b - a) / substeps
        xx = _chained(step, 2 * n, substeps, p).map(len(a))(
            xa.T, taus.transpose(2, 0, 1).reshape(6, -1), h[None, :])
        e = np.array(xx).T - xb
        pos = np.abs(e[:, :n]).max(axis=1)
        vel = np.abs(e[:, n:]).max(axis=1)
        out[pm.name] = IntervalErrors(pm.name, a.copy(), b.copy(), pos, vel)
    return out


@dataclass(frozen=True)
class MomentumBalance:
    """Angular-momentum balance of one phase (about the stance toe; the COM in flight).

    Attributes
    ----------
    phase : str
    t : ndarray, shape (N,)
        Times of the rows [s].
    L : ndarray, shape (N,)
        Angular momentum of the robot from the rows' state [N·m·s]: about the pinned toe in a
        stance, about the centre of mass in flight.
    L_balance : ndarray, shape (N,)
        ``L[0]`` plus the integral of the external moment about the same point along the rows
        (stance: gravity and the toe joint's friction; flight: none, ``L`` is conserved)
        [N·m·s].
    """

    phase: str
    t: np.ndarray
    L: np.ndarray
    L_balance: np.ndarray

    @property
    def drift(self) -> np.ndarray:
        """``L - L_balance`` [N·m·s]: zero for any motion that obeys the dynamics."""
        return self.L - self.L_balance

    @property
    def max_drift(self) -> float:
        return float(np.abs(self.drift).max(initial=0.0))


def momentum_function(view, mode) -> ca.Function:
    """``(q_v, dq_v, p) -> (L, M_ext)``: angular momentum and external moment of a view.

    Stance (pinned view): about the pinned toe, ``L = sum_i m_i (r_i - toe) x v_i + J_i
    omega_i`` and ``M_ext = sum_i (r_i - toe) x m_i g_vec - V_1 dth_1`` (gravity and the
    friction of the toe joint; the contact force acts at the toe and has no moment about it).
    Flight (minimal view): about the centre of mass, ``M_ext = 0``.  The motor torques are
    internal: they cannot change ``L``.
    """
    from catjump_opt.model.robot import CHAIN_OFFSET, friction_vector, robot_kinematics

    params = view.params
    qv = ca.SX.sym("qv", view.n)
    dqv = ca.SX.sym("dqv", view.n)
    p = ca.SX.sym("p", view.n_params)
    q = view.to_redundant(qv, p)
    dq = ca.jtimes(q, qv, dqv)
    kin = robot_kinematics(q, params)
    links = [(params.chain(c).m[i], params.chain(c).J[i], kin[c].coms[i], kin[c].phis[i])
             for c in ("F", "R") for i in range(4)]
    if view.pinned is not None:
        o = CHAIN_OFFSET[view.pinned]
        ref = q[o: o + 2]
    else:
        ref = sum(m * r for m, _, r, _ in links) / params.mass
    vref = ca.jtimes(ref, qv, dqv)
    L = 0
    M = 0
    for m, J, r, phi in links:
        d = r - ref
        v = ca.jtimes(r, qv, dqv) - vref
        L += m * (d[0] * v[1] - d[1] * v[0]) + J * ca.jtimes(phi, qv, dqv)
        if view.pinned is not None:
            M += -m * params.g * d[0]
    if view.pinned is not None:
        M -= float(friction_vector(params, mode)[o + 2]) * dq[o + 2]
    return ca.Function("momentum", [qv, dqv, p], [L, M])


def _momentum_functions(phases, codegen: str | None) -> dict[str, ca.Function]:
    """Per phase, its :func:`momentum_function`, once per view and mode: compiled from the
    cache when it has it (:func:`_compiled_or`; 16 ms per phase to build otherwise)."""
    fs = _compiled_or(phases, "momentum", momentum_function,
                      inspect.getsource(momentum_function),
                      lambda pm: momentum_function(pm.view, pm.mode), codegen)
    return {pm.name: fs[_view_mode(pm)][1] for pm in phases}


def momentum_balance(view, mode, t, x, p, f: ca.Function | None = None
                     ) -> tuple[np.ndarray, np.ndarray]:
    """``(L, L_balance)`` along the rows ``t`` (N,), ``x`` (N, >= 2n) of one phase's view.

    The external moment is integrated with the trapezoidal rule between the rows, so pass
    densely sampled rows (e.g. ``result.dense(20)``) for a tight balance.  ``f``: the view's
    :func:`momentum_function` if already built.
    """
    f = momentum_function(view, mode) if f is None else f
    n = view.n
    t = np.asarray(t, dtype=float)
    x = np.asarray(x, dtype=float)
    L, M = (np.array(v).ravel() for v in f.map(len(t))(x[:, :n].T, x[:, n: 2 * n].T, p))
    Lb = L[0] + np.concatenate([[0.0], np.cumsum(0.5 * (M[1:] + M[:-1]) * np.diff(t))])
    return L, Lb


def phase_momentum_balance(problem: JumpProblem, result, n_per_interval: int = 20,
                           codegen: str | None = None) -> dict[str, MomentumBalance]:
    """Per phase, the angular-momentum balance (:func:`momentum_function`).

    Only gravity (and a stance toe's joint friction) has a moment about the pinned toe of a
    stance, and nothing about the centre of mass in flight, so ``dL/dt = M_ext`` whatever the
    motor torques do.  A drift ``L - L_balance`` is angular momentum the collocation "found"
    between its points that the true dynamics cannot supply — the signature of an unresolved
    phase (the default wall-jump push drifts by 0.7-1.2 N·m·s, see docs/ocp.md).  Rows:
    ``result.dense(n_per_interval)``.  A double stance is left out (the held fore toe's force
    has a moment about the hind toe).  ``codegen`` as for :func:`integration_errors` (the
    momentum Functions compiled in the cache).
    """
    dense = result.dense(n_per_interval)
    out: dict[str, MomentumBalance] = {}
    # the held fore toe's force of a double stance has a moment too: no closed balance
    todo = [(pm, spec) for pm, spec in zip(problem.phases, problem.spec.phases, strict=True)
            if not pm.is_double]
    fs = _momentum_functions([pm for pm, _ in todo], codegen)
    for pm, spec in todo:
        seg = dense.segment(pm.name)
        p = _view_params(result, pm, spec)
        L, Lb = momentum_balance(pm.view, pm.mode, seg.t, seg.x, p, fs[pm.name])
        out[pm.name] = MomentumBalance(pm.name, np.asarray(seg.t, dtype=float), L, Lb)
    return out
