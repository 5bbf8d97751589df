"""Mesh refinement by measured defects (``jump.refine``)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from catjump_opt.cli import main
from catjump_opt.jump.accuracy import IntervalErrors
from catjump_opt.jump.refine import refined_mesh

ROOT = Path(__file__).resolve().parents[2]


def _err(pos):
    n = len(pos)
    return IntervalErrors("p", np.zeros(n), np.ones(n), np.asarray(pos, float), np.zeros(n))


def test_split_counts_follow_the_order():
    lengths = np.array([0.25, 0.25, 0.25, 0.25])
    # tol 1e-3, order 4: 1e-3 keeps, 3e-3 -> ceil(3^(1/5)) = 2, 1e2 -> 100000^(1/5) = 10 -> cap 4
    new = refined_mesh(lengths, _err([1e-3, 3e-3, 1e2, np.nan]), 1e-3, order=4, max_split=4)
    np.testing.assert_allclose(new, [0.25, 0.125, 0.125] + [0.0625] * 8)
    assert new.sum() == pytest.approx(1.0)


@pytest.mark.slow
def test_refine_cli_on_a_coarse_vertical_jump(tmp_path):
    text = (ROOT / "problems" / "vertical_jump.toml").read_text()
    cfg = tmp_path / "coarse.toml"
    cfg.write_text(text)
    out = tmp_path / "run"
    code = main(["solve", str(cfg), "--out", str(out), "--quiet", "--no-plots",
                 "--refine", "1e-3", "--refine-rounds", "1"])
    rep = json.loads((out / "refinement.json").read_text())
    assert len(rep["rounds"]) in (1, 2)
    first = rep["rounds"][0]
    assert first["status"] in ("Solve_Succeeded", "Solved_To_Acceptable_Level")
    if max(first["max_error"].values()) > 1e-3:  # something to refine: a second solve ran
        assert len(rep["rounds"]) == 2
        assert sum(rep["rounds"][1]["intervals"].values()) > sum(first["intervals"].values())
        # the phases that were within tolerance keep their mesh
        for name, e in first["max_error"].items():
            if e <= 1e-3:
                assert rep["rounds"][1]["intervals"][name] == first["intervals"][name]
    assert rep["converged"] == (code == 0 and all(
        v <= 1e-3 for v in rep["rounds"][-1]["max_error"].values()))
    d = rep["defects"]
    assert set(d) == set(rep["intervals"])
    for name, e in d.items():
        assert len(e["position"]) == rep["intervals"][name]
