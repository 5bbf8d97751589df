"""Files users read and reload: ``trajectory.csv`` (the contract) and JSON sidecars.

``trajectory.csv`` columns, in order (SI units, angles in rad)::

    t            time [s]
    phase        phase name
    phase_index  0-based index of the phase
    knot         1 where the producer enforced the dynamics, 0 on interpolated rows
    x_F, y_F, th_F1..th_F4, x_R, y_R, th_R1..th_R4    coordinates [m, rad] (paper eq. 1-3)
    d_<coord>    velocities [m/s, rad/s]
    dd_<coord>   accelerations [m/s², rad/s²]
    tau_F2, tau_F3, tau_F4, tau_R2, tau_R3, tau_R4    motor torques [N·m]
    f_F_x, f_F_y, f_R_x, f_R_y    force of the environment on each toe, world axes [N]
    contact_F, contact_R          'floor', 'wall', 'roof' or empty

At an impact the same ``t`` appears twice: the last row of the phase before (pre-impact
velocity) and the first row of the phase after (post-impact velocity).

A robot trajectory in memory is a :class:`~catjump_opt.trajectory.Trajectory` whose segments
have ``x = [q (12), dq (12)]``, ``u = tau (6)``, ``z = [ddq (12), f (4)]``; the contact of each
segment is passed alongside (``contacts``: phase name -> (surface of F, surface of R)).
"""

from __future__ import annotations

import csv
import json
import math
import os
import tempfile
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from catjump_opt.errors import CatjumpError
from catjump_opt.model.robot import Q_NAMES, TAU_NAMES
from catjump_opt.trajectory import Segment, Trajectory

FORCE_NAMES = ("f_F_x", "f_F_y", "f_R_x", "f_R_y")
X_NAMES = Q_NAMES + tuple(f"d_{n}" for n in Q_NAMES)
Z_NAMES = tuple(f"dd_{n}" for n in Q_NAMES) + FORCE_NAMES
CSV_COLUMNS = (
    ("t", "phase", "phase_index", "knot")
    + X_NAMES
    + tuple(f"dd_{n}" for n in Q_NAMES)
    + TAU_NAMES
    + FORCE_NAMES
    + ("contact_F", "contact_R")
)
NUMERIC_COLUMNS = tuple(c for c in CSV_COLUMNS if c not in ("phase", "contact_F", "contact_R"))


def robot_segment(name: str, t, q, dq, ddq, tau, forces, knot, params=None) -> Segment:
    """A robot :class:`Segment` from arrays (N,), (N,12)x3, (N,6), (N,4), (N,)."""
    return Segment(
        name=name,
        t=np.asarray(t, dtype=float),
        x=np.hstack([np.asarray(q), np.asarray(dq)]),
        u=np.asarray(tau, dtype=float).reshape(-1, 6),
        z=np.hstack([np.asarray(ddq), np.asarray(forces).reshape(-1, 4)]),
        knot=np.asarray(knot, dtype=bool),
        x_names=X_NAMES,
        u_names=TAU_NAMES,
        z_names=Z_NAMES,
        params=dict(params or {}),
    )


