"""Affine fusion of the sparse light-field disparity with a dense prior: D_s ≈ α·D_d + β.

The light field gives metric-consistent but sparse disparities D_s (structure tensor, confident
pixels only); a dense prior D_d (plane sweep, sensor, or Depth Anything's relative inverse depth)
fills every pixel but may carry an unknown scale and shift. The fit

    (α, β) = argmin Σ_i w_i·ρ(D_s,i − α·D_d,i − β)

runs on confident pixels of the object *and its surroundings* (the mask dilated by a band; the
reference fits the whole image with plain least squares). RANSAC on pairs of pixels finds the
inliers, then Huber IRLS refits α, β on them (weights w_i = confidence²). The fused map is α·D_d + β
everywhere. Why: lift_nb/disparity/design.md#affine-fusion.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..config import ConfigNode, seed_of
from ..errors import LiftDataError
from .result import DisparityResult

#: Flags that make a fit unusable (callers raise or flag on them).
FAILURE_FLAGS = ("too_few_points", "degenerate_prior", "low_inlier_share", "negative_scale", "uncorrelated_prior")


@dataclass
class FusionConfig(ConfigNode):
    """Parameters of :func:`fit_affine` / :func:`fuse_disparity`.

    Attributes:
        min_confidence: D_s confidence needed for a pixel to enter the fit.
        band_px: radius (px) by which the object mask is dilated to form the fit region; None uses
            max(8, 6 % of the shorter image side).
        method: "ransac" (RANSAC then Huber IRLS, default), "huber" (IRLS from least squares) or
            "ols" (plain least squares, as the reference).
        inlier_threshold: |D_s − α·D_d − β| (px per view step) that counts as an inlier.
        ransac_iterations: pairs tried by RANSAC.
        huber_delta: Huber threshold in px; None uses 1.345·σ with σ = 1.4826·MAD of the residuals.
        irls_iterations: Huber reweighting rounds.
        min_points: fewer usable pixels than this flags "too_few_points".
        min_inlier_share: a smaller inlier share flags "low_inlier_share".
        min_correlation: a weighted correlation of D_s and D_d over the inliers below this flags
            "uncorrelated_prior": the inliers are then explained by β alone (e.g. a constant
            background), and α is meaningless.
        max_points: pixels beyond this are subsampled (evenly, seeded) for speed.
        seed: RANSAC / subsampling seed.
        scale: "affine" fits α and β (a relative prior such as Depth Anything: the paper's eq.);
            "offset" keeps α = 1 and fits β alone, shrunk towards 0 when the pixels are few (a
            prior in light-field disparity from another instrument: a depth sensor); "none" takes
            the prior as it is, α = 1, β = 0 (the plane sweep: the same views, the same geometry as
            D_s); "auto": "none" for the plane sweep, "offset" for the sensor, "affine" for a
            relative prior (lift_nb.disparity.pointcloud). Under capture noise a fitted α is biased
            towards 0 by the prior's own noise (errors in variables) and a fitted β follows the few
            confident pixels: lift_nb/disparity/design.md#fusion-under-noise.
    """

    min_confidence: float = 0.9
    band_px: int | None = None
    method: str = "ransac"
    inlier_threshold: float = 0.1
    ransac_iterations: int = 500
    huber_delta: float | None = None
    irls_iterations: int = 10
    min_points: int = 50
    min_inlier_share: float = 0.5
    min_correlation: float = 0.5
    max_points: int = 50_000
    seed: int | None = None
    scale: str = "auto"

    def check(self) -> "FusionConfig":
        if self.scale not in SCALES:
            raise LiftDataError(f"FusionConfig.scale must be one of {SCALES}, got {self.scale!r}")
        if self.method not in ("ransac", "huber", "ols"):
            raise LiftDataError(f"FusionConfig.method must be 'ransac', 'huber' or 'ols', got {self.method!r}")
        if not (self.inlier_threshold > 0 and self.min_points >= 2 and 0 <= self.min_inlier_share <= 1):
            raise LiftDataError("FusionConfig: inlier_threshold > 0, min_points >= 2, 0 <= min_inlier_share <= 1")
        return self


SCALES = ("auto", "affine", "offset", "none")
AUTO_SCALE = {"plane-sweep": "none", "sensor": "offset"}  # anything else is a relative prior: affine
NEVER_FAILS = ("offset", "none")  # fits that are the prior as it is when the data says nothing


@dataclass
class AffineFit:
    """Result of the D_s ≈ α·D_d + β fit.

    Attributes:
        alpha, beta: the affine map (β in px per view step; NaN when the fit failed).
        residual: RMS of the weighted inlier residuals, px per view step.
        residual_mad: 1.4826·MAD of all residuals (robust σ), px per view step.
        inlier_share: share of the fit pixels within `inlier_threshold`.
        n_points, n_inliers: pixels used / inliers.
        correlation: weighted Pearson correlation of D_s and D_d over the inliers.
        flags: problems found (see FAILURE_FLAGS; "subsampled" is informative only).
        method: fitting method.
    """

    alpha: float
    beta: float
    residual: float
    residual_mad: float
    inlier_share: float
    n_points: int
    n_inliers: int
    correlation: float = float("nan")
    flags: list[str] = field(default_factory=list)
    method: str = "ransac"

    @property
    def ok(self) -> bool:
        return not any(f in FAILURE_FLAGS for f in self.flags)

    def apply(self, dense: np.ndarray) -> np.ndarray:
        """α·D_d + β."""
        return (self.alpha * np.asarray(dense, dtype=np.float64) + self.beta).astype(np.float32)

    def describe(self) -> str:
        return (f"alpha={self.alpha:.4f} beta={self.beta:+.4f} residual={self.residual:.4f}px "
                f"inliers={100 * self.inlier_share:.1f}% of {self.n_points}"
                + (f" flags={','.join(self.flags)}" if self.flags else ""))


def _weighted_lstsq(x: np.ndarray, y: np.ndarray, w: np.ndarray) -> tuple[float, float]:
    """Weighted least squares of y ≈ a·x + b (closed form)."""
    sw = w.sum()
    if sw <= 0:
        return float("nan"), float("nan")
    mx, my = (w * x).sum() / sw, (w * y).sum() / sw
    vx = (w * (x - mx) ** 2).sum()
    if vx <= 1e-18 * max(1.0, sw):
        return float("nan"), float("nan")
    a = (w * (x - mx) * (y - my)).sum() / vx
    return float(a), float(my - a * mx)


def _mad_sigma(r: np.ndarray) -> float:
    return float(1.4826 * np.median(np.abs(r - np.median(r)))) if r.size else float("nan")


def fit_affine(sparse: np.ndarray, dense: np.ndarray, weights: np.ndarray | None = None,
               config: FusionConfig | None = None) -> AffineFit:
    """Robust fit of sparse ≈ α·dense + β on paired samples.

    Args:
        sparse: (N,) D_s values, px per view step.
        dense: (N,) D_d values at the same pixels (any affine-related unit).
        weights: (N,) non-negative weights (e.g. confidence²); default 1.
        config: parameters.

    Returns:
        AffineFit; failures are reported by flags (never raised here).
    """
    cfg = (config or FusionConfig()).validate()
    s, d, w = _paired_samples(sparse, dense, weights)
    flags: list[str] = []
    rng = np.random.default_rng(seed_of(cfg.seed))
    if s.size > cfg.max_points:
        idx = rng.choice(s.size, cfg.max_points, replace=False)
        s, d, w = s[idx], d[idx], w[idx]
        flags.append("subsampled")
    n = int(s.size)
    nan_fit = AffineFit(float("nan"), float("nan"), float("nan"), float("nan"), 0.0, n, 0, float("nan"), flags,
                        cfg.method)
    if n < cfg.min_points:
        nan_fit.flags = flags + ["too_few_points"]
        return nan_fit
    spread = np.percentile(d, 95) - np.percentile(d, 5)
    if not spread > 1e-9 * max(1.0, np.abs(d).max()):
        nan_fit.flags = flags + ["degenerate_prior"]
        return nan_fit
    thr = cfg.inlier_threshold
    if cfg.method == "ols":
        a, b = _weighted_lstsq(d, s, np.ones_like(w))
    else:
        if cfg.method == "ransac":
            i = rng.integers(0, n, cfg.ransac_iterations)
            j = rng.integers(0, n, cfg.ransac_iterations)
            dd = d[j] - d[i]
            good = np.abs(dd) > 0.05 * spread
            i, j, dd = i[good], j[good], dd[good]
            a_c = (s[j] - s[i]) / dd
            b_c = s[i] - a_c * d[i]
            best, best_score = None, -1.0
            for k0 in range(0, a_c.size, 64):  # score candidates in blocks (memory bound)
                res = np.abs(s[None, :] - a_c[k0:k0 + 64, None] * d[None, :] - b_c[k0:k0 + 64, None])
                score = ((res < thr) * w[None, :]).sum(axis=1)
                k = int(np.argmax(score))
                if score[k] > best_score:
                    best_score, best = score[k], (a_c[k0 + k], b_c[k0 + k])
            if best is None:
                a, b = _weighted_lstsq(d, s, w)
            else:
                inl = np.abs(s - best[0] * d - best[1]) < thr
                a, b = _weighted_lstsq(d[inl], s[inl], w[inl]) if inl.sum() >= 2 else best
        else:
            a, b = _weighted_lstsq(d, s, w)
        # Huber IRLS from the starting point (on all samples: gross outliers get tiny weights).
        for _ in range(cfg.irls_iterations):
            if not np.isfinite(a):
                break
            r = s - a * d - b
            delta = cfg.huber_delta or max(1.345 * _mad_sigma(r), 1e-6)
            hw = np.where(np.abs(r) <= delta, 1.0, delta / np.maximum(np.abs(r), 1e-30))
            if cfg.method == "ransac":
                # Samples far beyond the inlier threshold (RANSAC outliers) stay out of the refit.
                hw = np.where(np.abs(r) <= max(3 * thr, 3 * delta), hw, 0.0)
            a_new, b_new = _weighted_lstsq(d, s, w * hw)
            if not np.isfinite(a_new):
                break
            converged = abs(a_new - a) < 1e-10 * max(1.0, abs(a)) and abs(b_new - b) < 1e-10
            a, b = a_new, b_new
            if converged:
                break
    if not np.isfinite(a):
        nan_fit.flags = flags + ["degenerate_prior"]
        return nan_fit
    r = s - a * d - b
    inl = np.abs(r) < thr
    share = float((w * inl).sum() / w.sum())
    rms = float(np.sqrt((w[inl] * r[inl] ** 2).sum() / w[inl].sum())) if inl.any() else float("nan")
    corr = _weighted_correlation(s[inl], d[inl], w[inl]) if inl.sum() >= 3 else float("nan")
    if share < cfg.min_inlier_share:
        flags.append("low_inlier_share")
    if a <= 0:
        flags.append("negative_scale")
    if not corr >= cfg.min_correlation:
        flags.append("uncorrelated_prior")
    return AffineFit(float(a), float(b), rms, _mad_sigma(r), share, n, int(inl.sum()), corr, flags, cfg.method)


def fit_offset(sparse: np.ndarray, dense: np.ndarray, weights: np.ndarray | None = None,
               config: FusionConfig | None = None) -> AffineFit:
    """Robust fit of sparse ≈ dense + β (α = 1) on paired samples, for a prior in the same unit.

    β is the Huber mean m of r = D_s − D_d (IRLS from the median; samples beyond 3·max(δ,
    inlier_threshold) out), shrunk towards 0 as the posterior mean under a N(0, τ²) prior with
    τ = inlier_threshold: β = m · τ² / (τ² + σ_m²), σ_m² = (1.4826·MAD)² / n_eff the Huber mean's
    variance (n_eff the kept samples' effective count). Plentiful pixels leave m as it is; few or
    scattered ones pull β to 0, the prior as it is, without a threshold on their count that would
    switch the result. The flags ("too_few_points", "low_inlier_share") still say what the data
    was like, for a caller that raises on them; the point cloud's "fallback" policy keeps this fit
    (it is already the prior as it is when the data says nothing).

    Args:
        sparse, dense: (N,) D_s and D_d at the same pixels, px per view step.
        weights: (N,) non-negative weights (e.g. confidence²); default 1.
        config: parameters (min_points, huber_delta, irls_iterations, inlier_threshold).

    Returns:
        AffineFit with alpha = 1 and method "offset".
    """
    cfg = (config or FusionConfig()).validate()
    s, d, w = _paired_samples(sparse, dense, weights)
    r = s - d
    n = int(r.size)
    thr = cfg.inlier_threshold
    location = float(np.median(r)) if n else 0.0
    for _ in range(cfg.irls_iterations if n else 0):  # the Huber mean of r, from the median
        e = r - location
        delta = cfg.huber_delta or max(1.345 * _mad_sigma(e), 1e-6)
        hw = np.where(np.abs(e) <= delta, 1.0, delta / np.maximum(np.abs(e), 1e-30))
        hw = np.where(np.abs(e) <= max(3 * thr, 3 * delta), hw, 0.0)
        if not (w * hw).sum() > 0:
            break
        new = float((w * hw * r).sum() / (w * hw).sum())
        converged = abs(new - location) < 1e-10
        location = new
        if converged:
            break
    beta = 0.0
    if n >= 2:  # the MAP of β under a N(0, inlier_threshold²) prior and the Huber mean's own variance
        kept = hw > 0 if cfg.irls_iterations else np.ones(n, bool)
        wk = w[kept]
        n_eff = float(wk.sum() ** 2 / (wk ** 2).sum()) if wk.size else 0.0
        var_mean = _mad_sigma(r[kept] - location) ** 2 / max(n_eff, 1e-12) if n_eff else np.inf
        beta = location * thr ** 2 / (thr ** 2 + var_mean) if np.isfinite(var_mean) else 0.0
    return _unit_scale_fit(s, d, w, beta, cfg, "offset")


def identity_fit(sparse: np.ndarray, dense: np.ndarray, weights: np.ndarray | None = None,
                 config: FusionConfig | None = None) -> AffineFit:
    """α = 1, β = 0, with how well the samples agree with that (residual, inlier share, flags for
    a caller that raises on them): the plane sweep taken as it is. Never fails."""
    return _unit_scale_fit(*_paired_samples(sparse, dense, weights), 0.0, (config or FusionConfig()).validate(), "none")


def _paired_samples(sparse, dense, weights) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(D_s, D_d, weights) as flat float64, the pairs with a non-finite value or no weight left out."""
    s = np.asarray(sparse, dtype=np.float64).ravel()
    d = np.asarray(dense, dtype=np.float64).ravel()
    if s.shape != d.shape:
        raise LiftDataError(f"sparse and dense samples differ in length ({s.size} vs {d.size})")
    w = np.ones_like(s) if weights is None else np.asarray(weights, dtype=np.float64).ravel()
    ok = np.isfinite(s) & np.isfinite(d) & np.isfinite(w) & (w > 0)
    return s[ok], d[ok], w[ok]


def _unit_scale_fit(s: np.ndarray, d: np.ndarray, w: np.ndarray, beta: float, cfg: FusionConfig,
                    method: str) -> AffineFit:
    """The AffineFit of D_s ≈ D_d + β on usable samples: residual, inlier share, correlation and the
    flags a caller raising on them needs ("too_few_points", "low_inlier_share")."""
    e = s - d - beta
    n = int(e.size)
    inl = np.abs(e) < cfg.inlier_threshold
    share = float((w * inl).sum() / w.sum()) if n else 0.0
    rms = float(np.sqrt((w[inl] * e[inl] ** 2).sum() / w[inl].sum())) if inl.any() else float("nan")
    flags = ([] if n >= cfg.min_points else ["too_few_points"]) + (
        ["low_inlier_share"] if n and share < cfg.min_inlier_share else [])
    corr = _weighted_correlation(s[inl], d[inl], w[inl]) if inl.sum() >= 3 else float("nan")
    return AffineFit(1.0, float(beta), rms, _mad_sigma(e), share, n, int(inl.sum()), corr, flags, method)


def _weighted_correlation(x: np.ndarray, y: np.ndarray, w: np.ndarray) -> float:
    sw = w.sum()
    mx, my = (w * x).sum() / sw, (w * y).sum() / sw
    vx, vy = (w * (x - mx) ** 2).sum(), (w * (y - my) ** 2).sum()
    if vx <= 0 or vy <= 0:
        return 0.0
    return float((w * (x - mx) * (y - my)).sum() / np.sqrt(vx * vy))


def fusion_region(mask: np.ndarray, band_px: int | None = None) -> np.ndarray:
    """The object mask dilated by `band_px` (a disk): object plus its surroundings.

    Args:
        mask: (H, W) bool centre-view object mask.
        band_px: dilation radius, px; None uses max(8, 6 % of the shorter side).

    Returns:
        (H, W) bool.
    """
    import cv2

    m = np.asarray(mask, dtype=bool)
    if band_px is None:
        band_px = max(8, int(round(0.06 * min(m.shape))))
    if band_px <= 0:
        return m.copy()
    disk = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * band_px + 1, 2 * band_px + 1))
    return cv2.dilate(m.astype(np.uint8), disk).astype(bool)


