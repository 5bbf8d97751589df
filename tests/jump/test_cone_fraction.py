"""``problem.cone_fraction``: the plan's friction cones at a fraction of the real ``mu``.

Every friction row of the plan is checked against the rows of the same problem at fraction 1
at random points: the normal-force row gives ``f_n / (m g)``, the fraction-1 cone rows give
``f_t`` (their half difference), and the rows at fraction ``c`` must equal ``c mu f_n -+ f_t``
(stance paths, the crouch's double stance, the impact impulse and the start-of-stance
force).
"""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pytest

from catjump_opt.config import parse_config
from catjump_opt.errors import ConfigError
from catjump_opt.jump.problem import build_jump_problem

ROOT = Path(__file__).resolve().parents[2]
C = 0.7


def _raw(name: str, **problem):
    raw = tomllib.loads((ROOT / "problems" / name).read_text())
    raw["problem"].update(problem)
    return raw


def _rows(spec, phase: str, name: str):
    ph = next(p for p in spec.phases if p.name == phase)
    return next(pc.fn for pc in ph.path if pc.name == name), ph


@pytest.mark.parametrize("name", ["wall_roof_jump.toml", "wall_roof_jump_resolved.toml"])
def test_stance_cones_use_the_fraction(name):
    one = build_jump_problem(parse_config(_raw(name, cone_fraction=1.0)))
    frac = build_jump_problem(parse_config(_raw(name, cone_fraction=C)))
    rng = np.random.default_rng(3)
    checked = 0
    for pm in one.phases:
        if pm.config.is_flight:
            continue
        pairs = [("normal_force", "friction_cone")]
        if pm.is_double:
            pairs.append(("held_normal_force", "held_friction_cone"))
        mu = one.config.env.mu(pm.config.surface)
        for fn_name, cone_name in pairs:
            fn1, ph = _rows(one.spec, pm.name, fn_name)
            cone1, _ = _rows(one.spec, pm.name, cone_name)
            conec, _ = _rows(frac.spec, pm.name, cone_name)
            for _ in range(3):
                args = [rng.uniform(-1, 1, len(v)) for v in
                        (ph.x_names, ph.u_names, ph.z_names, ph.p_names)]
                fn = float(fn1(*args))
                c1 = np.array(cone1(*args)).ravel()
                ft = 0.5 * (c1[1] - c1[0])
                np.testing.assert_allclose(c1, [mu * fn - ft, mu * fn + ft], rtol=1e-10,
                                           atol=1e-12)
                np.testing.assert_allclose(np.array(conec(*args)).ravel(),
                                           [C * mu * fn - ft, C * mu * fn + ft], rtol=1e-10,
                                           atol=1e-12)
                checked += 1
    assert checked >= 9


def test_impact_rows_use_the_fraction():
    raw = "wall_roof_jump_tracking.toml"
    one = build_jump_problem(parse_config(_raw(raw, cone_fraction=1.0)))
    frac = build_jump_problem(parse_config(_raw(raw, cone_fraction=C)))
    l1 = next(lk for lk in one.spec.links if lk.name == "impact_kick")
    lc = next(lk for lk in frac.spec.links if lk.name == "impact_kick")
    mu = one.config.env.mu("wall")
    rng = np.random.default_rng(5)
    n_in = [l1.fn.sparsity_in(i).numel() for i in range(l1.fn.n_in())]
    for _ in range(3):
        args = [rng.uniform(-1, 1, k) for k in n_in]
        g1 = np.array(l1.fn(*args)).ravel()
        gc = np.array(lc.fn(*args)).ravel()
        # impulse cone rows 19, 20: mu lam_n -+ lam_t
        lam_n = 0.5 * (g1[19] + g1[20]) / mu
        lam_t = 0.5 * (g1[20] - g1[19])
        np.testing.assert_allclose(gc[19:21], [C * mu * lam_n - lam_t, C * mu * lam_n + lam_t],
                                   rtol=1e-10, atol=1e-12)
        # start-force rows (last three): f_n, mu f_n -+ f_t
        fn, ft = g1[-3], 0.5 * (g1[-1] - g1[-2])
        np.testing.assert_allclose(gc[-3:], [fn, C * mu * fn - ft, C * mu * fn + ft],
                                   rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(gc[:19], g1[:19], rtol=0, atol=0)


@pytest.mark.parametrize("bad", [0.0, -0.5, 1.2, "0.8", True])
def test_bad_fractions_are_named(bad):
    with pytest.raises(ConfigError, match="problem.cone_fraction"):
        parse_config(_raw("wall_roof_jump.toml", cone_fraction=bad))
