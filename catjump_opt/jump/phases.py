"""Per-phase formulation of the jump (implicit dynamics, contact forces, obstacles, limits).

Each phase uses the coordinate view that removes its contact constraint (see
:mod:`catjump_opt.model.coordinates`):

* a stance on toe ``c`` uses ``pinned_c`` (7 coordinates, the toe anchor ``(X, Y)`` as the
  phase's parameters ``p``): no constraint is left, and the toe force follows from Newton's law
  for the whole robot, ``f = m (a_com + g e_y)``;
* a flight uses the minimal view (9 coordinates).

States ``x = [q_v, dq_v]``, controls ``u = tau`` (6 motor torques [N·m]), algebraic variables
``z = ddq_v`` (accelerations).  The collocation enforces ``xdot = [dq_v, z]`` and the equations
of motion ``M z + C dq + G - B tau - Q_fric = 0`` as an equality path constraint (implicit
dynamics: nothing is inverted symbolically, so exact Hessians stay small).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import casadi as ca
import numpy as np

from catjump_opt.config import PhaseConfig, ProblemConfig
from catjump_opt.model.contact import ContactMode, surface_normal, surface_tangent
from catjump_opt.model.coordinates import CoordinateView, pinned_contact_force
from catjump_opt.model.robot import MIDPOINT_ENDS, POINT_NAMES, TAU_NAMES
from catjump_opt.ocp.spec import PathConstraint, PhaseSpec

#: Typical magnitudes used to scale the NLP variables.
ANGLE_SCALE = 1.0
VELOCITY_SCALE = 10.0
ACCEL_SCALE = 200.0
TORQUE_RATE_SCALE = 20.0  # 1/s: torque rates are scaled by tau_max * this
#: Points that are toes (checked with the exact block clearance).
TOE_POINTS = ("F_toe", "R_toe")
#: The environment's geometry [m], appended to every phase's parameters ``p`` as parameters
#: fixed by their bounds: the constraints' symbolic expressions then do not depend on where
#: the floor, wall and roof are, so a problem that differs only there has the same NLP graph
#: (the same compiled derivatives, a solver that can be reused; see ``ocp.SolverCache``).
ENV_NAMES = ("floor_y", "wall_x", "roof_y")


def env_values(cfg: ProblemConfig) -> np.ndarray:
    """``[floor_y, wall_x, roof_y]`` of ``cfg`` [m], shape (3,)."""
    return np.array([cfg.env.floor_y, cfg.env.wall_x, cfg.env.roof_y], dtype=float)


def phase_params(view: CoordinateView) -> tuple[ca.SX, ca.SX, ca.SX]:
    """Symbols ``(p, p_view, env)`` of a phase: ``p = [p_view; env]``.

    ``p_view`` (``view.n_params``: the toe anchor ``(X, Y)`` [m] of a stance, empty in flight)
    goes to the view's functions, ``env = [floor_y, wall_x, roof_y]`` [m] to the obstacles.
    """
    p = ca.SX.sym("p", view.n_params + len(ENV_NAMES))
    return p, p[: view.n_params], p[view.n_params:]


@dataclass(frozen=True)
class PhaseModel:
    """What the builder, the guess and the export need to know about one phase.

    Attributes
    ----------
    config : PhaseConfig
    view : CoordinateView
    mode : ContactMode
    normal, tangent : (2,) arrays or None
        Surface normal/tangent of the stance (``None`` in flight).
    """

    config: PhaseConfig
    view: CoordinateView
    mode: ContactMode

    @property
    def name(self) -> str:
        return self.config.name

    @property
    def n(self) -> int:
        return self.view.n

    @property
    def normal(self) -> np.ndarray | None:
        s = self.config.surface
        return None if s is None else np.array(surface_normal(s))

    @property
    def tangent(self) -> np.ndarray | None:
        s = self.config.surface
        return None if s is None else np.array(surface_tangent(s))

    @property
    def is_double(self) -> bool:
        return self.config.is_double

    @property
    def n_lambda(self) -> int:
        """Contact-force variables among ``z`` (2 for the held fore toe of a double stance)."""
        return 2 if self.is_double else 0

    @property
    def n_extra(self) -> int:
        """Algebraic variables after the accelerations: the double stance's contact force
        and its two stabilising multipliers (:func:`double_stance_constraints`)."""
        return 6 if self.is_double else 0

    def toe_force(self) -> ca.Function | None:
        """``(q_v, dq_v, ddq_v, p) -> f (2)`` world force on the pinned toe [N].

        Single stances only; for the double stance use :meth:`toe_forces`.
        """
        if self.view.pinned is None:
            return None
        if self.is_double:
            raise ValueError("toe_force: a double stance has two toe forces, use toe_forces")
        return pinned_contact_force(self.view, self.mode)

    def toe_forces(self) -> ca.Function | None:
        """``(q_v, dq_v, z, p) -> (f_F (2), f_R (2))`` world toe forces of a stance [N].

        ``z = [ddq_v(, lam)]``; in the double stance the held fore toe's force is ``-lam``
        and the pinned hind toe takes the rest of ``m (a_com + g e_y)``.
        """
        if self.view.pinned is None:
            return None
        n = self.n
        qv, dqv = ca.SX.sym("qv", n), ca.SX.sym("dqv", n)
        z = ca.SX.sym("z", n + self.n_lambda)
        p = ca.SX.sym("p", self.view.n_params)
        m = self.view.params.mass
        total = m * (self.view.com_acc(qv, dqv, z[:n], p) + ca.vertcat(0, self.view.params.g))
        zero = ca.SX.zeros(2)
        if self.is_double:
            fF = -z[n:]
            out = [fF, total - fF]
        else:
            out = [total, zero] if self.view.pinned == "F" else [zero, total]
        return ca.Function(f"toe_forces_{self.name}", [qv, dqv, z, p], out)


def joint_index(view: CoordinateView) -> dict[str, int]:
    """Position of each motorised joint angle (``th_F2`` ...) among the view's coordinates."""
    return {n: i for i, n in enumerate(view.names) if n[-1] in "234" and n.startswith("th_")}


