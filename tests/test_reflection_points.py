"""benchmarks/reflection_points.py: the cue scores against a brute-force count."""

from __future__ import annotations

import numpy as np

from lift_nb.testing import load_benchmark


def test_roc_auc_is_the_share_of_correctly_ordered_pairs():
    rng = np.random.default_rng(0)
    score = np.round(rng.normal(size=300), 1)  # rounded: ties, counted half
    positive = rng.random(300) < 0.4 + 0.2 * (score > 0)
    pos, neg = score[positive], score[~positive]
    pairs = (pos[:, None] > neg[None, :]).mean() + 0.5 * (pos[:, None] == neg[None, :]).mean()
    assert abs(load_benchmark("reflection_points").roc_auc(score, positive) - pairs) < 1e-12


def test_kept_off_share_keeps_the_best_ranked_until_enough_surface():
    # distances (mm) ranked by score: on, on, off, on, on, off, ... ; 80 % of the 4 on-surface points = 3.2
    dist = np.array([1.0, 2.0, 20.0, 1.5, 2.5, 30.0])
    score = -np.arange(6.0)
    share, kept = load_benchmark("reflection_points").kept_off_share(score, dist)
    # the 4th on-surface point (index 4) is needed to reach 3.2: five points kept, one of them off
    assert share == 1 / 5 and kept == 5 / 6
