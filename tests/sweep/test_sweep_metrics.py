import numpy as np
import pytest

from catjump_opt.io import robot_segment
from catjump_opt.sweep.metrics import peak_friction_ratio, peak_torque
from catjump_opt.trajectory import Trajectory


def _seg(name, t0, forces, tau, knot=None):
    n = len(forces)
    t = t0 + 0.01 * np.arange(n)
    z = np.zeros((n, 12))
    return robot_segment(name, t, z, z, z, tau, np.asarray(forces, float),
                         np.ones(n, bool) if knot is None else knot)


def test_peaks_against_hand_values():
    # floor (normal +y): f = (3, 4) -> |ft|/fn = 3/4; (-1, 10) -> 0.1
    # wall (normal +x, tangent -y... only |.| matters): f = (5, -2) -> 0.4
    # roof (normal +y): f = (0.6, 1.0) -> 0.6, but that row is not a knot
    # an almost-zero normal force (lift-off) is ignored: (1e-4, 1e-5)
    tau = np.zeros((3, 6))
    tau[1, 4] = -7.5
    push = _seg("push", 0.0, [[0, 0, 3, 4], [0, 0, -1, 10], [0, 0, 1e-4, 1e-5]], tau)
    fly = _seg("fly", 0.02, [[0, 0, 50, 1], [0, 0, 50, 1]], np.full((2, 6), 2.0))
    kick = _seg("kick", 0.03, [[0, 0, 5, -2], [0, 0, 5, -1]], np.zeros((2, 6)))
    land = _seg("land", 0.04, [[0.1, 1.0, 0, 0], [0.6, 1.0, 0, 0]], np.zeros((2, 6)),
                knot=np.array([True, False]))
    traj = Trajectory([push, fly, kick, land])
    contacts = {"push": (None, "floor"), "fly": (None, None), "kick": (None, "wall"),
                "land": ("roof", None)}
    assert peak_torque(traj) == 7.5
    assert peak_friction_ratio(traj, contacts) == pytest.approx(0.75)
    contacts_no_floor = dict(contacts, push=(None, None))
    assert peak_friction_ratio(traj, contacts_no_floor) == pytest.approx(0.4)
    assert peak_friction_ratio(traj, {"land": ("roof", None)}) == pytest.approx(0.1)
    assert peak_friction_ratio(traj, {}) == 0.0
