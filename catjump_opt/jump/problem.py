"""Build the jump NLP specification from a problem config."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from catjump_opt.config import DEFAULT_CROUCH, ProblemConfig
from catjump_opt.jump.links import impact_link, lift_off_link
from catjump_opt.jump.phases import PhaseModel, build_phase, n_torque_states
from catjump_opt.model.contact import ContactMode
from catjump_opt.model.coordinates import CoordinateView, build_view, redundant_to_pinned
from catjump_opt.ocp.spec import ProblemSpec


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
    return select_initial_posture_for(cfg, minimal, select_initial_posture)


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


def build_jump_problem(cfg: ProblemConfig) -> JumpProblem:
    """Assemble the phases, links, bounds and initial posture of ``cfg``."""
    views = {name: build_view(name, cfg.robot) for name in ("minimal", "pinned_F", "pinned_R")}
    q0, source = _initial_posture(cfg, views["minimal"])
    models = []
    for pc in cfg.phases:
        if pc.is_flight:
            models.append(PhaseModel(pc, views["minimal"], ContactMode()))
        else:
            models.append(PhaseModel(pc, views[f"pinned_{pc.toe}"],
                                     ContactMode(**{pc.toe: pc.surface})))
    specs = []
    for i, pm in enumerate(models):
        x0_bounds = None
        p_bounds = None
        if not pm.config.is_flight:
            p_bounds = _anchor_bounds(cfg, pm, i == 0, q0)
        if i == 0:
            qp, _ = redundant_to_pinned(pm.view.pinned, q0)
            nt = n_torque_states(cfg)
            x0 = np.concatenate([np.array(qp).ravel(), np.zeros(pm.n)])
            x0_bounds = (np.concatenate([x0, np.full(nt, -cfg.tau_max)]),
                         np.concatenate([x0, np.full(nt, cfg.tau_max)]))
        specs.append(build_phase(pm, cfg, last=i == len(models) - 1, p_bounds=p_bounds,
                                 x0_bounds=x0_bounds))
    links = []
    for before, after in zip(models[:-1], models[1:], strict=True):
        if after.config.is_flight:
            links.append(lift_off_link(before, after, n_torque_states(cfg)))
        else:
            links.append(impact_link(before, after, cfg.env.mu(after.config.surface),
                                     n_torque_states(cfg)))
    spec = ProblemSpec(phases=tuple(specs), links=tuple(links))
    return JumpProblem(cfg, spec, tuple(models), views, q0, source)
