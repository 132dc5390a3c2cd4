"""The object's coloured point cloud from fused disparity (paper §3.1, last step).

For every pixel (u, v) of the (slightly eroded) centre-view object mask,

    D = α·D_d + β,    Z = f·b / (D + offset),    X = Z·K⁻¹·[u, v, 1]ᵀ,

with (u, v) the OpenCV pixel centre (docs/conventions.md) and offset = `meta["disparity_offset"]`
for a sheared rig such as HCI's (0 otherwise). Points are in the centre camera frame, metres.

Reflections are cut first (``depth_band``): a mirror-like surface shows the room at its virtual
depth, behind the surface, so the points deeper than the cloud's front by more than `depth_band` ×
the silhouette's extent are dropped (a compact object is about as deep as it is wide). Why and what
it keeps: lift_nb/disparity/design.md#reflection-depth-band.

Outliers are then removed in two stages that each keep at least `min_keep_fraction` of their input,
so a good cloud can never be emptied: (1) depth farther than k·σ from the median depth (σ =
1.4826·MAD, two-sided; the reference drops only far points with mean + 2·std), (2) statistical
outlier removal on the mean distance to the nearest neighbours. Why: lift_nb/disparity/design.md#outliers.

Bad input raises LiftDataError with the reason (empty or whole-image mask, a box prompt outside the
image, no confident texture near the object, a prior without valid pixels, a failed fit); with
``on_bad_fit="flag"`` a failed fit returns an empty cloud whose ``flags`` say why instead, and with
``on_bad_fit="fallback"`` (the tracker's choice) the cloud is built without the fit: from D_d as it
is when the prior is already in light-field disparity ("plane-sweep", "sensor"), else from the
confident D_s pixels alone; ``flags`` say which. Why: lift_nb/disparity/design.md#a-failed-fit.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import numpy as np

from ..config import ConfigNode, one_of
from ..errors import LiftDataError, ObjectNotVisible
from ..geometry import unproject
from ..lightfield import LightField
from ..pointcloud import PointCloud
from .fusion import (FAILURE_FLAGS, NEVER_FAILS, AffineFit, FusionConfig, fuse_disparity, fusion_region, fusion_scale,
                     unchecked_identity)
from .plane_sweep import PlaneSweepConfig, plane_sweep_disparity, sweep_box
from .prior import DepthAnythingConfig, dense_prior, disparity_offset
from .result import DisparityResult
from .structure_tensor import StructureTensorConfig, estimate_disparity_range, structure_tensor_disparity


@dataclass
class PointCloudConfig(ConfigNode):
    """Parameters of :func:`object_point_cloud`.

    Attributes:
        prior: dense prior D_d: "plane-sweep" (weight-free default), "sensor", "depth-anything", or
            "auto" (Depth Anything when depth_anything.model_path is set, else the plane sweep).
        sparse: structure-tensor parameters (D_s).
        plane_sweep: plane-sweep parameters (prior "plane-sweep").
        depth_anything: model location (prior "depth-anything").
        fusion: affine-fit parameters (band, confidence threshold, robust method).
        crop: compute D_s and D_d only on the fit region's bounding box plus a margin, and the
            plane sweep's costs only where D_d is read (same result there, much faster for small
            objects; lift_nb/disparity/design.md#sweep-box).
        erode_px: the mask is eroded by this many px before unprojection (boundary pixels mix
            object and background); skipped when it would empty the mask.
        max_mask_share: a mask covering more of the image than this is refused (not an object).
        depth_band: drop points deeper than the cloud's front (its 5th-percentile depth) by more
            than this × the silhouette's extent (the larger side of the mask's bounding box at the
            cloud's median depth): the virtual depths of reflections (lift_nb/disparity/design.md
            #reflection-depth-band); 0: off (the paper). It keeps at least `band_min_keep` of the
            points. The tracker applies it only with the dataset's masks (lift_nb.method.pipeline).
        band_min_keep: the band's floor: the share of the points it keeps at least (the front-most).
        depth_mad_k: stage-1 outlier rule |Z − median| > k·1.4826·MAD.
        sor_neighbours, sor_std_ratio: stage-2 statistical outlier removal (k neighbours; mean
            neighbour distance above mean + ratio·std is an outlier).
        min_keep_fraction: each stage keeps at least this share of its input (the most inlying).
        on_bad_fit: "raise" (LiftDataError), "flag" (empty cloud, flags set) or "fallback" (a cloud
            without the fit, flagged "fit_fallback_prior_as_is" or "fit_fallback_sparse_only").
        sparse_report: compute D_s even where nothing uses it — a prior taken as it is (fusion
            scale "none", the plane sweep's) under on_bad_fit "fallback" — to report how far the
            prior lies from it (the fit's residual and inlier share); False skips the structure
            tensor there (about a quarter of the points stage; the cloud is the same).
    """

    prior: str = "plane-sweep"
    sparse: StructureTensorConfig = field(default_factory=StructureTensorConfig)
    plane_sweep: PlaneSweepConfig = field(default_factory=PlaneSweepConfig)
    depth_anything: DepthAnythingConfig | None = None
    fusion: FusionConfig = field(default_factory=FusionConfig)
    crop: bool = True
    erode_px: int = 1
    max_mask_share: float = 0.95
    depth_band: float = 0.75
    band_min_keep: float = 0.25
    depth_mad_k: float = 4.0
    sor_neighbours: int = 16
    sor_std_ratio: float = 2.0
    min_keep_fraction: float = 0.9
    on_bad_fit: str = "raise"
    sparse_report: bool = False

    def check(self) -> None:
        one_of("points.prior", self.prior, ("plane-sweep", "sensor", "depth-anything", "auto"))
        one_of("points.on_bad_fit", self.on_bad_fit, BAD_FIT_POLICIES)
        if not 0 < self.max_mask_share <= 1 or not 0 <= self.min_keep_fraction <= 1:
            raise LiftDataError("max_mask_share must be in (0, 1] and min_keep_fraction in [0, 1]")
        if self.depth_band < 0 or not 0 <= self.band_min_keep <= 1:
            raise LiftDataError(f"points.depth_band must be >= 0 (0: off) and points.band_min_keep in [0, 1], got "
                                f"{self.depth_band} and {self.band_min_keep}")

    def concrete_prior(self) -> str:
        """The prior actually used ("auto" resolved by whether local Depth Anything weights are given)."""
        if self.prior != "auto":
            return self.prior
        has_weights = self.depth_anything is not None and self.depth_anything.model_path is not None
        return "depth-anything" if has_weights else "plane-sweep"


@dataclass
class PointCloudResult:
    """The disparity stage's object point cloud and the report of the fit that made it.

    Attributes:
        cloud: the PointCloud (centre camera frame, metres, OpenCV axes; source "disparity"), with
            colours from the centre view, pixels (x, y), and per-point `disparity`: the fused
            image-space disparity α·D_d + β, px per view step.
        fit: the AffineFit (α, β, residual, inlier share, its flags).
        flags: every problem found (fit flags plus cloud flags such as "outlier_floor_reached",
            "prior_missing_on_object").
        info: counts per stage, crop box, the maps used ("sparse", "dense", "fused", "mask", "region").

    The cloud's fields (`points`, `colors`, `pixels`, `disparity`, `depth` = points[:, 2]) and the
    fit's numbers (`alpha`, `beta`, `residual`, `inlier_share`) are also properties of the result.
    """

    cloud: PointCloud
    fit: AffineFit
    flags: list[str] = field(default_factory=list)
    info: dict = field(default_factory=dict)

    @property
    def points(self) -> np.ndarray:
        return self.cloud.points

    @property
    def colors(self) -> np.ndarray:
        return self.cloud.colors

    @property
    def pixels(self) -> np.ndarray:
        return self.cloud.pixels

    @property
    def disparity(self) -> np.ndarray:
        return self.cloud.disparity

    @property
    def depth(self) -> np.ndarray:
        return self.cloud.depth

    @property
    def alpha(self) -> float:
        return self.fit.alpha

    @property
    def beta(self) -> float:
        return self.fit.beta

    @property
    def residual(self) -> float:
        return self.fit.residual

    @property
    def inlier_share(self) -> float:
        return self.fit.inlier_share

    @property
    def ok(self) -> bool:
        return self.fit.ok and len(self.cloud) > 0

    def __len__(self) -> int:
        return len(self.cloud)


# --- pure pieces ---------------------------------------------------------------------------------
def disparity_to_depth(disparity: np.ndarray, focal: float, baseline: float, offset: float = 0.0) -> np.ndarray:
    """Z = f·b / (d + offset), metres; NaN where d + offset <= 0 or d is not finite."""
    d = np.asarray(disparity, dtype=np.float64) + offset
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(np.isfinite(d) & (d > 0), focal * baseline / d, np.nan)


def _keep_with_floor(score: np.ndarray, keep: np.ndarray, min_keep_fraction: float) -> tuple[np.ndarray, bool]:
    """`keep`, or the ceil(f·N) lowest scores when `keep` would hold fewer."""
    n = score.size
    need = int(np.ceil(min_keep_fraction * n))
    if keep.sum() >= need:
        return keep, False
    order = np.argsort(score, kind="stable")
    out = np.zeros(n, bool)
    out[order[:need]] = True
    return out, True


def reflection_depth_band(points: np.ndarray, mask: np.ndarray, focal: float, band: float,
                          min_keep_fraction: float = 0.25, front_quantile: float = 0.05) -> tuple[np.ndarray, dict]:
    """Which points lie within the object's own depth, not at a reflection's virtual depth.

    A planar or convex mirror forms the image of the room behind its surface, so a reflection's
    point lies deeper than the surface it is seen on, by up to the room's distance; the visible
    surface of a compact object lies within about its width of its front. A point is kept when
    Z <= Z_front + band·L, with Z_front the `front_quantile` depth of the points and L the
    silhouette's extent: the larger side of the mask's bounding box, in metres at the median depth.

    Args:
        points: (N, 3) metres, centre camera frame.
        mask: (H, W) bool centre-view silhouette the points come from.
        focal: focal length, px.
        band: the depth band in units of L (0: keep everything).
        min_keep_fraction: keep at least this share (the front-most points).
        front_quantile: the quantile of depth taken as the front: robust to that share of stray points
            in front of the surface (the plane sweep's picks on weak texture under noise, clipped to
            the near edge of the tracker's disparity window: 2–5 % measured).

    Returns:
        (keep (N,) bool, report {"input", "kept", "floor_reached"}, and with the band on "extent_m",
        "front_m", "limit_m").
    """
    P = np.asarray(points, dtype=np.float64)
    n = len(P)
    report = {"input": n, "kept": n, "floor_reached": False}
    if band <= 0 or n < 4:
        return np.ones(n, bool), report
    ys, xs = np.nonzero(np.asarray(mask, dtype=bool))
    if xs.size == 0:
        raise LiftDataError("reflection_depth_band needs a non-empty mask")
    Z = P[:, 2]
    side_px = max(xs.max() - xs.min(), ys.max() - ys.min()) + 1
    extent = side_px * float(np.median(Z)) / focal
    front = float(np.quantile(Z, front_quantile))
    limit = front + band * extent
    keep, floor = _keep_with_floor(Z, Z <= limit, min_keep_fraction)
    report.update(extent_m=extent, front_m=front, limit_m=limit, kept=int(keep.sum()), floor_reached=floor)
    return keep, report


def remove_outliers(points: np.ndarray, depth_mad_k: float = 4.0, neighbours: int = 16, std_ratio: float = 2.0,
                    min_keep_fraction: float = 0.9) -> tuple[np.ndarray, dict]:
    """Two-stage outlier rejection with a floor on what each stage keeps.

    Args:
        points: (N, 3) metres, camera frame.
        depth_mad_k: stage 1 keeps |Z − median(Z)| <= k·σ, σ = max(1.4826·MAD, 1e-3·median).
        neighbours, std_ratio: stage 2 keeps mean k-NN distance <= mean + ratio·std.
        min_keep_fraction: each stage keeps at least this share (its most inlying points).

    Returns:
        (keep (N,) bool, report dict with per-stage counts and whether a floor was reached).
    """
    from scipy.spatial import cKDTree

    P = np.asarray(points, dtype=np.float64)
    n = len(P)
    report = {"input": n, "after_depth": n, "after_sor": n, "floor_reached": False}
    keep = np.ones(n, bool)
    if n < 4:
        return keep, report
    Z = P[:, 2]
    med = np.median(Z)
    sigma = max(1.4826 * np.median(np.abs(Z - med)), 1e-3 * abs(med), 1e-9)
    score1 = np.abs(Z - med) / sigma
    k1, floor1 = _keep_with_floor(score1, score1 <= depth_mad_k, min_keep_fraction)
    idx = np.flatnonzero(k1)
    report["after_depth"] = int(idx.size)
    floor2 = False
    if idx.size > neighbours + 1:
        Q = P[idx]
        dist, _ = cKDTree(Q).query(Q, k=neighbours + 1)
        mean_d = dist[:, 1:].mean(axis=1)
        thr = mean_d.mean() + std_ratio * mean_d.std()
        k2, floor2 = _keep_with_floor(mean_d, mean_d <= thr, min_keep_fraction)
        idx = idx[k2]
    keep = np.zeros(n, bool)
    keep[idx] = True
    report["after_sor"] = int(idx.size)
    report["floor_reached"] = bool(floor1 or floor2)
    return keep, report


# --- input checks --------------------------------------------------------------------------------
def resolve_mask(lf: LightField, mask, max_share: float = 0.95) -> np.ndarray:
    """The centre-view object mask from an array, a box prompt, or the light field's own masks.

    Args:
        lf: the light field.
        mask: (H, W) or (S, T, H, W) bool-like array; a box prompt (x0, y0, x1, y1) in pixels
            (inclusive corners, OpenCV pixel centres); or None to use `lf.masks`.
        max_share: larger masks are refused.

    Returns:
        (H, W) bool.

    Raises:
        LiftDataError: no mask, wrong shape, empty, covering (almost) the whole image, or a box
        prompt that lies outside the image.
    """
    H, W = lf.H, lf.W
    if mask is None:
        if lf.masks is None:
            raise LiftDataError("no object mask: pass mask=(H, W) array or a box prompt, "
                                "or use a light field with masks")
        m = lf.centre_mask()
    elif isinstance(mask, (tuple, list)) and len(mask) == 4 and all(np.isscalar(v) for v in mask):
        x0, y0, x1, y1 = (float(v) for v in mask)
        if not all(np.isfinite([x0, y0, x1, y1])) or x1 < x0 or y1 < y0:
            raise LiftDataError(f"box prompt must be finite (x0, y0, x1, y1) with x0 <= x1 and y0 <= y1, got {mask}")
        if x1 < -0.5 or y1 < -0.5 or x0 > W - 0.5 or y0 > H - 0.5:
            raise LiftDataError(f"box prompt {tuple(mask)} lies outside the {W}x{H} image "
                                f"(pixel centres run from (0, 0) to ({W - 1}, {H - 1}))")
        m = np.zeros((H, W), bool)
        rows = slice(max(0, int(np.ceil(y0))), min(H, int(np.floor(y1)) + 1))
        cols = slice(max(0, int(np.ceil(x0))), min(W, int(np.floor(x1)) + 1))
        m[rows, cols] = True
    else:
        m = np.asarray(mask)
        if m.ndim == 4 and m.shape == (lf.S, lf.T, H, W):
            m = m[lf.centre_index]
        if m.shape != (H, W):
            raise LiftDataError(f"mask must have shape ({H}, {W}) (centre view) or ({lf.S}, {lf.T}, {H}, {W}), "
                                f"got {m.shape}")
        if m.dtype != bool:
            if not np.all(np.isfinite(m.astype(np.float64))):
                raise LiftDataError("mask contains NaN or infinite values")
            m = m != 0
    m = np.asarray(m, dtype=bool)
    n = int(m.sum())
    if n == 0:
        raise ObjectNotVisible("the object mask is empty (no pixel set in the centre view)", lf.meta.get("path"))
    if n > max_share * m.size:
        raise LiftDataError(f"the object mask covers {100 * n / m.size:.1f} % of the image (more than "
                            f"{100 * max_share:.0f} %): that is not an object mask, and no surroundings are left "
                            "for the disparity fit")
    return m


def _erode(mask: np.ndarray, px: int) -> np.ndarray:
    import cv2

    if px <= 0:
        return mask
    k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * px + 1, 2 * px + 1))
    e = cv2.erode(mask.astype(np.uint8), k, borderType=cv2.BORDER_REPLICATE).astype(bool)
    return e if e.any() else mask


def _paste(full_shape, box, sub: DisparityResult) -> DisparityResult:
    x0, y0, w, h = box
    d = np.full(full_shape, np.nan, np.float32)
    c = np.zeros(full_shape, np.float32)
    d[y0:y0 + h, x0:x0 + w] = sub.disparity
    c[y0:y0 + h, x0:x0 + w] = sub.confidence
    return DisparityResult(d, c, {**sub.info, "crop": box})


def _bad_fit_message(fit: AffineFit, cfg: PointCloudConfig, prior: str) -> str:
    why = []
    if "too_few_points" in fit.flags:
        why.append(f"only {fit.n_points} pixels near the object have structure-tensor confidence >= "
                   f"{cfg.fusion.min_confidence} (at least {cfg.fusion.min_points} needed): the texture is too "
                   "flat or the mask and band too small")
    if "degenerate_prior" in fit.flags:
        why.append(f"the {prior} prior is (nearly) constant over the fit region, so its scale cannot be fitted")
    if "low_inlier_share" in fit.flags:
        why.append(f"only {100 * fit.inlier_share:.1f} % of the fit pixels agree with the affine model "
                   f"(at least {100 * cfg.fusion.min_inlier_share:.0f} % needed; "
                   f"residual MAD {fit.residual_mad:.3f} px)")
    if "uncorrelated_prior" in fit.flags:
        why.append(f"the {prior} prior does not follow the light-field disparity near the object (correlation "
                   f"{fit.correlation:.2f} over the inliers, at least {cfg.fusion.min_correlation} needed)")
    if "negative_scale" in fit.flags:
        why.append(f"the fitted scale alpha={fit.alpha:.4f} is not positive: the {prior} prior orders depth "
                   "oppositely to the light field")
    return "disparity fusion failed: " + "; ".join(why)


BAD_FIT_POLICIES = ("raise", "flag", "fallback")
PRIORS_IN_DISPARITY = ("plane-sweep", "sensor")  # already px per view step: α = 1, β = 0 is their fallback


def _fallback_disparity(sparse: DisparityResult, dense: DisparityResult, cfg: PointCloudConfig):
    """The disparity map to unproject when the affine fit failed, and the flag that says which."""
    if cfg.prior in PRIORS_IN_DISPARITY:
        d = dense.disparity.astype(np.float32, copy=True)
        return DisparityResult(d, np.isfinite(d).astype(np.float32), {"method": "prior_as_is"}), \
            "fit_fallback_prior_as_is"
    ok = sparse.valid(cfg.fusion.min_confidence)
    d = np.where(ok, sparse.disparity, np.nan).astype(np.float32)
    return DisparityResult(d, ok.astype(np.float32), {"method": "sparse_only"}), "fit_fallback_sparse_only"


def object_point_cloud(lf: LightField, mask=None, config: PointCloudConfig | None = None, *,
                       sparse: DisparityResult | None = None, dense: DisparityResult | None = None) -> PointCloudResult:
    """Coloured point cloud of the masked object: D_s and D_d, affine fit on a band, unprojection.

    Args:
        lf: the light field (finite baseline and focal length needed).
        mask: centre-view mask (H, W), an (S, T, H, W) mask stack, a box prompt (x0, y0, x1, y1), or
            None for `lf.masks`.
        config: parameters (prior, band, thresholds, outlier removal).
        sparse, dense: precomputed full-size D_s and D_d (skip their computation).

    Returns:
        PointCloudResult: the PointCloud (`.cloud`, centre camera frame, metres) with the fit report
        and flags.

    Raises:
        LiftDataError: see the module docstring.
    """
    cfg = (config or PointCloudConfig()).validate()
    if cfg.prior == "auto":
        cfg = replace(cfg, prior=cfg.concrete_prior())
    if not (np.isfinite(lf.baseline) and lf.baseline > 0):
        raise LiftDataError(f"the point cloud needs the light field's baseline (metres), got {lf.baseline!r}")
    t0 = time.perf_counter()
    m = resolve_mask(lf, mask, cfg.max_mask_share)
    region = fusion_region(m, cfg.fusion.band_px)
    H, W = lf.H, lf.W
    box = (0, 0, W, H)
    unused_sparse = sparse is None and not cfg.sparse_report and cfg.on_bad_fit == "fallback" \
        and fusion_scale(cfg.fusion, cfg.prior) == "none"
    compute_sparse = sparse is None and not unused_sparse
    if compute_sparse or dense is None:
        sp_cfg = cfg.sparse
        rng = sp_cfg.disparity_range or estimate_disparity_range(lf)
        sp_cfg = replace(sp_cfg, disparity_range=rng)
        ps_cfg = replace(cfg.plane_sweep, disparity_range=cfg.plane_sweep.disparity_range or rng)
        sub = lf
        if cfg.crop:
            reach = max(abs(rng[0]), abs(rng[1])) + sp_cfg.validity
            # the outer views shift a point by up to T/2·d px horizontally and S/2·d·ratio vertically
            views = max(lf.T, lf.S * lf.vertical_step_ratio)
            margin = int(np.ceil(reach * views / 2 + 3 * sp_cfg.outer_sigma + 3 * sp_cfg.inner_sigma)) + 4
            ys, xs = np.nonzero(region)
            x0, x1 = max(0, xs.min() - margin), min(W, xs.max() + 1 + margin)
            y0, y1 = max(0, ys.min() - margin), min(H, ys.max() + 1 + margin)
            box = (int(x0), int(y0), int(x1 - x0), int(y1 - y0))
            if box != (0, 0, W, H):
                sub = lf.crop(*box, copy=False)  # read, never written: no copy of the 81 views
        if compute_sparse:
            sparse = _paste((H, W), box, structure_tensor_disparity(sub, sp_cfg))
        if dense is None:
            if cfg.prior == "depth-anything":  # a monocular network wants the whole image for context
                dense = dense_prior(lf, cfg.prior, depth_anything=cfg.depth_anything)
            elif cfg.prior == "plane-sweep":
                # the sweep's costs only where D_d is read (the mask, or the fit's region), sampled
                # from the whole crop: the same values there (lift_nb/disparity/design.md#sweep-box)
                read = m if unused_sparse else region
                x0, y0 = box[:2]
                sweep = sweep_box(read[y0:y0 + box[3], x0:x0 + box[2]], ps_cfg) if cfg.crop else None
                dense = _paste((H, W), box, plane_sweep_disparity(sub, ps_cfg, sweep))
            else:
                dense = _paste((H, W), box, dense_prior(sub, cfg.prior, plane_sweep=ps_cfg))
    for name, r in (("sparse", sparse), ("dense", dense)):
        if r is not None and r.shape != (H, W):
            raise LiftDataError(f"{name} disparity map is {r.shape}, the light field's views are {(H, W)}")
    fused, fit = unchecked_identity(dense) if unused_sparse else \
        fuse_disparity(sparse, dense, region, cfg.fusion, prior=cfg.prior)
    flags = [f for f in fit.flags if f != "subsampled"]  # informative only; it stays in fit.flags
    info = {"crop": box, "mask": m, "region": region, "sparse": sparse, "dense": dense, "fused": fused,
            "prior": cfg.prior}
    # an offset or identity fit with poor data is already the prior as it is: "fallback" keeps it
    if not fit.ok and cfg.on_bad_fit == "fallback" and fit.method not in NEVER_FAILS:
        fused, how = _fallback_disparity(sparse, dense, cfg)
        flags.append(how)
        info["fused"] = fused
        info["fallback_reason"] = _bad_fit_message(fit, cfg, cfg.prior)
    elif not fit.ok and cfg.on_bad_fit != "fallback":
        if cfg.on_bad_fit == "raise":
            raise LiftDataError(_bad_fit_message(fit, cfg, cfg.prior))
        empty = PointCloud(np.zeros((0, 3), np.float32), np.zeros((0, 3), np.float32), np.zeros((0, 2), np.int64),
                           "disparity", np.zeros(0, np.float32))
        info["seconds"] = time.perf_counter() - t0
        return PointCloudResult(empty, fit, flags, info)
    use = _erode(m, cfg.erode_px)
    ys, xs = np.nonzero(use)
    D = fused.disparity[ys, xs]
    Z = disparity_to_depth(D, lf.focal, lf.baseline, disparity_offset(lf))
    good = np.isfinite(Z)
    info["mask_pixels"] = int(use.sum())
    info["invalid_depth"] = int((~good).sum())
    if (~good).sum() > 0.5 * good.size:
        flags.append("prior_missing_on_object")
    if not good.any():
        raise LiftDataError(f"no mask pixel has a valid fused depth (the {cfg.prior} prior is missing or the "
                            f"fused disparity + offset is <= 0 on all {good.size} object pixels)")
    xs, ys, D, Z = xs[good], ys[good], D[good], Z[good]
    P = unproject(np.column_stack([xs, ys]), Z, lf.K)
    in_band, info["depth_band"] = reflection_depth_band(P, m, lf.focal, cfg.depth_band, cfg.band_min_keep)
    xs, ys, D, P = xs[in_band], ys[in_band], D[in_band], P[in_band]
    keep, report = remove_outliers(P, cfg.depth_mad_k, cfg.sor_neighbours, cfg.sor_std_ratio, cfg.min_keep_fraction)
    if report["floor_reached"]:
        flags.append("outlier_floor_reached")
    info["outliers"] = report
    colors = lf.centre_view()[ys[keep], xs[keep]]
    info["seconds"] = time.perf_counter() - t0
    cloud = PointCloud(P[keep].astype(np.float32), np.asarray(colors, np.float32),
                       np.column_stack([xs[keep], ys[keep]]).astype(np.int64), "disparity", D[keep].astype(np.float32))
    return PointCloudResult(cloud, fit, flags, info)


__all__ = ["PointCloudConfig", "PointCloudResult", "object_point_cloud", "unproject", "disparity_to_depth",
           "remove_outliers", "reflection_depth_band", "resolve_mask", "FAILURE_FLAGS"]
