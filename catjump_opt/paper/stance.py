"""Fig. 7: standing on the hind toe, without and with the stance controller (eq. 31-32).

Assumptions (see ``docs/paper_controllers.md``): the stance model is derived from Table 2 with
the legs locked in :class:`~catjump_opt.model.reduced.LegPosture`; the printed
``L0 = 1.57`` is read as an angular *rate* of the whole robot about the toe,
``L0 = -1.57 rad/s · H_p(x0)`` [kg·m²/s], with the sign of the printed eq. 30 (clockwise
positive there, counter-clockwise here).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

from catjump_opt.control.stance import PAPER_KP, StanceController
from catjump_opt.errors import SingularityError
from catjump_opt.model.reduced import LegPosture, StanceModel
from catjump_opt.paper._io import write_csv, write_json
from catjump_opt.params import RobotParams


@dataclass(frozen=True)
class StanceExperiment:
    """Configuration of the Fig. 7 experiment.

    Attributes
    ----------
    x0, x_f : initial and desired posture ``[psi_H1, psi_H2, psi_F2]`` [rad]
    L0_rate : float
        The printed ``L0 = 1.57``, read as a rate [rad/s] (see module doc).
    Kp : velocity gains [1/s]
    horizon : float
        Duration of the controlled run [s].
    fall_horizon : float
        Longest uncontrolled run [s]; it ends earlier when the robot falls.
    posture : LegPosture
        Locked leg joints used to build the 3-link model.
    robot : RobotParams
    n_samples : int
        Output samples per run.
    """

    x0: tuple[float, float, float] = (1.42, 1.09, 1.70)
    x_f: tuple[float, float, float] = (1.75, 0.10, 1.57)
    L0_rate: float = 1.57
    Kp: tuple[float, float, float] = PAPER_KP
    horizon: float = 0.2
    fall_horizon: float = 1.5
    posture: LegPosture = field(default_factory=LegPosture)
    robot: RobotParams = field(default_factory=RobotParams)
    n_samples: int = 201

    def model(self) -> StanceModel:
        return StanceModel.from_robot(self.robot, self.posture)

    def initial_momentum(self, model: StanceModel) -> float:
        """``L0 = -L0_rate · H_p(x0)`` [kg·m²/s]."""
        return -self.L0_rate * float(model.momentum_row(np.asarray(self.x0))[0])


@dataclass(frozen=True)
class StanceRun:
    """One stance simulation.

    Attributes
    ----------
    t : (k,) [s]; x : (k, 3) [rad]; L : (k,) [kg·m²/s]; u : (k, 2) [rad/s];
    points : (k, 4, 2) toe, hip, shoulder, fore-toe positions [m];
    fell : bool, a joint or the fore toe reached the floor; stopped : str, why the run ended.
    """

    t: np.ndarray
    x: np.ndarray
    L: np.ndarray
    u: np.ndarray
    points: np.ndarray
    fell: bool
    stopped: str


@dataclass(frozen=True)
class StanceResult:
    config: StanceExperiment
    L0: float
    controlled: StanceRun
    uncontrolled: StanceRun

    def final_error(self, run: StanceRun) -> float:
        """``|x(t_end) - x_f|`` [rad]."""
        return float(np.linalg.norm(run.x[-1] - np.asarray(self.config.x_f)))


def _simulate(model: StanceModel, x0: np.ndarray, L0: float, T: float, n: int,
              ctrl: StanceController | None) -> StanceRun:
    def u_of(x: np.ndarray, L: float) -> np.ndarray:
        return np.zeros(2) if ctrl is None else ctrl(x, L)

    def rhs(_t: float, z: np.ndarray) -> list[float]:
        xd, Ld = model.rhs(z[:3], z[3], u_of(z[:3], z[3]))
        return [*xd, Ld]

    def floor(_t: float, z: np.ndarray) -> float:
        return float(model.points(z[:3])[1:, 1].min())

    floor.terminal = True  # type: ignore[attr-defined]
    floor.direction = -1  # type: ignore[attr-defined]
    t_eval = np.linspace(0.0, T, n)
    stopped = "horizon"
    try:
        sol = solve_ivp(rhs, (0.0, T), [*x0, L0], t_eval=t_eval, events=floor, rtol=1e-9,
                        atol=1e-10)
        t, Z = sol.t, sol.y.T
        if sol.status == 1:
            stopped = "fell"
            t = np.append(t, sol.t_events[0][0])
            Z = np.vstack([Z, sol.y_events[0][0]])
        elif sol.status != 0:
            stopped = f"solver: {sol.message}"
    except SingularityError as e:  # pragma: no cover - only for pathological settings
        raise SingularityError(f"stance run hit a singular posture: {e}") from None
    x, L = Z[:, :3], Z[:, 3]
    u = np.array([u_of(xi, Li) for xi, Li in zip(x, L, strict=True)])
    pts = np.array([model.points(xi) for xi in x])
    return StanceRun(t=t, x=x, L=L, u=u, points=pts, fell=stopped == "fell", stopped=stopped)


def run_stance(cfg: StanceExperiment | None = None) -> StanceResult:
    """Run Fig. 7 (a) ``u = 0`` (joints locked) until the robot falls, (b) with eq. 31."""
    cfg = cfg or StanceExperiment()
    model = cfg.model()
    L0 = cfg.initial_momentum(model)
    x0 = np.asarray(cfg.x0, float)
    ctrl = StanceController(model, cfg.x_f, cfg.Kp)
    with_ctrl = _simulate(model, x0, L0, cfg.horizon, cfg.n_samples, ctrl)
    without = _simulate(model, x0, L0, cfg.fall_horizon, cfg.n_samples, None)
    return StanceResult(config=cfg, L0=L0, controlled=with_ctrl, uncontrolled=without)


STANCE_COLUMNS = ("t_s", "psi_H1_rad", "psi_H2_rad", "psi_F2_rad", "L_kgm2_per_s",
                  "u_a1_rad_per_s", "u_a2_rad_per_s", "hip_x_m", "hip_y_m", "shoulder_x_m",
                  "shoulder_y_m", "fore_toe_x_m", "fore_toe_y_m")


def _table(run: StanceRun) -> np.ndarray:
    return np.column_stack([run.t, run.x, run.L, run.u, run.points[:, 1:, :].reshape(-1, 6)])


def summary(res: StanceResult) -> dict:
    """The ``results.json`` payload."""
    cfg = res.config
    err_c = res.final_error(res.controlled)
    err_u = res.final_error(res.uncontrolled)
    return {
        "experiment": "stance",
        "final_posture_error": {"with_control": err_c, "without_control": err_u},
        "final_posture": {"with_control": res.controlled.x[-1],
                          "without_control": res.uncontrolled.x[-1]},
        "x_p_error_with_control": abs(res.controlled.x[-1, 0] - cfg.x_f[0]),
        "fell": {"with_control": res.controlled.fell, "without_control": res.uncontrolled.fell},
        "t_end": {"with_control": res.controlled.t[-1],
                  "without_control": res.uncontrolled.t[-1]},
        "L0": res.L0,
        "L0_rate": cfg.L0_rate,
        "x0": cfg.x0,
        "x_f": cfg.x_f,
        "Kp": cfg.Kp,
    }


def write_stance(res: StanceResult, out: Path) -> list[Path]:
    """Write ``stance_with_control.csv``, ``stance_without_control.csv`` and ``results.json``."""
    out = Path(out)
    return [
        write_csv(out / "stance_with_control.csv", STANCE_COLUMNS, _table(res.controlled)),
        write_csv(out / "stance_without_control.csv", STANCE_COLUMNS, _table(res.uncontrolled)),
        write_json(out / "results.json", summary(res)),
    ]
