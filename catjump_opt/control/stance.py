"""Stance control on the hind toe (paper eq. 31-32).

The under-actuated hind-leg angle ``x_p`` follows a desired velocity exactly, and the two
actuated joints follow theirs as well as the remaining freedom allows:

``u = J_a⁺ (xdot_pd - L/H_p) + (I - J_a⁺ J_a) xdot_ad``,

the closed form of eq. 31 with ``ε`` minimising ``||xdot_ad - u||²`` (``I - J_a⁺ J_a`` is the
orthogonal projector onto the null space of ``J_a``, so the minimiser of
``||xdot_ad - u0 - N ε||²`` gives ``N ε = N xdot_ad``; with the printed sign
``(J_a⁺ J_a - I) ε`` the optimal ``ε`` is ``-N xdot_ad`` and ``u`` is the same).

Desired velocities: ``xdot_d = -K_p (x - x_f)`` (the printed ``+K_p`` diverges).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from catjump_opt.errors import ConfigError, SingularityError
from catjump_opt.model.reduced import StanceModel

PAPER_KP = (20.0, 30.0, 20.0)


def min_norm_input(J_a: np.ndarray, xp_dot_residual: float, xa_dot_desired: np.ndarray,
                   tol: float = 1e-9) -> np.ndarray:
    """``u = J_a⁺ r + (I - J_a⁺ J_a) xdot_ad`` for a row ``J_a`` (2,) [rad/s].

    Raises
    ------
    SingularityError
        If ``|J_a| < tol`` (the joints cannot move ``x_p``).
    """
    J_a = np.asarray(J_a, float).ravel()
    nrm2 = float(J_a @ J_a)
    if nrm2 < tol**2:
        raise SingularityError(f"J_a = {J_a} is singular: the actuated joints cannot move x_p")
    pinv = J_a / nrm2
    N = np.eye(J_a.size) - np.outer(pinv, J_a)
    return pinv * xp_dot_residual + N @ np.asarray(xa_dot_desired, float)


@dataclass(frozen=True)
class StanceController:
    """Eq. 31 with ``xdot_d = -K_p (x - x_f)``.

    Attributes
    ----------
    model : StanceModel
    x_f : tuple of 3 float
        Desired posture ``[psi_H1, psi_H2, psi_F2]`` [rad].
    Kp : tuple of 3 float
        Velocity gains [1/s], > 0 (paper: 20, 30, 20).
    """

    model: StanceModel
    x_f: tuple[float, float, float]
    Kp: tuple[float, float, float] = PAPER_KP

    def __post_init__(self) -> None:
        for name in ("x_f", "Kp"):
            v = tuple(float(a) for a in getattr(self, name))
            if len(v) != 3 or not np.all(np.isfinite(v)):
                raise ConfigError(f"stance.{name}", f"expected 3 finite numbers, got {v}")
            object.__setattr__(self, name, v)
        if min(self.Kp) <= 0:
            raise ConfigError("stance.Kp", f"gains must be > 0, got {self.Kp}")

    def desired_velocity(self, x: np.ndarray) -> np.ndarray:
        """``xdot_d = -K_p (x - x_f)`` [rad/s], shape (3,)."""
        return -np.asarray(self.Kp) * (np.asarray(x, float) - np.asarray(self.x_f))

    def __call__(self, x: np.ndarray, L: float) -> np.ndarray:
        """Joint-velocity input ``u = [xdot_a1, xdot_a2]`` [rad/s] at ``x``, momentum ``L``."""
        H = self.model.momentum_row(x)
        xd = self.desired_velocity(x)
        return min_norm_input(-H[1:] / H[0], xd[0] - L / H[0], xd[1:])
