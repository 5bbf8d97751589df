"""Fixtures of the plotting tests: synthetic run folders in ``tmp_path``; Agg backend."""

from __future__ import annotations

from pathlib import Path

import matplotlib
import pytest

matplotlib.use("Agg")

from plot_fixtures import make_jump_run, make_linear_csv  # noqa: E402


@pytest.fixture
def jump_run(tmp_path: Path) -> Path:
    """Folder with ``trajectory.csv`` + ``solution.json`` of the synthetic jump."""
    return make_jump_run(tmp_path / "run")


@pytest.fixture
def linear_csv(tmp_path: Path) -> Path:
    return make_linear_csv(tmp_path / "linear.csv")


@pytest.fixture
def make_run():
    """Factory ``make_run(folder, **kw)`` of synthetic jump folders."""
    return make_jump_run
