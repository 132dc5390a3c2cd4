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


def test_offset_fit_is_unbiased_where_a_noisy_prior_biases_the_affine_scale():
    """Errors in variables: a prior with its own noise (as the plane sweep has under capture noise)
    pulls a fitted α towards 0, var(truth) / (var(truth) + var(noise)); the offset fit of a prior in
    the same unit (α = 1) recovers β."""
    from lift_nb.disparity.fusion import fit_offset

    rng = np.random.default_rng(0)
    truth = rng.uniform(1.6, 2.0, 4000)  # an object spanning 0.4 px of disparity
    sparse = truth + 0.05 + rng.normal(0, 0.02, truth.size)  # D_s, 0.05 px above the prior's unit
    dense = truth + rng.normal(0, 0.2, truth.size)  # the prior's own noise, larger than the object's span
    cfg = FusionConfig(inlier_threshold=0.1)
    expected = np.var(truth) / (np.var(truth) + 0.2 ** 2)
    affine = fit_affine(sparse, dense, config=FusionConfig(method="ols"))
    assert abs(affine.alpha - expected) < 0.05 and affine.alpha < 0.4  # attenuated, as predicted
    off = fit_offset(sparse, dense, config=cfg)
    assert off.alpha == 1.0 and abs(off.beta - 0.05) < 0.02


def test_offset_fit_goes_to_the_prior_as_the_pixels_thin_out_without_a_jump():
    from lift_nb.disparity.fusion import fit_offset

    rng = np.random.default_rng(1)
    d = rng.uniform(1.0, 2.0, 4000)
    s = d + 0.3 + rng.normal(0, 0.05, d.size)
    cfg = FusionConfig(inlier_threshold=0.1, min_points=50)
    betas = [fit_offset(s[:n], d[:n], config=cfg).beta for n in (4000, 50, 49, 1, 0)]
    assert abs(betas[0] - 0.3) < 0.005  # plentiful pixels: the offset itself
    assert abs(betas[1] - betas[2]) < 0.01  # no step at min_points (50 vs 49 pixels)
    assert betas[3] == 0.0 and betas[4] == 0.0  # nothing to measure a spread on: the prior as it is
    assert "too_few_points" in fit_offset(s[:49], d[:49], config=cfg).flags
    # a few scattered pixels: their Huber mean is shrunk by τ² / (τ² + σ²/n), σ their robust spread
    few_s = d[:6] + 0.3 + rng.normal(0, 0.5, 6)
    fit = fit_offset(few_s, d[:6], config=FusionConfig(inlier_threshold=0.1, huber_delta=10.0))
    m, sigma = float(np.mean(few_s - d[:6])), 1.4826 * np.median(np.abs(few_s - d[:6] - np.median(few_s - d[:6])))
    assert abs(fit.beta - m * 0.01 / (0.01 + sigma ** 2 / 6)) < 1e-9 and abs(fit.beta) < abs(m)


def test_auto_scale_follows_what_the_prior_is():
    """The plane sweep (the same views as D_s) is taken as it is; a sensor gets its offset fitted;
    a relative prior the paper's affine fit."""
    rng = np.random.default_rng(2)
    H, W = 40, 50
    truth = rng.uniform(1.0, 3.0, (H, W)).astype(np.float32)
    sparse = DisparityResult(truth + 0.2, np.ones((H, W), np.float32))
    for prior, method in (("plane-sweep", "none"), ("sensor", "offset"), ("depth-anything", "ransac")):
        dense = DisparityResult(truth if prior != "depth-anything" else 0.5 * truth - 1, np.ones((H, W), np.float32))
        fused, fit = fuse_disparity(sparse, dense, None, FusionConfig(), prior=prior)
        assert fit.method == method, prior
        if method == "none":
            np.testing.assert_array_equal(fused.disparity, truth)  # the prior itself
        else:  # the 0.2 px offset (and, for the relative prior, its scale) fitted
            np.testing.assert_allclose(fused.disparity, truth + 0.2, atol=1e-3)
