"""Fig. 13-14: iterative learning control in the air with a repeating disturbance.

The LQ flight of :mod:`catjump_opt.paper.air` is repeated; each trial is disturbed by the same
seeded signal ``d(t)`` and the learning input is updated by eq. 50-52 using the linearised
closed loop.  By default the disturbance acts on the leg velocities (``channel="input"``):
``ξdot = f + g (μ + d)`` with ``max_t |d(t)| = amplitude < 5`` rad/s — a leg that moves
differently than commanded also turns the body through the momentum balance.
``channel="state"`` instead adds a 3-component signal of the same kind to ``ξdot``, as
eq. 50 is printed; it breaks momentum conservation and (measured) the landing then fails.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from catjump_opt.control.air_lq import AirLQ, AirRun, AirSimulator
from catjump_opt.control.ilc import LiftedLTI, error_weights, run_ilc
from catjump_opt.errors import ConfigError
from catjump_opt.paper._io import write_csv, write_json
from catjump_opt.paper.air import AIR_COLUMNS, AirExperiment, air_table


@dataclass(frozen=True)
class Disturbance:
    """Sum of ``harmonics`` sines over the flight, random amplitudes and phases (seeded),
    rescaled so that ``max_t |d(t)|_2 = amplitude`` [rad/s].

    ``d_k(t) = s · Σ_j a_jk sin(2π j t / t_f + φ_jk)``, ``j = 1..harmonics``,
    ``a ~ N(0, 1)``, ``φ ~ U(0, 2π)`` from ``numpy.random.default_rng(seed)``.

    Attributes
    ----------
    t_f : flight time [s]; dim : number of components; amplitude : [rad/s], in (0, 5);
    harmonics : int; seed : int
    """

    t_f: float
    dim: int = 2
    amplitude: float = 4.5
    harmonics: int = 3
    seed: int = 0

    def __post_init__(self) -> None:
        if not (0 < self.amplitude < 5):
            raise ConfigError("ilc.disturbance.amplitude",
                              f"must lie in (0, 5) rad/s (paper: |w| < 5), got {self.amplitude}")

    def _raw(self, t: np.ndarray) -> np.ndarray:
        rng = np.random.default_rng(self.seed)
        a = rng.normal(size=(self.harmonics, self.dim))
        ph = rng.uniform(0.0, 2 * np.pi, size=(self.harmonics, self.dim))
        t = np.asarray(t, float)[:, None]
        return sum(a[j] * np.sin(2 * np.pi * (j + 1) * t / self.t_f + ph[j])
                   for j in range(self.harmonics))

    def scale(self) -> float:
        tt = np.linspace(0.0, self.t_f, 4001)
        return self.amplitude / float(np.linalg.norm(self._raw(tt), axis=1).max())

    def __call__(self, t: np.ndarray) -> np.ndarray:
        """``d(t)``, shape (len(t), dim) [rad/s]."""
        return self.scale() * self._raw(t)


@dataclass(frozen=True)
class ILCExperiment:
    """Configuration of Fig. 13-14.

    Attributes
    ----------
    air : AirExperiment (its grid is overridden by ``n_intervals``)
    iterations : number of learning updates
    n_intervals : learning grid (and ZOH input) intervals
    alpha, beta : weight filter eq. 48 [1/s], [-]
    amplitude, seed : disturbance
    channel : ``"input"`` (leg velocities, default) or ``"state"`` (additive on ``ξdot``)
    """

    air: AirExperiment = field(default_factory=AirExperiment)
    iterations: int = 15
    n_intervals: int = 100
    alpha: float = 5.0
    beta: float = 1.0
    amplitude: float = 4.5
    seed: int = 0
    channel: str = "input"

    def __post_init__(self) -> None:
        if self.channel not in ("input", "state"):
            raise ConfigError("ilc.channel", f"expected 'input' or 'state', got {self.channel!r}")


@dataclass(frozen=True)
class ILCExperimentResult:
    config: ILCExperiment
    ctrl: AirLQ
    criterion: np.ndarray
    gammas: np.ndarray
    first: AirRun
    last: AirRun
    disturbance: Disturbance

    @property
    def reduction(self) -> float:
        """``1 - J_last / J_0``."""
        return float(1.0 - self.criterion[-1] / self.criterion[0])

    def landed(self, run: AirRun) -> bool:
        return bool(np.max(np.abs(run.xi[-1])) < self.config.air.landing_tol)


def run_ilc_experiment(cfg: ILCExperiment | None = None) -> ILCExperimentResult:
    """Learn the learning input over ``cfg.iterations`` disturbed trials on the nonlinear model."""
    cfg = cfg or ILCExperiment()
    ctrl = cfg.air.controller()
    sim = AirSimulator.build(ctrl, cfg.n_intervals, cfg.air.substeps)
    if cfg.channel == "input":
        dist = Disturbance(ctrl.t_f, dim=2, amplitude=cfg.amplitude, seed=cfg.seed)
        kw = {"d": dist}
    else:
        dist = Disturbance(ctrl.t_f, dim=3, amplitude=cfg.amplitude, seed=cfg.seed)
        kw = {"w": dist}
    x0 = np.asarray(cfg.air.x0, float)
    lifted = LiftedLTI.from_continuous(ctrl.A - ctrl.B @ ctrl.K, ctrl.B, ctrl.t_f,
                                       cfg.n_intervals)
    W = error_weights(sim.t[1:], ctrl.t_f, cfg.alpha, cfg.beta)

    def plant(v: np.ndarray) -> np.ndarray:
        return -sim.run(x0, v=v, **kw).xi[1:]  # e = ξ_d - ξ with ξ_d = 0

    res = run_ilc(plant, lifted, W, cfg.iterations)
    first = sim.run(x0, **kw)
    last = sim.run(x0, v=res.v, **kw)
    return ILCExperimentResult(config=cfg, ctrl=ctrl, criterion=res.criterion,
                               gammas=res.gammas, first=first, last=last, disturbance=dist)


def summary(res: ILCExperimentResult) -> dict:
    """The ``results.json`` payload."""
    return {
        "experiment": "ilc",
        "criterion": res.criterion,
        "reduction": res.reduction,
        "landed": res.landed(res.last),
        "landed_without_learning": res.landed(res.first),
        "xi_at_landing_first": res.first.xi[-1],
        "xi_at_landing_last": res.last.xi[-1],
        "gammas": res.gammas,
        "landing_time": res.ctrl.t_f,
        "L_used": res.ctrl.L,
        "disturbance": {"channel": res.config.channel, "amplitude": res.config.amplitude,
                        "seed": res.config.seed, "harmonics": res.disturbance.harmonics},
        "alpha": res.config.alpha,
        "beta": res.config.beta,
        "iterations": res.config.iterations,
    }


def write_ilc(res: ILCExperimentResult, out: Path) -> list[Path]:
    """Write ``ilc_first.csv``, ``ilc_last.csv``, ``ilc_criterion.csv`` and ``results.json``."""
    out = Path(out)
    air = res.config.air
    it = np.arange(res.criterion.size)
    return [
        write_csv(out / "ilc_first.csv", AIR_COLUMNS, air_table(air, res.first)),
        write_csv(out / "ilc_last.csv", AIR_COLUMNS, air_table(air, res.last)),
        write_csv(out / "ilc_criterion.csv", ("iteration", "criterion_rad2_s"),
                  np.column_stack([it, res.criterion])),
        write_json(out / "results.json", summary(res)),
    ]
