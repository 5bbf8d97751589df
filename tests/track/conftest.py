"""Fixtures of the tracking tests: a small, dynamically consistent run folder."""

import pytest

from catjump_opt.track.synthetic import write_synthetic_run


@pytest.fixture(scope="session")
def synthetic_run(tmp_path_factory):
    """Run folder: the last flight of the jump and the roof landing (simulated, nominal)."""
    return write_synthetic_run(tmp_path_factory.mktemp("synthetic_run") / "run")
