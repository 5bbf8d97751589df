"""Fig. 9-11: LQ landing control in the air on the nonlinear 3-link model (eq. 39-44).

Defaults are the paper's: Table 1 constants, ``x0 = [-π/12, π/12, -5π/12]``,
``x_des = [-0.1, 0.1, -π/2]``, ``Q = diag(1, 1, 100)``, ``R = diag(0.1, 0.1)``, ``d = 3``,
COM launched at 3 m/s, 60°.  Assumed: COM take-off height ``y0 = 0.2 m``, the flight ends
when the COM comes down through the roof height 0.5 m.

The momentum: the printed ``L0 = -0.4`` (with Table 1) spins the body at -4.5 rad/s, which
over the 0.36 s flight turns it 1.6 rad instead of the 0.26 rad wanted; no input of the
linearised model can remove that (see :func:`~catjump_opt.control.air_lq.feasible_momentum`).
``momentum="feasible"`` (default) therefore uses ``L* `` for which the landing is reachable;
``momentum="paper"`` uses ``L0`` literally.  Both runs are reported.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from catjump_opt.control.air_lq import (
    PAPER_D,
    PAPER_Q,
    PAPER_R,
    AirLQ,
    AirRun,
    AirSimulator,
    Ballistic,
    design_air_lq,
    eta,
    feasible_momentum,
)
from catjump_opt.errors import CatjumpError, ConfigError
from catjump_opt.model.reduced import AirConstants, AirModel
from catjump_opt.paper._io import write_csv, write_json

PAPER_X0 = (-math.pi / 12, math.pi / 12, -5 * math.pi / 12)
PAPER_XDES = (-0.1, 0.1, -math.pi / 2)


@dataclass(frozen=True)
class AirExperiment:
    """Configuration of Fig. 9-11.

    Attributes
    ----------
    x0, x_des : ``[psi_F2, psi_H2, theta_b]`` [rad]
    L0_paper : printed angular momentum [kg·m²/s]
    momentum : ``"feasible"`` (use ``L*``) or ``"paper"`` (use ``L0_paper``)
    ballistic : Ballistic, gives the landing time
    constants : AirConstants (default Table 1, kg·m²)
    Q, R, d : LQ weights (diagonals) and degree of stability [1/s]
    n_intervals, substeps : integration grid (RK4)
    landing_tol : float, ``max |ξ(t_f)|`` [rad] below which the landing counts as successful
    """

    x0: tuple[float, float, float] = PAPER_X0
    x_des: tuple[float, float, float] = PAPER_XDES
    L0_paper: float = -0.4
    momentum: str = "feasible"
    ballistic: Ballistic = field(default_factory=Ballistic)
    constants: AirConstants = field(default_factory=AirConstants.table1)
    Q: tuple[float, float, float] = PAPER_Q
    R: tuple[float, float] = PAPER_R
    d: float = PAPER_D
    n_intervals: int = 200
    substeps: int = 8
    landing_tol: float = 0.05

    def __post_init__(self) -> None:
        if self.momentum not in ("feasible", "paper"):
            raise ConfigError("air.momentum", f"expected 'feasible' or 'paper', got "
                                              f"{self.momentum!r}")

    def model(self) -> AirModel:
        return AirModel.from_constants(self.constants)

    def momentum_value(self, model: AirModel, t_f: float) -> float:
        if self.momentum == "paper":
            return float(self.L0_paper)
        return feasible_momentum(model, np.asarray(self.x0), np.asarray(self.x_des), t_f)

    def controller(self, L: float | None = None) -> AirLQ:
        """The LQ design for momentum ``L`` (default: :meth:`momentum_value`)."""
        model = self.model()
        t_f = self.ballistic.landing_time()
        L = self.momentum_value(model, t_f) if L is None else L
        return design_air_lq(model, np.asarray(self.x_des), L, t_f, self.Q, self.R, self.d)


@dataclass(frozen=True)
class AirResult:
    config: AirExperiment
    ctrl: AirLQ
    run: AirRun
    literal: dict

    @property
    def xi_at_landing(self) -> np.ndarray:
        return self.run.xi[-1]

    @property
    def landed(self) -> bool:
        return bool(np.max(np.abs(self.xi_at_landing)) < self.config.landing_tol)


def _literal_summary(cfg: AirExperiment) -> dict:
    ctrl = cfg.controller(cfg.L0_paper)
    out = {"L0": cfg.L0_paper, "xi0": ctrl.xi_from_x(np.array(0.0), np.array(cfg.x0, float)),
           "eta0": float(eta(ctrl, ctrl.xi_from_x(np.array(0.0), np.array(cfg.x0, float))))}
    try:
        run = AirSimulator.build(ctrl, cfg.n_intervals, cfg.substeps).run(np.asarray(cfg.x0))
        out.update(xi_at_landing=run.xi[-1], body_angle_at_landing=run.x[-1, 2],
                   max_abs_leg_angle=np.abs(run.x[:, :2]).max(),
                   landed=bool(np.abs(run.xi[-1]).max() < cfg.landing_tol), diverged=False)
    except CatjumpError:
        out.update(diverged=True, landed=False)
    return out


def run_air(cfg: AirExperiment | None = None) -> AirResult:
    """Design the LQ, fly the nonlinear model from ``x0``; also fly the literal ``L0``."""
    cfg = cfg or AirExperiment()
    ctrl = cfg.controller()
    run = AirSimulator.build(ctrl, cfg.n_intervals, cfg.substeps).run(np.asarray(cfg.x0))
    return AirResult(config=cfg, ctrl=ctrl, run=run, literal=_literal_summary(cfg))


AIR_COLUMNS = ("t_s", "psi_F2_rad", "psi_H2_rad", "theta_b_rad", "xi_F_rad", "xi_H_rad",
               "xi_theta_rad", "u_F_rad_per_s", "u_H_rad_per_s", "com_x_m", "com_y_m")


def air_table(cfg: AirExperiment, run: AirRun) -> np.ndarray:
    """Rows of :data:`AIR_COLUMNS`; ``u`` of the last node repeats the last interval."""
    u = np.vstack([run.u, run.u[-1:]])
    return np.column_stack([run.t, run.x, run.xi, u, cfg.ballistic.com(run.t)])


def summary(res: AirResult) -> dict:
    """The ``results.json`` payload."""
    eig = res.ctrl.lq.eigenvalues
    return {
        "experiment": "air",
        "landing_time": res.ctrl.t_f,
        "body_angle_at_landing": res.run.x[-1, 2],
        "xi_at_landing": res.xi_at_landing,
        "closed_loop_eigenvalues": [[float(z.real), float(z.imag)] for z in eig],
        "landed": res.landed,
        "L_used": res.ctrl.L,
        "momentum": res.config.momentum,
        "drift_rate": res.ctrl.drift_rate,
        "gain_K": res.ctrl.K,
        "A": res.ctrl.A,
        "B": res.ctrl.B,
        "max_abs_leg_velocity": np.abs(res.run.u).max(),
        "paper_literal_momentum": res.literal,
        "x0": res.config.x0,
        "x_des": res.config.x_des,
        "ballistic": {"speed": res.config.ballistic.speed,
                      "angle_deg": res.config.ballistic.angle_deg,
                      "y0": res.config.ballistic.y0, "y_land": res.config.ballistic.y_land},
    }


def write_air(res: AirResult, out: Path) -> list[Path]:
    """Write ``air.csv`` and ``results.json``."""
    out = Path(out)
    return [write_csv(out / "air.csv", AIR_COLUMNS, air_table(res.config, res.run)),
            write_json(out / "results.json", summary(res))]
