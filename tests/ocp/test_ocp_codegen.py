"""Compiled C per-interval derivatives (``codegen``) and the per-iteration progress throttle.

The compiled derivatives are checked against the SX ones they are generated from (they must
agree to rounding, 1e-12).  Every test writes its cache into a temporary folder
(``tests/ocp/conftest.py`` points ``$CATJUMP_CACHE_DIR`` there).  No timing assertions.
"""

from __future__ import annotations

import dataclasses
import io
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from ocp_problems import brachistochrone, bryson_denham, bryson_denham_3, jump_problem
from test_ocp_assembly import _point, _scaled_problem

from catjump_opt.errors import CatjumpError, ConfigError
from catjump_opt.ocp import HermiteSimpson, Radau, assembly, build, print_progress, solve
from catjump_opt.ocp.assembly import REST, cache_dir, structured_derivatives

needs_cc = pytest.mark.skipif(assembly.compiler() is None, reason="no C compiler")


def _dense(v) -> np.ndarray:
    return np.asarray(ca.densify(v), dtype=float)


def _all_outputs(d, x, lam) -> list[np.ndarray]:
    f, grad = d.grad_f(x, [])
    g, jac = d.jac_g(x, [])
    hess = d.hess_lag(x, [], 0.7, lam)
    return [_dense(v) for v in (f, grad, g, jac, hess, d.g(x))]


def _assert_equal_derivatives(d_sx, d_c, nlp, seeds=(1, 2)) -> None:
    for seed in seeds:
        x, lam = _point(nlp, seed)
        for a, b in zip(_all_outputs(d_sx, x, lam), _all_outputs(d_c, x, lam), strict=True):
            scale = max(1.0, float(np.abs(a).max(initial=0.0)))
            np.testing.assert_allclose(b, a, rtol=1e-12, atol=1e-12 * scale)


def test_cache_dir_follows_the_environment(monkeypatch, tmp_path):
    monkeypatch.setenv("CATJUMP_CACHE_DIR", str(tmp_path / "mine"))
    assert cache_dir() == tmp_path / "mine"
    monkeypatch.delenv("CATJUMP_CACHE_DIR")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert cache_dir() == tmp_path / "xdg" / "catjump_opt"
    monkeypatch.delenv("XDG_CACHE_HOME")
    assert cache_dir() == Path.home() / ".cache" / "catjump_opt"


@needs_cc
@pytest.mark.parametrize("tr", [HermiteSimpson(), Radau(3)], ids=lambda t: repr(t))
@pytest.mark.parametrize("make", [lambda: bryson_denham_3(3), lambda: jump_problem(1.0),
                                  _scaled_problem],
                         ids=["bryson_denham_3", "jump_problem", "scaled"])
def test_compiled_derivatives_equal_the_sx_ones(make, tr):
    nlp = build(make(), tr)
    d_sx = structured_derivatives(nlp, codegen="off")
    d_c = structured_derivatives(nlp, codegen="on")
    assert d_sx.compiled == {}
    assert set(d_c.compiled) == {b.phase for b in nlp.blocks} | {REST}
    for lib in d_c.compiled.values():
        assert Path(lib).parent == cache_dir() and Path(lib).is_file()
    _assert_equal_derivatives(d_sx, d_c, nlp)


@needs_cc
def test_thread_map_of_compiled_derivatives():
    nlp = build(bryson_denham_3(3), HermiteSimpson())
    _assert_equal_derivatives(structured_derivatives(nlp, codegen="off"),
                              structured_derivatives(nlp, parallel="thread", codegen="on"), nlp)


@needs_cc
def test_auto_uses_only_a_warm_cache_and_never_writes():
    nlp = build(bryson_denham_3(3), HermiteSimpson())
    folder = cache_dir()
    assert not folder.exists() or not any(folder.iterdir())
    cold = structured_derivatives(nlp, codegen="auto")
    assert cold.compiled == {}
    assert not folder.exists() or not any(folder.iterdir())  # auto never compiles or writes
    on = structured_derivatives(nlp, codegen="on")
    libs = sorted(p.name for p in folder.glob("*.so"))
    # the three phases (two double integrators with different bounds, one constrained arc)
    # have identical per-interval equations: one library for all of them, one for the rest
    assert len(libs) == 2
    assert len({on.compiled[p] for p in ("rise", "on", "fall")}) == 1
    warm = structured_derivatives(nlp, codegen="auto")
    assert warm.compiled == on.compiled
    assert sorted(p.name for p in folder.glob("*.so")) == libs  # nothing recompiled
    # another problem: a miss for auto, no new files
    other = build(brachistochrone(3), HermiteSimpson())
    assert structured_derivatives(other, codegen="auto").compiled == {}
    assert sorted(p.name for p in folder.glob("*.so")) == libs


