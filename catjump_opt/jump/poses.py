"""Key poses of the jump by small inverse-kinematics NLPs (used for the initial guess).

A key pose is a posture with one toe at a given anchor, its centre of mass near a target,
its body angle near a target, every joint inside its limits and every point clear of the
floor and the block.  Each is a 9-variable Ipopt solve of a few milliseconds.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from catjump_opt.config import ProblemConfig
from catjump_opt.model.contact import block_clearance
from catjump_opt.model.coordinates import CoordinateView
from catjump_opt.model.robot import CHAIN_OFFSET, POINT_NAMES


@dataclass(frozen=True)
class PoseTarget:
    """What a key pose should look like.

    Attributes
    ----------
    toe : str or None
        Chain whose toe is placed at ``anchor``.
    anchor : (2,) [m]
    com : (2,) [m]
        Desired centre of mass.
    th_b : float
        Desired body angle [rad] (hip -> shoulder direction).
    joints : (6,) [rad]
        Preferred joint angles (weakly weighted).
    """

    toe: str | None
    anchor: tuple[float, float]
    com: tuple[float, float]
    th_b: float
    joints: tuple[float, ...]


def pose_key(cfg: ProblemConfig, target: PoseTarget, x0: np.ndarray | None,
             margin: float) -> str:
    """Every input of :func:`solve_pose` but the view (the minimal view of ``cfg.robot``)."""
    start = None if x0 is None else [float(v) for v in np.asarray(x0).ravel()]
    limits = {c: [list(map(float, b)) for b in cfg.joint_limits[c]] for c in ("F", "R")}
    return repr((cfg.robot, cfg.env, limits, float(cfg.clearance_smoothing), target, start,
                 float(margin)))


def solve_pose(minimal: CoordinateView, cfg: ProblemConfig, target: PoseTarget,
               x0: np.ndarray | None = None, margin: float = 0.01) -> np.ndarray:
    """Minimal coordinates (9,) of a key pose; see :class:`PoseTarget`.

    ``minimal`` is the minimal view of ``cfg.robot``.  The result is read from the on-disk
    cache when the same inputs were solved before (:func:`pose_key`,
    :mod:`catjump_opt.jump.posture_cache`; ``$CATJUMP_POSTURE_CACHE=off`` disables it).
    """
    from catjump_opt.jump import posture_cache

    key = pose_key(cfg, target, x0, margin)
    cached = posture_cache.load_pose(key)
    if cached is not None:
        return cached
    qm = _solve_pose(minimal, cfg, target, x0, margin)
    posture_cache.store_pose(key, qm)
    return qm


def _solve_pose(minimal: CoordinateView, cfg: ProblemConfig, target: PoseTarget,
                x0: np.ndarray | None, margin: float) -> np.ndarray:
    qm = ca.SX.sym("qm", 9)
    q = minimal.to_redundant(qm, ca.SX(0, 1))
    pts = minimal.points(qm, ca.SX(0, 1))
    com = minimal.com(qm, ca.SX(0, 1))
    J = np.asarray(target.joints)
    f = (100 * ca.sumsqr(com - ca.DM(target.com)) + 1.0 * (qm[2] - target.th_b) ** 2
         + 0.05 * ca.sumsqr(qm[3:9] - ca.DM(J)))
    g, lbg, ubg = [], [], []
    if target.toe is not None:
        o = CHAIN_OFFSET[target.toe]
        g.append(q[o : o + 2] - ca.DM(target.anchor))
        lbg += [0.0, 0.0]
        ubg += [0.0, 0.0]
    skip = f"{target.toe}_toe"
    for i, name in enumerate(POINT_NAMES):
        if name == skip:
            continue
        g.append(pts[1, i] - cfg.env.floor_y)
        g.append(block_clearance(pts[:, i], cfg.env, cfg.clearance_smoothing))
        lbg += [margin, margin]
        ubg += [np.inf, np.inf]
    lbx = np.full(9, -np.inf)
    ubx = np.full(9, np.inf)
    for k, chain in enumerate(("F", "R")):
        lo, hi = cfg.joint_limits[chain]
        lbx[3 + 3 * k : 6 + 3 * k] = np.asarray(lo) + 0.05
        ubx[3 + 3 * k : 6 + 3 * k] = np.asarray(hi) - 0.05
    solver = ca.nlpsol("pose", "ipopt", {"x": qm, "f": f, "g": ca.vertcat(*g)},
                       {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes"})
    if x0 is None:
        x0 = np.concatenate([np.asarray(target.com) + [0.0, 0.05], [target.th_b], J])
    sol = solver(x0=np.clip(x0, lbx, ubx), lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
    return np.array(sol["x"]).ravel()
