"""The reference motion of a solved run, phase by phase, in each phase's own view coordinates.

A run folder (``catjump solve``) holds ``trajectory.csv`` (redundant coordinates, the
``catjump_opt.io`` contract) and ``solution.json`` (config, phases, anchors, limits).  The
tracking controllers work per phase in the coordinates the optimiser used
(:mod:`catjump_opt.model.coordinates`): a stance on toe ``c`` in ``pinned_c`` (7 coordinates,
toe anchor ``p = (X, Y)``), a flight in ``minimal`` (9).  In those coordinates a single-toe
stance or a flight has no constraint left.

Each :class:`PhaseReference` is resampled on a uniform grid of ``dt`` [s] (the controller
period) measured from the start of the phase: positions by cubic Hermite interpolation of the
CSV rows (with their velocities), velocities and torques linearly.  The phase is indexed by the
time since the simulator *detected* the phase's mode, not by the clock.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np
from scipy.interpolate import CubicHermiteSpline

from catjump_opt.config import parse_config
from catjump_opt.errors import CatjumpError, ConfigError
from catjump_opt.io import read_json, read_trajectory_csv
from catjump_opt.model.contact import ContactMode
from catjump_opt.model.coordinates import CoordinateView, build_view, redundant_to_minimal
from catjump_opt.model.robot import CHAIN_OFFSET, Q_NAMES, TAU_NAMES
from catjump_opt.params import Environment, RobotParams
from catjump_opt.sim.integrators import FastCall

DQ_NAMES = tuple(f"d_{n}" for n in Q_NAMES)


def view_indices(view_name: str) -> tuple[np.ndarray, np.ndarray] | None:
    """Indices in redundant ``q`` of a pinned view's coordinates and of its anchor.

    ``pinned_c``: ``q_p = q[[c th1..th4, other th2..th4]]``, anchor ``q[[x_c, y_c]]``.
    ``None`` for ``minimal`` (a nonlinear map).
    """
    if view_name == "minimal":
        return None
    chain = view_name[-1]
    other = "R" if chain == "F" else "F"
    oc, oo = CHAIN_OFFSET[chain], CHAIN_OFFSET[other]
    return (np.r_[oc + 2: oc + 6, oo + 3: oo + 6], np.r_[oc: oc + 2])


@dataclass(frozen=True)
class ViewMap:
    """Numeric map from the redundant state ``(q, dq)`` (12 + 12) to a view state.

    Attributes
    ----------
    view : CoordinateView
    """

    view: CoordinateView
    _minimal: FastCall | None

    @classmethod
    def build(cls, view: CoordinateView) -> ViewMap:
        if view.pinned is not None:
            return cls(view, None)
        q = ca.SX.sym("q", 12)
        dq = ca.SX.sym("dq", 12)
        qm = redundant_to_minimal(q, view.params)
        dqm = ca.jtimes(qm, q, dq)
        return cls(view, FastCall(ca.Function("to_minimal", [q, dq], [ca.vertcat(qm, dqm)])))

    def __call__(self, q: np.ndarray, dq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(x_v (2n,), p (n_params,))``: the view state and the pinned toe's anchor [m]."""
        if self._minimal is not None:
            return self._minimal(q, dq)[0], np.zeros(0)
        iq, ip = view_indices(self.view.name)
        return np.concatenate([q[iq], dq[iq]]), q[ip].copy()

    def to_redundant(self, xv: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Redundant ``(q, dq)`` of a view state (exact body constraint)."""
        n = self.view.n
        return self.view.state_to_redundant(xv[:n], xv[n:], p=p)


@dataclass(frozen=True)
class PhaseReference:
    """One phase of the reference on the controller grid.

    Attributes
    ----------
    name : str
        Phase name.
    view : CoordinateView
        Coordinates of the phase (``pinned_R``, ``pinned_F`` or ``minimal``).
    mode : ContactMode
        Contact mode of the phase (its ``label`` is what the simulator reports).
    anchor : ndarray, shape (2,) or (0,)
        Reference toe anchor of a stance [m].
    t_start, duration : float
        Reference start time and length of the phase [s].
    dt : float
        Grid step [s].
    x : ndarray, shape (N, 2n)
        Reference view state ``[q_v, dq_v]`` at ``s_k = k dt`` (last row at ``duration``).
    u : ndarray, shape (N, 6)
        Reference torques [N·m].
    s : ndarray, shape (N,)
        Grid times from the start of the phase [s].
    """

    name: str
    view: CoordinateView
    mode: ContactMode
    anchor: np.ndarray
    t_start: float
    duration: float
    dt: float
    s: np.ndarray
    x: np.ndarray
    u: np.ndarray

    @property
    def label(self) -> str:
        return self.mode.label

    @property
    def n(self) -> int:
        return self.view.n

    @property
    def n_grid(self) -> int:
        return self.s.size

    @property
    def is_flight(self) -> bool:
        return self.view.pinned is None

    def at(self, s: float) -> tuple[int, np.ndarray, np.ndarray]:
        """``(k, x_ref, u_ref)`` at phase time ``s`` [s]: linear between grid points, clamped."""
        k = self.index(s)
        if k + 1 < self.n_grid:
            w = min(max((s - self.s[k]) / (self.s[k + 1] - self.s[k]), 0.0), 1.0)
            return (k, (1 - w) * self.x[k] + w * self.x[k + 1],
                    (1 - w) * self.u[k] + w * self.u[k + 1])
        return k, self.x[k], self.u[k]

    def index(self, s: float) -> int:
        """Grid index of the sample at or just before ``s`` (clamped to the grid)."""
        return int(min(max(math.floor(s / self.dt + 1e-9), 0), self.n_grid - 1))


@dataclass(frozen=True)
class Reference:
    """A solved jump as a sequence of phase references.

    Attributes
    ----------
    phases : tuple of PhaseReference
    params : RobotParams
        Nominal robot of the run.
    env : Environment
    tau_max : float
        Torque limit [N·m] (symmetric).
    q0 : ndarray (12,)
        Initial posture (redundant coordinates, at rest).
    maps : dict view name -> ViewMap
    run_dir : str
    x_init : ndarray (24,)
        Initial simulator state ``[q; dq]``: the first phase's first reference state (``[q0; 0]``
        for a jump from rest).
    """

    phases: tuple[PhaseReference, ...]
    params: RobotParams
    env: Environment
    tau_max: float
    q0: np.ndarray
    maps: dict
    run_dir: str
    x_init: np.ndarray

    @property
    def t_end(self) -> float:
        last = self.phases[-1]
        return last.t_start + last.duration

    @property
    def x0(self) -> np.ndarray:
        """Initial simulator state (24,)."""
        return self.x_init.copy()

    def phase_index(self, name: str) -> int:
        for i, p in enumerate(self.phases):
            if p.name == name:
                return i
        raise KeyError(name)

    def with_feedforward(self, u_ff: dict[str, np.ndarray]) -> Reference:
        """A copy whose phase torques are replaced by ``u_ff[name]`` (N, 6) where given."""
        phases = []
        for p in self.phases:
            u = u_ff.get(p.name)
            if u is not None:
                u = np.asarray(u, dtype=float)
                if u.shape != p.u.shape:
                    raise ConfigError(f"feedforward.{p.name}",
                                      f"expected shape {p.u.shape}, got {u.shape}")
                p = PhaseReference(p.name, p.view, p.mode, p.anchor, p.t_start, p.duration,
                                   p.dt, p.s, p.x, u)
            phases.append(p)
        return Reference(tuple(phases), self.params, self.env, self.tau_max, self.q0,
                         self.maps, self.run_dir, self.x_init)


def _mode_of(contact: str) -> ContactMode:
    if contact == "flight":
        return ContactMode()
    kw = {}
    for part in contact.split("+"):
        chain, surface = part.split(":")
        kw[chain] = surface
    return ContactMode(**kw)


def load_reference(run_dir: str | Path, dt: float = 1e-3,
                   start_phase: str | None = None) -> Reference:
    """Read a run folder and resample each phase on a grid of ``dt`` [s].

    ``start_phase``: follow the jump from the start of that phase on (earlier phases are
    dropped, the initial state is that phase's first reference state, times are shifted so the
    first kept phase starts at ``t = 0``).

    Raises
    ------
    CatjumpError
        Missing or inconsistent files (a phase with two contacts, a CSV phase not in the JSON).
    """
    if not (isinstance(dt, (int, float)) and math.isfinite(dt) and 0 < dt <= 0.05):
        raise ConfigError("dt", f"must be a number in (0, 0.05] s, got {dt!r}")
    run_dir = Path(run_dir)
    sol = read_json(run_dir / "solution.json")
    table = read_trajectory_csv(run_dir / "trajectory.csv")
    try:
        cfg = parse_config(sol["config"])
        phase_info = {p["name"]: p for p in sol["phases"]}
        q0 = np.asarray(sol["initial_posture"]["q"], dtype=float)
        tau_max = float(sol["limits"]["tau_max"])
    except (KeyError, TypeError) as e:
        raise CatjumpError(f"{run_dir}/solution.json: missing entry {e}") from None
    views = {name: build_view(name, cfg.robot) for name in ("minimal", "pinned_F", "pinned_R")}
    maps = {name: ViewMap.build(v) for name, v in views.items()}
    Q = table.matrix(Q_NAMES)
    DQ = table.matrix(DQ_NAMES)
    U = table.matrix(TAU_NAMES)
    t_all = table["t"]
    phase_col = np.array(table.phase)
    phases = []
    all_names = list(table.phases())
    if start_phase is not None and start_phase not in all_names:
        raise ConfigError("start_phase", f"unknown phase {start_phase!r}; phases: {all_names}")
    first_kept = all_names.index(start_phase) if start_phase is not None else 0
    for name in all_names[first_kept:]:  # earlier phases are not followed: not even read
        if name not in phase_info:
            raise CatjumpError(f"{run_dir}: phase {name!r} of trajectory.csv not in solution.json")
        info = phase_info[name]
        mode = _mode_of(info["contact"])
        if len(mode.contacts) > 1:
            later = all_names[all_names.index(name) + 1:]
            hint = f"; follow from a later phase: --start-phase {later[0]}" if later else ""
            raise CatjumpError(f"{run_dir}: phase {name!r} has two contacts; tracking supports "
                               f"single-toe stances and flights{hint}")
        view_name = "minimal" if not mode.contacts else f"pinned_{mode.contacts[0][0]}"
        vmap = maps[view_name]
        idx = np.nonzero(phase_col == name)[0]
        t = t_all[idx]
        keep = np.r_[True, np.diff(t) > 1e-12]
        idx, t = idx[keep], t[keep]
        X = np.array([vmap(Q[i], DQ[i])[0] for i in idx])
        n = vmap.view.n
        t0 = float(info["t_start"])
        dur = float(info["t_end"]) - t0
        N = int(math.floor(dur / dt + 1e-9)) + 1
        s = np.arange(N) * dt
        if s[-1] < dur - 1e-9:
            s = np.r_[s, dur]
        tt = np.clip(t0 + s, t[0], t[-1])
        if t.size >= 2:
            spline = CubicHermiteSpline(t, X[:, :n], X[:, n:], axis=0)
            xq = spline(tt)
            xd = np.column_stack([np.interp(tt, t, X[:, n + j]) for j in range(n)])
            uu = np.column_stack([np.interp(tt, t, U[idx, j]) for j in range(6)])
        else:
            xq, xd, uu = (np.repeat(a[None, :], s.size, 0) for a in (X[0, :n], X[0, n:], U[idx[0]]))
        anchor = (np.asarray(info["anchor"], dtype=float) if info.get("anchor") is not None
                  else np.zeros(0))
        phases.append(PhaseReference(name, vmap.view, mode, anchor, t0, dur, float(dt), s,
                                     np.hstack([xq, xd]), uu))
    if not phases:
        raise CatjumpError(f"{run_dir}/trajectory.csv: no rows")
    first = phases[0]
    q, dq = maps[first.view.name].to_redundant(first.x[0], first.anchor)
    x_init = np.concatenate([q, dq])
    if start_phase is not None:
        t_shift = first.t_start
        phases = [PhaseReference(p.name, p.view, p.mode, p.anchor, p.t_start - t_shift,
                                 p.duration, p.dt, p.s, p.x, p.u) for p in phases]
    return Reference(tuple(phases), cfg.robot, cfg.env, tau_max, q0, maps, str(run_dir),
                     x_init)
