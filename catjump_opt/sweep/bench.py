"""Benchmark: a 16-point sweep serially and on a 2-worker LocalCluster, cold and warm.

Run ``python -m catjump_opt.sweep.bench [--points 16] [--workers 2] [--intervals 3]
[--out DIR]``.  The sweep varies ``environment.roof_y`` over ``[0.40, 0.55]`` m on
``problems/roof_direct.toml`` with every phase cut to ``--intervals`` collocation intervals.
Each mode runs into a fresh folder ``DIR/<mode>``; the figures go to ``DIR/bench.json`` and
stdout:

* speed-up = wall time serial / wall time Dask, both cold (the same solves);
* the machine's parallel efficiency just before each mode (busy loops in ``--workers``
  processes, :func:`parallel_efficiency`): other load on the machine caps the speed-up;
* warm-start effect = Ipopt iterations of the warm run vs the cold run, per point and in total.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import tempfile
import time
from pathlib import Path

from catjump_opt.sweep.engine import run_sweep
from catjump_opt.sweep.executor import DaskExecutor, SerialExecutor
from catjump_opt.sweep.spec import load_sweep

MODES = ("dask-cold", "dask-warm", "serial-cold", "serial-warm")
DEFAULT_BASE = Path(__file__).resolve().parents[2] / "problems" / "roof_direct.toml"


def _spin(n: int) -> float:
    t = time.perf_counter()
    x = 0
    for i in range(n):
        x += i * i
    return time.perf_counter() - t


def parallel_efficiency(workers: int, n: int = 10_000_000) -> float:
    """Calibration of the machine at this moment: ``workers`` x (time of one busy loop) /
    (time of ``workers`` such loops in parallel processes).  ~``workers`` on an idle machine;
    less when other processes compete for the cores.  The sweep's speed-up cannot beat it."""
    import multiprocessing as mp

    one = _spin(n)
    with mp.get_context("spawn").Pool(workers) as pool:
        t = time.perf_counter()
        pool.map(_spin, [n] * workers)
        many = time.perf_counter() - t
    return workers * one / many


def _sweep_file(folder: Path, base: Path, points: int, intervals: int) -> Path:
    path = folder / "bench_sweep.toml"
    path.write_text(
        "[sweep]\n"
        f'name = "bench"\nbase = {json.dumps(str(base))}\n'
        f'set = {{ "phases[*].intervals" = {intervals} }}\n'
        "[[parameters]]\n"
        'path = "environment.roof_y"\n'
        f"values = {{ start = 0.40, stop = 0.55, num = {points} }}\n")
    return path


def run_bench(out: Path, points: int = 16, workers: int = 2, intervals: int = 3,
              base: Path = DEFAULT_BASE, modes: tuple[str, ...] = MODES) -> dict:
    """Run the benchmark modes; returns (and writes) the figures."""
    out.mkdir(parents=True, exist_ok=True)
    spec = load_sweep(_sweep_file(out, base, points, intervals))
    figures: dict = {"points": points, "workers": workers, "intervals": intervals,
                     "base": str(base), "cpu_count": os.cpu_count(), "modes": {}}
    for mode in modes:
        figures.setdefault("parallel_efficiency_before", {})[mode] = parallel_efficiency(workers)
        kind, warmth = mode.split("-")
        folder = out / mode
        if folder.exists():
            shutil.rmtree(folder)
        ex = DaskExecutor(workers=workers) if kind == "dask" else SerialExecutor()
        load_before = os.getloadavg()[0]
        t0 = time.perf_counter()
        with ex:  # the cluster start-up is part of the Dask wall time
            rep = run_sweep(spec, folder, executor=ex, warm=warmth == "warm", progress=True,
                            plot=False)
        wall = time.perf_counter() - t0
        rows = rep.rows
        figures["modes"][mode] = {
            "wall_time_s": wall,
            "converged": sum(bool(r["success"]) for r in rows),
            "iterations_total": sum(r["iterations_total"] or 0 for r in rows),
            "iterations": {f"{r['environment.roof_y']:.3f}": r["iterations"] for r in rows},
            "warm_started": sum(bool(r["warm_used"]) for r in rows),
            "point_wall_time_s_mean": sum(r["wall_time_s"] or 0 for r in rows) / len(rows),
            "point_cpu_time_s_mean": sum(r["cpu_time_s"] or 0 for r in rows) / len(rows),
            # busy fraction of the worker slots: sum of point wall times / (slots * wall)
            "utilisation": sum(r["wall_time_s"] or 0 for r in rows)
            / ((workers if kind == "dask" else 1) * wall),
            # other processes on the machine skew the comparison: recorded alongside
            "load_average_1min": [load_before, os.getloadavg()[0]],
        }
        f = figures["modes"][mode]
        print(f"{mode}: {wall:.1f} s, {f['converged']}/{len(rows)} converged, "
              f"{f['iterations_total']} iterations, load {f['load_average_1min'][0]:.1f} -> "
              f"{f['load_average_1min'][1]:.1f}", flush=True)
    m = figures["modes"]
    if "serial-cold" in m and "dask-cold" in m:
        figures["speedup_cold"] = m["serial-cold"]["wall_time_s"] / m["dask-cold"]["wall_time_s"]
    if "serial-cold" in m and "dask-cold" in m:
        # what the speed-up would be without other processes on the machine: the measured
        # utilisation times the workers, scaled by the CPU time per point of both runs
        figures["speedup_cold_cpu_bound_estimate"] = (
            m["dask-cold"]["utilisation"] * workers
            * m["serial-cold"]["point_cpu_time_s_mean"] / m["dask-cold"]["point_cpu_time_s_mean"])
    if "serial-warm" in m and "dask-warm" in m:
        figures["speedup_warm"] = m["serial-warm"]["wall_time_s"] / m["dask-warm"]["wall_time_s"]
    for kind in ("serial", "dask"):
        if f"{kind}-cold" in m and f"{kind}-warm" in m:
            figures[f"iteration_ratio_{kind}"] = (m[f"{kind}-warm"]["iterations_total"]
                                                  / m[f"{kind}-cold"]["iterations_total"])
    (out / "bench.json").write_text(json.dumps(figures, indent=2))
    return figures


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m catjump_opt.sweep.bench", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--points", type=int, default=16)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--intervals", type=int, default=3)
    ap.add_argument("--base", type=Path, default=DEFAULT_BASE)
    ap.add_argument("--modes", default=",".join(MODES),
                    help=f"comma-separated subset of {', '.join(MODES)}")
    ap.add_argument("--out", type=Path, default=None,
                    help="output folder (default: a temporary folder)")
    args = ap.parse_args(argv)
    modes = tuple(m.strip() for m in args.modes.split(",") if m.strip())
    bad = [m for m in modes if m not in MODES]
    if bad:
        ap.error(f"unknown mode(s) {bad}; choose from {MODES}")
    out = args.out or Path(tempfile.mkdtemp(prefix="catjump_sweep_bench_"))
    figures = run_bench(out, args.points, args.workers, args.intervals, args.base, modes)
    print("machine parallel efficiency (busy loops in", args.workers, "processes):",
          ", ".join(f"{v:.2f}" for v in figures["parallel_efficiency_before"].values()))
    for k in ("speedup_cold", "speedup_cold_cpu_bound_estimate", "speedup_warm",
              "iteration_ratio_serial", "iteration_ratio_dask"):
        if k in figures:
            print(f"{k}: {figures[k]:.2f}")
    print(out / "bench.json")
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
