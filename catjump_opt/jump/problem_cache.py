"""On-disk cache of built jump problems (:func:`catjump_opt.jump.problem.build_jump_problem`).

Building the wall jump's :class:`~catjump_opt.jump.problem.JumpProblem` takes ~0.4 s per
command: the three coordinate views are symbolic differentiation of the robot's kinematics
(0.2 s), the five phases' constraint Functions and the spec's checks another 0.2 s.  The
build is deterministic, so a later process with the same inputs unpickles it instead
(CasADi Functions pickle as their serialization): ~0.1 s.

The file name is a SHA-256 of the pickled :class:`~catjump_opt.config.ProblemConfig` (every
input of the build; a config that pickles differently is only a miss), the versions of the
package, CasADi, numpy and Python, and the source of every module of the package: editing
any of them invalidates the cache.  The crouch inside comes from the posture search or its
own cache (:mod:`catjump_opt.jump.posture_cache`), as a fresh build would give it.

Location: ``<cache_dir>/problems/<sha>.pkl.z`` (``cache_dir`` as for the compiled
derivatives), zlib-compressed (~0.7 MB for the wall jump); the :data:`MAX_FILES` most recent
are kept.  ``$CATJUMP_PROBLEM_CACHE=off`` disables reading and writing.  A missing,
unreadable or mismatching file is a miss; a failed write is ignored.  Only builds without a
caller's :class:`~catjump_opt.jump.problem.JumpCache` use it (a sweep or a warm re-solve
already shares its views in the process).
"""

from __future__ import annotations

import functools
import hashlib
import os
import pickle
import sys
import tempfile
import zlib
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from catjump_opt import __version__
from catjump_opt.ocp.assembly import cache_dir

if TYPE_CHECKING:
    from catjump_opt.config import ProblemConfig
    from catjump_opt.jump.problem import JumpProblem

#: Environment variable: ``off`` disables the problem cache.
PROBLEM_CACHE_ENV = "CATJUMP_PROBLEM_CACHE"
#: Files kept in ``<cache_dir>/problems`` (the oldest are removed after a write).
MAX_FILES = 64


def env_switch(name: str) -> bool:
    """False when the environment variable ``name`` is ``off``, ``0`` or ``no`` (any case)."""
    return os.environ.get(name, "").strip().lower() not in ("off", "0", "no")


def enabled() -> bool:
    """False when ``$CATJUMP_PROBLEM_CACHE`` is ``off`` (or ``0``/``no``)."""
    return env_switch(PROBLEM_CACHE_ENV)


@functools.lru_cache(maxsize=8)
def source_digest(*parts: str) -> bytes:
    """SHA-256 of the package's modules under ``parts`` (paths relative to the package, a
    folder or a file; none: the whole package), paths and contents, read once per process."""
    root = Path(__file__).resolve().parent.parent
    files = sorted(f for part in (parts or (".",))
                   for f in ((root / part).rglob("*.py") if (root / part).is_dir()
                             else [root / part]))
    h = hashlib.sha256()
    for path in files:
        h.update(str(path.relative_to(root)).encode())
        h.update(path.read_bytes())
    return h.digest()


def problem_key(cfg: ProblemConfig) -> str:
    """The cache key (hex SHA-256) of the problem that ``cfg`` builds."""
    h = hashlib.sha256()
    h.update(pickle.dumps(cfg, protocol=5))
    versions = (__version__, ca.__version__, np.__version__, sys.version_info[:2])
    h.update(repr(versions).encode())
    h.update(source_digest())
    return h.hexdigest()


def problem_file(cfg: ProblemConfig) -> Path:
    """Cache file of the problem of ``cfg``."""
    return cache_dir() / "problems" / f"{problem_key(cfg)}.pkl.z"


def load(cfg: ProblemConfig) -> JumpProblem | None:
    """The cached problem of ``cfg`` (its ``config`` is ``cfg`` itself), or None."""
    if not enabled():
        return None
    path = problem_file(cfg)
    try:
        key, problem = pickle.loads(zlib.decompress(path.read_bytes()))
    except Exception:  # noqa: BLE001 - any unreadable file is a miss
        return None
    if key != path.name.split(".")[0]:
        return None
    try:
        os.utime(path)  # recently used: kept by the pruning of store()
    except OSError:
        pass
    return replace(problem, config=cfg)


def store(cfg: ProblemConfig, problem: JumpProblem) -> None:
    """Write ``problem`` for ``cfg`` (atomically), then keep the newest :data:`MAX_FILES`."""
    if not enabled():
        return
    path = problem_file(cfg)
    try:
        blob = zlib.compress(pickle.dumps((path.name.split(".")[0], problem), protocol=5), 1)
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=".tmp-", dir=path.parent)
        with os.fdopen(fd, "wb") as fh:
            fh.write(blob)
        os.replace(tmp, path)
        files = sorted(path.parent.glob("*.pkl.z"), key=lambda p: p.stat().st_mtime)
        for old in files[:-MAX_FILES]:
            old.unlink(missing_ok=True)
    except Exception:  # noqa: BLE001 - the cache is an optimisation, never an error
        return
