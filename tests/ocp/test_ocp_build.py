"""NLP assembly: naming tables, packing, scaling, parameters, options, progress, timing."""

from __future__ import annotations

import io

import casadi as ca
import numpy as np
import pytest
from ocp_problems import L_BD, brachistochrone, bryson_denham, double_integrator

from catjump_opt.ocp import (
    BoundaryConstraint,
    HermiteSimpson,
    PathConstraint,
    PhaseSpec,
    PhaseValues,
    ProblemSpec,
    Radau,
    build,
    print_progress,
    solve,
)


@pytest.mark.parametrize("tr", [HermiteSimpson(), Radau(3)], ids=lambda t: t.name)
def test_row_and_variable_tables(tr):
    n = 5
    pb = bryson_denham(n)
    nlp = build(pb, tr)
    assert len(nlp.rows) == nlp.n_con and len(nlp.variables) == nlp.n_var
    defects = [r for r in nlp.rows if r.name.startswith("defect.")]
    assert len(defects) == n * len(tr.defect_names) * 2
    assert {r.node for r in defects} == set(range(n))
    assert {r.label for r in defects} == {"x", "v"}
    n_xpts = n * len(tr.x_tau) + 1
    n_uz = n * len(tr.uz_tau) + (1 if tr.shares_end_uz else 0)
    kinds = [v.kind for v in nlp.variables]
    assert kinds.count("x") == 2 * n_xpts and kinds.count("u") == n_uz
    assert kinds.count("T") == 1
    assert nlp.variables[0] == nlp.variables[0].__class__("arc", 0, "x", "x")
    assert nlp.variables[1].name == "v" and nlp.variables[2].node == 1


def test_pack_unpack_round_trip_with_scaling():
    ph = double_integrator("a", 3, (0.5, 2.0), x_scale=[2.0, 0.5], u_scale=[10.0],
                           p_names=("k",))
    pb = ProblemSpec((ph,))
    nlp = build(pb, Radau(2))
    rng = np.random.default_rng(0)
    lay = nlp.layouts["a"]
    pv = PhaseValues(X=rng.normal(size=(2, lay.n_xpts)), U=rng.normal(size=(1, lay.n_uzpts)),
                     Z=np.zeros((0, lay.n_uzpts)), p=np.array([0.3]), T=1.2)
    v = nlp.pack({"a": pv})
    back, links = nlp.unpack(v)
    np.testing.assert_allclose(back["a"].X, pv.X)
    np.testing.assert_allclose(back["a"].U, pv.U)
    assert back["a"].T == 1.2 and back["a"].p[0] == 0.3 and links == {}
    # the NLP sees v / scale
    np.testing.assert_allclose(v[:2], pv.X[:, 0] / [2.0, 0.5])


def test_scaling_and_objective_scale_do_not_change_the_optimum():
    tight = {"tol": 1e-12}
    ref = solve(bryson_denham(20), HermiteSimpson(), options=tight)
    scaled = solve(bryson_denham(20, x_scale=[0.1, 3.0], u_scale=[7.0]), HermiteSimpson(),
                   options=tight)
    pb = bryson_denham(20)
    pb2 = ProblemSpec(pb.phases, objective_scale=0.01)
    obj_scaled = solve(pb2, HermiteSimpson(), options=tight)
    for r in (scaled, obj_scaled):
        assert r.success
        assert r.objective == pytest.approx(ref.objective, rel=1e-6)
        np.testing.assert_allclose(r.trajectory.segment("arc").x, ref.trajectory.segment("arc").x,
                                   atol=1e-5)


def test_threaded_map_gives_the_same_solution():
    a = solve(brachistochrone(20), HermiteSimpson())
    b = solve(brachistochrone(20), HermiteSimpson(), parallel="thread")
    assert b.success and b.objective == pytest.approx(a.objective, abs=1e-10)


def test_phase_parameter_and_final_path_constraint():
    """x'' = a (a: phase parameter), x(0)=v(0)=0; x(1) = 0.5 imposed as a 'final' path
    constraint; min (a - 3)^2 + v(1)^2.  Closed form: v(1) = a, 2 x(1) = a => a = 1."""
    ph = PhaseSpec(name="push", x_names=("x", "v"), u_names=(), p_names=("a",),
                   dynamics=lambda x, u, z, p: ca.vertcat(x[1], p[0]), n_intervals=4,
                   duration=(1.0, 1.0), x0_bounds=([0, 0], [0, 0]), p_bounds=([-10], [10]),
                   path=(PathConstraint("land", lambda x, u, z, p: x[0] - 0.5, 0, 0,
                                        where="final"),),
                   terminal_cost=lambda x0, xf, p, T: (p[0] - 3) ** 2 + xf[1] ** 2)
    for tr in (HermiteSimpson(), Radau(3)):
        r = solve(ProblemSpec((ph,)), tr)
        assert r.success, r.status
        assert r.params["push"]["a"] == pytest.approx(1.0, abs=1e-8)
        assert r.trajectory.segment("push").params == {"a": pytest.approx(1.0, abs=1e-8)}
        assert r.objective == pytest.approx(5.0, abs=1e-8)
        nlp = build(ProblemSpec((ph,)), tr)
        final_rows = [row for row in nlp.rows if row.name == "land"]
        assert len(final_rows) == 1 and final_rows[0].node == nlp.layouts["push"].n_uzpts - 1


