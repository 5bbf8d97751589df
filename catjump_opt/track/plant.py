"""The perturbed plant of a tracking run: mass mismatch, disturbance torques, sensor noise.

Everything is reproducible from one integer seed (``numpy.random.default_rng([seed, k])`` with
a different ``k`` per ingredient, so changing one level does not reshuffle the others).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from catjump_opt.errors import ConfigError
from catjump_opt.params import ChainParams, RobotParams
from catjump_opt.sim.disturbance import NoDisturbance, PiecewiseConstantDisturbance


@dataclass(frozen=True)
class PlantSpec:
    """How the simulated plant differs from the controller's model.

    Attributes
    ----------
    mass_error : float
        Every link mass (and its inertia with it) is multiplied by its own factor drawn
        uniformly in ``[1 - mass_error, 1 + mass_error]`` (e.g. 0.1 = ±10 %).
    disturbance : float
        Bound [N·m] of piecewise-constant disturbance torques on all six motors.
    disturbance_period : float
        Hold time of each disturbance value [s].
    noise : float
        Sensor noise standard deviation on positions [m, rad] (velocities ×10).
    seed : int
    """

    mass_error: float = 0.0
    disturbance: float = 0.0
    disturbance_period: float = 0.02
    noise: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.mass_error) and 0 <= self.mass_error < 1):
            raise ConfigError("mass_error", f"must lie in [0, 1), got {self.mass_error!r}")
        for k in ("disturbance", "noise"):
            v = getattr(self, k)
            if not (math.isfinite(v) and v >= 0):
                raise ConfigError(k, f"must be a finite number >= 0, got {v!r}")
        if not (math.isfinite(self.disturbance_period) and self.disturbance_period > 0):
            raise ConfigError("disturbance_period", "must be > 0 s")
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)):
            raise ConfigError("seed", f"must be an integer, got {self.seed!r}")

    def with_seed(self, seed: int) -> PlantSpec:
        return replace(self, seed=int(seed))

    def mass_factors(self) -> np.ndarray:
        """Factors (2, 4): fore links 1-4, rear links 1-4."""
        rng = np.random.default_rng([int(self.seed), 1])
        return rng.uniform(1 - self.mass_error, 1 + self.mass_error, size=(2, 4))

    def params(self, nominal: RobotParams) -> RobotParams:
        """The plant's parameters."""
        if self.mass_error == 0.0:
            return nominal
        f = self.mass_factors()

        def sc(c: ChainParams, row: np.ndarray) -> ChainParams:
            m = tuple(float(x * k) for x, k in zip(c.m, row, strict=True))
            J = tuple(float(x * k) for x, k in zip(c.J, row, strict=True))  # type: ignore
            return replace(c, m=m, J=J)

        return replace(nominal, fore=sc(nominal.fore, f[0]), rear=sc(nominal.rear, f[1]))

    def disturbance_signal(self, t_end: float):
        """The disturbance object for the simulator (``NoDisturbance`` when the bound is 0)."""
        if self.disturbance == 0.0:
            return NoDisturbance(6)
        return PiecewiseConstantDisturbance(6, self.disturbance, self.disturbance_period,
                                            seed=int(self.seed) * 7919 + 3, t0=0.0,
                                            t_end=float(t_end))
