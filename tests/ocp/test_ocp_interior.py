"""``PathConstraint(where="interior")``: enforced everywhere except at the phase's final point."""

from __future__ import annotations

import numpy as np
import pytest
from ocp_problems import double_integrator

from catjump_opt.ocp import HermiteSimpson, PathConstraint, ProblemSpec, Radau, build, solve

V_CAP, V_END = 2.0, 3.0


def _problem(where: str) -> ProblemSpec:
    # from rest, end at v(1) = 3 while v <= 2 is asked for: only the final point may exceed it
    cap = PathConstraint("v_cap", lambda x, u, z, p: x[1], -np.inf, V_CAP, where=where)
    ph = double_integrator("run", 10, (1.0, 1.0), x0=([0, 0], [0, 0]),
                           xf=([-np.inf, V_END], [np.inf, V_END]), path=(cap,))
    return ProblemSpec((ph,))


@pytest.mark.parametrize("tr", [HermiteSimpson(), Radau(2), Radau(3)], ids=lambda t: t.name)
def test_interior_constraint_gives_way_at_the_final_point(tr):
    r = solve(_problem("interior"), tr)
    assert r.success, r.status
    seg = r.trajectory.segment("run")
    knots = seg.knot.astype(bool) if seg.knot is not None else np.ones(len(seg.t), bool)
    v = seg.x[:, 1]
    assert v[-1] == pytest.approx(V_END, abs=1e-7)
    inner = knots & (seg.t < seg.t[-1] - 1e-12)
    assert inner.sum() >= 10
    assert v[inner].max() <= V_CAP + 1e-6
    # the cap is active somewhere (otherwise the test would prove nothing)
    assert v[inner].max() == pytest.approx(V_CAP, abs=1e-5)


@pytest.mark.parametrize("tr", [HermiteSimpson(), Radau(2)], ids=lambda t: t.name)
def test_the_same_constraint_everywhere_is_infeasible(tr):
    nlp = build(_problem("all"), tr)
    names = [r.name for r in nlp.rows]
    n_all = names.count("v_cap")
    n_int = [r.name for r in build(_problem("interior"), tr).rows].count("v_cap")
    # HS keeps the final point's row out (it lives outside the intervals); Radau keeps it free
    assert n_all - n_int == (1 if tr.shares_end_uz else 0)
    r = solve(_problem("all"), tr, options={"max_iter": 200})
    assert not r.success


def test_bad_where_is_named():
    from catjump_opt.errors import ConfigError

    with pytest.raises(ConfigError, match="where"):
        build(_problem("sometimes"), HermiteSimpson())


def test_interior_rows_are_free_only_at_the_end():
    nlp = build(_problem("interior"), Radau(2))
    rows = [i for i, r in enumerate(nlp.rows) if r.name == "v_cap"]
    ub = np.asarray(nlp.ubg).ravel()[rows]
    assert np.isinf(ub[-1]) and np.all(ub[:-1] == V_CAP)
