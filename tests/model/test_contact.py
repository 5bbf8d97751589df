"""Contact modes, gaps, clearance and the paper's switching rule."""

import casadi as ca
import numpy as np
import pytest

from catjump_opt.model.contact import (
    ContactMode,
    block_clearance,
    is_touchdown,
    should_lift_off,
    surface_gap,
    surface_normal,
)
from catjump_opt.model.dynamics import contact_forces
from catjump_opt.params import Environment

ENV = Environment()


def test_gaps_and_normals():
    p = (-0.3, 0.2)
    assert surface_gap("floor", p, ENV) == pytest.approx(0.2)
    assert surface_gap("wall", p, ENV) == pytest.approx(0.1)
    assert surface_gap("roof", p, ENV) == pytest.approx(-0.3)
    assert surface_normal("wall") == (1.0, 0.0)
    with pytest.raises(ValueError, match="ceiling"):
        surface_gap("ceiling", p, ENV)


def test_modes():
    m = ContactMode(R="floor")
    assert m.contacts == (("R", "floor"),) and m.n_constraints == 2
    assert ContactMode().label == "flight"
    assert m.with_contact("F", "roof").label == "F:roof+R:floor"
    with pytest.raises(ValueError, match="ceiling"):
        ContactMode(F="ceiling")


def test_switching_rule():
    assert should_lift_off(-1e-9) and not should_lift_off(0.0)
    assert is_touchdown(0.0, -0.1) and not is_touchdown(0.0, 0.1) and not is_touchdown(1e-3, -1)


def test_world_forces_are_minus_multipliers():
    f = contact_forces(ContactMode(F="roof", R="wall"), [1.0, 2.0, 3.0, 4.0])
    assert np.allclose(f["F"], [-1, -2]) and np.allclose(f["R"], [-3, -4])
    f = contact_forces(ContactMode(R="floor"), [1.0, 2.0])
    assert np.allclose(f["F"], 0) and np.allclose(f["R"], [-1, -2])


@pytest.mark.parametrize("s", [0.0, 0.005, 0.02])
def test_block_clearance_is_exact_or_conservative(s):
    rng = np.random.default_rng(1)
    for _ in range(200):
        p = rng.uniform([-0.6, 0.3], [-0.2, 0.7])
        exact = max(p[0] - ENV.wall_x, p[1] - ENV.roof_y)
        val = float(ca.evalf(block_clearance(ca.DM(p), ENV, s)))
        if s == 0:
            assert val == pytest.approx(exact)
        else:
            assert exact - s * np.log(2) - 1e-12 <= val <= exact + 1e-12
