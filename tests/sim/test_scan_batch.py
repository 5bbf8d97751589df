"""The batch scan's fast path for closing guards against its full vectorised test."""

import numpy as np

from catjump_opt.sim.events import _scan_rows, scan_batch

TOL = 1e-10


def _case(rng, n, k):
    """Guards near zero (scale ~tol), a few large, random arming; sometimes NaN or a bad state."""
    scale = rng.choice([TOL, 10 * TOL, 1.0])
    G0 = rng.normal(3 * scale, 2 * scale, size=(n, k))
    G1 = rng.normal(3 * scale, 2 * scale, size=(n, k))
    if rng.random() < 0.5:  # mostly quiet batches with one crossing
        G0, G1 = np.abs(G0) + scale, np.abs(G1) + scale
        r = rng.integers(n)
        G1[r, rng.integers(k)] = -rng.random() * 2 * TOL
    Z = rng.normal(size=(n, 5))
    if rng.random() < 0.1:
        G1[rng.integers(n), rng.integers(k)] = np.nan
    if rng.random() < 0.1:
        Z[rng.integers(n), 0] = 1e9
    g_prev = rng.normal(3 * scale, 2 * scale, size=k)
    armed = rng.random(k) < 0.7
    return Z, G0, G1, g_prev, armed


def test_fast_scan_equals_full_scan_for_closing_guards():
    rng = np.random.default_rng(5)
    d = None
    hits = 0
    for _ in range(3000):
        n, k = int(rng.integers(1, 12)), int(rng.integers(1, 5))
        Z, G0, G1, g_prev, armed = _case(rng, n, k)
        d = -np.ones(k, dtype=int)
        a = scan_batch(Z, G0, G1, g_prev, armed, d, 1e8, TOL)
        b = _scan_rows(Z, G0, G1, g_prev, armed, d, 1e8, TOL)
        assert a == b, (Z, G0, G1, g_prev, armed)
        hits += a < n
    assert 500 < hits < 2900  # both outcomes are exercised


def test_quiet_batch_shortcut_still_rejects_bad_states():
    # every guard positive at both ends: the three-reduction shortcut; a non-finite or too
    # large state must still stop the batch at its row (the row test decides)
    rng = np.random.default_rng(7)
    n, k = 20, 3
    G0, G1 = rng.random((n, k)) + 0.1, rng.random((n, k)) + 0.1
    d, armed, g_prev = -np.ones(k, dtype=int), np.ones(k, dtype=bool), np.ones(k)
    Z = rng.normal(size=(n, 6))
    assert scan_batch(Z, G0, G1, g_prev, armed, d, 1e8, TOL) == n
    for row, bad in ((7, np.nan), (3, np.inf), (11, 2e8)):
        Zb = Z.copy()
        Zb[row, 2] = bad
        assert scan_batch(Zb, G0, G1, g_prev, armed, d, 1e8, TOL) == row
    # many rows each below the bound but together above it: the shortcut declines and the
    # row test accepts them all
    Zs = np.full((n, 6), 0.0)
    Zs[:, 0] = 0.9e8
    assert scan_batch(Zs, G0, G1, g_prev, armed, d, 1e8, TOL) == n
    # the time column (last) is not part of the state norm
    Zt = Z.copy()
    Zt[:, -1] = 1e9
    assert scan_batch(Zt, G0, G1, g_prev, armed, d, 1e8, TOL) == n
