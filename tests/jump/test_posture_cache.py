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


def test_key_poses_are_read_back_bit_for_bit_and_other_inputs_miss(setup, tmp_path,
                                                                     monkeypatch):
    from catjump_opt.jump import poses

    cfg, minimal, _ = setup
    monkeypatch.setenv("CATJUMP_CACHE_DIR", str(tmp_path))
    target = poses.PoseTarget("F", (-0.45, 0.5), (-0.37, 0.6), 2.6, (0.0,) * 6)
    direct = poses._solve_pose(minimal, cfg, target, None, 0.01)
    q1 = poses.solve_pose(minimal, cfg, target)
    np.testing.assert_array_equal(q1, direct)
    assert len(list((tmp_path / "poses").glob("*.json"))) == 1

    def no_ik(*args, **kwargs):
        raise AssertionError("the pose IK ran although the pose is cached")

    monkeypatch.setattr(poses, "_solve_pose", no_ik)
    np.testing.assert_array_equal(poses.solve_pose(minimal, cfg, target), direct)
    # another target, start point, margin or environment is another solve
    moved = dataclasses.replace(target, com=(-0.36, 0.6))
    roof = dataclasses.replace(cfg, env=dataclasses.replace(cfg.env, roof_y=0.52))
    for args in ((cfg, moved, None, 0.01), (cfg, target, direct, 0.01),
                 (cfg, target, None, 0.02), (roof, target, None, 0.01)):
        with pytest.raises(AssertionError, match="pose IK ran"):
            poses.solve_pose(minimal, args[0], args[1], args[2], args[3])
    monkeypatch.setenv("CATJUMP_POSTURE_CACHE", "off")
    with pytest.raises(AssertionError, match="pose IK ran"):
        poses.solve_pose(minimal, cfg, target)