def n_torque_states(cfg: ProblemConfig) -> int:
    """6 when the torques are states (``problem.torque_rate_weight > 0``), else 0."""
    return 6 if cfg.torque_rate_weight > 0 else 0


def state_bounds(pm: PhaseModel, cfg: ProblemConfig) -> tuple[np.ndarray, np.ndarray]:
    """Bounds on ``x = [q_v, dq_v(, tau)]``: joint limits on the joint angles, torque limits."""
    n = pm.n
    nt = n_torque_states(cfg)
    lb = np.full(2 * n + nt, -np.inf)
    ub = np.full(2 * n + nt, np.inf)
    lb[2 * n :], ub[2 * n :] = -cfg.tau_max, cfg.tau_max
    for name, i in joint_index(pm.view).items():
        chain, j = name[3], int(name[4]) - 2
        lo, hi = cfg.joint_limits[chain]
        lb[i], ub[i] = lo[j], hi[j]
    lb[n : 2 * n], ub[n : 2 * n] = -60.0, 60.0  # rad/s and m/s: beyond anything reachable
    return lb, ub


def _scales(pm: PhaseModel, cfg: ProblemConfig):
    n = pm.n
    x_scale = np.concatenate([np.full(n, ANGLE_SCALE), np.full(n, VELOCITY_SCALE),
                              np.full(n_torque_states(cfg), cfg.tau_max)])
    if pm.view.pinned is None:
        x_scale[0:2] = 0.3  # junction position [m]
    u_scale = np.full(6, cfg.tau_max * (TORQUE_RATE_SCALE if n_torque_states(cfg) else 1.0))
    weight = cfg.robot.mass * cfg.robot.g
    extra = [weight, weight, 1e-2, 1e-2, 1.0, 1.0] if pm.is_double else []
    return x_scale, u_scale, np.concatenate([np.full(n, ACCEL_SCALE), extra])


