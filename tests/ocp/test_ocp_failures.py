"""Failed solves report, bad specifications raise ConfigError with the key path."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from ocp_problems import bryson_denham, double_integrator

from catjump_opt.errors import ConfigError
from catjump_opt.ocp import (
    BoundaryConstraint,
    Guess,
    HermiteSimpson,
    LinkSpec,
    PathConstraint,
    PhaseGuess,
    PhaseSpec,
    ProblemSpec,
    Radau,
    continuity,
    solve,
)


def _infeasible() -> ProblemSpec:
    """Rest-to-rest over 10 m in 1 s with |u| <= 1 (reachable: 0.25 m)."""
    ph = double_integrator("move", 10, (1.0, 1.0), x0=([0, 0], [0, 0]),
                           u_bounds=([-1.0], [1.0]),
                           boundary=(BoundaryConstraint("reach", lambda x0, xf, p, T:
                                                        ca.vertcat(xf[0] - 10, xf[1]), 0, 0),))
    return ProblemSpec((ph,))


def test_infeasible_problem_returns_failure_with_named_violation():
    r = solve(_infeasible(), HermiteSimpson(), options={"max_iter": 300})
    assert not r.success
    assert r.status in ("Infeasible_Problem_Detected", "Restoration_Failed",
                        "Maximum_Iterations_Exceeded", "Local_Infeasibility")
    v = r.max_violation
    assert v.value > 1.0  # at least several metres short of the target
    assert v.phase == "move"
    assert v.constraint == "reach" or v.constraint.startswith("defect.")
    if v.constraint == "reach":
        assert v.node is None
    else:
        assert 0 <= v.node < 10
    # the result is complete even on failure
    assert r.trajectory.segment("move").t.size == 21


def test_iteration_limit_is_a_failure_not_an_exception():
    r = solve(bryson_denham(20), HermiteSimpson(), options={"max_iter": 1})
    assert not r.success
    assert r.status == "Maximum_Iterations_Exceeded"
    assert r.iterations == 1


def _phase(**kw) -> PhaseSpec:
    base = dict(name="a", x_names=("x",), u_names=("u",), dynamics=lambda x, u, z, p: u,
                n_intervals=4, duration=(1.0, 1.0))
    base.update(kw)
    return PhaseSpec(**base)


def _one_input_function() -> ca.Function:
    x = ca.SX.sym("x", 2)
    return ca.Function("f", [x], [x])


def _link_fn(xf, pb, x0, pa, w):
    return x0 - xf


BAD = [
    (lambda: ProblemSpec((_phase(duration=(2.0, 1.0)),)), "phases[0].duration.max"),
    (lambda: ProblemSpec((_phase(duration=(-1.0, 1.0)),)), "phases[0].duration.min"),
    (lambda: ProblemSpec((_phase(), _phase())), "phases[1].name"),
    (lambda: ProblemSpec((_phase(n_intervals=0),)), "phases[0].n_intervals"),
    (lambda: ProblemSpec((_phase(x_names=("x", "x")),)), "phases[0].x_names[1]"),
    (lambda: ProblemSpec((_phase(dynamics=lambda x, u, z, p: ca.vertcat(u, u)),)),
     "phases[0].dynamics"),
    (lambda: ProblemSpec((_phase(dynamics=_one_input_function()),)), "phases[0].dynamics"),
    (lambda: ProblemSpec((_phase(x_bounds=([0, 0], [1, 1])),)), "phases[0].x_bounds.lb"),
    (lambda: ProblemSpec((_phase(u_bounds=([1.0], [0.0])),)), "phases[0].u_bounds.lb[0]"),
    (lambda: ProblemSpec((_phase(x_scale=[-1.0]),)), "phases[0].x_scale"),
    (lambda: ProblemSpec((_phase(path=(PathConstraint("c", lambda x, u, z, p: x, [0, 0],
                                                      [1, 1]),)),)), "phases[0].path[0].lb"),
    (lambda: ProblemSpec((_phase(path=(PathConstraint("c", lambda x, u, z, p: x, 0, 1,
                                                      where="end"),)),)),
     "phases[0].path[0].where"),
    (lambda: ProblemSpec((_phase(boundary=(BoundaryConstraint("b", lambda x0, xf: x0, 0,
                                                              0),)),)),
     "phases[0].boundary[0].fn"),
    (lambda: ProblemSpec((_phase(name="a"), _phase(name="b"), _phase(name="c")),
                         links=(continuity("a", "c", 1),)), "links[0].after"),
    (lambda: ProblemSpec((_phase(name="a"), _phase(name="b")),
                         links=(continuity("nope", "b", 1),)), "links[0].before"),
    (lambda: ProblemSpec((_phase(name="a"), _phase(name="b")),
                         links=(LinkSpec("k", "a", "b", _link_fn, 0, 0, w_names=("w",),
                                         w_bounds=([1.0], [0.0])),)), "links[0].w_bounds.lb[0]"),
    (lambda: ProblemSpec((_phase(),), objective_scale=0.0), "objective_scale"),
    (lambda: Radau(degree=0), "transcription.degree"),
]


@pytest.mark.parametrize("make,path", BAD, ids=[p for _, p in BAD])
def test_bad_spec_names_key_path(make, path):
    with pytest.raises(ConfigError) as info:
        make()
    assert info.value.path == path


def test_bad_guess_names_key_path():
    pb = ProblemSpec((_phase(),))
    with pytest.raises(ConfigError) as info:
        solve(pb, HermiteSimpson(), guess=Guess(phases={"nope": PhaseGuess()}))
    assert info.value.path == "guess.nope"
    with pytest.raises(ConfigError) as info:
        solve(pb, HermiteSimpson(), guess=Guess(phases={"a": PhaseGuess(x=np.zeros(3))}))
    assert info.value.path == "guess.a.x"


def test_bad_parallel_option():
    with pytest.raises(ConfigError) as info:
        solve(ProblemSpec((_phase(),)), HermiteSimpson(), parallel="gpu")
    assert info.value.path == "parallel"
