"""CSV and JSON writers shared by the paper experiments (atomic: write to temp, rename)."""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np


def _atomic_write(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.")
    try:
        with os.fdopen(fd, "w") as fh:
            fh.write(text)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def write_csv(path: Path, columns: Sequence[str], data: np.ndarray) -> Path:
    """Write ``data (rows, len(columns))`` with a one-line header of column names (with units)."""
    data = np.atleast_2d(np.asarray(data, float))
    if data.shape[1] != len(columns):
        raise ValueError(f"{path.name}: {len(columns)} columns but data has {data.shape[1]}")
    lines = [",".join(columns)]
    lines += [",".join(f"{v:.10g}" for v in row) for row in data]
    _atomic_write(Path(path), "\n".join(lines) + "\n")
    return Path(path)


def _plain(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _plain(obj.tolist())
    if isinstance(obj, (np.floating, float)):
        return float(obj)
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (np.bool_,)):
        return bool(obj)
    return obj


def write_json(path: Path, payload: dict[str, Any]) -> Path:
    """Write ``payload`` (numpy values converted to plain JSON) with sorted keys."""
    _atomic_write(Path(path), json.dumps(_plain(payload), indent=2, sort_keys=True) + "\n")
    return Path(path)
