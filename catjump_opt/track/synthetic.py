"""A small, dynamically consistent run folder: the last flight and the roof landing.

The state right after the wall kick of the paper's jump (rounded from a solved run) is flown
forward in the nominal hybrid simulator under a smooth torque profile until the fore toe lands
on the roof, then held for ``land_duration``.  The result is written as a run folder
(``trajectory.csv`` + ``solution.json``) that :func:`~catjump_opt.track.reference.load_reference`
reads like a solver's.  Because the reference *is* a simulation of the nominal plant, open-loop
replay must reproduce it (a check of the whole tracking pipeline), and perturbed plants show
what feedback and learning add.  Used by the tests and the documentation.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np

from catjump_opt.errors import CatjumpError
from catjump_opt.io import write_json
from catjump_opt.model.coordinates import build_view
from catjump_opt.params import Environment, RobotParams
from catjump_opt.sim import ControlSchedule, RunOptions, Simulator
from catjump_opt.sim.robot import build_robot_hybrid
from catjump_opt.track.results import write_simulation_csv
from catjump_opt.track.runner import RunSettings

#: Minimal-coordinate state ``[x_b, y_b, th_b, joints(6); velocities(9)]`` after the kick.
AFTER_KICK = np.array([
    -0.218, 0.312, 1.289, -0.979, 1.48, -2.185, 0.16, -2.504, 2.934,
    0.133, -0.412, 3.921, 1.014, -0.338, 0.763, 5.402, 3.452, 1.75,
])
#: Torques [N·m] at t = 0 and at the end (linear in between).
TORQUE_START = np.array([0.44, 0.21, 0.60, 0.13, 0.17, 0.15])
TORQUE_END = np.array([0.0, -0.05, -0.05, 0.13, 0.20, 0.13])

_CONFIG = {
    "problem": {"name": "synthetic_landing", "objective": "effort"},
    "limits": {"tau_max": 10.0},
    "phases": [
        {"name": "push", "contact": "R:floor", "duration": {"min": 0.05, "max": 0.6}},
        {"name": "flight", "contact": "flight", "duration": {"min": 0.01, "max": 0.6}},
        {"name": "land", "contact": "F:roof", "duration": {"min": 0.01, "max": 0.2}},
    ],
}


def write_synthetic_run(out: str | Path, land_duration: float = 0.04,
                        params: RobotParams | None = None) -> Path:
    """Write the run folder ``out`` (phases ``flight`` then ``land`` on ``F:roof``).

    Raises
    ------
    CatjumpError
        If the simulated motion does not land on the roof with the fore toe alone.
    """
    params = params or RobotParams()
    env = Environment()
    minimal = build_view("minimal", params)
    hy = build_robot_hybrid(params, env)
    q, dq = minimal.state_to_redundant(AFTER_KICK[:9], AFTER_KICK[9:])
    x0 = np.concatenate([q, dq])
    t_total = 0.05 + land_duration + 0.05

    def ctrl(t: float, x: np.ndarray, mode: str) -> np.ndarray:
        w = min(t / t_total, 1.0)
        return (1 - w) * TORQUE_START + w * TORQUE_END

    # the tracking runs' default integrator and step, so that an open-loop replay on the
    # nominal plant reproduces the run (the test of solver/simulator agreement)
    settings = RunSettings()
    sim = Simulator(hy.system, settings.integrator_options())
    res = sim.run(x0, "flight", (0.0, t_total), ctrl, ControlSchedule.continuous(1e-3),
                  options=RunOptions(max_step=settings.step))
    touch = [e for e in res.events if e.mode_after == "F:roof"]
    if not touch:
        raise CatjumpError("synthetic landing: the fore toe did not land on the roof")
    t_land = touch[0].t
    t_end = t_land + land_duration
    keep = res.t <= t_end + 1e-12
    if any(m not in ("flight", "F:roof") for m, k in zip(res.mode, keep, strict=True) if k):
        raise CatjumpError("synthetic landing: another contact occurred before the end")
    cut = replace(res, t=res.t[keep], x=res.x[keep], u=res.u[keep],
                  mode=tuple(m for m, k in zip(res.mode, keep, strict=True) if k))
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    csv = write_simulation_csv(out / "trajectory.csv", cut, hy)
    text = csv.read_text().splitlines()
    # phase names of the run folder: "flight" then "land" (the CSV segments are mode labels)
    rows = [text[0]] + [r.replace(",F:roof,1,", ",land,1,") for r in text[1:]]
    csv.write_text("\n".join(rows) + "\n")
    toe = touch[0].x_minus[0:2]
    write_json(out / "solution.json", {
        "config": _CONFIG,
        "limits": {"tau_max": 10.0},
        "initial_posture": {"q": q.tolist(), "source": "synthetic (after the wall kick)"},
        "phases": [
            {"name": "flight", "contact": "flight", "t_start": 0.0, "t_end": t_land,
             "duration": t_land, "anchor": None},
            {"name": "land", "contact": "F:roof", "t_start": t_land, "t_end": t_end,
             "duration": land_duration, "anchor": [float(toe[0]), float(toe[1])]},
        ],
        "impacts": [{"phase": "land", "toe": "F", "surface": "roof", "t": t_land,
                     "impulse": touch[0].impulse.tolist()}],
        "solver": {"status": "synthetic", "success": True},
    })
    return out
