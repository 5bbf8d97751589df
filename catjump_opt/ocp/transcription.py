"""Swappable direct-collocation transcriptions with one small common interface.

An interval of length ``h`` is described on normalised time ``tau`` in ``[0, 1]``.

* State points owned by an interval are at ``x_tau`` (the interval start, ``tau = 0``, is always
  the first); the interval end (``tau = 1``) is the next interval's first state point, or the
  phase's final state.  An interval therefore sees ``len(x_tau) + 1`` state columns.
* Points carrying ``u`` and ``z`` ("collocation points") owned by an interval are at ``uz_tau``.
  If ``shares_end_uz`` is true, the interval also uses ``u``/``z`` at its end, owned by the next
  interval (or by the phase's extra final point).
* ``uz_x_col[j]`` is the state column at the j-th ``u``/``z`` column the interval sees.
* ``weights[j]``: quadrature weights on those columns, ``int_0^1 L dtau ~ sum_j w_j L_j``;
  ``quadrature(L, h)`` returns ``h sum_j w_j L_j``.
* ``defects(X, F, h)``: the collocation equations (zero when satisfied), with ``X`` the
  ``(n_x, n_xcols)`` state columns and ``F`` the ``(n_x, n_uzcols)`` dynamics values.
* ``interpolate(X, U, Z, F, tau, h)``: the interval's own interpolating polynomials
  (``F`` in physical units per second, ``h`` the interval length in s).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

import casadi as ca
import numpy as np

from catjump_opt.errors import ConfigError


class Transcription(Protocol):
    """Interface shared by all transcriptions (see module docstring)."""

    name: str

    @property
    def x_tau(self) -> tuple[float, ...]: ...

    @property
    def uz_tau(self) -> tuple[float, ...]: ...

    @property
    def shares_end_uz(self) -> bool: ...

    @property
    def uz_x_col(self) -> tuple[int, ...]: ...

    @property
    def weights(self) -> tuple[float, ...]: ...

    @property
    def defect_names(self) -> tuple[str, ...]: ...

    def defects(self, X: Any, F: Any, h: Any) -> Any: ...

    def quadrature(self, L: Any, h: Any) -> Any: ...

    def interpolate(self, X: np.ndarray, U: np.ndarray, Z: np.ndarray, F: np.ndarray,
                    tau: np.ndarray, h: float = 1.0
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]: ...


@dataclass(frozen=True)
class HermiteSimpson:
    """Separated Hermite–Simpson collocation.

    States, controls and algebraic variables live at the knots and at the interval midpoints;
    ``u``/``z`` at a knot are shared by the two intervals meeting there (continuous controls).
    Defects per interval (``n_x`` rows each):

    * ``simpson``: ``x1 - x0 - h/6 (f0 + 4 fm + f1)``
    * ``hermite``: ``xm - (x0 + x1)/2 - h/8 (f0 - f1)``

    Dynamics and path constraints hold at knots and midpoints; the quadrature is Simpson's
    rule.  Dense output: the cubic Hermite state interpolant (through ``x0, x1`` with slopes
    ``f0, f1``, which passes ``xm`` by construction) and quadratic ``u``, ``z``.
    Order 4 in the states at the knots for smooth problems.
    """

    name: str = "hermite-simpson"

    @property
    def x_tau(self) -> tuple[float, ...]:
        return (0.0, 0.5)

    @property
    def uz_tau(self) -> tuple[float, ...]:
        return (0.0, 0.5)

    @property
    def shares_end_uz(self) -> bool:
        return True

    @property
    def uz_x_col(self) -> tuple[int, ...]:
        return (0, 1, 2)

    @property
    def weights(self) -> tuple[float, ...]:
        return (1 / 6, 4 / 6, 1 / 6)

    @property
    def defect_names(self) -> tuple[str, ...]:
        return ("simpson", "hermite")

    def defects(self, X: Any, F: Any, h: Any) -> Any:
        """Stacked ``[simpson; hermite]`` defects, shape ``(2 n_x, 1)``."""
        x0, xm, x1 = X[:, 0], X[:, 1], X[:, 2]
        f0, fm, f1 = F[:, 0], F[:, 1], F[:, 2]
        simpson = x1 - x0 - h / 6 * (f0 + 4 * fm + f1)
        hermite = xm - (x0 + x1) / 2 - h / 8 * (f0 - f1)
        return ca.vertcat(simpson, hermite)

    def quadrature(self, L: Any, h: Any) -> Any:
        """``h * sum_j w_j L_j`` for the values ``L_j`` at the interval's u/z columns."""
        return h * sum(w * L[j] for j, w in enumerate(self.weights))

    def interpolate(self, X: np.ndarray, U: np.ndarray, Z: np.ndarray, F: np.ndarray,
                    tau: np.ndarray, h: float = 1.0
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Evaluate the interval polynomials at ``tau`` (shape (M,)).

        ``F`` holds the dynamics values in physical units (per second); ``h`` is the interval
        length in s.  Returns ``x (M, n_x)``, ``u (M, n_u)``, ``z (M, n_z)``.
        """
        s = np.asarray(tau, dtype=float)[:, None]
        x0, x1 = X[:, 0], X[:, 2]
        d0, d1 = h * F[:, 0], h * F[:, 2]
        h00 = 2 * s**3 - 3 * s**2 + 1
        h10 = s**3 - 2 * s**2 + s
        h01 = -2 * s**3 + 3 * s**2
        h11 = s**3 - s**2
        x = h00 * x0 + h10 * d0 + h01 * x1 + h11 * d1
        nodes = np.array([0.0, 0.5, 1.0])
        L = _lagrange_matrix(nodes, s[:, 0])
        return x, L @ U.T, L @ Z.T


def _lagrange_matrix(nodes: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """``L[m, j] = l_j(tau_m)`` for the Lagrange basis on ``nodes``."""
    tau = np.asarray(tau, dtype=float)
    L = np.ones((tau.size, nodes.size))
    for j, tj in enumerate(nodes):
        for k, tk in enumerate(nodes):
            if k != j:
                L[:, j] *= (tau - tk) / (tj - tk)
    return L


@dataclass(frozen=True)
class Radau:
    """Legendre–Gauss–Radau orthogonal collocation of configurable degree (h-version).

    Per interval the states live at ``tau = 0`` and at the ``degree`` Radau points
    ``0 < tau_1 < ... < tau_d = 1``; ``u`` and ``z`` live at the Radau points only (so the
    phase's initial point carries no ``u``/``z``; at an interior knot the ``u``/``z`` column is
    that of the interval ending there).  The state polynomial has degree ``d`` through the
    ``d + 1`` state points; the defects are ``sum_i x_i l_i'(tau_j) - h f_j`` for ``j = 1..d``.
    The quadrature is the Radau rule (exact for polynomials of degree ``2d - 2``).  Dense
    output: the state polynomial and the degree ``d - 1`` Lagrange polynomial of ``u``, ``z``
    through the collocation points (extrapolated on ``[0, tau_1)``).
    Order ``2d - 1`` at the knots for smooth problems.
    """

    degree: int = 3
    name: str = "radau"

    def __post_init__(self) -> None:
        if not isinstance(self.degree, int) or isinstance(self.degree, bool) \
                or not 1 <= self.degree <= 12:
            raise ConfigError("transcription.degree",
                              f"expected an integer in 1..12, got {self.degree!r}")

    @property
    def _tau(self) -> np.ndarray:
        return np.array(ca.collocation_points(self.degree, "radau"), dtype=float)

    @property
    def x_tau(self) -> tuple[float, ...]:
        return (0.0, *self._tau[:-1].tolist())

    @property
    def uz_tau(self) -> tuple[float, ...]:
        return tuple(self._tau.tolist())

    @property
    def shares_end_uz(self) -> bool:
        return False

    @property
    def uz_x_col(self) -> tuple[int, ...]:
        return tuple(range(1, self.degree + 1))

    @property
    def weights(self) -> tuple[float, ...]:
        tau = self._tau
        w = []
        for j in range(tau.size):
            others = np.delete(tau, j)
            coef = np.atleast_1d(np.poly(others)) / np.prod(tau[j] - others)
            w.append(float(np.polyval(np.polyint(coef), 1.0)))
        return tuple(w)

    @property
    def defect_names(self) -> tuple[str, ...]:
        return tuple(f"collocation[{j + 1}]" for j in range(self.degree))

    def _derivative_matrix(self) -> np.ndarray:
        """``D[i, j] = l_i'(tau_j)``, i over the d+1 state points, j over the d Radau points."""
        nodes = np.concatenate([[0.0], self._tau])
        n = nodes.size
        D = np.zeros((n, self.degree))
        for i in range(n):
            others = np.delete(nodes, i)
            coef = np.poly(others) / np.prod(nodes[i] - others)
            dcoef = np.polyder(coef)
            D[i, :] = np.polyval(dcoef, nodes[1:])
        return D

    def defects(self, X: Any, F: Any, h: Any) -> Any:
        """Collocation defects stacked point by point, shape ``(d n_x, 1)``."""
        D = ca.DM(self._derivative_matrix())
        R = ca.mtimes(X, D) - h * F
        return ca.vec(R)

    def quadrature(self, L: Any, h: Any) -> Any:
        """``h * sum_j w_j L_j`` for the values ``L_j`` at the interval's u/z columns."""
        return h * sum(w * L[j] for j, w in enumerate(self.weights))

    def interpolate(self, X: np.ndarray, U: np.ndarray, Z: np.ndarray, F: np.ndarray,
                    tau: np.ndarray, h: float = 1.0
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Evaluate the interval polynomials at ``tau`` (shape (M,)).

        Returns ``x (M, n_x)``, ``u (M, n_u)``, ``z (M, n_z)``.
        """
        nodes = np.concatenate([[0.0], self._tau])
        Lx = _lagrange_matrix(nodes, tau)
        Lu = _lagrange_matrix(self._tau, tau)
        return Lx @ X.T, Lu @ U.T, Lu @ Z.T