def clearance_constraints(pm: PhaseModel, cfg: ProblemConfig, landing: str | None = None,
                          final_floor_margin: float = 0.0, block_margin: float = 0.0,
                          margin_chains: tuple[str, ...] = (),
                          drop_implied: bool = False) -> tuple[PathConstraint, ...]:
    """No point of the robot inside the floor or the wall-and-roof block.

    All points but the pinned toe: ``y >= floor_y``; block clearance ``>= 0`` — exact
    (``max(x - wall_x, y - roof_y)``) for the free toes, which touch the wall or roof at
    the end of a flight, and a smooth conservative under-estimate (log-sum-exp, smoothing
    ``problem.clearance_smoothing``) for the other points.  ``landing`` (a flight's landing
    toe, with ``problem.regular_switches``): that toe's rows hold at the interior points only
    (``landing_clearance``), so that they are not active together with the impact at the end.
    ``final_floor_margin > 0`` [m] adds ``y >= floor_y + margin`` at the phase's final point
    (``landing_floor_clearance``).  ``block_margin`` [m]: the points whose name starts with
    one of ``margin_chains`` (``"F"``, ``"R"``, ``"junction"``) keep at least this block
    clearance (:func:`_block_margin`).  ``drop_implied`` (``problem.drop_implied_floor_rows``):
    leave out the floor rows that :func:`implied_floor_points` lists (the same feasible set).
    """
    from catjump_opt.model.contact import block_clearance

    view = pm.view
    held = ("F_toe", "R_toe") if pm.is_double else (f"{view.pinned}_toe",)
    keep = [i for i, nm in enumerate(POINT_NAMES) if nm not in held]
    qv = ca.SX.sym("qv", view.n)
    p, p_view, env = phase_params(view)
    pts = view.points(qv, p_view)
    floor = ca.vertcat(*[pts[1, i] - env[0] for i in keep])
    block = ca.vertcat(*[
        block_clearance(pts[:, i], cfg.env, 0.0 if POINT_NAMES[i] in TOE_POINTS
                        else cfg.clearance_smoothing, corner=(env[1], env[2]))
        for i in keep
    ])
    n = view.n
    x = ca.SX.sym("x", 2 * n + n_torque_states(cfg))
    u = ca.SX.sym("u", 6)
    z = ca.SX.sym("z", n + pm.n_extra)
    sub = ca.Function("pts", [qv, p], [floor, block])
    f_floor, f_block = sub(x[:n], p)
    k = len(keep)
    rows = [i for i, j in enumerate(keep) if POINT_NAMES[j] != f"{landing}_toe"]
    implied = implied_floor_points([POINT_NAMES[keep[i]] for i in rows]) if drop_implied else ()
    floor_rows = [i for i in rows if POINT_NAMES[keep[i]] not in implied]
    out = (
        PathConstraint("floor_clearance",
                       ca.Function("floor_clearance", [x, u, z, p], [f_floor[floor_rows]]),
                       np.zeros(len(floor_rows)), np.full(len(floor_rows), np.inf)),
        PathConstraint("block_clearance",
                       ca.Function("block_clearance", [x, u, z, p], [f_block[rows]]),
                       np.array([block_margin if POINT_NAMES[keep[i]].split("_")[0]
                                 in margin_chains else 0.0 for i in rows]),
                       np.full(len(rows), np.inf)),
    )
    if len(rows) < k:
        i = next(i for i in range(k) if i not in rows)
        out += (PathConstraint("landing_clearance",
                               ca.Function("landing_clearance", [x, u, z, p],
                                           [ca.vertcat(f_floor[i], f_block[i])]),
                               np.zeros(2), np.full(2, np.inf), where="interior"),)
    if final_floor_margin > 0:
        out += (PathConstraint("landing_floor_clearance",
                               ca.Function("landing_floor_clearance", [x, u, z, p], [f_floor]),
                               np.full(k, final_floor_margin), np.full(k, np.inf),
                               where="final"),)
    return out


def implied_floor_points(names: Sequence[str]) -> tuple[str, ...]:
    """The link midpoints among ``names`` whose floor row the rows of their link's ends imply.

    A link is straight, so its midpoint's height is the mean of its ends' heights
    (:func:`catjump_opt.model.chain.chain_kinematics`): ``y_mid >= floor_y`` follows from
    ``y >= floor_y`` at both ends (:data:`~catjump_opt.model.robot.MIDPOINT_ENDS`).  A
    midpoint is listed only when both of its ends are in ``names`` (the points that have a
    floor row at every point of the phase).
    """
    have = set(names)
    return tuple(nm for nm in names if nm in MIDPOINT_ENDS
                 and all(e in have for e in MIDPOINT_ENDS[nm]))


def _block_margin(pm: PhaseModel, cfg: ProblemConfig, last: bool, landing: str | None,
                  departing: str | None) -> tuple[float, tuple[str, ...]]:
    """``(margin [m], point-name prefixes)`` of the block clearance margin:
    ``problem.flight_block_margin`` in a flight for the chains of neither the departing nor the
    landing toe, ``problem.landing_block_margin`` in the last phase when it is a single stance
    for every point (the pinned landing toe has no row), no margin otherwise."""
    if pm.config.is_flight:
        return cfg.flight_block_margin, tuple(c for c in ("F", "R")
                                              if c not in (landing, departing))
    if last and not pm.is_double:
        return cfg.landing_block_margin, ("F", "R", "junction")
    return 0.0, ()


