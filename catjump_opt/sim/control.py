"""How a controller ``(t, x, mode) -> u`` is applied by the simulator.

* ``ControlSchedule.zoh(rate_hz)``: zero-order hold.  ``u`` is evaluated at the sample
  instants ``t0 + k / rate_hz`` only and held in between, across events too (a real digital
  controller does not resample at an impact).  Integration steps never straddle a sample.
* ``ControlSchedule.continuous(dt)``: ``u`` is re-evaluated at the start of every internal
  integration step of fixed length ``dt`` and right after every event; this is a ZOH at the
  (small) step ``dt``, an O(dt) approximation of a continuous-time feedback ``u(t, x(t))``.

Controllers the engine can batch (``RunOptions.batch``, both schedules):

* :class:`CompiledController`: one CasADi Function ``(t, x) -> u`` for the whole run;
* :class:`SwitchedController`: a Python controller that picks, at its first call after a
  change of mode, a compiled law ``(s, x) -> u`` on a shifted clock ``s = t - t_origin``
  (e.g. a phase law whose clock restarts at the event that started the phase).  Between two
  events the engine integrates whole batches with that law and reports the calls it made
  (:meth:`SwitchedController.record_batch`), so the Python side keeps its logs.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass

import casadi as ca
import numpy as np

from catjump_opt.errors import ConfigError
from catjump_opt.sim.integrators import FastCall

#: A controller: ``(t [s], x (nx,), mode label) -> u (nu,)``.
Controller = Callable[[float, np.ndarray, str], np.ndarray]


@dataclass(frozen=True)
class ControlSchedule:
    """When the controller is evaluated.

    Parameters
    ----------
    kind : {"zoh", "continuous"}
    period : float
        Sample period [s] (ZOH) or internal step [s] (continuous).
    """

    kind: str = "continuous"
    period: float = 1e-3

    def __post_init__(self) -> None:
        if self.kind not in ("zoh", "continuous"):
            raise ConfigError("control.kind", f"expected 'zoh' or 'continuous', got {self.kind!r}")
        if not (isinstance(self.period, (int, float)) and math.isfinite(self.period)
                and self.period > 0):
            raise ConfigError("control.period", f"must be a finite number > 0 s, got "
                              f"{self.period!r}")

    @classmethod
    def zoh(cls, rate_hz: float) -> ControlSchedule:
        """Zero-order hold at ``rate_hz`` [Hz]."""
        if not (isinstance(rate_hz, (int, float)) and math.isfinite(rate_hz) and rate_hz > 0):
            raise ConfigError("control.rate_hz", f"must be a finite number > 0, got {rate_hz!r}")
        return cls("zoh", 1.0 / float(rate_hz))

    @classmethod
    def continuous(cls, dt: float = 1e-3) -> ControlSchedule:
        """Re-evaluation at every internal step of ``dt`` [s]."""
        return cls("continuous", float(dt))


class CompiledController:
    """A mode-independent controller given as a CasADi Function ``(t (1), x (nx)) -> u (nu)``.

    It is callable like any controller, and it lets the simulator integrate many ZOH periods
    in one CasADi call (``RunOptions.batch``): the controller, the integration step, the
    projection and the guards of ``batch`` periods are evaluated in one ``mapaccum`` loop, and
    the engine falls back to single steps around an event.

    Parameters
    ----------
    fn : casadi.Function
        ``(t, x) -> u``; only the first output is used.
    """

    def __init__(self, fn: ca.Function):
        if not isinstance(fn, ca.Function) or fn.n_in() != 2 or fn.n_out() < 1:
            raise ConfigError("controller", "CompiledController needs a casadi.Function "
                              "(t, x) -> u")
        if fn.numel_in(0) != 1:
            raise ConfigError("controller", "the first input of the Function must be t (1)")
        self.fn = fn
        self.nx = fn.numel_in(1)
        self.nu = fn.numel_out(0)
        t = ca.MX.sym("t")
        x = ca.MX.sym("x", self.nx)
        u = fn.call([t, ca.reshape(x, fn.size_in(1))])[0]
        self.dense = ca.Function(f"{fn.name()}_dense", [t, x], [ca.densify(ca.vec(u))])
        self._fast = FastCall(self.dense)
        #: the Function a batch evaluates: ``fn`` itself (one call level less per period) when
        #: its ``x`` is a column and its first output a dense column, else ``dense``
        self.batch_fn = fn if (fn.size2_in(1) == 1 and fn.size2_out(0) == 1
                               and fn.nnz_out(0) == fn.numel_out(0)) else self.dense

    def __call__(self, t: float, x: np.ndarray, mode: str) -> np.ndarray:
        return self._fast(t, x)[0]


class SwitchedController(ABC):
    """Base class: a Python controller whose law between two events is a compiled Function.

    The engine calls it like any controller, ``(t, x, mode) -> u``; the first evaluation after
    an event (and at the start) is always such a Python call, in which the controller chooses
    its law for the new mode.  Before integrating a batch the engine asks
    :meth:`compiled_law` for the law of the last call, ``(law, t_origin)``: ``law`` is a
    :class:`CompiledController` of ``(s, x) -> u`` with ``s = t - t_origin``; it must give the
    same ``u`` as a Python call would at every later instant of the same mode segment (a law
    may switch on ``s`` internally, e.g. with ``if_else``).  ``None`` disables batching for
    now (e.g. with sensor noise drawn in Python).  After a batch the engine reports the
    instants and states at which the law was evaluated (:meth:`record_batch`), in order.
    :meth:`batch_horizon` may announce the next expected event, to shorten the batches that
    would run past it.
    """

    @abstractmethod
    def __call__(self, t: float, x: np.ndarray, mode: str) -> np.ndarray:
        """The input at ``t`` in ``mode`` (a Python call; chooses the law for the segment)."""

    def compiled_law(self) -> tuple[CompiledController, float] | None:
        """The law of the last call and its clock origin [s], or ``None`` (no batching)."""
        return None

    def record_batch(self, t: np.ndarray, x: np.ndarray) -> None:
        """The law was evaluated at times ``t`` (k,) [s] on states ``x`` (k, nx), in order."""
        return None  # an optional hook: nothing to record by default

    def batch_horizon(self) -> float:
        """Time [s] of the next event the controller expects (``inf``: none).

        Only a hint for the batch length: until then batches end one step after it (the
        part of a batch past an event is discarded); once it has passed, full batches.
        """
        return math.inf


def zero_controller(nu: int) -> Controller:
    """A controller returning zeros (nu,)."""
    z = np.zeros(nu)

    def ctrl(t: float, x: np.ndarray, mode: str) -> np.ndarray:
        return z

    return ctrl
