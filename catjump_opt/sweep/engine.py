"""Run a sweep: schedule points (warm starts), execute them, stream rows into results.csv.

Crash safety and resume:

* the worker writes each finished point's row to ``DIR/points/<key>.json`` (atomically) before
  returning it, and checks that file before solving: a point whose result exists is never
  solved again, even when Dask re-runs its task (worker lost before the result was fetched);
* the driver appends each row to ``DIR/results.csv`` and flushes it at once;
* a re-run reads ``results.csv`` (and recovers rows that reached ``points/`` but not the
  table), skips every point whose key is there and retries only the ``status = 'error'`` rows
  (a raised exception or a worker that kept dying - not a solver failure, which is a result).
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable, Mapping
from contextlib import nullcontext
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from catjump_opt.sweep.executor import DaskExecutor, SerialExecutor
from catjump_opt.sweep.neighbours import ParameterSpace, choose_next
from catjump_opt.sweep.progress import Progress
from catjump_opt.sweep.solver import JumpPointSolver
from catjump_opt.sweep.spec import SweepSpec
from catjump_opt.sweep.table import RESULT_COLUMNS, ResultsTable, columns_for

SolvePoint = Callable[[Mapping[str, Any], str | None], Mapping[str, Any]]


@dataclass(frozen=True)
class PointTask:
    """What a worker needs to solve one point (picklable).

    Attributes
    ----------
    key : str
    config : dict
        Resolved problem config mapping.
    warm_dir : str or None
        Absolute run folder of the warm-start source.
    warm_from : str
        Key of the warm-start source (``''`` if cold).
    cache : str
        Absolute path of ``points/<key>.json``.
    solve_point : callable
    """

    key: str
    config: Mapping[str, Any] = field(repr=False)
    warm_dir: str | None
    warm_from: str
    cache: str
    solve_point: SolvePoint = field(repr=False)


def _write_json_atomic(path: Path, data: Mapping[str, Any]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with tmp.open("w") as fh:
        json.dump(data, fh, allow_nan=True)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def run_point(task: PointTask) -> dict[str, Any]:
    """Worker side: the point's row, from its cache file if it was already solved.

    Exceptions of ``solve_point`` are caught and reported as a row with ``status = 'error'``
    (not cached, so a re-run retries them).
    """
    cache = Path(task.cache)
    if cache.exists():
        with cache.open() as fh:
            return json.load(fh)
    t0, c0 = time.perf_counter(), time.process_time()
    try:
        row = dict(task.solve_point(task.config, task.warm_dir))
    except Exception as e:  # noqa: BLE001 - the row reports it
        return {"success": False, "status": "error", "error": f"{type(e).__name__}: {e}",
                "warm_from": task.warm_from, "wall_time_s": time.perf_counter() - t0}
    unknown = set(row) - set(RESULT_COLUMNS)
    if unknown:
        return {"success": False, "status": "error",
                "error": f"solve_point returned unknown keys {sorted(unknown)}",
                "warm_from": task.warm_from, "wall_time_s": time.perf_counter() - t0}
    row.setdefault("warm_used", task.warm_dir is not None)
    row["warm_from"] = task.warm_from
    row["wall_time_s"] = time.perf_counter() - t0
    row["cpu_time_s"] = time.process_time() - c0
    row["success"] = bool(row.get("success", False))
    _write_json_atomic(cache, row)
    return row


@dataclass(frozen=True)
class SweepReport:
    """Summary of one :func:`run_sweep` call.

    Attributes
    ----------
    rows : tuple of dict
        Every point's row (previous runs included), in point order.
    solved : int
        Points finished in this run.
    skipped : int
        Points already done by a previous run.
    failed : int
        Points of this run that did not converge (``success`` false, errors included).
    errors : int
        Points of this run with ``status = 'error'``.
    wall_time_s : float
    results : Path
        ``results.csv``.
    figure : Path or None
        ``feasibility_map.png`` when written.
    """

    rows: tuple[dict[str, Any], ...]
    solved: int
    skipped: int
    failed: int
    errors: int
    wall_time_s: float
    results: Path
    figure: Path | None = None

    def iteration_summary(self) -> dict[str, Any]:
        """Mean Ipopt iterations of the warm-started and of the cold-started points."""
        warm = [r["iterations"] for r in self.rows if r.get("warm_used") and
                r.get("iterations") is not None]
        cold = [r["iterations"] for r in self.rows if not r.get("warm_used") and
                r.get("iterations") is not None]
        return {"warm_points": len(warm), "warm_mean": sum(warm) / len(warm) if warm else None,
                "cold_points": len(cold), "cold_mean": sum(cold) / len(cold) if cold else None}


def _row_for(spec_point, row: Mapping[str, Any], out: Path) -> dict[str, Any]:
    full: dict[str, Any] = {"key": spec_point.key, "variant": spec_point.variant}
    full.update({p: v for p, v in spec_point.values})
    full.update({k: row.get(k) for k in RESULT_COLUMNS})
    for k, v in full.items():  # an empty cell reads back as None: the same in memory
        if v == "":
            full[k] = None
    rd = full.get("run_dir")
    if rd:
        try:
            full["run_dir"] = str(Path(rd).resolve().relative_to(out.resolve()))
        except ValueError:
            pass
    return full


def run_sweep(spec: SweepSpec, out: str | Path, *, solve_point: SolvePoint | None = None,
              executor: SerialExecutor | DaskExecutor | None = None, warm: bool | None = None,
              progress: bool = True, plot: bool = True) -> SweepReport:
    """Solve every point of ``spec`` not yet in ``out/results.csv``.

    Parameters
    ----------
    spec : SweepSpec
    out : path
        Sweep folder: ``results.csv``, ``points/``, ``runs/`` and ``feasibility_map.png``.
    solve_point : callable, optional
        ``solve_point(config, warm_dir) -> row`` (picklable for Dask).  Default
        :class:`~catjump_opt.sweep.solver.JumpPointSolver` writing into ``out/runs``.
    executor : SerialExecutor or DaskExecutor, optional
        Entered here if it was not.  Default: serial.
    warm : bool, optional
        Warm-start from the nearest solved point; default ``spec.warm_start``.
    progress : bool
        Show the progress bar/line on stderr.
    plot : bool
        Write ``feasibility_map.png`` at the end (when the sweep has a plottable shape).
    """
    t0 = time.perf_counter()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    cache_dir = out / "points"
    solve_point = solve_point or JumpPointSolver(str((out / "runs").resolve()))
    warm = spec.warm_start if warm is None else warm
    table = ResultsTable(out / "results.csv", columns_for(spec.paths))
    by_key = {p.key: p for p in spec.points}

    previous = table.read()
    kept = [r for r in previous if r.get("status") != "error"]
    if len(kept) != len(previous) or table.dropped_lines:
        table.rewrite(kept)
    done: dict[str, dict[str, Any]] = {r["key"]: r for r in kept}
    for key, p in by_key.items():  # rows that reached points/ but not the table
        cache = cache_dir / f"{key}.json"
        if key not in done and cache.exists():
            with cache.open() as fh:
                row = _row_for(p, json.load(fh), out)
            table.append(row)
            done[key] = row

    space = ParameterSpace.of(spec.points)
    index_of = {p.key: p.index for p in spec.points}
    solved = {index_of[k] for k, r in done.items()
              if k in index_of and r.get("success") and r.get("run_dir")}
    pending = {p.index for p in spec.points if p.key not in done}
    busy: set[int] = set()
    n_skipped = len(spec.points) - len(pending)

    def tasks():
        while pending:
            i, src = choose_next(space, pending, solved, busy, warm=warm,
                                 radius=spec.warm_radius)
            pending.discard(i)
            busy.add(i)
            p = spec.points[i]
            warm_dir = warm_from = None
            if src is not None:
                srow = done[spec.points[src].key]
                warm_dir = str((out / srow["run_dir"]).resolve())
                warm_from = spec.points[src].key
            yield PointTask(key=p.key, config=p.config, warm_dir=warm_dir,
                            warm_from=warm_from or "",
                            cache=str((cache_dir / f"{p.key}.json").resolve()),
                            solve_point=solve_point)

    bar = Progress(len(pending), enabled=progress)
    n_failed = n_errors = n_solved = 0
    executor = executor or SerialExecutor()
    context = nullcontext(executor) if executor.opened else executor
    try:
        with context:
            for outcome in executor.map_unordered(run_point, tasks()):
                task: PointTask = outcome.item
                p = by_key[task.key]
                if outcome.ok:
                    row = outcome.value
                else:
                    row = {"success": False, "status": "error", "warm_from": task.warm_from,
                           "error": f"{type(outcome.error).__name__}: {outcome.error}"}
                full = _row_for(p, row, out)
                table.append(full)
                done[p.key] = full
                busy.discard(p.index)
                n_solved += 1
                if full.get("success") and full.get("run_dir"):
                    solved.add(p.index)
                else:
                    n_failed += 1
                    n_errors += int(full.get("status") == "error")
                bar.update(failed=not full.get("success"))
    finally:
        bar.close()

    rows = tuple(done[p.key] for p in spec.points if p.key in done)
    figure = None
    if plot:
        from catjump_opt.sweep.plot import feasibility_map

        figure = feasibility_map(spec, rows, out / "feasibility_map.png")
    return SweepReport(rows=rows, solved=n_solved, skipped=n_skipped, failed=n_failed,
                       errors=n_errors, wall_time_s=time.perf_counter() - t0,
                       results=table.path, figure=figure)
