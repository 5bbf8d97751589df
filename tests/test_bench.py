"""``catjump bench`` on a tiny problem: the printed table and the JSON carry every field.

No timing assertions; the figures that are not timings are checked against independent
knowledge (the NLP size from the mesh, the roof shift of the warm re-solve, the baseline's
trapezoidal size).
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from catjump_opt.bench import QUICK_DIVISOR, run_bench, with_intervals, with_roof
from catjump_opt.cli import main
from catjump_opt.config import load_config
from catjump_opt.errors import ConfigError

CONFIG = Path(__file__).resolve().parents[1] / "problems" / "wall_roof_jump.toml"


@pytest.fixture(autouse=True)
def _private_codegen_cache(tmp_path, monkeypatch):
    """Compiled derivatives go to (and come from) a temporary cache only."""
    monkeypatch.setenv("CATJUMP_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.delenv("CATJUMP_CODEGEN", raising=False)


def test_interval_and_roof_variants():
    cfg = load_config(CONFIG)
    q = with_intervals(cfg, divisor=QUICK_DIVISOR)
    assert [p.intervals for p in q.phases] == [3, 3, 2, 3, 2]  # 12/4, 12/4, 10/4, 12/4, 5/4
    assert [p.intervals for p in with_intervals(cfg, factor=2).phases] == [24, 24, 20, 24, 10]
    assert with_roof(cfg, 0.02).env.roof_y == pytest.approx(cfg.env.roof_y + 0.02)
    assert cfg.env.roof_y == 0.5  # the original is untouched (frozen dataclasses)


@pytest.mark.slow
def test_bench_command_prints_every_field(tmp_path, capsys):
    out = tmp_path / "bench.json"
    rc = main(["bench", str(CONFIG), "--quick", "--warm", "--scaling", "--factors", "1,2",
               "--baseline", "--max-iter", "3", "--json", str(out)])
    assert rc in (0, 1)  # 3 iterations do not converge: exit 1 is the failed-solve code
    text = capsys.readouterr().out
    for label in ("NLP variables", "NLP constraints", "build: model + guess [s]",
                  "build: NLP + solver setup [s]", "build again, same spec, cached [s]",
                  "Ipopt iterations", "solve wall time [s]",
                  "time per iteration [ms]", "function evaluation [s]", "Ipopt internals [s]",
                  "eval f ", "eval g ", "eval grad_f", "eval jac_g", "eval hess_l",
                  "Ipopt CPU per iteration [ms]", "linear solver CPU/iter [ms]",
                  "KKT factorizations/iter", "CPU per factorization [ms]",
                  "back-solves CPU/iter [ms]", "compiled derivatives (codegen)",
                  "max constraint violation", "peak memory [MB]",
                  "warm re-solve (roof +0.02 m)", "mesh refinement", "baseline (Opti",
                  "baseline / cold total time", "baseline / cold CPU time"):
        assert label in text, label
    data = json.loads(out.read_text())
    cold = data["cold"]
    # NLP size of Radau(2) (the config's transcription) from the mesh, derived independently
    # of the builder: stance phases (pinned view, 7 coordinates): x 14, u 6, z 7, p 2 + 3;
    # flights (9): x 18, u 6, z 9, p 3 (the floor/wall/roof parameters, fixed by their
    # bounds); a phase of N intervals has 2N+1 state points (its start and 2 collocation points
    # per interval, the second at the interval's end) and 2N u/z points (the collocation
    # points), plus T; impacts add 2 w.
    sizes = {"stance": (14, 6, 7, 5), "flight": (18, 6, 9, 3)}
    kinds = ["stance", "flight", "stance", "flight", "stance"]
    n_int = [3, 3, 2, 3, 2]

    def nlp_size(uz_points) -> int:  # uz_points(N): u/z points of a phase of N intervals
        return sum(nx * (2 * n + 1) + (nu + nz) * uz_points(n) + np_ + 1
                   for k, n in zip(kinds, n_int, strict=True)
                   for nx, nu, nz, np_ in [sizes[k]]) + 2 * 2

    n_var = nlp_size(lambda n: 2 * n)
    assert cold["n_var"] == n_var
    assert cold["n_intervals"] == sum(n_int)
    assert cold["iterations"] == 3
    # Ipopt's own profile: at least one KKT factorization per iteration
    assert cold["factorizations"] >= 3
    assert 0 < cold["linear_solver_cpu_s"] <= cold["ipopt_cpu_s"]
    assert 0 <= cold["backsolve_cpu_s"] <= cold["linear_solver_cpu_s"]
    assert data["codegen"] == "auto" and cold["compiled_blocks"] == 0  # empty private cache
    assert data["warm"]["factorizations"] >= 1
    assert set(cold["evaluations"]) >= {"f", "g", "grad_f", "jac_g", "hess_l"}
    assert all(cold["evaluations"][k]["calls"] >= 1 for k in ("f", "g", "jac_g", "hess_l"))
    assert data["warm"]["n_var"] == n_var
    assert [s["label"] for s in data["scaling"]] == ["1x", "2x", "2x<1x", "2x coarse"]
    assert data["scaling"][1]["n_intervals"] == 2 * sum(n_int)
    assert data["scaling"][2]["n_var"] == data["scaling"][1]["n_var"]
    # coarse_start = 2: the 1x mesh (3 iterations, the max) solved first, inside the total
    coarse = data["scaling"][3]
    assert coarse["n_var"] == data["scaling"][1]["n_var"]
    assert coarse["coarse_iterations"] == 3 and coarse["coarse_time_s"] > 0
    assert coarse["total_time_s"] > coarse["coarse_time_s"] + coarse["solve_time_s"]
    assert data["scaling"][1]["coarse_iterations"] == 0
    assert "2x coarse" in text and "whole/1x" in text
    # trapezoidal baseline on the same 2N+1 state points per phase, u and z at every one
    assert data["baseline"]["n_var"] == nlp_size(lambda n: 2 * n + 1)
    assert data["baseline_ratio"] > 0 and data["baseline_cpu_ratio"] > 0
    assert 0 <= data["cached_build_s"] < cold["build_time_s"]


def test_ipopt_profile_parses_timing_and_factorizations():
    from catjump_opt.bench import ipopt_profile

    log = ("Number of trial factorizations performed: 1\n"
           "Number of trial factorizations performed: 3\n"
           "OverallAlgorithm....................:      2.500 (sys:      0.100 wall:      2.700)\n"
           " ComputeSearchDirection.............:      1.200 (sys:      0.050 wall:      1.300)\n"
           " LinearSystemBackSolve..............:      0.200 (sys:      0.000 wall:      0.210)\n")
    p = ipopt_profile(log)
    assert p["factorizations"] == 4
    assert p["ipopt_cpu_s"] == pytest.approx(2.6)
    assert p["linear_solver_cpu_s"] == pytest.approx(1.25)
    assert p["backsolve_cpu_s"] == pytest.approx(0.2)
    empty = ipopt_profile("")
    assert empty["factorizations"] == -1 and empty["ipopt_cpu_s"] != empty["ipopt_cpu_s"]


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("cc") is None and shutil.which("gcc") is None,
                    reason="no C compiler")
def test_bench_codegen_comparison(tmp_path, capsys):
    """``--compare-codegen`` compiles the quick mesh's phases into the private cache and
    solves with SX and with C derivatives: the same iterates (3 iterations here)."""
    out = tmp_path / "bench.json"
    main(["bench", str(CONFIG), "--quick", "--compare-codegen", "--max-iter", "3",
          "--json", str(out)])
    text = capsys.readouterr().out
    assert "codegen: cold start with SX" in text
    data = json.loads(out.read_text())
    sx, c = data["codegen_compare"]
    assert (sx["label"], c["label"]) == ("SX", "C")
    assert sx["compiled_blocks"] == 0 and c["compiled_blocks"] == 6  # 5 phases + the rest
    assert c["objective"] == pytest.approx(sx["objective"], rel=1e-9)
    assert c["iterations"] == sx["iterations"] == 3
    assert list((tmp_path / "cache").glob("*.so"))  # written to the private cache only


def test_bench_rejects_bad_factors(capsys):
    with pytest.raises(SystemExit):
        main(["bench", "--factors", "0,2"])
    assert "factors" in capsys.readouterr().err


def test_run_bench_rejects_bad_factor_values():
    from catjump_opt.bench import run_bench

    with pytest.raises(ConfigError, match="factors"):
        run_bench(CONFIG, quick=True, factors=(0,))
    with pytest.raises(ConfigError, match="codegen"):
        run_bench(CONFIG, quick=True, codegen="sometimes")


def test_whole_command_times_fresh_processes(tmp_path):
    """``--whole``: the CLI timed in fresh processes, after an untimed run that writes the
    crouch into the (private) cache; a failing command is an error naming its exit code."""
    from catjump_opt.bench import whole_command_times
    from catjump_opt.errors import CatjumpError

    text = CONFIG.read_text()
    for n, k in (("12", "3"), ("10", "2"), ("5", "2")):
        text = text.replace(f"\nintervals = {n}\n", f"\nintervals = {k}\n")
    small = tmp_path / "small.toml"
    small.write_text(text)
    times = whole_command_times(small, 1)
    assert len(times) == 1 and 0.0 < times[0] < 300.0
    assert list((tmp_path / "cache" / "postures").glob("*.json"))  # the untimed run's crouch
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace("[robot]", "[robot]\nnot_a_key = 1", 1))
    with pytest.raises(CatjumpError, match="exited with 2"):
        whole_command_times(bad, 1)
    with pytest.raises(ConfigError, match="whole"):
        whole_command_times(small, 0)
    with pytest.raises(ConfigError, match="whole"):
        run_bench(small, quick=True, whole=-1)
