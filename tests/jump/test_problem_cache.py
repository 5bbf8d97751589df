"""The on-disk cache of built jump problems (``jump.problem_cache``).

Reference: a fresh build of the same config in the same process.  A problem read back must
transcribe to the same NLP (the same serialized Functions, bounds and start point) and carry
the same crouch; any change of the config is a miss.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from catjump_opt.config import load_config, with_intervals
from catjump_opt.jump import problem as jp
from catjump_opt.jump import problem_cache
from catjump_opt.jump.guess import initial_guess
from catjump_opt.ocp.build import build
from catjump_opt.ocp.guess import initial_point
from catjump_opt.ocp.solve import nlp_fingerprint
from catjump_opt.ocp.transcription import Radau

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture
def cache_on(monkeypatch, tmp_path):
    """The problem cache on, in a folder of its own (the crouch stays in the session's)."""
    monkeypatch.setenv(problem_cache.PROBLEM_CACHE_ENV, "on")
    monkeypatch.setattr(problem_cache, "cache_dir", lambda: tmp_path)
    return tmp_path


@pytest.fixture(scope="module")
def quick_cfg():
    return with_intervals(load_config(ROOT / "problems" / "wall_roof_jump.toml"), divisor=4)


def _nlp(problem):
    return build(problem.spec, Radau(2))


def test_a_second_build_is_read_back_and_transcribes_to_the_same_nlp(cache_on, monkeypatch,
                                                                        quick_cfg):
    fresh = jp.build_jump_problem(quick_cfg)
    path = problem_cache.problem_file(quick_cfg)
    assert path.is_file() and path.parent == cache_on / "problems"

    def no_build(*_a, **_k):
        raise AssertionError("built again instead of read back")

    monkeypatch.setattr(jp, "_build", no_build)
    back = jp.build_jump_problem(quick_cfg)
    assert back is not fresh and back.config is quick_cfg
    np.testing.assert_array_equal(back.q0, fresh.q0)
    assert back.posture_source == fresh.posture_source
    assert [p.name for p in back.phases] == [p.name for p in fresh.phases]
    a, b = _nlp(fresh), _nlp(back)
    assert nlp_fingerprint(a) == nlp_fingerprint(b)
    for k in ("lbx", "ubx", "lbg", "ubg", "scale"):
        np.testing.assert_array_equal(getattr(a, k), getattr(b, k), err_msg=k)
    # and the cold guess built on it starts from the same point
    np.testing.assert_array_equal(initial_point(a, initial_guess(fresh))[0],
                                  initial_point(b, initial_guess(back))[0])


def test_other_configs_miss_and_broken_files_are_rebuilt(cache_on, quick_cfg):
    jp.build_jump_problem(quick_cfg)
    higher = dataclasses.replace(quick_cfg, env=dataclasses.replace(
        quick_cfg.env, roof_y=quick_cfg.env.roof_y + 0.02))
    assert problem_cache.problem_file(higher) != problem_cache.problem_file(quick_cfg)
    assert problem_cache.load(higher) is None
    path = problem_cache.problem_file(quick_cfg)
    path.write_bytes(b"not a pickle")
    assert problem_cache.load(quick_cfg) is None
    jp.build_jump_problem(quick_cfg)  # rebuilt and written again
    assert problem_cache.load(quick_cfg) is not None


def test_the_key_covers_the_source(cache_on, quick_cfg, monkeypatch):
    before = problem_cache.problem_key(quick_cfg)
    monkeypatch.setattr(problem_cache, "source_digest", lambda *parts: b"edited")
    assert problem_cache.problem_key(quick_cfg) != before


def test_off_writes_nothing_and_old_files_are_pruned(cache_on, quick_cfg, monkeypatch):
    monkeypatch.setenv(problem_cache.PROBLEM_CACHE_ENV, "off")
    jp.build_jump_problem(quick_cfg)
    assert not (cache_on / "problems").exists()
    monkeypatch.setenv(problem_cache.PROBLEM_CACHE_ENV, "on")
    monkeypatch.setattr(problem_cache, "MAX_FILES", 2)
    for dy in (0.0, 0.01, 0.02):
        cfg = dataclasses.replace(quick_cfg, env=dataclasses.replace(
            quick_cfg.env, roof_y=quick_cfg.env.roof_y + dy))
        jp.build_jump_problem(cfg)
    assert len(list((cache_on / "problems").glob("*.pkl.z"))) == 2
