"""Result types of the hybrid simulator (immutable)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class SimEvent:
    """One located event.

    Attributes
    ----------
    t : float
        Event time [s] (right end of the located bracket).
    kind : str
        Event family (``"touchdown"``, ``"liftoff"``, ``"stop"``, ...).
    name : str
        Guard name.
    mode_before, mode_after : str
        Modes around the event (equal for a terminal event).
    impulse : ndarray or None
        Impulses of the reset [N·s], if any.
    x_minus, x_plus : ndarray, shape (nx,)
        States just before and just after the reset.
    """

    t: float
    kind: str
    name: str
    mode_before: str
    mode_after: str
    impulse: np.ndarray | None
    x_minus: np.ndarray
    x_plus: np.ndarray


@dataclass(frozen=True)
class SimResult:
    """Samples of a hybrid simulation.

    Attributes
    ----------
    t : ndarray, shape (N,)
        Sample times [s], non-decreasing; an event time appears twice (pre- then post-reset).
    x : ndarray, shape (N, nx)
        States.
    u : ndarray, shape (N, nu)
        Input applied on the interval that starts at each sample (controller + disturbance).
    mode : tuple of str, length N
        Mode label of each sample.
    events : tuple of SimEvent
        Events in time order.
    status : str
        ``"t_final"``, ``"terminal_event"`` or ``"stop_condition"``.
    message : str
        Human-readable reason for stopping.
    n_steps : int
        Accepted integration steps.
    n_calls : int
        Integrator calls, including event-location re-integrations.
    wall_time : float
        Wall-clock time of the run [s].
    """

    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    mode: tuple[str, ...]
    events: tuple[SimEvent, ...]
    status: str
    message: str
    n_steps: int
    n_calls: int
    wall_time: float

    @property
    def t_final(self) -> float:
        return float(self.t[-1])

    @property
    def x_final(self) -> np.ndarray:
        return self.x[-1].copy()

    @property
    def realtime_factor(self) -> float:
        """Simulated seconds per wall-clock second."""
        return (self.t[-1] - self.t[0]) / max(self.wall_time, 1e-12)

    def events_of(self, kind: str) -> tuple[SimEvent, ...]:
        """Events whose ``kind`` equals ``kind``."""
        return tuple(e for e in self.events if e.kind == kind)

    def in_mode(self, name: str) -> np.ndarray:
        """Boolean mask (N,) of the samples taken in mode ``name``."""
        return np.array([m == name for m in self.mode], dtype=bool)
