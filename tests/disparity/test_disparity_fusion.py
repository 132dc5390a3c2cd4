"""Affine fusion D_s ≈ α·D_d + β: recovery with outliers, failure flags, the band region."""

from __future__ import annotations

import numpy as np
import pytest

from lift_nb.disparity import DisparityResult, FusionConfig, fit_affine, fuse_disparity, fusion_region
from lift_nb.errors import LiftDataError


def _pairs(rng, n=3000, alpha=0.37, beta=1.25, noise=0.01, outliers=0.3):
    dense = rng.uniform(-2.0, 3.0, n)
    sparse = alpha * dense + beta + rng.normal(0, noise, n)
    bad = rng.random(n) < outliers
    sparse[bad] = rng.uniform(-3, 3, bad.sum())
    return sparse, dense, bad


@pytest.mark.parametrize("method", ["ransac", "huber"])
def test_recovers_alpha_beta_with_outliers(rng, method):
    s, d, bad = _pairs(rng, outliers=0.3 if method == "ransac" else 0.1)
    fit = fit_affine(s, d, config=FusionConfig(method=method))
    assert fit.ok
    assert fit.alpha == pytest.approx(0.37, abs=2e-3)
    assert fit.beta == pytest.approx(1.25, abs=2e-3)
    assert fit.inlier_share == pytest.approx(1 - bad.mean(), abs=0.05)
    assert fit.residual == pytest.approx(0.01, rel=0.3)
    assert fit.correlation > 0.99


def test_plain_least_squares_is_pulled_by_outliers(rng):
    s, d, _ = _pairs(rng, outliers=0.3)
    ols = fit_affine(s, d, config=FusionConfig(method="ols"))
    assert abs(ols.alpha - 0.37) > 0.02          # why the reference's OLS fit is not good enough


def test_weights_enter_the_fit(rng):
    d = rng.uniform(0, 2, 400)
    s = 2.0 * d + 0.5
    s[:200] = 1.0 * d[:200]                       # a second, low-weight population
    w = np.where(np.arange(400) < 200, 1e-3, 1.0)
    fit = fit_affine(s, d, w, FusionConfig(min_inlier_share=0.3))
    assert fit.alpha == pytest.approx(2.0, abs=2e-3) and fit.beta == pytest.approx(0.5, abs=2e-3)
    other = fit_affine(s, d, w[::-1], FusionConfig(min_inlier_share=0.3))
    assert other.alpha == pytest.approx(1.0, abs=2e-3) and other.beta == pytest.approx(0.0, abs=2e-3)


def test_failure_flags(rng):
    d = rng.uniform(0, 1, 30)
    assert "too_few_points" in fit_affine(d, d).flags
    flat = np.full(500, 0.7)
    assert "degenerate_prior" in fit_affine(rng.normal(size=500), flat).flags
    neg = fit_affine(-1.5 * np.linspace(0, 1, 500) + 2, np.linspace(0, 1, 500))
    assert "negative_scale" in neg.flags and not neg.ok
    noise = fit_affine(rng.uniform(-3, 3, 2000), rng.uniform(-3, 3, 2000))
    assert "low_inlier_share" in noise.flags and not noise.ok
    # A constant D_s "explained" by β alone, whatever D_d does: uncorrelated.
    const = fit_affine(np.full(2000, 0.99) + rng.normal(0, 0.005, 2000), rng.uniform(0, 3, 2000))
    assert "uncorrelated_prior" in const.flags and not const.ok
    assert not fit_affine(np.array([np.nan] * 100), np.ones(100)).ok
    with pytest.raises(LiftDataError, match="differ in length"):
        fit_affine(np.ones(3), np.ones(4))


def test_fusion_region_is_a_bounded_dilation():
    m = np.zeros((60, 80), bool)
    m[25:35, 30:40] = True
    band = fusion_region(m, 5)
    assert band[m].all()
    yy, xx = np.nonzero(band)
    assert yy.min() == 20 and yy.max() == 39 and xx.min() == 25 and xx.max() == 44
    assert not band[20, 25]                      # a disk, not a square: corners stay out
    assert fusion_region(m, None).sum() > m.sum()


def test_fuse_uses_only_the_band(rng):
    """Inside the band D_s = 2·D_d − 0.3; outside, a different relation that must not matter."""
    H, W = 60, 80
    dense = rng.uniform(0.5, 1.5, (H, W)).astype(np.float32)
    sparse = 0.5 * dense + 1.0
    m = np.zeros((H, W), bool)
    m[20:40, 25:50] = True
    region = fusion_region(m, 6)
    sparse[region] = 2.0 * dense[region] - 0.3
    S = DisparityResult(sparse, np.ones((H, W), np.float32))
    D = DisparityResult(dense, np.ones((H, W), np.float32))
    fused, fit = fuse_disparity(S, D, region)
    assert fit.alpha == pytest.approx(2.0, abs=1e-5) and fit.beta == pytest.approx(-0.3, abs=1e-5)
    assert np.allclose(fused.disparity, 2.0 * dense - 0.3, atol=1e-5)
    whole, fit_all = fuse_disparity(S, D, None)
    assert abs(fit_all.alpha - 2.0) > 0.1                 # the whole image would give another fit
    # Low-confidence pixels are ignored.
    conf = np.where(region, 0.2, 1.0).astype(np.float32)
    _, fit_low = fuse_disparity(DisparityResult(sparse, conf), D, region)
    assert "too_few_points" in fit_low.flags
    with pytest.raises(LiftDataError, match="differ in size"):
        fuse_disparity(S, DisparityResult(dense[:10], np.ones((10, W), np.float32)))
