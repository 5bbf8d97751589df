"""Scalar figures of a solved jump for the results table."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from catjump_opt.model.contact import surface_normal, surface_tangent
from catjump_opt.trajectory import Trajectory

#: Normal forces below this [N] are ignored by the friction ratio (lift-off instants, where
#: both components vanish and their ratio is noise).
MIN_NORMAL_FORCE = 1e-3
#: Columns of the toe forces in a robot segment's ``z`` (``[ddq (12), f (4)]``).
_FORCE_COLS = {"F": (12, 13), "R": (14, 15)}


def peak_torque(traj: Trajectory) -> float:
    """Largest motor torque magnitude over every row of ``traj`` [N·m]."""
    return float(max(np.max(np.abs(s.u)) for s in traj.segments))


def peak_friction_ratio(traj: Trajectory,
                        contacts: Mapping[str, tuple[str | None, str | None]]) -> float:
    """Largest ``|f . t| / (f . n)`` over the knots of the stance phases [-].

    Parameters
    ----------
    traj : Trajectory
        Robot trajectory (``catjump_opt.io`` layout: forces of the environment on the toes are
        ``z[:, 12:16] = f_F_x, f_F_y, f_R_x, f_R_y`` [N]).
    contacts : mapping phase name -> (surface of F, surface of R)
        As :func:`catjump_opt.jump.export.contacts_of`.

    Returns
    -------
    float
        ``0.0`` when no knot has a normal force above :data:`MIN_NORMAL_FORCE`.
    """
    peak = 0.0
    for seg in traj.segments:
        surf_f, surf_r = contacts.get(seg.name, (None, None))
        for toe, surface in (("F", surf_f), ("R", surf_r)):
            if not surface:
                continue
            n, t = np.array(surface_normal(surface)), np.array(surface_tangent(surface))
            cx, cy = _FORCE_COLS[toe]
            f = seg.z[seg.knot][:, [cx, cy]]
            fn, ft = f @ n, f @ t
            keep = fn > MIN_NORMAL_FORCE
            if np.any(keep):
                peak = max(peak, float(np.max(np.abs(ft[keep]) / fn[keep])))
    return peak
