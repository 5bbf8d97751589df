"""Shared test set-up: make ``tests/reference.py`` importable from every test folder, and keep
catjump_opt's on-disk caches (compiled derivatives, selected crouches) in a temporary folder for
the session (one for all xdist workers), so tests never write to the user's cache nor read what
an earlier version left."""

import atexit
import os
import shutil
import sys
import tempfile
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
sys.path.insert(0, str(Path(__file__).resolve().parent))

# One cache folder for the whole run, shared by pytest-xdist's workers (they inherit the
# environment of the controller, which loads this file first): a library compiled by one worker
# is not compiled again by the other.  Only the process that made it removes it.
_OWNER = "CATJUMP_TEST_CACHE_OWNER"
if os.environ.get(_OWNER) is None:
    _CACHE = tempfile.mkdtemp(prefix="catjump_test_cache_")
    os.environ["CATJUMP_CACHE_DIR"] = _CACHE
    os.environ[_OWNER] = str(os.getpid())
    atexit.register(shutil.rmtree, _CACHE, ignore_errors=True)
# the tests compare compiled and SX derivatives, not their speed: gcc -O0 compiles ~4x faster
# than the default -O1 (tests/ocp/test_ocp_codegen.py checks -O1 once)
os.environ.setdefault("CATJUMP_CC_OPT", "-O0")
# tests monkeypatch the builders of a problem (the posture search, the IK, phase parts): a
# problem read back from the disk cache would bypass them.  tests/jump/test_problem_cache.py
# turns it on where it is the subject.
os.environ.setdefault("CATJUMP_PROBLEM_CACHE", "off")
