"""The hybrid-system contract: modes, guards, resets.

A hybrid system is a finite set of named modes.  In mode ``m`` the state ``x`` (nx,) obeys
``dx/dt = f_m(x, u)`` with an input ``u`` (nu,) held constant over each integration step.
Each mode carries guard functions ``g_k(x, u)`` (scalars); an event fires when ``g_k``
crosses zero in the guard's direction (as in :func:`scipy.integrate.solve_ivp`):

* ``direction = -1``: a positive -> non-positive crossing (e.g. a toe gap closing, a normal
  force reaching zero);
* ``direction = +1``: a negative -> non-negative crossing;
* ``direction = 0``: either.

At an event the engine applies the guard's reset map ``x+ = Delta(x-, u)`` (an impact, or the
identity), and continues in ``next_mode`` (or the mode the reset names).  A terminal guard
stops the simulation at its (located) crossing.

No module-level state; all objects are immutable.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from catjump_opt.errors import ConfigError

#: A guard value: CasADi Function ``(x, u) -> scalar`` or a Python callable with that signature.
GuardFn = ca.Function | Callable[[np.ndarray, np.ndarray], float]


@dataclass(frozen=True)
class Reset:
    """Outcome of a reset map.

    Attributes
    ----------
    x : ndarray, shape (nx,)
        Post-event state.
    impulse : ndarray or None
        Impulses exchanged at the event [N·s] (any shape the system defines), ``None`` if the
        event is not an impact.
    mode : str or None
        Mode to continue in; ``None`` means the guard's ``next_mode``.
    """

    x: np.ndarray
    impulse: np.ndarray | None = None
    mode: str | None = None


#: A reset map: ``(x_minus (nx,), u (nu,)) -> Reset``.
ResetFn = Callable[[np.ndarray, np.ndarray], Reset]


@dataclass(frozen=True)
class Guard:
    """A guard surface ``g(x, u) = 0`` that triggers an event.

    Parameters
    ----------
    name : str
        Label recorded in the event list (e.g. ``"touchdown:F:floor"``).
    fn : casadi.Function or callable
        ``(x (nx,), u (nu,)) -> float``.
    direction : {-1, 0, +1}
        Crossing direction that fires (see module docstring).
    next_mode : str or None
        Mode after the event; ``None`` keeps the current mode.
    reset : callable or None
        ``(x_minus, u) -> Reset``; ``None`` is the identity (no impulse).
    terminal : bool
        Stop the simulation at this event.
    kind : str
        Free label of the event family (``"touchdown"``, ``"liftoff"``, ``"stop"``...).
    fire_on_entry : bool
        Fire at once when the run starts, or a mode is entered, with this guard already past
        zero in its direction (by more than ``RunOptions.guard_zero_tol``), instead of waiting
        for a crossing; e.g. a contact that would have to pull is released immediately.
    resample : bool
        ``True`` (default): the controller is re-evaluated right after the event (continuous
        schedule; a ``SwitchedController`` re-picks its law), as after every event.  ``False``
        (identity resets such as the robot's stick/slip transitions): if the mode label the
        controller sees (``Mode.control_label``) is unchanged, the input is kept until the next
        regular evaluation, so the reset's choice of mode (made with that input) stays
        consistent; re-evaluating a noisy or feedback controller right after each stick/slip
        switch made the contact chatter (and, at a feedback-held cone boundary, accumulate
        events).
    """

    name: str
    fn: Any
    direction: int = -1
    next_mode: str | None = None
    reset: ResetFn | None = None
    terminal: bool = False
    kind: str = "event"
    fire_on_entry: bool = False
    resample: bool = True

    def __post_init__(self) -> None:
        if self.direction not in (-1, 0, 1):
            raise ConfigError(f"guard[{self.name}].direction",
                              f"must be -1, 0 or +1, got {self.direction!r}")
        if not (isinstance(self.fn, ca.Function) or callable(self.fn)):
            raise ConfigError(f"guard[{self.name}].fn", "must be a casadi.Function or callable")


@dataclass(frozen=True)
class Mode:
    """One continuous mode.

    Parameters
    ----------
    name : str
        Mode label, recorded for every sample.
    dynamics : casadi.Function
        ``(x (nx,), u (nu,)) -> dx/dt (nx,)``; SX or MX, may contain linear solves
        (implicit constrained dynamics are solved inside the Function).
    guards : tuple of Guard
        Events watched while in this mode.
    project : casadi.Function, callable or None
        ``x (nx,) -> x (nx,)`` applied after every accepted step and every reset (e.g. onto a
        constraint manifold); ``None`` for none.  A CasADi Function is fused into the step
        Function (no extra call per step) and guards are evaluated on the projected state.
    stiff : casadi.Function or None
        The linear solve of the Rosenbrock-W scheme (``IntegratorOptions(method="rosw")``):
        ``(x0 (nx,), hg, r (nx,), s (nx,)) -> (I - hg T)^-1 (r + T s)`` with ``T`` an
        approximation of the stiff part of the Jacobian ``df/dx`` at ``x0`` (e.g. the joint
        friction, :func:`catjump_opt.sim.fast_dynamics.friction_solve_sx`).  ``None``: ``T = 0``
        (the scheme is then an explicit third-order Runge-Kutta method).  Other schemes ignore it.
    control_label : str or None
        The mode label the controller is called with (``None``: ``name``), e.g. the robot's
        sliding modes show their contact set (``'R:wall~up'`` -> ``'R:wall'``), so a tracker
        that switches phases on contact changes is not disturbed by stick/slide switches.
        Results, events and stop conditions keep ``name``.
    """

    name: str
    dynamics: ca.Function
    guards: tuple[Guard, ...] = ()
    project: Any = None
    stiff: Any = None
    control_label: str | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.dynamics, ca.Function):
            raise ConfigError(f"mode[{self.name}].dynamics", "must be a casadi.Function (x, u)")
        if self.dynamics.n_in() != 2 or self.dynamics.n_out() < 1:
            raise ConfigError(
                f"mode[{self.name}].dynamics",
                f"expected inputs (x, u) and output xdot, got {self.dynamics.n_in()} inputs",
            )
        object.__setattr__(self, "guards", tuple(self.guards))
        if self.stiff is not None and (not isinstance(self.stiff, ca.Function)
                                       or self.stiff.n_in() != 4):
            raise ConfigError(f"mode[{self.name}].stiff",
                              "must be a casadi.Function (x0, hg, r, s) -> k")


@dataclass(frozen=True)
class HybridSystem:
    """A set of modes sharing one state and input space.

    Parameters
    ----------
    modes : tuple of Mode
        The modes built up front; names must be unique and every ``next_mode`` must exist
        (among these or the lazy ones).
    nx, nu : int
        State and input dimensions (checked against each mode's dynamics).
    lazy : Mapping
        ``name -> builder () -> Mode`` of modes built on first use (:meth:`mode`), e.g. the
        rarely visited sliding-contact modes of the robot; each is built once per system and
        checked like the others.
    """

    modes: tuple[Mode, ...]
    nx: int
    nu: int
    lazy: Mapping[str, Callable[[], Mode]] = field(default_factory=dict, repr=False)
    _by_name: Mapping[str, Mode] = field(init=False, repr=False, compare=False)
    _built: dict[str, Mode] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        modes = tuple(self.modes)
        object.__setattr__(self, "modes", modes)
        by_name: dict[str, Mode] = {}
        for m in modes:
            if m.name in by_name or m.name in self.lazy:
                raise ConfigError(f"modes[{m.name}]", "duplicate mode name")
            by_name[m.name] = m
            self._check_sizes(m)
        object.__setattr__(self, "_by_name", by_name)
        object.__setattr__(self, "_built", {})
        for m in modes:
            self._check_next_modes(m)

    def _check_sizes(self, m: Mode) -> None:
        f = m.dynamics
        if f.size1_in(0) * f.size2_in(0) != self.nx or f.nnz_out(0) > self.nx or (
            f.size1_out(0) * f.size2_out(0) != self.nx
        ):
            raise ConfigError(f"mode[{m.name}].dynamics",
                              f"x and xdot must have {self.nx} elements")
        if f.size1_in(1) * f.size2_in(1) != self.nu:
            raise ConfigError(f"mode[{m.name}].dynamics", f"u must have {self.nu} elements")

    def _check_next_modes(self, m: Mode) -> None:
        for g in m.guards:
            if g.next_mode is not None and g.next_mode not in self._by_name \
                    and g.next_mode not in self.lazy:
                raise ConfigError(f"mode[{m.name}].guard[{g.name}].next_mode",
                                  f"unknown mode {g.next_mode!r}; known: "
                                  f"{sorted(self._by_name)} (and {len(self.lazy)} lazy modes)")

    def mode(self, name: str) -> Mode:
        """The mode called ``name`` (a lazy one is built on first use); :class:`ConfigError` if
        unknown."""
        m = self._by_name.get(name) or self._built.get(name)
        if m is not None:
            return m
        if name not in self.lazy:
            raise ConfigError("mode", f"unknown mode {name!r}; known: {sorted(self._by_name)}"
                              f" (and {len(self.lazy)} lazy modes)")
        m = self.lazy[name]()
        if m.name != name:
            raise ConfigError(f"lazy[{name}]", f"builder returned mode {m.name!r}")
        self._check_sizes(m)
        self._check_next_modes(m)
        self._built[name] = m
        return m

    @property
    def mode_names(self) -> tuple[str, ...]:
        """Names of the modes built up front, then of the lazy ones."""
        return tuple(m.name for m in self.modes) + tuple(self.lazy)
