"""Independent audit of an exported run: ``catjump check RUN_DIR``.

Everything is re-derived from ``trajectory.csv`` and ``solution.json`` alone, with the
robot's *redundant* 12-coordinate model (paper eq. 11-16) — not the toe-pinned and minimal
coordinate views the collocation used — so the check does not share the solver's
formulation.  At every knot row (``knot = 1``) it verifies:

* ``equations_of_motion``: ``M ddq + C dq + G - B tau - Q_fric + J_v^T lambda_v +
  J_b^T lambda_b = 0`` with ``lambda_v = -f`` (the exported toe forces) and the internal body
  force ``lambda_b`` fitted by least squares [N or N·m];
* ``body_constraint``: ``C_b(q)``, ``J_b dq`` and ``J_b ddq + dJ_b dq`` [m, m/s, m/s²];
* ``contact``: a pinned toe on its surface, at a fixed point through the phase, with zero
  velocity and acceleration;
* ``normal_force`` (>= 0 in contact; forces exactly zero on a free toe) and
  ``friction_cone`` (``|f_t| <= c mu f_n`` with ``c`` the run's ``problem.cone_fraction``,
  default 1: the plan's cone, not only the real one) [N];
* ``penetration``: every point of the robot above the floor and outside the block
  ``x <= wall_x, y <= roof_y`` (the contacting toe excepted) [m];
* ``torque_limit`` and ``joint_limit``;
* ``impacts``: at each touchdown the post-impact toe velocity is zero and the robot's
  linear momentum jumps by exactly the exported impulse [N·s].

Between the knots it re-integrates the motion (``resolution``): from each knot row to the
next one of the same phase, RK4 (at least 20 steps, at most 0.25 ms each) of the redundant
KKT dynamics of the row's contact mode under the exported torques (linear between rows),
compared with the next knot's
positions [rad, m].  The collocation enforces nothing between its points, so this is the
measure of whether the motion is resolved by the mesh — and of whether a tracker can follow
it.  It is reported with an infinite tolerance by default (coarse meshes of this robot give
0.1-0.5 rad in the push, see the README); ``catjump check --max-defect TOL`` makes it a
criterion.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from catjump_opt.errors import CatjumpError
from catjump_opt.io import FORCE_NAMES, TrajectoryTable, read_json, read_trajectory_csv
from catjump_opt.model.contact import ContactMode, surface_gap, surface_normal, surface_tangent
from catjump_opt.model.robot import CHAIN_OFFSET, POINT_NAMES, Q_NAMES, TAU_NAMES, build_robot_model
from catjump_opt.params import ChainParams, Environment, RobotParams

#: Default pass/fail tolerances (absolute, SI units).
TOLERANCES = {
    "equations_of_motion": 1e-6,
    "body_constraint": 1e-7,
    "contact": 1e-7,
    "normal_force": 1e-6,
    "friction_cone": 1e-6,
    "penetration": 1e-6,
    "torque_limit": 1e-6,
    "joint_limit": 1e-6,
    "impacts": 1e-6,
    "resolution": float("inf"),
}


@dataclass
class CheckItem:
    """Worst violation of one check."""

    name: str
    worst: float = 0.0
    where: str = ""
    tolerance: float = 0.0
    rows: int = 0

    def update(self, value: float, where: str) -> None:
        self.rows += 1
        if value > self.worst or not np.isfinite(value):
            self.worst = float(value)
            self.where = where

    @property
    def passed(self) -> bool:
        # NaN never passes; an infinite worst value passes only a report-only (inf) tolerance
        return bool(not np.isnan(self.worst) and self.worst <= self.tolerance)


@dataclass
class CheckReport:
    run_dir: str
    items: dict[str, CheckItem] = field(default_factory=dict)

    @property
    def passed(self) -> bool:
        return all(i.passed for i in self.items.values())

    def format(self) -> str:
        lines = [f"catjump check {self.run_dir}", f"{'check':<22}{'worst':>12}{'tol':>10}  "
                 f"result  where"]
        for it in self.items.values():
            lines.append(f"{it.name:<22}{it.worst:>12.3e}{it.tolerance:>10.1e}  "
                         f"{'ok' if it.passed else 'FAIL':<6}  {it.where}")
        lines.append("PASSED" if self.passed else "FAILED")
        return "\n".join(lines)


def _params(sol: dict) -> tuple[RobotParams, Environment]:
    p = sol.get("parameters", {})
    chains = {}
    for side in ("fore", "rear"):
        kw = {}
        for k in ("m", "l", "a", "J", "V"):
            v = p.get(k)
            if v is None:
                continue
            kw[k] = tuple(v[side]) if isinstance(v, dict) else tuple(v)
        chains[side] = ChainParams(**kw)
    robot = RobotParams(fore=chains["fore"], rear=chains["rear"], g=float(p.get("g", 9.81)))
    e = sol.get("environment", {})
    mu = e.get("mu", {})
    mu = mu if isinstance(mu, dict) else {s: mu for s in ("floor", "wall", "roof")}
    env = Environment(floor_y=e.get("floor_y", 0.0), wall_x=e.get("wall_x", -0.4),
                      roof_y=e.get("roof_y", 0.5), mu_floor=mu.get("floor", 1.0),
                      mu_wall=mu.get("wall", 1.0), mu_roof=mu.get("roof", 1.0))
    return robot, env


def check_run(run_dir: str | Path, csv_name: str = "trajectory.csv",
              tolerances: dict | None = None) -> CheckReport:
    """Audit a run folder; see the module docstring."""
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise CatjumpError(f"{run_dir}: not a directory")
    table = read_trajectory_csv(run_dir / csv_name)
    sol = read_json(run_dir / "solution.json") if (run_dir / "solution.json").exists() else {}
    robot, env = _params(sol)
    tol = dict(TOLERANCES)
    tol.update(tolerances or {})
    limits = sol.get("limits", {})
    return _check_table(table, sol, robot, env, limits, tol, str(run_dir))


def _check_table(table: TrajectoryTable, sol: dict, robot: RobotParams, env: Environment,
                 limits: dict, tol: dict, label: str) -> CheckReport:
    model = build_robot_model(robot, env)
    rep = CheckReport(label, {k: CheckItem(k, tolerance=v) for k, v in tol.items()})
    it = rep.items
    Q = table.matrix(Q_NAMES)
    DQ = table.matrix(tuple(f"d_{n}" for n in Q_NAMES))
    DDQ = table.matrix(tuple(f"dd_{n}" for n in Q_NAMES))
    TAU = table.matrix(TAU_NAMES)
    F = table.matrix(FORCE_NAMES)
    t = table["t"]
    knot = table["knot"] > 0.5
    B = model.B
    tau_max = limits.get("tau_max")
    jmin, jmax = limits.get("joint_min"), limits.get("joint_max")
    # the plan's friction cones: problem.cone_fraction of mu (a margin inside the real cone)
    cone = float(sol.get("config", {}).get("problem", {}).get("cone_fraction", 1.0))
    anchors: dict[tuple[str, str], np.ndarray] = {}
    for i in np.nonzero(knot)[0]:
        where = f"phase {table.phase[i]}, t = {t[i]:.4f} s (row {i + 2})"
        q, dq, ddq, tau, f = Q[i], DQ[i], DDQ[i], TAU[i], F[i]
        mode = ContactMode(F=table.contact_F[i] or None, R=table.contact_R[i] or None)
        Jb = np.array(model.Jb(q))
        Jv = model.contact_jacobian(mode)
        lam_v = np.concatenate([-f[2 * (0 if c == "F" else 1):][:2] for c, _ in mode.contacts]
                               ) if mode.contacts else np.zeros(0)
        r = (np.array(model.M(q)) @ ddq + np.array(model.Cdq(q, dq)).ravel()
             + np.array(model.G(q)).ravel() - B @ tau + model.friction_vector(mode) * dq
             + Jv.T @ lam_v)
        lam_b = np.linalg.lstsq(Jb.T, -r, rcond=None)[0]
        it["equations_of_motion"].update(float(np.abs(r + Jb.T @ lam_b).max()), where)
        cb = max(np.abs(np.array(model.Cb(q))).max(), np.abs(Jb @ dq).max(),
                 np.abs(Jb @ ddq + np.array(model.dJb_dq(q, dq)).ravel()).max())
        it["body_constraint"].update(float(cb), where)
        for chain in ("F", "R"):
            o = CHAIN_OFFSET[chain]
            fc = f[(0 if chain == "F" else 2):][:2]
            surface = mode.surface(chain)
            if surface is None:
                it["normal_force"].update(float(np.abs(fc).max()), where + f", free toe {chain}")
                continue
            key = (table.phase[i], chain)
            anchors.setdefault(key, q[o : o + 2].copy())
            c = max(abs(float(surface_gap(surface, q[o : o + 2], env))),
                    np.abs(q[o : o + 2] - anchors[key]).max(), np.abs(dq[o : o + 2]).max(),
                    np.abs(ddq[o : o + 2]).max())
            it["contact"].update(float(c), where + f", toe {chain}")
            fn = float(np.dot(surface_normal(surface), fc))
            ft = float(np.dot(surface_tangent(surface), fc))
            it["normal_force"].update(max(0.0, -fn), where + f", toe {chain}")
            it["friction_cone"].update(max(0.0, abs(ft) - cone * env.mu(surface) * fn),
                                       where + f", toe {chain}")
        pts = np.array(model.points(q))
        worst, wname = 0.0, ""
        for k, name in enumerate(POINT_NAMES):
            chain = name[0] if name.endswith("_toe") else None
            if chain is not None and mode.surface(chain) is not None:
                continue
            x, y = pts[:, k]
            pen = max(env.floor_y - y, -max(x - env.wall_x, y - env.roof_y))
            if pen > worst:
                worst, wname = pen, name
        it["penetration"].update(max(0.0, worst), where + (f", point {wname}" if wname else ""))
        if tau_max is not None:
            it["torque_limit"].update(max(0.0, float(np.abs(tau).max() - tau_max)), where)
        if jmin and jmax:
            v = 0.0
            for chain in ("F", "R"):
                o = CHAIN_OFFSET[chain]
                th = q[o + 3 : o + 6]
                v = max(v, float(np.max(np.asarray(jmin[chain]) - th)),
                        float(np.max(th - np.asarray(jmax[chain]))))
            it["joint_limit"].update(max(0.0, v), where)
    _check_impacts(table, sol, model, it["impacts"])
    _check_resolution(table, model, it["resolution"])
    return rep


def _rk4_step(model, mode: ContactMode):
    import casadi as ca

    from catjump_opt.model.dynamics import build_forward_dynamics
    from catjump_opt.rk4 import linear_input_rk4

    fd = build_forward_dynamics(model, mode)
    return linear_input_rk4(lambda x, tau: ca.vertcat(x[12:], fd(x[:12], x[12:], tau)[0]),
                            24, 6)


#: Largest RK4 step of the resolution check [s]: the light links' ~1 ms time constants.
MAX_RK4_STEP = 2.5e-4


def _check_resolution(table: TrajectoryTable, model, item: CheckItem, substeps: int = 20
                      ) -> None:
    Q = table.matrix(Q_NAMES)
    DQ = table.matrix(tuple(f"d_{n}" for n in Q_NAMES))
    TAU = table.matrix(TAU_NAMES)
    t = table["t"]
    phase = np.array(table.phase)
    knot = table["knot"] > 0.5
    steps: dict[str, object] = {}
    for name in table.phases():
        rows = np.nonzero(phase == name)[0]
        kn = rows[knot[rows]]
        for i, j in zip(kn[:-1], kn[1:], strict=True):
            if t[j] - t[i] <= 1e-12:
                continue
            mode = ContactMode(F=table.contact_F[i] or None, R=table.contact_R[i] or None)
            if mode.label not in steps:
                steps[mode.label] = _rk4_step(model, mode)
            step = steps[mode.label]
            m = max(substeps, int(np.ceil((t[j] - t[i]) / MAX_RK4_STEP)))
            ts = np.linspace(t[i], t[j], m + 1)
            taus = np.column_stack([np.interp(ts, t[rows], TAU[rows, k]) for k in range(6)])
            x = np.concatenate([Q[i], DQ[i]])
            h = (t[j] - t[i]) / m
            for k in range(m):
                x = np.array(step(x, taus[k], taus[k + 1], h)).ravel()
            d = float(np.abs(x[:12] - Q[j]).max())
            item.update(d if np.isfinite(d) else np.inf,  # a blow-up: as unresolved as it gets
                        f"phase {name}, t = {t[i]:.4f} -> {t[j]:.4f} s")


def _check_impacts(table: TrajectoryTable, sol: dict, model, item: CheckItem) -> None:
    phases = table.phases()
    phase = np.array(table.phase)
    imps = {i["phase"]: i for i in sol.get("impacts", [])}
    for a, b in zip(phases[:-1], phases[1:], strict=True):
        if b not in imps:
            continue
        i_pre = np.nonzero(phase == a)[0][-1]
        i_post = np.nonzero(phase == b)[0][0]
        q = table.matrix(Q_NAMES)[i_post]
        dq_m = table.matrix(tuple(f"d_{n}" for n in Q_NAMES))[i_pre]
        dq_p = table.matrix(tuple(f"d_{n}" for n in Q_NAMES))[i_post]
        imp = np.asarray(imps[b]["impulse"], dtype=float)
        o = CHAIN_OFFSET[imps[b]["toe"]]
        dp = (np.array(model.linear_momentum(q, dq_p)).ravel()
              - np.array(model.linear_momentum(q, dq_m)).ravel())
        where = f"impact into {b} at t = {table['t'][i_post]:.4f} s"
        q_pre = table.matrix(Q_NAMES)[i_pre]
        v = max(np.abs(dp - imp).max(), np.abs(dq_p[o : o + 2]).max(),
                abs(table["t"][i_post] - table["t"][i_pre]), np.abs(q - q_pre).max())
        item.update(float(v), where)
