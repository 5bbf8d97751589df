"""CSV and JSON writers shared by the paper experiments (atomic: write to temp, rename)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from catjump_opt.io import atomic_write
from catjump_opt.io import write_json as _write_json


def write_csv(path: Path, columns: Sequence[str], data: np.ndarray) -> Path:
    """Write ``data (rows, len(columns))`` with a one-line header of column names (with units)."""
    data = np.atleast_2d(np.asarray(data, float))
    if data.shape[1] != len(columns):
        raise ValueError(f"{path.name}: {len(columns)} columns but data has {data.shape[1]}")
    lines = [",".join(columns)]
    lines += [",".join(f"{v:.10g}" for v in row) for row in data]
    text = "\n".join(lines) + "\n"
    atomic_write(Path(path), lambda fh: fh.write(text))
    return Path(path)


def write_json(path: Path, payload: dict[str, Any]) -> Path:
    """Write ``payload`` (numpy values converted to plain JSON) with sorted keys."""
    _write_json(Path(path), payload, sort_keys=True)
    return Path(path)