def released_toe_rising(pm: PhaseModel, cfg: ProblemConfig, toe: str) -> PathConstraint:
    """The toe released at ``t = 0`` accelerates away from the floor all along the first phase.

    ``d²/dt² y_toe >= initial.release_phase_accel`` [m/s²] at every collocation point (off
    by default: it made the Radau(2) torque-state jump take 542 instead of 168 iterations and
    did not make it trackable, see README), so the toe
    is at least ``a t² / 2`` above the floor: without it the optimiser lets the released toe
    graze the floor (clearance ``>= 0`` active, or stalled a fraction of a millimetre above
    it), where any tracking error puts it back on the floor.
    """
    n = pm.n
    nt = n_torque_states(cfg)
    x = ca.SX.sym("x", 2 * n + nt)
    u = ca.SX.sym("u", 6)
    z = ca.SX.sym("z", n)
    p, p_view, _ = phase_params(pm.view)
    q, dq = x[:n], x[n: 2 * n]
    k = POINT_NAMES.index(f"{toe}_toe")
    y = pm.view.points(q, p_view)[1, k]
    vy = ca.jtimes(y, q, dq)
    ay = ca.jtimes(vy, q, dq) + ca.jtimes(vy, dq, z)
    return PathConstraint("release_accel", ca.Function(f"rise_{pm.name}", [x, u, z, p], [ay]),
                          cfg.start("release_phase_accel"), np.inf)


def _param_bounds(view: CoordinateView, cfg: ProblemConfig, anchor_bounds):
    """Bounds of ``p = [anchor; env]``: the anchor's (free if ``None``), env fixed."""
    if anchor_bounds is None:
        anchor_bounds = (np.full(view.n_params, -np.inf), np.full(view.n_params, np.inf))
    env = env_values(cfg)
    return (np.concatenate([np.asarray(anchor_bounds[0], dtype=float).ravel(), env]),
            np.concatenate([np.asarray(anchor_bounds[1], dtype=float).ravel(), env]))


