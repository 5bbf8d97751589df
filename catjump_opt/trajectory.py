"""One trajectory type for optimisation and simulation alike.

A :class:`Trajectory` is a time-ordered sequence of named :class:`Segment` objects (one per
phase / contact mode).  Each segment holds rows of time, states, controls and algebraic
variables; ``knot`` marks rows where the producer enforced the dynamics (collocation points of
a transcription, integrator steps of a simulator) as opposed to interpolated rows.
Consecutive segments share their boundary time; ``sample`` lets the later segment win there
unless ``side="left"``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from catjump_opt.errors import CatjumpError, ConfigError

_TIME_TOL = 1e-9


def _names(v: Any) -> tuple[str, ...]:
    return tuple(str(s) for s in v)


@dataclass(frozen=True)
class Segment:
    """Rows of one phase.

    Attributes
    ----------
    name : str
        Phase (mode) name.
    t : ndarray, shape (N,)
        Non-decreasing times in s.
    x : ndarray, shape (N, n_x)
    u : ndarray, shape (N, n_u)
    z : ndarray, shape (N, n_z)
    knot : ndarray of bool, shape (N,)
        True where the dynamics were enforced, False for interpolated rows.
    x_names, u_names, z_names : tuple of str
    params : dict of str -> float
        Constant parameters of the phase (e.g. optimised phase parameters).
    """

    name: str
    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    z: np.ndarray
    knot: np.ndarray
    x_names: tuple[str, ...]
    u_names: tuple[str, ...] = ()
    z_names: tuple[str, ...] = ()
    params: Mapping[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        t = np.asarray(self.t, dtype=float).ravel()
        n = t.size
        if n == 0:
            raise ConfigError(f"segment[{self.name}].t", "a segment needs at least one row")
        if np.any(np.diff(t) < 0):
            raise ConfigError(f"segment[{self.name}].t", "times must be non-decreasing")
        object.__setattr__(self, "t", t)
        for k in ("x", "u", "z"):
            names = _names(getattr(self, f"{k}_names"))
            object.__setattr__(self, f"{k}_names", names)
            a = np.asarray(getattr(self, k), dtype=float)
            if a.size == 0:
                a = a.reshape(n, len(names))
            if a.ndim == 1 and len(names) == 1:
                a = a[:, None]
            if a.shape != (n, len(names)):
                raise ConfigError(f"segment[{self.name}].{k}",
                                  f"expected shape {(n, len(names))}, got {a.shape}")
            object.__setattr__(self, k, a)
        kn = np.asarray(self.knot, dtype=bool).ravel()
        if kn.size != n:
            raise ConfigError(f"segment[{self.name}].knot", f"expected {n} flags, got {kn.size}")
        object.__setattr__(self, "knot", kn)
        object.__setattr__(self, "params", {str(k): float(v) for k, v in self.params.items()})

    @property
    def t0(self) -> float:
        """Start time in s."""
        return float(self.t[0])

    @property
    def tf(self) -> float:
        """End time in s."""
        return float(self.t[-1])

    def sample(self, t: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Piecewise-linear interpolation of the rows at times ``t`` (shape (M,)).

        Returns ``x (M, n_x)``, ``u (M, n_u)``, ``z (M, n_z)``.  Times outside
        ``[t0, tf]`` (beyond a 1e-9 s tolerance) raise :class:`CatjumpError`.
        """
        tt = np.atleast_1d(np.asarray(t, dtype=float)).ravel()
        if tt.size and (tt.min() < self.t0 - _TIME_TOL or tt.max() > self.tf + _TIME_TOL):
            raise CatjumpError(f"segment {self.name!r}: time outside [{self.t0}, {self.tf}]")
        tt = np.clip(tt, self.t0, self.tf)
        # duplicate times (e.g. a jump inside a segment): interp takes the last by side
        tk = self.t
        out = []
        for a in (self.x, self.u, self.z):
            if a.shape[1] == 0:
                out.append(np.zeros((tt.size, 0)))
                continue
            out.append(np.column_stack([np.interp(tt, tk, a[:, j]) for j in range(a.shape[1])]))
        return out[0], out[1], out[2]

    def to_dict(self, lists: bool = False) -> dict[str, Any]:
        """Plain numpy arrays and lists of names (``lists=True``: nested lists, for JSON)."""
        conv = (lambda a: a.tolist()) if lists else (lambda a: a.copy())
        return {"name": self.name, "t": conv(self.t), "x": conv(self.x), "u": conv(self.u),
                "z": conv(self.z), "knot": conv(self.knot), "x_names": list(self.x_names),
                "u_names": list(self.u_names), "z_names": list(self.z_names),
                "params": dict(self.params)}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Segment:
        """Inverse of :meth:`to_dict` (lists or arrays accepted)."""
        try:
            return cls(name=str(d["name"]), t=d["t"], x=d["x"], u=d["u"], z=d["z"],
                       knot=d["knot"], x_names=d["x_names"], u_names=d["u_names"],
                       z_names=d["z_names"], params=d.get("params", {}))
        except KeyError as exc:
            raise ConfigError(f"segment.{exc.args[0]}", "missing key") from exc


