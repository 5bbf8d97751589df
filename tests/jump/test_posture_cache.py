"""The on-disk cache of the selected crouch (:mod:`catjump_opt.jump.posture_cache`).

Reference: the manipulability search run directly; a cached read must return exactly its
result without searching again (the search is replaced by a function that fails).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from catjump_opt.config import load_config
from catjump_opt.jump import posture_cache, problem
from catjump_opt.model.coordinates import build_view
from catjump_opt.model.manipulability import select_initial_posture

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def setup():
    cfg = load_config(ROOT / "problems/wall_roof_jump.toml")
    minimal = build_view("minimal", cfg.robot)
    direct = problem.select_initial_posture_for(cfg, minimal, select_initial_posture)
    return cfg, minimal, direct


def _no_search(*args, **kwargs):
    raise AssertionError("the posture search ran although the crouch is cached")


def test_second_build_reads_the_crouch_without_searching(setup, tmp_path, monkeypatch):
    cfg, minimal, (q_direct, src_direct) = setup
    monkeypatch.setenv("CATJUMP_CACHE_DIR", str(tmp_path))
    q1, src1 = problem._initial_posture(cfg, minimal)
    files = list((tmp_path / "postures").glob("*.json"))
    assert len(files) == 1
    np.testing.assert_array_equal(q1, q_direct)
    assert src1 == src_direct
    monkeypatch.setattr(problem, "select_initial_posture_for", _no_search)
    q2, src2 = problem._initial_posture(cfg, minimal)
    np.testing.assert_array_equal(q2, q_direct)  # bit for bit
    assert src2 == src_direct


def test_other_inputs_miss_and_garbage_is_ignored(setup, tmp_path, monkeypatch):
    cfg, minimal, (q_direct, _) = setup
    monkeypatch.setenv("CATJUMP_CACHE_DIR", str(tmp_path))
    key = problem.posture_key(cfg)
    moved = dataclasses.replace(cfg, initial={**cfg.initial, "rear_toe_x": 0.2})
    assert posture_cache.posture_file(key) != posture_cache.posture_file(
        problem.posture_key(moved))
    # the roof is not an input of the crouch: same file
    roof = dataclasses.replace(cfg, env=dataclasses.replace(cfg.env, roof_y=0.6))
    assert posture_cache.posture_file(problem.posture_key(roof)) == posture_cache.posture_file(key)
    path = posture_cache.posture_file(key)
    path.parent.mkdir(parents=True)
    path.write_text("{not json")
    assert posture_cache.load(key) is None
    path.write_text('{"key": "other", "q": [0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0], "source": "x"}')
    assert posture_cache.load(key) is None  # a hash collision or a tampered file: a miss
    posture_cache.store(key, q_direct, "s")
    np.testing.assert_array_equal(posture_cache.load(key)[0], q_direct)


def test_the_cache_can_be_switched_off(setup, tmp_path, monkeypatch):
    _, _, (q_direct, _) = setup
    monkeypatch.setenv("CATJUMP_CACHE_DIR", str(tmp_path))
    monkeypatch.setenv("CATJUMP_POSTURE_CACHE", "off")
    posture_cache.store("k", q_direct, "s")
    assert not (tmp_path / "postures").exists()
    assert posture_cache.load("k") is None