def atomic_write(path: Path, write) -> None:
    """Write a file through ``write(fh)`` into a temporary file renamed into place."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", text=True)
    try:
        with os.fdopen(fd, "w", newline="") as fh:
            write(fh)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def write_trajectory_csv(path: str | Path, traj: Trajectory,
                         contacts: Mapping[str, tuple[str | None, str | None]]) -> None:
    """Write a robot trajectory in the ``trajectory.csv`` contract (atomically)."""

    def write(fh):
        w = csv.writer(fh)
        w.writerow(CSV_COLUMNS)
        for k, seg in enumerate(traj.segments):
            cF, cR = contacts.get(seg.name, (None, None))
            for i in range(seg.t.size):
                row = [repr(float(seg.t[i])), seg.name, k, int(seg.knot[i])]
                row += [repr(float(v)) for v in seg.x[i]]
                row += [repr(float(v)) for v in seg.z[i, :12]]
                row += [repr(float(v)) for v in seg.u[i]]
                row += [repr(float(v)) for v in seg.z[i, 12:16]]
                row += [cF or "", cR or ""]
                w.writerow(row)

    atomic_write(Path(path), write)


@dataclass(frozen=True)
class TrajectoryTable:
    """A ``trajectory.csv`` read back: numeric columns as arrays plus the string columns."""

    columns: Mapping[str, np.ndarray]
    phase: tuple[str, ...]
    contact_F: tuple[str, ...]
    contact_R: tuple[str, ...]

    def __getitem__(self, key: str) -> np.ndarray:
        return self.columns[key]

    @property
    def n_rows(self) -> int:
        return len(self.phase)

    def matrix(self, names) -> np.ndarray:
        """Columns ``names`` stacked as an (N, len(names)) array."""
        return np.column_stack([self.columns[n] for n in names])

    def phases(self) -> list[str]:
        """Phase names in order of first appearance."""
        seen: list[str] = []
        for p in self.phase:
            if p not in seen:
                seen.append(p)
        return seen

    def to_trajectory(self) -> tuple[Trajectory, dict[str, tuple[str | None, str | None]]]:
        """The in-memory :class:`Trajectory` and the contacts of each phase."""
        segs, contacts = [], {}
        phase = np.array(self.phase)
        for name in self.phases():
            idx = np.nonzero(phase == name)[0]
            segs.append(robot_segment(
                name, self["t"][idx], self.matrix(Q_NAMES)[idx],
                self.matrix(tuple(f"d_{n}" for n in Q_NAMES))[idx],
                self.matrix(tuple(f"dd_{n}" for n in Q_NAMES))[idx],
                self.matrix(TAU_NAMES)[idx], self.matrix(FORCE_NAMES)[idx],
                self["knot"][idx] > 0.5))
            contacts[name] = (self.contact_F[idx[0]] or None, self.contact_R[idx[0]] or None)
        return Trajectory(tuple(segs)), contacts


def read_trajectory_csv(path: str | Path) -> TrajectoryTable:
    """Read a ``trajectory.csv``; missing columns or non-numeric values raise clearly."""
    path = Path(path)
    try:
        fh = path.open(newline="")
    except OSError as e:
        raise CatjumpError(f"{path}: cannot read: {e.strerror}") from None
    with fh:
        reader = csv.reader(fh)
        try:
            header = next(reader)
        except StopIteration:
            raise CatjumpError(f"{path}: empty file") from None
        missing = [c for c in CSV_COLUMNS if c not in header]
        if missing:
            raise CatjumpError(f"{path}: missing columns {missing[:5]}")
        idx = {c: header.index(c) for c in header}
        rows = list(reader)
    cols: dict[str, np.ndarray] = {}
    for c in NUMERIC_COLUMNS:
        j = idx[c]
        try:
            cols[c] = np.array([float(r[j]) for r in rows])
        except (ValueError, IndexError) as e:
            raise CatjumpError(f"{path}: column {c!r}: {e}") from None
    return TrajectoryTable(
        columns=cols,
        phase=tuple(r[idx["phase"]] for r in rows),
        contact_F=tuple(r[idx["contact_F"]] for r in rows),
        contact_R=tuple(r[idx["contact_R"]] for r in rows),
    )


def to_jsonable(v: Any) -> Any:
    """Plain JSON data from numpy values; NaN becomes null, infinities the strings ±inf."""
    if isinstance(v, Mapping):
        return {str(k): to_jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [to_jsonable(x) for x in v]
    if isinstance(v, np.ndarray):
        return to_jsonable(v.tolist())
    if isinstance(v, (np.floating, float)):
        f = float(v)
        return f if math.isfinite(f) else (None if math.isnan(f) else ("inf" if f > 0 else "-inf"))
    if isinstance(v, (np.integer,)):
        return int(v)
    if isinstance(v, (np.bool_,)):
        return bool(v)
    return v


def write_json(path: str | Path, data: Mapping[str, Any], sort_keys: bool = False) -> None:
    """Write JSON atomically (non-finite floats become null / "inf")."""
    atomic_write(Path(path), lambda fh: fh.write(
        json.dumps(to_jsonable(data), indent=2, sort_keys=sort_keys) + "\n"))


def read_json(path: str | Path) -> dict[str, Any]:
    path = Path(path)
    try:
        return json.loads(path.read_text())
    except OSError as e:
        raise CatjumpError(f"{path}: cannot read: {e.strerror}") from None
    except json.JSONDecodeError as e:
        raise CatjumpError(f"{path}: not valid JSON: {e}") from None