def fusion_scale(config: FusionConfig, prior: str) -> str:
    """The fit :func:`fuse_disparity` makes of a `prior` ("affine", "offset" or "none"): the
    config's ``scale``, with "auto" resolved by the prior (AUTO_SCALE)."""
    return config.scale if config.scale != "auto" else AUTO_SCALE.get(prior, "affine")


def unchecked_identity(dense: DisparityResult) -> tuple[DisparityResult, AffineFit]:
    """The fused map and fit of a prior taken as it is (scale "none") without D_s to compare it
    with: α = 1, β = 0, no residuals (NaN, 0 samples) and no flags, since nothing was checked."""
    fit = AffineFit(1.0, 0.0, float("nan"), float("nan"), float("nan"), 0, 0, float("nan"), [], "none (unchecked)")
    fused = fit.apply(dense.disparity)
    return DisparityResult(fused, np.isfinite(fused).astype(np.float32), {"method": "fused", "prior": dense.info.get(
        "method"), "fit": fit}), fit


def fuse_disparity(sparse: DisparityResult, dense: DisparityResult, region: np.ndarray | None = None,
                   config: FusionConfig | None = None, prior: str = "depth-anything"
                   ) -> tuple[DisparityResult, AffineFit]:
    """Fit D_s ≈ α·D_d + β on confident pixels of `region` and return α·D_d + β everywhere.

    Args:
        sparse: structure-tensor result (its confidence selects and weights the fit pixels).
        dense: dense prior (NaN pixels are skipped).
        region: (H, W) bool fit region (e.g. :func:`fusion_region` of the object mask); None = whole image.
        config: parameters (``scale`` "auto" resolves by `prior`).
        prior: what the dense map is: "plane-sweep", "sensor" or a relative prior ("depth-anything").

    Returns:
        (fused DisparityResult — confidence 1 where D_d is finite — , the AffineFit). Failures are
        reported in ``fit.flags``; the fused map of a failed affine fit is all NaN (an offset or
        identity fit's map is always D_d + β: :func:`fit_offset`, :func:`identity_fit`).
    """
    cfg = (config or FusionConfig()).validate()
    if sparse.shape != dense.shape:
        raise LiftDataError(f"sparse map {sparse.shape} and dense prior {dense.shape} differ in size")
    use = sparse.valid(cfg.min_confidence) & np.isfinite(dense.disparity)
    if region is not None:
        region = np.asarray(region, dtype=bool)
        if region.shape != sparse.shape:
            raise LiftDataError(f"fit region {region.shape} differs from the disparity maps {sparse.shape}")
        use &= region
    scale = fusion_scale(cfg, prior)
    fitter = {"offset": fit_offset, "none": identity_fit}.get(scale, fit_affine)
    fit = fitter(sparse.disparity[use], dense.disparity[use], sparse.confidence[use] ** 2, cfg)
    fused = fit.apply(dense.disparity) if fit.ok or fit.method in NEVER_FAILS else np.full(dense.shape, np.nan, np.float32)
    info = {"method": "fused", "prior": dense.info.get("method"), "fit": fit, "fit_pixels": use}
    return DisparityResult(fused, np.isfinite(fused).astype(np.float32), info), fit