@dataclass(frozen=True)
class TrajectorySample:
    """Values of a trajectory at requested times.

    Attributes
    ----------
    t : ndarray, shape (M,)
    phase : tuple of str, length M
        Segment each time was taken from.
    x, u, z : ndarray, shape (M, n)
    """

    t: np.ndarray
    phase: tuple[str, ...]
    x: np.ndarray
    u: np.ndarray
    z: np.ndarray


@dataclass(frozen=True)
class Trajectory:
    """Time-ordered named segments.

    Parameters
    ----------
    segments : sequence of Segment
        Unique names; each segment starts at or after the previous one's end.
    """

    segments: tuple[Segment, ...]

    def __post_init__(self) -> None:
        segs = tuple(self.segments)
        if not segs:
            raise ConfigError("segments", "a trajectory needs at least one segment")
        seen = set()
        for i, s in enumerate(segs):
            if not isinstance(s, Segment):
                raise ConfigError(f"segments[{i}]", f"expected a Segment, got {type(s).__name__}")
            if s.name in seen:
                raise ConfigError(f"segments[{i}].name", f"duplicate segment name {s.name!r}")
            seen.add(s.name)
            if i and s.t0 < segs[i - 1].tf - _TIME_TOL:
                raise ConfigError(f"segments[{i}].t", "segment starts before the previous ends")
        object.__setattr__(self, "segments", segs)

    @property
    def t0(self) -> float:
        """Start time in s."""
        return self.segments[0].t0

    @property
    def tf(self) -> float:
        """End time in s."""
        return self.segments[-1].tf

    @property
    def names(self) -> tuple[str, ...]:
        """Segment names in time order."""
        return tuple(s.name for s in self.segments)

    def segment(self, name: str) -> Segment:
        """The segment called ``name`` (:class:`CatjumpError` if absent)."""
        for s in self.segments:
            if s.name == name:
                return s
        raise CatjumpError(f"no segment named {name!r}; have {list(self.names)}")

    def phase_at(self, t: float, side: str = "right") -> str:
        """Name of the segment active at time ``t``.

        At a boundary time shared by two segments the later one is returned unless
        ``side="left"``; in a gap between segments, the earlier one.
        """
        if side not in ("left", "right"):
            raise ConfigError("side", f"expected 'left' or 'right', got {side!r}")
        t = float(t)
        if t < self.t0 - _TIME_TOL or t > self.tf + _TIME_TOL:
            raise CatjumpError(f"time {t} outside [{self.t0}, {self.tf}]")
        segs = self.segments
        if side == "right":
            for s in reversed(segs):
                if t >= s.t0 - _TIME_TOL:
                    return s.name
            return segs[0].name
        for s in segs:
            if t <= s.tf + _TIME_TOL:
                return s.name
        return segs[-1].name

    def sample(self, t: Any, side: str = "right") -> TrajectorySample:
        """Linear interpolation within the active segment at each time of ``t`` (shape (M,)).

        All sampled segments must have the same variable names (otherwise sample each
        segment separately with :meth:`Segment.sample`).
        """
        tt = np.atleast_1d(np.asarray(t, dtype=float)).ravel()
        names = [self.phase_at(ti, side) for ti in tt]
        used = [self.segment(n) for n in dict.fromkeys(names)]
        ref = used[0] if used else self.segments[0]
        for s in used[1:]:
            if (s.x_names, s.u_names, s.z_names) != (ref.x_names, ref.u_names, ref.z_names):
                raise CatjumpError(f"segments {ref.name!r} and {s.name!r} have different "
                                   "variables; sample them separately")
        x = np.zeros((tt.size, len(ref.x_names)))
        u = np.zeros((tt.size, len(ref.u_names)))
        z = np.zeros((tt.size, len(ref.z_names)))
        for s in used:
            idx = np.array([i for i, n in enumerate(names) if n == s.name])
            xs, us, zs = s.sample(tt[idx])
            x[idx], u[idx], z[idx] = xs, us, zs
        return TrajectorySample(t=tt, phase=tuple(names), x=x, u=u, z=z)

    def to_dict(self, lists: bool = False) -> dict[str, Any]:
        """``{"segments": [segment dicts]}``; ``lists=True`` gives JSON-ready nested lists."""
        return {"segments": [s.to_dict(lists) for s in self.segments]}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Trajectory:
        """Inverse of :meth:`to_dict`."""
        if "segments" not in d:
            raise ConfigError("segments", "missing key")
        return cls(tuple(Segment.from_dict(s) for s in d["segments"]))

    @staticmethod
    def concat(parts: Sequence[Trajectory]) -> Trajectory:
        """Join trajectories whose segments follow each other in time."""
        return Trajectory(tuple(s for p in parts for s in p.segments))
