"""Files of a tracking run: ``simulation.csv`` (the trajectory.csv contract) and JSON.

``simulation.csv`` has the columns of ``trajectory.csv`` (:mod:`catjump_opt.io`); its
segments are the simulator's contiguous mode runs, named by the mode label (``flight``,
``R:floor``, ...; a label seen again gets ``#2``, ``#3``), every row has ``knot = 0``.
Accelerations and toe forces are those of the simulated plant (its own constrained dynamics
with the applied torque, disturbance included; a sliding toe's force lies on its friction cone,
``|f_t| = mu f_n``, as the Coulomb plant of ``RunSettings.sliding`` has it).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from catjump_opt.io import robot_segment, write_trajectory_csv
from catjump_opt.sim.result import SimResult
from catjump_opt.sim.robot import RobotHybrid
from catjump_opt.trajectory import Trajectory


def simulation_trajectory(result: SimResult, hybrid: RobotHybrid
                          ) -> tuple[Trajectory, dict[str, tuple[str | None, str | None]]]:
    """The simulation as a redundant-coordinate :class:`Trajectory` plus contacts per segment."""
    labels = list(result.mode)
    starts = [0] + [i for i in range(1, len(labels)) if labels[i] != labels[i - 1]]
    ends = starts[1:] + [len(labels)]
    seen: dict[str, int] = {}
    segs, contacts = [], {}
    for a, b in zip(starts, ends, strict=True):
        label = labels[a]
        seen[label] = seen.get(label, 0) + 1
        name = label if seen[label] == 1 else f"{label}#{seen[label]}"
        cm = hybrid.contact_mode(label)
        X = result.x[a:b]
        U = result.u[a:b]
        n = b - a
        DDQ = np.zeros((n, 12))
        F = np.zeros((n, 4))
        for i in range(n):
            # the plant's dynamics of this mode, sliding toes included (label with slide tags)
            DDQ[i], lam_v = hybrid.forward_dynamics(X[i], U[i], label)
            for j, (chain, _) in enumerate(cm.contacts):
                o = 0 if chain == "F" else 2
                F[i, o: o + 2] = -lam_v[2 * j: 2 * j + 2]  # world force on the toe
        segs.append(robot_segment(name, result.t[a:b], X[:, :12], X[:, 12:], DDQ, U, F,
                                  np.zeros(n, dtype=bool)))
        contacts[name] = (cm.F, cm.R)
    return Trajectory(tuple(segs)), contacts


def write_simulation_csv(path: str | Path, result: SimResult, hybrid: RobotHybrid) -> Path:
    """Write ``simulation.csv`` (atomically) and return its path."""
    traj, contacts = simulation_trajectory(result, hybrid)
    path = Path(path)
    write_trajectory_csv(path, traj, contacts)
    return path