@needs_cc
def test_default_mode_comes_from_the_environment(monkeypatch):
    nlp = build(bryson_denham(3), HermiteSimpson())
    monkeypatch.setenv("CATJUMP_CODEGEN", "on")
    assert set(structured_derivatives(nlp).compiled) == {"arc", REST}
    monkeypatch.setenv("CATJUMP_CODEGEN", "off")
    assert structured_derivatives(nlp).compiled == {}
    monkeypatch.setenv("CATJUMP_CODEGEN", "sometimes")
    with pytest.raises(CatjumpError, match="CATJUMP_CODEGEN"):
        structured_derivatives(nlp)
    with pytest.raises(ConfigError) as info:
        solve(bryson_denham(3), HermiteSimpson())
    assert info.value.path == "codegen"


@needs_cc
def test_optimisation_level_comes_from_the_environment_and_keys_the_cache(monkeypatch):
    """The suite compiles with -O0 (tests/conftest.py); the default level is -O1: both give
    the SX values to rounding, in libraries of their own."""
    nlp = build(bryson_denham_3(3), Radau(3))
    monkeypatch.delenv("CATJUMP_CC_OPT")
    assert assembly.cc_flags()[0] == assembly.CC_OPT_DEFAULT == "-O1"
    d1 = structured_derivatives(nlp, codegen="on")
    monkeypatch.setenv("CATJUMP_CC_OPT", "-O0")
    d0 = structured_derivatives(nlp, codegen="on")
    for phase in d1.compiled:
        assert d1.compiled[phase] != d0.compiled[phase]
    d_sx = structured_derivatives(nlp, codegen="off")
    _assert_equal_derivatives(d_sx, d1, nlp)
    _assert_equal_derivatives(d_sx, d0, nlp)
    monkeypatch.setenv("CATJUMP_CC_OPT", "-O9")
    with pytest.raises(CatjumpError, match="CATJUMP_CC_OPT"):
        structured_derivatives(nlp, codegen="on")
    monkeypatch.setenv("CATJUMP_CACHE_DIR", str(Path(cache_dir()) / "empty"))
    with pytest.raises(ConfigError, match="CATJUMP_CC_OPT") as info:
        solve(bryson_denham(3), HermiteSimpson())  # auto, nothing cached: still an error
    assert info.value.path == "codegen"


@needs_cc
def test_stale_index_entry_is_ignored_and_repaired():
    nlp = build(bryson_denham(3), HermiteSimpson())
    lib = Path(structured_derivatives(nlp, codegen="on").compiled["arc"])
    lib.unlink()  # e.g. the user cleaned the .so files but not the index
    assert "arc" not in structured_derivatives(nlp, codegen="auto").compiled
    assert Path(structured_derivatives(nlp, codegen="on").compiled["arc"]) == lib
    assert lib.is_file()


@needs_cc
@pytest.mark.parametrize("tr", [HermiteSimpson(), Radau(3)], ids=lambda t: t.name)
def test_solve_with_compiled_derivatives_takes_the_same_iterates(tr):
    a = solve(brachistochrone(12), tr, codegen="off")
    b = solve(brachistochrone(12), tr, codegen="on")
    assert a.compiled_blocks == ()
    assert set(b.compiled_blocks) == {p.name for p in brachistochrone(12).phases} | {REST}
    assert a.success and b.success
    assert b.iterations == a.iterations
    np.testing.assert_allclose(b.x_nlp, a.x_nlp, rtol=1e-10, atol=1e-12)


def test_without_a_compiler(monkeypatch):
    monkeypatch.setattr(assembly, "compiler", lambda: None)
    nlp = build(bryson_denham(3), HermiteSimpson())
    assert structured_derivatives(nlp, codegen="auto").compiled == {}
    with pytest.raises(CatjumpError, match="compiler"):
        structured_derivatives(nlp, codegen="on")
    with pytest.raises(ConfigError) as info:
        solve(bryson_denham(3), HermiteSimpson(), codegen="on")
    assert info.value.path == "codegen"
    r = solve(bryson_denham(3), HermiteSimpson())  # auto: silently the SX derivatives
    assert r.success and r.compiled_blocks == ()


def test_bad_codegen_mode():
    with pytest.raises(ConfigError) as info:
        solve(bryson_denham(3), HermiteSimpson(), codegen="yes")
    assert info.value.path == "codegen"
    with pytest.raises(CatjumpError, match="codegen"):
        structured_derivatives(build(bryson_denham(3), HermiteSimpson()), codegen="maybe")


def test_failed_compilation_is_reported(monkeypatch, tmp_path):
    fake = tmp_path / "fakecc"
    fake.write_text("#!/bin/sh\necho 'fakecc: no thanks' >&2\nexit 1\n")
    fake.chmod(0o755)
    monkeypatch.setattr(assembly, "compiler", lambda: str(fake))
    nlp = build(bryson_denham(3), HermiteSimpson())
    with pytest.raises(CatjumpError, match="no thanks"):
        structured_derivatives(nlp, codegen="on")
    folder = cache_dir()
    assert not list(folder.glob("*.so")) and not list(folder.glob("build-*"))


