import math

import numpy as np
import pytest

from catjump_opt.sweep.neighbours import ParameterSpace, choose_next
from catjump_opt.sweep.spec import Point


def _points(values, variants=None):
    out = []
    for i, v in enumerate(values):
        var = variants[i] if variants else ""
        out.append(Point(index=i, variant=var, values=tuple(v.items()), config={}, key=str(i)))
    return out


def test_normalised_coordinates_by_hand():
    pts = _points([{"a": 1.0, "b": [0.0, 5.0], "c": "x"},
                   {"a": 3.0, "b": [2.0, 5.0], "c": "x"},
                   {"a": 2.0, "b": [1.0, 5.0], "c": "y"}])
    sp = ParameterSpace.of(pts)
    # a: (v - 1) / 2; b[0]: v / 2; b[1]: constant -> 0; c categorical
    assert np.allclose(sp.coords, [[0, 0, 0], [1, 1, 0], [0.5, 0.5, 0]])
    assert sp.distance(0, 1) == pytest.approx(math.sqrt(2))
    assert sp.distance(0, 2) == math.inf  # different 'c'
    assert sp.groups[0] == sp.groups[1] != sp.groups[2]


def test_nearest_matches_brute_force():
    rng = np.random.default_rng(0)
    raw = rng.uniform(-3, 7, size=(40, 2)) * [1.0, 100.0]
    variants = ["A" if i % 3 else "B" for i in range(40)]
    sp = ParameterSpace.of(_points([{"x": float(x), "y": float(y)} for x, y in raw], variants))
    lo, hi = raw.min(0), raw.max(0)
    unit = (raw - lo) / (hi - lo)
    cands = set(range(0, 40, 2))
    for i in range(40):
        j, d = sp.nearest(i, cands - {i})
        ok = [k for k in sorted(cands - {i}) if variants[k] == variants[i]]
        dists = [np.linalg.norm(unit[i] - unit[k]) for k in ok]
        assert j == ok[int(np.argmin(dists))]
        assert d == pytest.approx(min(dists))


def test_choose_next_rules():
    sp = ParameterSpace.of(_points([{"y": v} for v in (0.0, 0.1, 0.2, 0.3, 0.4, 1.0)]))
    # nothing solved: a seed; the first seed is the lowest index, the next the farthest one
    assert choose_next(sp, {0, 1, 2, 3, 4, 5}, set(), set()) == (0, None)
    assert choose_next(sp, {1, 2, 3, 4, 5}, set(), {0}) == (5, None)
    # solved 0: its neighbour 1 goes next, warm from 0
    assert choose_next(sp, {1, 2, 3, 4}, {0}, {5}) == (1, 0)
    # the closest (pending, solved) pair wins; the source is the nearest solved point
    assert choose_next(sp, {3, 4}, {0, 5}, set()) == (3, 0)  # 0.3 < 0.4 < 0.6
    assert choose_next(sp, {4}, {0, 5}, set()) == (4, 0)  # 0.4 from 0.0, 0.6 from 1.0
    # beyond the radius: a cold start instead
    assert choose_next(sp, {2, 3}, {0}, set(), radius=0.1) == (3, None)
    # no warm starts: index order
    assert choose_next(sp, {3, 1, 2}, {0}, set(), warm=False) == (1, None)
    with pytest.raises(ValueError):
        choose_next(sp, set(), {0}, set())
