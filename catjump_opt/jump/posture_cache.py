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

The key poses of the cold guess (:func:`catjump_opt.jump.poses.solve_pose`, four small IK
solves of ~0.3 s together) are cached the same way in ``<cache_dir>/poses/<sha>.json``: the key
lists every input of the solve (robot, environment, joint limits, smoothing, target, start
point, margin), and the hash covers the source of the modules that compute it
(``jump/poses.py`` and the model's kinematics); :func:`load_pose` and :func:`store_pose`.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import numpy as np

from catjump_opt import __version__
from catjump_opt.jump.problem_cache import env_switch, source_digest
from catjump_opt.ocp.assembly import cache_dir

#: Environment variable: ``off`` disables the posture cache.
POSTURE_CACHE_ENV = "CATJUMP_POSTURE_CACHE"
_SOURCES = ("model/manipulability.py", "model/transform.py", "jump/problem.py")
_POSE_SOURCES = ("jump/poses.py", "model/coordinates.py", "model/robot.py", "model/chain.py",
                 "model/contact.py")


def enabled() -> bool:
    """False when ``$CATJUMP_POSTURE_CACHE`` is ``off`` (or ``0``/``no``)."""
    return env_switch(POSTURE_CACHE_ENV)


def posture_file(key: str) -> Path:
    """Cache file of a :func:`~catjump_opt.jump.problem.posture_key` string."""
    return _file(key, "postures", _SOURCES)


def pose_file(key: str) -> Path:
    """Cache file of a key pose's key string (:func:`catjump_opt.jump.poses.pose_key`)."""
    return _file(key, "poses", _POSE_SOURCES)


def _file(key: str, folder: str, sources: tuple[str, ...]) -> Path:
    h = hashlib.sha256()
    h.update(key.encode())
    h.update(__version__.encode())
    h.update(source_digest(*sources))
    return cache_dir() / folder / f"{h.hexdigest()}.json"


def load(key: str) -> tuple[np.ndarray, str] | None:
    """``(q0 (12,) [m, rad], source)`` cached for ``key``, or None."""
    data = _read(posture_file(key), key, 12)
    if data is None or "source" not in data[1]:
        return None
    return data[0], str(data[1]["source"])


def store(key: str, q: np.ndarray, source: str) -> None:
    """Write ``(q, source)`` for ``key`` (atomically; errors ignored)."""
    _write(posture_file(key), key, q, {"source": source})


def load_pose(key: str) -> np.ndarray | None:
    """Minimal coordinates (9,) [m, rad] of the key pose cached for ``key``, or None."""
    data = _read(pose_file(key), key, 9)
    return None if data is None else data[0]


def store_pose(key: str, qm: np.ndarray) -> None:
    """Write the key pose ``qm`` (9,) for ``key`` (atomically; errors ignored)."""
    _write(pose_file(key), key, qm, {})


def _read(path: Path, key: str, n: int) -> tuple[np.ndarray, dict] | None:
    """``(q (n,), the file's data)`` when ``path`` holds ``key`` and n finite values."""
    if not enabled():
        return None
    try:
        data = json.loads(path.read_text())
        q = np.array(data["q"], dtype=float)
        if q.shape != (n,) or not np.all(np.isfinite(q)) or data.get("key") != key:
            return None
        return q, data
    except (OSError, ValueError, KeyError, TypeError):
        return None


def _write(path: Path, key: str, q: np.ndarray, extra: dict) -> None:
    if not enabled():
        return
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(json.dumps({"key": key, "q": [float(v) for v in q], **extra}))
        os.replace(tmp, path)
    except OSError:
        pass
