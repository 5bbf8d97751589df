"""``results.csv``: one row per sweep point, appended and flushed as points finish.

Columns, in order::

    key            stable hash of the point's resolved config (see spec.config_key)
    variant        variant name (empty without variants)
    <path>...      the varied values, one column per parameter path (lists as JSON)
    success        true/false: Ipopt converged (an infeasible problem is a valid result)
    status         Ipopt status, or 'error' when the solve raised / the worker kept dying
    objective      objective value (effort [N²·m²·s] for objective = "effort")
    iterations     Ipopt iterations of the accepted solve
    iterations_total  all iterations spent on the point (a failed warm start + cold retry)
    iterations_cold   iterations of a cold solve of the point, when one was made
    warm_from      key of the point whose solution warm-started this one (empty if cold)
    warm_used      true when the accepted solve was warm-started
    solve_time_s   Ipopt wall time of the accepted solve [s]
    wall_time_s    wall time of the whole point on its worker (build, solves, export) [s]
    cpu_time_s     CPU time of the worker process on the point [s] (independent of other load)
    peak_torque_Nm     max |tau| over the motion [N·m]
    peak_friction_ratio  max |f_t| / f_n over the stance knots [-]
    run_dir        run folder (relative to the sweep folder when inside it)
    error          exception text for status 'error' (such rows are retried on re-run)

Booleans are written ``true``/``false``, missing values as empty cells (read back as None;
the rows in memory use None as well).
"""

from __future__ import annotations

import csv
import json
import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from catjump_opt.errors import CatjumpError

HEAD_COLUMNS = ("key", "variant")
RESULT_COLUMNS = ("success", "status", "objective", "iterations", "iterations_total",
                  "iterations_cold", "warm_from", "warm_used", "solve_time_s", "wall_time_s",
                  "cpu_time_s", "peak_torque_Nm", "peak_friction_ratio", "run_dir", "error")
BOOL_COLUMNS = ("success", "warm_used")
INT_COLUMNS = ("iterations", "iterations_total", "iterations_cold")
STR_COLUMNS = ("key", "variant", "status", "warm_from", "run_dir", "error")


def columns_for(paths: Sequence[str]) -> tuple[str, ...]:
    """Header of a sweep varying ``paths``."""
    clash = set(paths) & set(HEAD_COLUMNS + RESULT_COLUMNS)
    if clash:
        raise CatjumpError(f"parameter path(s) {sorted(clash)} clash with result columns")
    return HEAD_COLUMNS + tuple(paths) + RESULT_COLUMNS


def format_cell(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else str(v)
    if isinstance(v, (list, dict)):
        return json.dumps(v, separators=(",", ":"))
    return str(v)


def parse_cell(column: str, text: str) -> Any:
    """Inverse of :func:`format_cell` for one column."""
    if text == "":
        return None
    if column in BOOL_COLUMNS:
        return text == "true"
    if column in INT_COLUMNS:
        return int(text)
    if column in STR_COLUMNS:
        return text
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        try:
            return float(text)  # inf, nan
        except ValueError:
            return text


class ResultsTable:
    """Append-only CSV of sweep rows (one instance per sweep run; not shared by processes).

    Parameters
    ----------
    path : Path
        ``results.csv``.
    columns : tuple of str
        See :func:`columns_for`.
    """

    def __init__(self, path: str | Path, columns: Sequence[str]):
        self.path = Path(path)
        self.columns = tuple(columns)
        #: Lines cut by a crash that the last :meth:`read` skipped.
        self.dropped_lines = 0

    def read(self) -> list[dict[str, Any]]:
        """Rows already in the file (parsed), ``[]`` if there is none.

        Raises
        ------
        CatjumpError
            If the file's header differs (another sweep wrote it).
        """
        self.dropped_lines = 0
        if not self.path.exists():
            return []
        with self.path.open(newline="") as fh:
            reader = csv.reader(fh)
            header = next(reader, None)
            if header is None:
                return []
            if tuple(header) != self.columns:
                raise CatjumpError(f"{self.path}: written by a different sweep (columns "
                                   f"{header} != {list(self.columns)}); use another --out")
            rows = []
            for line in reader:
                if len(line) != len(self.columns):  # a line cut by a crash
                    self.dropped_lines += 1
                    continue
                rows.append({c: parse_cell(c, t) for c, t in zip(self.columns, line,
                                                                  strict=True)})
        return rows

    def rewrite(self, rows: Sequence[Mapping[str, Any]]) -> None:
        """Replace the file's content by ``rows`` (atomically)."""
        tmp = self.path.with_name(f".{self.path.name}.tmp")
        with tmp.open("w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(self.columns)
            for r in rows:
                w.writerow([format_cell(r.get(c)) for c in self.columns])
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, self.path)

    def append(self, row: Mapping[str, Any]) -> None:
        """Append one row and flush it to disk (a crash after this loses nothing)."""
        new = not self.path.exists() or self.path.stat().st_size == 0
        if not new:
            with self.path.open("rb") as fh:  # repair a last line cut by a crash
                fh.seek(-1, os.SEEK_END)
                cut = fh.read(1) != b"\n"
        with self.path.open("a", newline="") as fh:
            w = csv.writer(fh)
            if new:
                w.writerow(self.columns)
            elif cut:
                fh.write("\r\n")
            w.writerow([format_cell(row.get(c)) for c in self.columns])
            fh.flush()
            os.fsync(fh.fileno())


def read_results(path: str | Path) -> list[dict[str, Any]]:
    """Rows of a ``results.csv`` (any sweep), values parsed back to Python types."""
    path = Path(path)
    with path.open(newline="") as fh:
        header = next(csv.reader(fh), None)
    if header is None:
        return []
    return ResultsTable(path, header).read()