def build_phase(pm: PhaseModel, cfg: ProblemConfig, *, last: bool,
                p_bounds: tuple[np.ndarray, np.ndarray] | None = None,
                x0_bounds=None, released: str | None = None,
                held_anchor=None, landing: str | None = None,
                departing: str | None = None) -> PhaseSpec:
    """The :class:`~catjump_opt.ocp.spec.PhaseSpec` of one jump phase.

    Parameters
    ----------
    pm : PhaseModel
    cfg : ProblemConfig
    last : bool
        The final phase (the landing) ends without lift-off.
    p_bounds : (lb, ub)
        Bounds of the toe anchor ``(X, Y)`` of a stance phase [m]; the environment parameters
        (:data:`ENV_NAMES`) are appended, fixed to ``cfg``'s values.
    x0_bounds : (lb, ub) or None
        Bounds of the initial state (the first phase starts at rest in a fixed posture).
    released : str or None
        Chain (``'F'``/``'R'``) whose toe leaves the floor at the phase start: it must keep
        rising (:func:`released_toe_rising`).
    held_anchor : (2,) array or None
        Double stance only: where the held fore toe stands [m].
    landing : str or None
        Flight only: the toe that lands at its end (used with ``problem.regular_switches``).
    departing : str or None
        Flight only: the toe that left its surface at the flight's start.  With
        ``problem.flight_block_margin`` the chains of neither toe keep that clearance from the
        wall-and-roof block.
    """
    view, mode = pm.view, pm.mode
    n = view.n
    nt = n_torque_states(cfg)
    nl = pm.n_lambda
    x = ca.SX.sym("x", 2 * n + nt)
    u = ca.SX.sym("u", 6)
    z = ca.SX.sym("z", n + pm.n_extra)
    p, p_view, _ = phase_params(view)
    q, dq = x[:n], x[n : 2 * n]
    ddq, lam = z[:n], z[n: n + nl]
    tau = x[2 * n :] if nt else u
    residual = view.implicit_dynamics(mode)(q, dq, ddq, tau, lam if nl else ca.SX(0, 1), p_view)
    dq_dot, ddq_dot = dq, ddq
    if pm.is_double:  # stabilised index reduction (Gear-Gupta-Leimkuhler), see below
        J = view.contact(mode)[0](q, p_view)
        dq_dot = dq + J.T @ z[n + 2: n + 4]
        ddq_dot = ddq + J.T @ z[n + 4: n + 6]
    xdot = ca.vertcat(dq_dot, ddq_dot, u) if nt else ca.vertcat(dq_dot, ddq_dot)
    dynamics = ca.Function(f"dyn_{pm.name}", [x, u, z, p], [xdot])
    x_scale, u_scale, z_scale = _scales(pm, cfg)
    rate_max = (pm.config.torque_rate_max if pm.config.torque_rate_max is not None
                else cfg.torque_rate_max)
    path = [PathConstraint(
        "equations_of_motion",
        ca.Function(f"eom_{pm.name}", [x, u, z, p], [residual]),
        np.zeros(n), np.zeros(n),
    )]
    if pm.is_double:
        path += double_stance_constraints(pm, cfg, x, u, z, p, held_anchor)
    elif view.pinned is not None:
        f = pm.toe_force()(q, dq, z, p_view)
        nrm, tan = ca.DM(pm.normal), ca.DM(pm.tangent)
        fn = ca.dot(nrm, f)
        ft = ca.dot(tan, f)
        mu = cfg.plan_mu(pm.config.surface)
        weight = cfg.robot.mass * cfg.robot.g
        # regular switches: the unilateral rows give way to the lift-off at the final point
        unilateral = "interior" if cfg.regular_switches and not last else "all"
        path.append(PathConstraint(
            "normal_force", ca.Function(f"fn_{pm.name}", [x, u, z, p], [fn / weight]), 0.0, np.inf,
            where=unilateral))
        if cfg.normal_force_margin > 0:
            path.append(PathConstraint(
                "normal_force_margin",
                ca.Function(f"fnm_{pm.name}", [x, u, z, p], [fn / weight]),
                cfg.normal_force_margin, np.inf, where="interior"))
        path.append(PathConstraint(
            "friction_cone",
            ca.Function(f"cone_{pm.name}", [x, u, z, p],
                        [ca.vertcat(mu * fn - ft, mu * fn + ft) / weight]),
            np.zeros(2), np.full(2, np.inf), where=unilateral))
        if not last and cfg.regular_switches:  # the toe leaves: no force at all
            path.append(PathConstraint(
                "lift_off", ca.Function(f"lo_{pm.name}", [x, u, z, p],
                                        [ca.vertcat(fn, ft) / weight]),
                np.zeros(2), np.zeros(2), where="final"))
        elif not last:
            path.append(PathConstraint(
                "lift_off", ca.Function(f"lo_{pm.name}", [x, u, z, p], [fn / weight]),
                0.0, 0.0, where="final"))
    path += list(clearance_constraints(
        pm, cfg, landing if cfg.regular_switches else None,
        cfg.landing_floor_clearance if last else 0.0,
        *_block_margin(pm, cfg, last, landing, departing),
        drop_implied=cfg.drop_implied_floor_rows))
    if released is not None:
        path.append(released_toe_rising(pm, cfg, released))

    if cfg.objective == "time":
        w_effort, w_time = 0.0, 1.0
    elif cfg.objective == "effort":
        w_effort, w_time = 1.0, 0.0
    else:
        w_effort, w_time = cfg.weights["effort"], cfg.weights["time"]
    effort = w_effort * ca.sumsqr(tau)
    if nt:
        effort += cfg.torque_rate_weight * ca.sumsqr(u)
    running = ca.Function(f"L_{pm.name}", [x, u, z, p], [effort])
    x0 = ca.SX.sym("x0", 2 * n + nt)
    xf = ca.SX.sym("xf", 2 * n + nt)
    T = ca.SX.sym("T")
    terminal = ca.Function(f"Phi_{pm.name}", [x0, xf, p, T], [w_time * T])
    return PhaseSpec(
        name=pm.name,
        x_names=tuple(view.names) + tuple(f"d_{s}" for s in view.names)
        + (TAU_NAMES if nt else ()),
        u_names=tuple(f"d_{t}" for t in TAU_NAMES) if nt else TAU_NAMES,
        z_names=tuple(f"dd_{s}" for s in view.names)
        + (("lam_F_x", "lam_F_y", "mu_q_x", "mu_q_y", "mu_dq_x", "mu_dq_y") if nl else ()),
        p_names=(("X", "Y") if view.pinned else ()) + ENV_NAMES,
        dynamics=dynamics,
        n_intervals=pm.config.intervals,
        mesh=pm.config.mesh,
        duration=pm.config.duration,
        x_bounds=state_bounds(pm, cfg),
        u_bounds=(np.full(6, -rate_max), np.full(6, rate_max)) if nt
        else (np.full(6, -cfg.tau_max), np.full(6, cfg.tau_max)),
        p_bounds=_param_bounds(view, cfg, p_bounds),
        path=tuple(path),
        running_cost=running if (w_effort > 0 or nt) else None,
        terminal_cost=terminal if w_time > 0 else None,
        x_scale=x_scale,
        u_scale=u_scale,
        z_scale=z_scale,
        x0_bounds=x0_bounds,
    )


