"""The shared synthetic-data factory itself (tests/conftest.py)."""

from __future__ import annotations

import numpy as np

from vorausad import schema


def test_every_category_of_many_deviates_from_normal(make_episodes):
    """Categories >= 3 (noise bursts) work for any n_hit vs window width (a broadcast bug once)."""
    ep = make_episodes(n_normal=6, n_anomalous=10, n_steps=40, n_signals=7, n_categories=5, seed=0)
    assert ep.x.shape == (16, 40, 7) and np.isfinite(ep.x).all()
    assert sorted(set(ep.category[ep.anomaly].tolist())) == [0, 1, 2, 3, 4]
    assert (ep.category[~ep.anomaly] == schema.NORMAL_CATEGORY).all()
    # the same normal draws without anomalies: the anomalous cycles' deviation is their anomaly
    normal = make_episodes(n_normal=16, n_anomalous=0, n_steps=40, n_signals=7, seed=0)
    for i in np.flatnonzero(ep.anomaly):
        lo, hi = int(round(ep.onset[i] * ep.hz)), int(round(ep.end[i] * ep.hz))
        diff = np.abs(ep.x[i] - normal.x[i])
        assert diff[lo:hi].max() > 1.0, f"cycle {i} (category {ep.category[i]}) does not deviate"
        outside = np.ones(40, bool)
        outside[lo:hi] = False
        assert diff[outside].max() == 0.0, f"cycle {i}: deviation outside its window"
        hit = (diff[lo:hi] > 0).any(axis=0)
        assert hit.sum() == max(1, 7 // 3), f"cycle {i}: the anomaly should hit n_signals // 3 signals"

