"""Every test of catjump_opt.ocp gets an empty, private derivative cache.

Code generation (``catjump_opt.ocp.assembly``) reads and writes ``$CATJUMP_CACHE_DIR``: pointing
it at a temporary folder keeps the tests independent of the user's cache and makes sure they
never write into it.
"""

import pytest


@pytest.fixture(autouse=True)
def _private_codegen_cache(tmp_path_factory, monkeypatch):
    monkeypatch.setenv("CATJUMP_CACHE_DIR", str(tmp_path_factory.mktemp("catjump_cache")))
    monkeypatch.delenv("CATJUMP_CODEGEN", raising=False)
