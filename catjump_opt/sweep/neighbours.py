"""Normalised parameter space of a sweep and the warm-start scheduling rule.

Each numeric axis (a number, or a list of numbers of fixed length) is scaled component-wise by
its range over the sweep, so every coordinate lies in [0, 1] and the distance between
neighbouring grid points does not depend on units.  Non-numeric axes (strings, mixed lists)
and the variant are *categorical*: points are only neighbours when those agree (same phase
sequence, same transcription...).
"""

from __future__ import annotations

import json
import math
from collections.abc import Collection, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from catjump_opt.sweep.spec import Point


def _flat(v: Any) -> list[float] | None:
    if isinstance(v, bool):
        return None
    if isinstance(v, (int, float)):
        return [float(v)]
    if isinstance(v, list):
        out: list[float] = []
        for x in v:
            f = _flat(x)
            if f is None:
                return None
            out += f
        return out
    return None


@dataclass(frozen=True)
class ParameterSpace:
    """Points of a sweep in normalised coordinates.

    Attributes
    ----------
    coords : ndarray, shape (n_points, n_dims)
        Normalised numeric coordinates, each in [0, 1] [-].
    groups : tuple of str, length n_points
        Categorical signature (variant and non-numeric values); neighbours share it.
    """

    coords: np.ndarray
    groups: tuple[str, ...]

    @classmethod
    def of(cls, points: Sequence[Point]) -> ParameterSpace:
        n = len(points)
        n_axes = len(points[0].values) if points else 0
        cols: list[np.ndarray] = []
        cat: list[list[Any]] = [[p.variant] for p in points]
        for a in range(n_axes):
            flats = [_flat(p.values[a][1]) for p in points]
            numeric = all(f is not None for f in flats) and len({len(f) for f in flats}) == 1
            if not numeric:
                for c, p in zip(cat, points, strict=True):
                    c.append(p.values[a][1])
                continue
            m = np.array(flats, dtype=float).reshape(n, -1)
            lo, hi = m.min(axis=0), m.max(axis=0)
            span = np.where(hi > lo, hi - lo, 1.0)
            cols.append((m - lo) / span)
        coords = np.hstack(cols) if cols else np.zeros((n, 0))
        groups = tuple(json.dumps(c, sort_keys=True) for c in cat)
        return cls(coords=coords, groups=groups)

    def distance(self, i: int, j: int) -> float:
        """Euclidean distance in normalised coordinates; ``inf`` across groups."""
        if self.groups[i] != self.groups[j]:
            return math.inf
        return float(np.linalg.norm(self.coords[i] - self.coords[j]))

    def nearest(self, i: int, candidates: Collection[int]) -> tuple[int | None, float]:
        """Nearest candidate to point ``i`` (lowest index on ties) and its distance."""
        best, best_d = None, math.inf
        for j in sorted(candidates):
            d = self.distance(i, j)
            if d < best_d:
                best, best_d = j, d
        return best, best_d


def choose_next(space: ParameterSpace, pending: Collection[int], solved: Collection[int],
                busy: Collection[int], warm: bool = True, radius: float = math.inf
                ) -> tuple[int, int | None]:
    """Pick the next point to solve and its warm-start source.

    Rule: when ``warm``, the pending point closest to a successfully solved one of its group
    (within ``radius``) goes next, warm-started from that neighbour.  When no pending point has
    such a neighbour, a cold start is spent where it is worth most: on the pending point
    farthest from every solved or busy point of its group (a new "seed").  Without ``warm``
    points go in index order, cold.  Ties go to the lowest index.

    Parameters
    ----------
    space : ParameterSpace
    pending : indices not yet started
    solved : indices solved successfully (usable warm-start sources)
    busy : indices being solved now
    warm : bool
    radius : float
        Largest distance [-] of a warm-start source.

    Returns
    -------
    (index, source index or None)
    """
    if not pending:
        raise ValueError("no pending point")
    order = sorted(pending)
    if not warm:
        return order[0], None
    best, src, best_d = None, None, math.inf
    for i in order:
        j, d = space.nearest(i, solved)
        if j is not None and d <= radius and d < best_d:
            best, src, best_d = i, j, d
    if best is not None:
        return best, src
    seeds = set(solved) | set(busy)
    far, far_d = order[0], -1.0
    for i in order:
        _, d = space.nearest(i, seeds)
        if d > far_d:
            far, far_d = i, d
    return far, None