def test_boundary_constraint_with_duration():
    """Free-time double integrator with T >= 2 imposed by a boundary constraint on T:
    min int u^2/2 rest-to-rest over 1 m is 12/T^3, so T hits its upper bound 3."""
    ph = double_integrator("a", 10, (0.5, 3.0), x0=([0, 0], [0, 0]), xf=([1, 0], [1, 0]),
                           boundary=(BoundaryConstraint("slow", lambda x0, xf, p, T: T, 2.0,
                                                        np.inf),))
    r = solve(ProblemSpec((ph,)), HermiteSimpson())
    assert r.success
    assert r.durations["a"] == pytest.approx(3.0, abs=1e-6)
    assert r.objective == pytest.approx(6.0 / 27.0, rel=1e-6)  # 1/2 * 12/T^3


def test_progress_callback_and_timing():
    calls = []
    r = solve(bryson_denham(20), HermiteSimpson(), progress=lambda *a: calls.append(a))
    assert r.success
    its = [c[0] for c in calls]
    assert its == list(range(len(its))) and len(its) == r.iterations + 1
    assert calls[-1][1] == pytest.approx(r.objective, rel=1e-8)
    assert calls[-1][2] < 1e-7 and calls[-1][3] < 1e-6
    assert calls[0][2] > 1e-3  # initial guess violates the boundary conditions
    assert all(c[4] >= 0 for c in calls)
    assert r.eval_time_s > 0 and r.ipopt_time_s >= 0 and r.build_time_s > 0
    assert r.eval_time_s + r.ipopt_time_s + r.callback_time_s == pytest.approx(r.solve_time_s,
                                                                               rel=1e-6)
    out = io.StringIO()
    solve(bryson_denham(8), HermiteSimpson(), progress=print_progress(out))
    lines = out.getvalue().splitlines()
    assert lines[0].split() == ["iter", "objective", "inf_pr", "inf_du", "time[s]"]
    assert len(lines) >= 3 and lines[1].split()[0] == "0"


def test_large_problem_sets_up_in_seconds():
    r = solve(brachistochrone(2000), HermiteSimpson(), options={"max_iter": 0})
    assert r.x_nlp.size == 3 * 4001 + 4001 + 1
    assert r.build_time_s < 10.0
    assert not r.success and r.status == "Maximum_Iterations_Exceeded"


def test_state_bound_violation_is_reported_by_name():
    r = solve(bryson_denham(10), HermiteSimpson(), options={"max_iter": 0})
    v = r.max_violation
    assert v.value > 0 and v.phase == "arc"
    assert v.constraint.startswith("defect.") or v.constraint.startswith("bound.")


def test_default_guess_interpolates_boundary_values():
    from catjump_opt.ocp.guess import initial_point

    nlp = build(bryson_denham(4), HermiteSimpson())
    pv = nlp.unpack(initial_point(nlp, None)[0])[0]["arc"]
    s = nlp.layouts["arc"].s_x
    np.testing.assert_allclose(pv.X[0], 0.0)  # x: 0 -> 0
    np.testing.assert_allclose(pv.X[1], 1 - 2 * s)  # v: 1 -> -1
    assert pv.T == 1.0
    assert np.all(pv.X[0] <= L_BD)


def test_nan_in_the_model_is_a_reported_failure():
    ph = double_integrator("a", 4, (1.0, 1.0), x0=([-1, 0], [-1, 0]),
                           path=(PathConstraint("root", lambda x, u, z, p: ca.sqrt(x[0]),
                                                -np.inf, np.inf),))
    r = solve(ProblemSpec((ph,)), HermiteSimpson())
    assert not r.success
    assert r.status == "Invalid_Number_Detected"


def test_bad_transcription_object():
    from catjump_opt.errors import ConfigError

    with pytest.raises(ConfigError) as info:
        build(bryson_denham(4), "radau")
    assert info.value.path == "transcription"


def _brachistochrone_with(dynamics) -> ProblemSpec:
    ph = brachistochrone(10).phases[0]
    fields = {k: getattr(ph, k) for k in ph.__dataclass_fields__}
    fields["dynamics"] = dynamics
    return ProblemSpec((PhaseSpec(**fields),))


def test_casadi_function_dynamics_sx_and_mx():
    ref = solve(brachistochrone(10), HermiteSimpson())
    for sym in (ca.SX, ca.MX):
        s, u, z, p = sym.sym("s", 3), sym.sym("u", 1), sym.sym("z", 0), sym.sym("p", 0)
        f = ca.Function("f", [s, u, z, p], [ca.vertcat(s[2] * ca.sin(u), -s[2] * ca.cos(u),
                                                        9.80665 * ca.cos(u))])
        r = solve(_brachistochrone_with(f), HermiteSimpson())
        assert r.success and r.objective == pytest.approx(ref.objective, abs=1e-10)