@needs_cc
@pytest.mark.slow
def test_jump_problem_compiled_derivatives_equal_the_sx_ones():
    """The robot jump (coarse mesh), its push and first flight (a stance and a flight block and
    the rest block: the kick and the landing are stances of the same code): three libraries
    of 1-2 MB of C."""
    from catjump_opt.bench import with_intervals
    from catjump_opt.config import load_config
    from catjump_opt.jump.guess import initial_guess
    from catjump_opt.jump.problem import build_jump_problem
    from catjump_opt.ocp.guess import initial_point

    cfg = load_config(Path(__file__).resolve().parents[2] / "problems/wall_roof_jump.toml")
    jp = build_jump_problem(with_intervals(cfg, divisor=6))
    spec = dataclasses.replace(jp.spec, phases=jp.spec.phases[:2], links=jp.spec.links[:1])
    nlp = build(spec, HermiteSimpson())
    d_sx = structured_derivatives(nlp, codegen="off")
    d_c = structured_derivatives(nlp, codegen="on")
    assert set(d_c.compiled) == {b.phase for b in nlp.blocks} | {REST}
    g = initial_guess(jp)
    keep = {ph.name for ph in spec.phases}
    g = dataclasses.replace(g, phases={k: v for k, v in g.phases.items() if k in keep},
                            links={k: v for k, v in g.links.items()
                                   if k in {lk.name for lk in spec.links}})
    x0, _, _ = initial_point(nlp, g)
    rng = np.random.default_rng(5)
    for _ in range(2):
        x = x0 + 0.01 * rng.normal(size=x0.size)
        lam = rng.normal(size=nlp.n_con)
        for a, b in zip(_all_outputs(d_sx, x, lam), _all_outputs(d_c, x, lam), strict=True):
            np.testing.assert_allclose(b, a, rtol=1e-12,
                                       atol=1e-12 * max(1.0, float(np.abs(a).max())))


def test_print_progress_is_called_only_on_printed_iterations():
    calls = []

    def prog(*a):
        calls.append(a)

    prog.every = 3
    r = solve(bryson_denham(20), HermiteSimpson(), progress=prog)
    assert r.success and r.iterations >= 4
    assert [c[0] for c in calls] == list(range(0, r.iterations + 1, 3))
    out = io.StringIO()
    pp = print_progress(out, every=2)
    assert pp.every == 2
    r = solve(bryson_denham(20), HermiteSimpson(), progress=pp)
    rows = [ln.split()[0] for ln in out.getvalue().splitlines()[1:]]
    assert rows == [str(i) for i in range(0, r.iterations + 1, 2)]


def test_mumps_memory_option_keeps_the_iterates():
    """``mumps_mem_percent`` (our default 20, Ipopt's 1000) changes MUMPS' workspace, and with
    it the arithmetic at the rounding level only (not bit-identical: up to 5e-11 here, far
    below Ipopt's tolerance)."""
    a = solve(brachistochrone(12), HermiteSimpson())
    b = solve(brachistochrone(12), HermiteSimpson(), options={"mumps_mem_percent": 1000})
    c = solve(brachistochrone(12), HermiteSimpson())
    assert a.iterations == b.iterations
    np.testing.assert_allclose(a.x_nlp, b.x_nlp, rtol=1e-8, atol=1e-9)  # far below tol
    np.testing.assert_array_equal(a.x_nlp, c.x_nlp)  # deterministic



@needs_cc
def test_compiled_functions_cache_by_description():
    """``compiled_functions``: ``auto`` takes only the cache, ``on`` compiles, a later lookup
    finds the library by the description alone (the maker is not called), ``off`` nothing."""
    x = ca.SX.sym("x", 3)
    fn = ca.Function("f", [x], [ca.vertcat(ca.sin(x[0]) * x[1], ca.exp(x[2]) - x[0] ** 2)])
    parts = {"f": ["test-f", fn.serialize()]}

    def not_called():
        raise AssertionError("a cache hit must not build the Function")

    assert assembly.compiled_functions({"f": lambda: fn}, parts, "auto") == {}
    got = assembly.compiled_functions({"f": lambda: fn}, parts, "on")
    assert got["f"].is_a("External")
    hit = assembly.compiled_functions({"f": not_called}, parts, "auto")
    for v in ([0.3, -1.2, 0.7], [2.0, 0.5, -3.0]):
        np.testing.assert_allclose(_dense(hit["f"](v)), _dense(fn(v)), rtol=1e-14, atol=1e-15)
    assert assembly.compiled_functions({"f": not_called}, parts, "off") == {}
    other = {"f": ["test-f", "another model"]}
    assert assembly.compiled_functions({"f": not_called}, other, "auto") == {}
    with pytest.raises(CatjumpError, match="codegen"):
        assembly.compiled_functions({"f": lambda: fn}, parts, "always")
