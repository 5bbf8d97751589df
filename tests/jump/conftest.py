"""Shared fixture of the jump tests: the wall-and-roof problem, built once."""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest

from catjump_opt.config import parse_config
from catjump_opt.jump.problem import build_jump_problem

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="session")
def wall_jump():
    """``build_jump_problem`` of ``problems/wall_roof_jump.toml`` (one crouch search)."""
    raw = tomllib.loads((ROOT / "problems" / "wall_roof_jump.toml").read_text())
    return build_jump_problem(parse_config(raw))
