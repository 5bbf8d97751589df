"""Iterative learning control over repeated jumps (trial to trial), on top of LQ feedback.

The jump is repeated against the same plant.  After trial ``j`` the feed-forward torques of
every phase are updated on the phase's own grid (time measured from the detected start of the
phase, so trials are aligned phase by phase even when events move)::

    u_ff^{j+1}[k] = u_ff^j[k] + gain * S( u_fb^j )[k + lead]

``u_fb^j`` is the torque the feedback (and the contact safeguard and saturation) added to the
feed-forward in trial ``j`` — a feedback-error-learning (P-type in the feedback signal)
update: a feed-forward that makes the feedback idle makes the tracking error idle too.  ``S``
is a zero-phase centred moving average over ``window`` samples (the learning filter), ``lead``
a time advance in samples; grid points a trial did not reach get no update.  Torques stay
within ``±tau_max``.

Tracking criterion of a trial: the mean squared view-position error over all controller calls
(:func:`catjump_opt.track.runner.tracking_criterion`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from catjump_opt.errors import ConfigError


@dataclass(frozen=True)
class ILCOptions:
    """Learning law settings.

    Attributes
    ----------
    gain : float
        Learning gain (0 < gain <= 1; 1 moves the whole feedback effort into the feed-forward).
    window : int
        Moving-average length [samples] of the learning filter (odd, >= 1).
    lead : int
        Time advance of the error [samples] (>= 0).
    trials : int
        Number of trials (>= 1; the first uses the reference torques).
    """

    gain: float = 0.5
    window: int = 9
    lead: int = 0
    trials: int = 10

    def __post_init__(self) -> None:
        if not (isinstance(self.gain, (int, float)) and math.isfinite(self.gain)
                and 0 < self.gain <= 2):
            raise ConfigError("ilc.gain", f"must lie in (0, 2], got {self.gain!r}")
        for k, lo in (("window", 1), ("lead", 0), ("trials", 1)):
            v = getattr(self, k)
            if isinstance(v, bool) or not isinstance(v, int) or v < lo:
                raise ConfigError(f"ilc.{k}", f"must be an integer >= {lo}, got {v!r}")
        if self.window % 2 == 0:
            raise ConfigError("ilc.window", f"must be odd, got {self.window}")


def moving_average(a: np.ndarray, window: int, valid: np.ndarray | None = None) -> np.ndarray:
    """Centred moving average along axis 0 over the ``valid`` rows (zero-phase).

    Parameters
    ----------
    a : (N, m)
    window : int (odd)
    valid : (N,) bool or None
        Rows that carry data; the average is taken over valid rows only, invalid rows get 0.
    """
    N = a.shape[0]
    valid = np.ones(N, dtype=bool) if valid is None else valid
    w = np.where(valid, 1.0, 0.0)
    kern = np.ones(window)
    num = np.column_stack([np.convolve(a[:, j] * w, kern, mode="same") for j in range(a.shape[1])])
    den = np.convolve(w, kern, mode="same")
    out = np.where(den[:, None] > 0, num / np.maximum(den, 1e-300)[:, None], 0.0)
    out[~valid] = 0.0
    return out


def grid_signal(k: np.ndarray, values: np.ndarray, n_grid: int) -> tuple[np.ndarray, np.ndarray]:
    """Values logged at grid indices ``k`` (last one wins) on the full grid, with a mask."""
    out = np.zeros((n_grid, values.shape[1]))
    mask = np.zeros(n_grid, dtype=bool)
    if k.size:
        out[k] = values
        mask[k] = True
    return out, mask


def ilc_update(u_ff: np.ndarray, k: np.ndarray, u_fb: np.ndarray, options: ILCOptions,
               tau_max: float) -> np.ndarray:
    """One phase's learning step.

    Parameters
    ----------
    u_ff : (N, 6)
        Feed-forward of the trial just run [N·m].
    k : (M,) int
        Grid index of each controller call of the phase.
    u_fb : (M, 6)
        Feedback torque of each call [N·m].
    options : ILCOptions
    tau_max : float

    Returns
    -------
    (N, 6) ndarray
        The next trial's feed-forward.
    """
    N = u_ff.shape[0]
    sig, mask = grid_signal(np.asarray(k, dtype=int), np.asarray(u_fb, dtype=float), N)
    sig = moving_average(sig, options.window, mask)
    if options.lead:
        sig = np.vstack([sig[options.lead:], np.zeros((options.lead, sig.shape[1]))])
        mask = np.r_[mask[options.lead:], np.zeros(options.lead, dtype=bool)]
    return np.clip(u_ff + options.gain * sig * mask[:, None], -tau_max, tau_max)


@dataclass(frozen=True)
class ILCHistory:
    """Per-trial record of a learning run.

    Attributes
    ----------
    criterion : list of float
        Tracking criterion of each trial.
    feedforward : dict phase -> (N, 6) ndarray
        The feed-forward after the last update.
    trials : list
        Whatever ``run_trial`` returned for each trial (e.g. metrics).
    """

    criterion: list[float]
    feedforward: dict[str, np.ndarray]
    trials: list


def run_ilc(reference, run_trial: Callable, options: ILCOptions | None = None) -> ILCHistory:
    """Repeat ``run_trial`` with learned feed-forward.

    Parameters
    ----------
    reference : Reference
        Initial feed-forward = its phase torques.
    run_trial : callable
        ``run_trial(reference_with_ff) -> (criterion, phase_errors, record)`` where
        ``phase_errors`` is ``PhaseTracker.phase_errors()`` (``k`` and ``u_fb`` per phase).
    options : ILCOptions
    """
    options = options or ILCOptions()
    ff = {p.name: p.u.copy() for p in reference.phases}
    crit, records = [], []
    for _ in range(options.trials):
        c, pe, rec = run_trial(reference.with_feedforward(ff))
        crit.append(float(c))
        records.append(rec)
        for p in reference.phases:
            e = pe.get(p.name)
            if e is not None and e["k"].size:
                ff[p.name] = ilc_update(ff[p.name], e["k"], e["u_fb"], options,
                                        reference.tau_max)
    return ILCHistory(crit, ff, records)
