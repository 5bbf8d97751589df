"""Bounded, seeded disturbance inputs ``d(t)`` (nu,) added to the controller's output.

Every disturbance is reproducible from ``numpy.random.default_rng(seed)`` and bounded
component-wise, ``|d_j(t)| <= bound_j`` for all ``t``, by construction.

* :class:`PiecewiseConstantDisturbance`: independent uniform values in ``[-bound, bound]`` held
  over intervals of ``period`` [s] starting at ``t0``; its switch instants are integration step
  boundaries of the simulator, so it is applied exactly.
* :class:`SmoothDisturbance`: ``d_j(t) = bound_j * sum_k w_jk sin(2 pi f_jk t + phi_jk)`` with
  ``sum_k |w_jk| = 1``, frequencies uniform in ``[0, f_max]`` Hz and random phases; it is
  sampled at the start of each integration step (held over the step), so keep the step short
  compared with ``1 / f_max``.
* :class:`NoDisturbance`.

``mask`` (nu,) of 0/1 (or any weights) selects which inputs are disturbed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from catjump_opt.errors import ConfigError


def _bound_vec(bound, nu: int, path: str) -> np.ndarray:
    b = np.broadcast_to(np.asarray(bound, dtype=float), (nu,)).copy()
    if not np.all(np.isfinite(b)) or np.any(b < 0):
        raise ConfigError(path, f"bound must be finite and >= 0, got {bound!r}")
    return b


@dataclass(frozen=True)
class NoDisturbance:
    """``d(t) = 0``."""

    nu: int

    def __call__(self, t: float) -> np.ndarray:
        return np.zeros(self.nu)

    def breakpoints(self, t0: float, tf: float) -> np.ndarray:
        return np.zeros(0)


@dataclass(frozen=True)
class PiecewiseConstantDisturbance:
    """Uniform random values in ``[-bound, bound]`` held for ``period`` seconds.

    Parameters
    ----------
    nu : int
        Input dimension.
    bound : float or array (nu,)
        Component-wise bound [input units, e.g. N·m].
    period : float
        Hold interval [s].
    seed : int
        Seed of ``numpy.random.default_rng``.
    t0, t_end : float
        Time span covered [s]; outside it ``d = 0``.
    mask : array (nu,) or None
        Per-input weights (``None``: all ones).
    """

    nu: int
    bound: float | tuple = 0.1
    period: float = 0.02
    seed: int = 0
    t0: float = 0.0
    t_end: float = 10.0
    mask: tuple | None = None
    values: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not (self.period > 0 and math.isfinite(self.period)):
            raise ConfigError("disturbance.period", f"must be > 0 s, got {self.period!r}")
        if not self.t_end > self.t0:
            raise ConfigError("disturbance.t_end", "must be > t0")
        b = _bound_vec(self.bound, self.nu, "disturbance.bound")
        if self.mask is not None:
            b = b * _bound_vec(self.mask, self.nu, "disturbance.mask")
        n = int(math.ceil((self.t_end - self.t0) / self.period))
        rng = np.random.default_rng(self.seed)
        vals = rng.uniform(-1.0, 1.0, size=(n, self.nu)) * b
        vals.setflags(write=False)
        object.__setattr__(self, "values", vals)

    def __call__(self, t: float) -> np.ndarray:
        k = int(math.floor((t - self.t0) / self.period + 1e-12))
        if k < 0 or k >= len(self.values) or t >= self.t_end:
            return np.zeros(self.nu)
        return self.values[k].copy()

    def breakpoints(self, t0: float, tf: float) -> np.ndarray:
        """Switch instants in ``(t0, tf)`` [s]."""
        ts = self.t0 + self.period * np.arange(len(self.values) + 1)
        return ts[(ts > t0) & (ts < tf)]


@dataclass(frozen=True)
class SmoothDisturbance:
    """A bounded random sum of sinusoids.

    Parameters
    ----------
    nu : int
        Input dimension.
    bound : float or array (nu,)
        Component-wise bound.
    f_max : float
        Highest frequency [Hz].
    n_harmonics : int
        Sinusoids per component.
    seed : int
        Seed of ``numpy.random.default_rng``.
    mask : array (nu,) or None
        Per-input weights.
    """

    nu: int
    bound: float | tuple = 0.1
    f_max: float = 5.0
    n_harmonics: int = 4
    seed: int = 0
    mask: tuple | None = None
    amp: np.ndarray = field(init=False, repr=False, compare=False)
    freq: np.ndarray = field(init=False, repr=False, compare=False)
    phase: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not (self.f_max > 0 and math.isfinite(self.f_max)):
            raise ConfigError("disturbance.f_max", f"must be > 0 Hz, got {self.f_max!r}")
        if int(self.n_harmonics) != self.n_harmonics or self.n_harmonics < 1:
            raise ConfigError("disturbance.n_harmonics", "must be an integer >= 1")
        b = _bound_vec(self.bound, self.nu, "disturbance.bound")
        if self.mask is not None:
            b = b * _bound_vec(self.mask, self.nu, "disturbance.mask")
        rng = np.random.default_rng(self.seed)
        w = rng.uniform(-1.0, 1.0, size=(self.nu, self.n_harmonics))
        w /= np.maximum(np.abs(w).sum(axis=1, keepdims=True), 1e-300)
        amp = w * b[:, None]
        freq = rng.uniform(0.0, self.f_max, size=(self.nu, self.n_harmonics))
        phase = rng.uniform(0.0, 2 * np.pi, size=(self.nu, self.n_harmonics))
        for name, arr in (("amp", amp), ("freq", freq), ("phase", phase)):
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    def __call__(self, t: float) -> np.ndarray:
        return (self.amp * np.sin(2 * np.pi * self.freq * t + self.phase)).sum(axis=1)

    def breakpoints(self, t0: float, tf: float) -> np.ndarray:
        return np.zeros(0)