def test_unknown_casadi_option_is_a_config_error():
    from catjump_opt.errors import ConfigError
    with pytest.raises(ConfigError) as info:
        solve(bryson_denham(5), HermiteSimpson(), options={"casadi.no_such_option": 1})
    assert info.value.path == "options"


def test_summary_is_json_ready():
    import json

    from ocp_problems import jump_problem

    r = solve(jump_problem(1.0), HermiteSimpson())
    s = json.loads(json.dumps(r.summary()))
    assert s["success"] and s["w"]["kick"] == [pytest.approx(1.5, abs=1e-6)]
    assert set(s["durations"]) == {"rest", "go"}
    assert s["max_violation"]["value"] < 1e-6


def test_explicit_uniform_mesh_equals_default_and_graded_mesh_is_accurate():
    from ocp_problems import lq

    base = lq(8).phases[0]
    fields = {k: getattr(base, k) for k in base.__dataclass_fields__}
    ref = solve(lq(8), Radau(3), options={"tol": 1e-12})
    uni = solve(ProblemSpec((PhaseSpec(**{**fields, "mesh": [3.0] * 8}),)), Radau(3),
                options={"tol": 1e-12})
    assert uni.objective == pytest.approx(ref.objective, abs=1e-13)
    graded = [1.5**k for k in range(8)]  # short intervals first, where x varies fastest
    r = solve(ProblemSpec((PhaseSpec(**{**fields, "mesh": graded}),)), Radau(3),
              options={"tol": 1e-12})
    assert r.success
    seg = r.trajectory.segment("lq")
    edges = 2.0 * np.concatenate([[0.0], np.cumsum(graded) / np.sum(graded)])
    np.testing.assert_allclose(seg.t[::3], edges, atol=1e-14)
    exact = np.cosh(2.0 - seg.t) / np.cosh(2.0)
    assert np.abs(seg.x[::3, 0] - exact[::3]).max() < 1e-5
    d = r.dense(5).segment("lq")
    assert np.all(np.diff(d.t) > 0)
    assert np.abs(d.x[:, 0] - np.cosh(2.0 - d.t) / np.cosh(2.0)).max() < 1e-4


@pytest.mark.parametrize("mesh", [[1.0, 2.0], [1.0, -1.0, 1.0, 1.0]])
def test_bad_mesh(mesh):
    from catjump_opt.errors import ConfigError

    ph = bryson_denham(4).phases[0]
    fields = {k: getattr(ph, k) for k in ph.__dataclass_fields__}
    with pytest.raises(ConfigError) as info:
        ProblemSpec((PhaseSpec(**{**fields, "mesh": mesh}),))
    assert info.value.path == "phases[0].mesh"


def test_link_cost_on_the_impulse():
    """J(w) = 6 - 6w + 2w^2 + c w  =>  w* = (6 - c)/4; c = 2: w* = 1, J* = 4."""
    from ocp_problems import jump_problem

    pb = jump_problem(1.0)
    lk = pb.links[0]
    fields = {k: getattr(lk, k) for k in lk.__dataclass_fields__}
    fields["cost"] = lambda xf, pb_, x0, pa, w: 2.0 * w[0]
    from catjump_opt.ocp import LinkSpec

    r = solve(ProblemSpec(pb.phases, links=(LinkSpec(**fields),)), HermiteSimpson())
    assert r.success
    assert r.w["kick"][0] == pytest.approx(1.0, abs=1e-6)
    assert r.objective == pytest.approx(4.0, rel=1e-6)


def test_names_need_not_be_identifiers():
    """Phase, constraint and link names with spaces, dashes and brackets are fine."""
    from ocp_problems import jump_problem

    from catjump_opt.ocp import LinkSpec

    pb = jump_problem(1.0)
    a, b = pb.phases
    fa = {k: getattr(a, k) for k in a.__dataclass_fields__}
    fb = {k: getattr(b, k) for k in b.__dataclass_fields__}
    fa["name"], fb["name"] = "rear stance", "wall-kick[1]"
    fb["path"] = (PathConstraint("speed limit.v", lambda x, u, z, p: x[1], -10.0, 10.0),)
    lk = pb.links[0]
    fl = {k: getattr(lk, k) for k in lk.__dataclass_fields__}
    fl.update(name="impact 1", before="rear stance", after="wall-kick[1]")
    r = solve(ProblemSpec((PhaseSpec(**fa), PhaseSpec(**fb)), links=(LinkSpec(**fl),)),
              Radau(3))
    assert r.success and r.w["impact 1"][0] == pytest.approx(1.5, abs=1e-6)
    assert r.trajectory.names == ("rear stance", "wall-kick[1]")
