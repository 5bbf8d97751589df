"""Build the jump NLP specification from a problem config."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import casadi as ca
import numpy as np

from catjump_opt.config import DEFAULT_CROUCH, ProblemConfig
from catjump_opt.jump.links import impact_link, lift_off_link, release_link
from catjump_opt.jump.phases import PhaseModel, build_phase, n_torque_states, phase_params
from catjump_opt.model.contact import ContactMode
from catjump_opt.model.coordinates import CoordinateView, build_view, redundant_to_pinned
from catjump_opt.model.robot import POINT_NAMES
from catjump_opt.ocp.solve import SolverCache
from catjump_opt.ocp.spec import BoundaryConstraint, ProblemSpec


@dataclass(frozen=True)
class JumpProblem:
    """A jump problem ready for the collocation engine.

    Attributes
    ----------
    config : ProblemConfig
    spec : ProblemSpec
        The generic multi-phase problem.
    phases : tuple of PhaseModel
        View and contact mode of each phase, in order.
    views : dict name -> CoordinateView
    q0 : (12,) ndarray
        Initial posture in redundant coordinates [m, rad] (at rest, both toes on the floor).
    posture_source : str
        How ``q0`` was chosen (``'manipulability'`` or ``'joints'``), with the measure if any.
    """

    config: ProblemConfig
    spec: ProblemSpec
    phases: tuple[PhaseModel, ...]
    views: dict
    q0: np.ndarray
    posture_source: str

    def phase(self, name: str) -> PhaseModel:
        for p in self.phases:
            if p.name == name:
                return p
        raise KeyError(name)


def level_crouch(minimal: CoordinateView, joints, rear_toe_x: float, floor_y: float) -> np.ndarray:
    """Minimal coordinates placing both toes on the floor with the given joint angles.

    The body angle is chosen so that the fore toe lies on the floor level with the rear toe,
    ahead of it (toward -x); the rear toe is put at ``(rear_toe_x, floor_y)``.
    """
    qm = np.concatenate([[0.0, 0.0, math.pi], np.asarray(joints, dtype=float)])
    q = np.array(minimal.to_redundant(qm, [])).ravel()
    d = q[0:2] - q[6:8]
    qm[2] += math.pi - math.atan2(d[1], d[0])
    q = np.array(minimal.to_redundant(qm, [])).ravel()
    qm[0] += rear_toe_x - q[6]
    qm[1] += floor_y - q[7]
    return qm


def _initial_posture(cfg: ProblemConfig, minimal: CoordinateView) -> tuple[np.ndarray, str]:
    init = cfg.initial
    if init["posture"] == "joints":
        qm = level_crouch(minimal, init["joints"], init["rear_toe_x"], cfg.env.floor_y)
        return np.array(minimal.to_redundant(qm, [])).ravel(), "joints"
    try:
        from catjump_opt.model.manipulability import select_initial_posture
    except ImportError:  # pragma: no cover - the module ships with the package
        qm = level_crouch(minimal, DEFAULT_CROUCH, init["rear_toe_x"], cfg.env.floor_y)
        return np.array(minimal.to_redundant(qm, [])).ravel(), "default crouch"
    from catjump_opt.jump import posture_cache

    key = posture_key(cfg)
    cached = posture_cache.load(key)
    if cached is not None:
        return cached
    q, source = select_initial_posture_for(cfg, minimal, select_initial_posture)
    posture_cache.store(key, q, source)
    return q, source


#: The crouch is selected inside the joint limits shrunk by this margin [rad]: the measure
#: alone drives every joint onto its limit, a posture the push-off cannot start from.
POSTURE_LIMIT_MARGIN = 0.4


def select_initial_posture_for(cfg, minimal, select):
    """Run the manipulability-based posture selection with the rear toe at ``rear_toe_x``.

    The selection works inside the joint limits shrunk by :data:`POSTURE_LIMIT_MARGIN`.
    """
    m = POSTURE_LIMIT_MARGIN
    jl = np.array([[cfg.joint_limits[c][0][j] + m, cfg.joint_limits[c][1][j] - m]
                   for c in ("F", "R") for j in range(3)])
    res = select(cfg.robot, cfg.env, direction=np.asarray(cfg.initial["direction"]),
                 tau_max=cfg.tau_max, joint_limits=jl, x_rear=cfg.initial["rear_toe_x"])
    q = np.asarray(res.q, dtype=float).copy()
    return q, f"manipulability (measure {float(res.measure.value):.4g})"


def _anchor_bounds(cfg: ProblemConfig, pm: PhaseModel, first: bool, q0: np.ndarray):
    env = cfg.env
    surface = pm.config.surface
    if first:
        a = q0[6:8] if pm.view.pinned == "R" else q0[0:2]
        return (a.copy(), a.copy())
    if surface == "floor":
        return (np.array([env.wall_x + 0.05, env.floor_y]), np.array([np.inf, env.floor_y]))
    if surface == "wall":
        return (np.array([env.wall_x, env.floor_y + 0.05]),
                np.array([env.wall_x, env.roof_y - 0.05]))
    return (np.array([-np.inf, env.roof_y]),
            np.array([env.wall_x - cfg.landing_margin, env.roof_y]))


@dataclass
class JumpCache:
    """Caller-owned reuse across jump builds and solves (e.g. a sweep, a warm re-solve).

    Attributes
    ----------
    solver : SolverCache
        Passed to :func:`catjump_opt.ocp.solve.solve`: a problem that differs only in the
        environment's geometry (floor, wall, roof: parameters fixed by bounds) reuses the
        derivatives and the Ipopt instance of its twin.
    views : dict
        Coordinate views per robot (keyed by ``repr(cfg.robot)``).
    postures : dict
        Selected crouches per posture input (:func:`posture_key`), the ~1.5 s manipulability
        search; it depends on the robot, the floor, the wall, the torque and joint limits
        and the ``[initial]`` table, not on the roof.
    """

    solver: SolverCache = field(default_factory=SolverCache)
    views: dict = field(default_factory=dict)
    postures: dict = field(default_factory=dict)


def posture_key(cfg: ProblemConfig) -> str:
    """Everything the initial posture of ``cfg`` depends on, as a string."""
    init = {k: cfg.initial.get(k) for k in ("posture", "joints", "rear_toe_x", "direction")}
    return repr((cfg.robot, cfg.env.floor_y, cfg.env.wall_x, cfg.tau_max,
                 sorted(cfg.joint_limits.items()), sorted(init.items())))


def build_jump_problem(cfg: ProblemConfig, cache: JumpCache | None = None) -> JumpProblem:
    """Assemble the phases, links, bounds and initial posture of ``cfg``.

    ``cache`` (optional) reuses the coordinate views and the selected posture of an earlier
    build with the same inputs.  Without it, a build of the same config in an earlier process
    is read back from disk (:mod:`catjump_opt.jump.problem_cache`, ~0.1 s instead of ~0.4 s).
    """
    if cache is None:
        from catjump_opt.jump import problem_cache

        problem = problem_cache.load(cfg)
        if problem is None:
            problem = _build(cfg, JumpCache())
            problem_cache.store(cfg, problem)
        return problem
    return _build(cfg, cache)


def _build(cfg: ProblemConfig, memo: JumpCache) -> JumpProblem:
    vkey = repr(cfg.robot)
    if vkey not in memo.views:
        memo.views[vkey] = {name: build_view(name, cfg.robot)
                            for name in ("minimal", "pinned_F", "pinned_R")}
    views = dict(memo.views[vkey])
    pkey = posture_key(cfg)
    if pkey not in memo.postures:
        memo.postures[pkey] = _initial_posture(cfg, views["minimal"])
    q0, source = memo.postures[pkey]
    q0 = np.array(q0, dtype=float)
    models = []
    for pc in cfg.phases:
        if pc.is_flight:
            models.append(PhaseModel(pc, views["minimal"], ContactMode()))
        elif pc.is_double:
            models.append(PhaseModel(pc, views["pinned_R"], ContactMode(F="floor", R="floor")))
        else:
            models.append(PhaseModel(pc, views[f"pinned_{pc.toe}"],
                                     ContactMode(**{pc.toe: pc.surface})))
    specs = []
    for i, pm in enumerate(models):
        x0_bounds = None
        p_bounds = None
        # the push that follows a double stance keeps its anchor (the release link ties it)
        on_start_anchor = i == 0 or (i == 1 and models[0].is_double)
        if not pm.config.is_flight:
            p_bounds = _anchor_bounds(cfg, pm, on_start_anchor, q0)
        if i == 0:
            qp, _ = redundant_to_pinned(pm.view.pinned, q0)
            nt = n_torque_states(cfg)
            x0 = np.concatenate([np.array(qp).ravel(), np.zeros(pm.n)])
            x0_bounds = (np.concatenate([x0, np.full(nt, -cfg.tau_max)]),
                         np.concatenate([x0, np.full(nt, cfg.tau_max)]))
        released = None
        first_single = i == 0 and not pm.is_double or i == 1 and models[0].is_double
        if (first_single and not pm.config.is_flight
                and cfg.start("release_phase_accel") > 0):
            released = "F" if pm.view.pinned == "R" else "R"
        spec_i = build_phase(pm, cfg, last=i == len(models) - 1, p_bounds=p_bounds,
                             x0_bounds=x0_bounds, released=released,
                             held_anchor=q0[0:2] if pm.is_double else None,
                             landing=(models[i + 1].view.pinned
                                      if pm.config.is_flight and i + 1 < len(models) else None),
                             departing=(models[i - 1].view.pinned
                                        if pm.config.is_flight and i > 0 else None))
        if i == 0 and not pm.config.is_flight and not pm.is_double and n_torque_states(cfg):
            spec_i = replace(spec_i, boundary=spec_i.boundary
                             + start_constraints(pm, cfg, x0_bounds[0][: 2 * pm.n],
                                                 p_bounds[0]))
        specs.append(spec_i)
    links = []
    for before, after in zip(models[:-1], models[1:], strict=True):
        if before.is_double:
            links.append(release_link(before, after, n_torque_states(cfg)))
        elif after.config.is_flight:
            links.append(lift_off_link(before, after, n_torque_states(cfg)))
        else:
            links.append(impact_link(before, after, cfg.plan_mu(after.config.surface),
                                     n_torque_states(cfg), start_forces=cfg.impact_start_forces,
                                     weight=cfg.robot.mass * cfg.robot.g,
                                     start_cone=cfg.impact_start_cone))
    spec = ProblemSpec(phases=tuple(specs), links=tuple(links))
    return JumpProblem(cfg, spec, tuple(models), views, q0, source)


def start_constraints(pm: PhaseModel, cfg: ProblemConfig, x0: np.ndarray,
                      anchor: np.ndarray) -> tuple[BoundaryConstraint, ...]:
    """Consistency of the crouch at ``t = 0``, where the double stance ends.

    The robot starts at rest with both toes on the floor and the first phase keeps only one
    of them: at ``t = 0`` the released toe must accelerate away from the floor (at least
    ``initial.release_accel`` [m/s²]) and the kept toe must press on it (normal force at least
    ``initial.min_normal_force`` × m g) inside its friction cone.  Otherwise a simulator
    started from the crouch puts the released toe straight back on the floor (seen: a touchdown
    after 0.4 µs and a contact paradox) or lifts the kept one.  Every coordinate's
    acceleration at ``t = 0`` is bounded by ``initial.max_start_accel`` [rad/s², m/s²]: the
    light distal links with joint friction have ~1 ms time constants, and a start far from
    their quasi-static motion is a transient no collocation interval of tens of ms resolves
    (the followed motion then lags the reference by 0.15 rad within 10 ms).

    At rest and in the fixed crouch, the accelerations are affine in the initial torques,
    ``ddq0 = M0⁻¹ (B0 tau0 - h0)`` with numeric ``M0``, so these are linear constraints on
    ``tau0`` — which is a decision variable only when the torques are states
    (``problem.torque_rate_weight > 0``); without torque states they are not applied.
    """
    view, n = pm.view, pm.n
    q0 = ca.DM(x0[:n])
    p0 = ca.DM(anchor)
    xs = ca.SX.sym("x0", 2 * n + 6)
    xf = ca.SX.sym("xf", 2 * n + 6)
    p = phase_params(view)[0]
    T = ca.SX.sym("T")
    tau0 = xs[2 * n:]
    M0 = np.array(view.M(q0, p0))
    zero = ca.DM.zeros(n)
    r0 = view.implicit_dynamics(pm.mode)(q0, zero, zero, tau0, ca.DM(0, 1), p0)
    ddq0 = -ca.DM(np.linalg.inv(M0)) @ r0
    weight = cfg.robot.mass * cfg.robot.g
    f = pm.toe_force()(q0, zero, ddq0, p0)
    nrm, tan = ca.DM(pm.normal), ca.DM(pm.tangent)
    fn, ft = ca.dot(nrm, f) / weight, ca.dot(tan, f) / weight
    mu = cfg.plan_mu(pm.config.surface)
    other = "F" if view.pinned == "R" else "R"
    k = POINT_NAMES.index(f"{other}_toe")
    qv = ca.SX.sym("qv", n)
    J = ca.Function("J", [qv], [ca.jacobian(view.points(qv, p0)[1, k], qv)])(q0)
    a_up = J @ ddq0  # floor normal = +y; dq0 = 0 so no velocity term
    fm = cfg.start("min_normal_force")
    amax = cfg.start("max_start_accel")
    sig = [xs, xf, p, T]
    return (
        BoundaryConstraint("start_normal_force",
                           ca.Function("start_fn", sig, [fn]), fm, np.inf),
        BoundaryConstraint("start_friction_cone",
                           ca.Function("start_cone", sig, [ca.vertcat(mu * fn - ft,
                                                                      mu * fn + ft)]),
                           np.zeros(2), np.full(2, np.inf)),
        BoundaryConstraint("start_accel", ca.Function("start_accel", sig, [ddq0]),
                           np.full(n, -amax), np.full(n, amax)),
        BoundaryConstraint("start_release_accel",
                           ca.Function("start_release", sig, [a_up]),
                           cfg.start("release_accel"), np.inf),
    )
