"""``[initial] stance_guess = "momentum"``: the stance guesses obey the angular-momentum balance.

The reference is independent of the fit's residual: the angular momentum about the stance toe
``L = (M(q) dq)[0]`` (the momentum conjugate to the toe link's absolute angle, which turns the
whole robot about the toe) is differentiated by central finite differences along the guess and
compared with the external moment about the toe, gravity ``-(x_com - x_toe) m g`` minus the toe
joint's viscous friction ``V_1 dth_1``.
"""

from __future__ import annotations

import tomllib
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from catjump_opt.config import parse_config
from catjump_opt.errors import ConfigError
from catjump_opt.jump.guess import initial_guess

ROOT = Path(__file__).resolve().parents[2]


def _with(problem, stance_guess):
    cfg = problem.config
    return replace(problem, config=replace(cfg, initial={**cfg.initial,
                                                         "stance_guess": stance_guess}))


def _balance_error(problem, guess, name, s_grid):
    """Largest |dL/dt - moment| [N m] along phase ``name`` of ``guess``."""
    pm = problem.phase(name)
    g = guess.phases[name]
    view, n = pm.view, pm.n
    anchor = np.array([g.p["X"], g.p["Y"]])
    T = g.T
    m, grav = problem.config.robot.mass, problem.config.robot.g
    V1 = problem.config.robot.chain(view.pinned).V[0]

    def L(s):
        x = g.x(s)
        return float((np.array(view.M(x[:n], anchor)) @ x[n:2 * n])[0])

    errs = []
    h = 1e-5
    for s in s_grid:
        x = g.x(s)
        dL = (L(s + h) - L(s - h)) / (2 * h * T)
        com = np.array(view.com(x[:n], anchor)).ravel()
        moment = -(com[0] - anchor[0]) * m * grav - V1 * x[n]
        errs.append(abs(dL - moment))
    return max(errs)


def test_momentum_stances_obey_the_toe_momentum_balance(wall_jump):
    s_grid = np.linspace(0.05, 0.95, 10)
    hermite = initial_guess(_with(wall_jump, "hermite"))
    momentum = initial_guess(_with(wall_jump, "momentum"))
    weight_moment = wall_jump.config.robot.mass * wall_jump.config.robot.g * 0.1  # [N m]
    for name in ("kick", "land"):
        e_h = _balance_error(wall_jump, hermite, name, s_grid)
        e_m = _balance_error(wall_jump, momentum, name, s_grid)
        assert e_h > weight_moment  # the kinematic guess violates it (the check can fail)
        assert e_m < 0.1 * weight_moment, (name, e_h, e_m)
    # the push starts at rest in the fixed crouch: a compromise, but far better than Hermite
    assert (_balance_error(wall_jump, momentum, "push", s_grid)
            < 0.5 * _balance_error(wall_jump, hermite, "push", s_grid))


def test_momentum_guess_keeps_the_touchdown_pose_and_the_duration_bounds(wall_jump):
    hermite = initial_guess(_with(wall_jump, "hermite"))
    momentum = initial_guess(_with(wall_jump, "momentum"))
    for name in ("push", "kick", "land"):
        n = wall_jump.phase(name).n
        lo, hi = wall_jump.phase(name).config.duration
        assert lo <= momentum.phases[name].T <= hi
        for s in (0.0, 1.0):  # positions at both ends are the Hermite ones (links unchanged)
            np.testing.assert_allclose(momentum.phases[name].x(s)[:n],
                                       hermite.phases[name].x(s)[:n], atol=1e-9)
    # the push starts from the fixed crouch at rest
    np.testing.assert_allclose(momentum.phases["push"].x(0.0)[7:14], 0.0, atol=1e-12)


def test_default_stance_guess_is_hermite(wall_jump):
    assert wall_jump.config.initial["stance_guess"] == "hermite"
    a = initial_guess(wall_jump)
    b = initial_guess(_with(wall_jump, "hermite"))
    for name, g in a.phases.items():
        assert g.T == b.phases[name].T
        for s in (0.0, 0.3, 1.0):
            xa = g.x(s) if callable(g.x) else g.x
            xb = b.phases[name].x(s) if callable(b.phases[name].x) else b.phases[name].x
            np.testing.assert_array_equal(xa, xb)


def test_stance_guess_key_is_validated():
    raw = tomllib.loads((ROOT / "problems" / "wall_roof_jump.toml").read_text())
    raw["initial"]["stance_guess"] = "momentum"
    assert parse_config(raw).initial["stance_guess"] == "momentum"
    raw["initial"]["stance_guess"] = "ballistic"
    with pytest.raises(ConfigError, match="initial.stance_guess"):
        parse_config(raw)