def double_stance_constraints(pm: PhaseModel, cfg: ProblemConfig, x, u, z, p, held_anchor
                              ) -> list[PathConstraint]:
    """Path constraints of the double stance (both toes on the floor, the hind toe pinned).

    ``z = [ddq_v, lam, mu_q, mu_dq]`` with ``-lam`` the world force on the held fore toe.  At
    every collocation point the fore toe is at ``held_anchor`` with zero velocity and
    acceleration (all three: the knots must satisfy the contact exactly, not only its second
    derivative).  Holding all three levels over-determines the collocated DAE, so the
    kinematic equations get the multipliers of a Gear-Gupta-Leimkuhler stabilisation,
    ``q' = dq + J_F^T mu_q``, ``dq' = ddq + J_F^T mu_dq`` (zero for the exact motion, of the
    order of the collocation error otherwise).  Both normal forces are ``>= 0`` inside their
    friction cones; at the phase end (its release into the hind-toe push) the fore toe's force
    is zero and its leg does not pivot about it (``th_F1`` at rest: the toe joint's friction
    stops with the contact, so a pivoting leg would start the push with a jump of the toe's
    acceleration — 38 m/s² into the floor, measured).
    """
    n = pm.n
    q, dq, ddq = x[:n], x[n: 2 * n], z[:n]
    p_view = p[: pm.view.n_params]  # p = [anchor; environment]
    Jf, dJf, chains = pm.view.contact(pm.mode)
    assert chains == ("F",)
    J = Jf(q, p_view)
    q_red = pm.view.to_redundant(q, p_view)
    toe = q_red[0:2]
    # the fore toe joint's friction acts only while the toe is on the floor: released with the
    # leg still pivoting about the toe, the toe would jump from zero acceleration into the floor
    dth_toe = ca.jtimes(q_red[2], q, dq)
    hold = ca.vertcat(toe - ca.DM(np.asarray(held_anchor, dtype=float)), J @ dq,
                      J @ ddq + dJf(q, dq, p_view))
    fF, fR = pm.toe_forces()(q, dq, z[: n + pm.n_lambda], p_view)
    weight = cfg.robot.mass * cfg.robot.g
    mu = cfg.plan_mu("floor")
    sig = [x, u, z, p]
    cone_F = ca.vertcat(mu * fF[1] - fF[0], mu * fF[1] + fF[0]) / weight
    cone_R = ca.vertcat(mu * fR[1] - fR[0], mu * fR[1] + fR[0]) / weight
    # the fore toe's unilateral rows give way to the release at the final point, where its
    # force is zero (all of them active there would be degenerate)
    return [
        PathConstraint("held_toe", ca.Function(f"held_{pm.name}", sig, [hold]),
                       np.zeros(6), np.zeros(6)),
        PathConstraint("normal_force", ca.Function(f"fn_{pm.name}", sig, [fR[1] / weight]),
                       0.0, np.inf),
        PathConstraint("friction_cone", ca.Function(f"cone_{pm.name}", sig, [cone_R]),
                       np.zeros(2), np.full(2, np.inf)),
        PathConstraint("held_normal_force", ca.Function(f"fnF_{pm.name}", sig,
                                                        [fF[1] / weight]),
                       0.0, np.inf, where="interior"),
        PathConstraint("held_friction_cone", ca.Function(f"coneF_{pm.name}", sig, [cone_F]),
                       np.zeros(2), np.full(2, np.inf), where="interior"),
        PathConstraint("release", ca.Function(f"rel_{pm.name}", sig,
                                              [ca.vertcat(fF / weight, dth_toe)]),
                       np.zeros(3), np.zeros(3), where="final"),
    ]
