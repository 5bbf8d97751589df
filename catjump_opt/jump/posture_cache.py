"""On-disk cache of the selected initial crouch (the manipulability search, ~2 s per build).

The crouch of ``[initial] posture = "manipulability"`` depends only on what
:func:`catjump_opt.jump.problem.posture_key` lists (robot, floor, wall, torque and joint limits,
the ``[initial]`` table) and is deterministic (a seeded search), so a later process building a
problem with the same inputs reads it back instead of searching again.  The file name is a
SHA-256 of that key, of the package version and of the source of the modules that compute the
crouch (``model/manipulability.py``, ``model/transform.py``, ``jump/problem.py``): editing any
of them invalidates the cache.

Location: ``<cache_dir>/postures/<sha>.json`` with ``cache_dir`` as for the compiled
derivatives (``$CATJUMP_CACHE_DIR``, else ``$XDG_CACHE_HOME/catjump_opt``, else
``~/.cache/catjump_opt``).  ``$CATJUMP_POSTURE_CACHE=off`` disables reading and writing.
A missing, unreadable or malformed file is a cache miss; a failed write is ignored (the
posture is then searched again next time).  The values round-trip exactly (JSON floats are
written with ``repr``).
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import numpy as np

from catjump_opt import __version__
from catjump_opt.ocp.assembly import cache_dir

#: Environment variable: ``off`` disables the posture cache.
POSTURE_CACHE_ENV = "CATJUMP_POSTURE_CACHE"
_SOURCES = ("model/manipulability.py", "model/transform.py", "jump/problem.py")


def enabled() -> bool:
    """False when ``$CATJUMP_POSTURE_CACHE`` is ``off`` (or ``0``/``no``)."""
    return os.environ.get(POSTURE_CACHE_ENV, "").strip().lower() not in ("off", "0", "no")


def posture_file(key: str) -> Path:
    """Cache file of a :func:`~catjump_opt.jump.problem.posture_key` string."""
    root = Path(__file__).resolve().parent.parent
    h = hashlib.sha256()
    h.update(key.encode())
    h.update(__version__.encode())
    for rel in _SOURCES:
        h.update((root / rel).read_bytes())
    return cache_dir() / "postures" / f"{h.hexdigest()}.json"


def load(key: str) -> tuple[np.ndarray, str] | None:
    """``(q0 (12,) [m, rad], source)`` cached for ``key``, or None."""
    if not enabled():
        return None
    try:
        data = json.loads(posture_file(key).read_text())
        q = np.array(data["q"], dtype=float)
        if q.shape != (12,) or not np.all(np.isfinite(q)) or data.get("key") != key:
            return None
        return q, str(data["source"])
    except (OSError, ValueError, KeyError, TypeError):
        return None


def store(key: str, q: np.ndarray, source: str) -> None:
    """Write ``(q, source)`` for ``key`` (atomically; errors ignored)."""
    if not enabled():
        return
    path = posture_file(key)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(json.dumps({"key": key, "q": [float(v) for v in q], "source": source}))
        os.replace(tmp, path)
    except OSError:
        pass
