"""The object's centre-view point cloud, from depth or from the disparity stage, and its subsampling."""

from __future__ import annotations

import numpy as np

from ..errors import LiftDataError
from ..geometry import unproject
from ..lightfield import LightField
from ..pointcloud import PointCloud  # the package's one point-cloud type, re-exported here


def centre_mask_or_raise(lf: LightField, mask: np.ndarray | None) -> np.ndarray:
    """The centre-view object mask: `mask` when given (checked), else `lf.masks` at the centre view."""
    if mask is None:
        mask = lf.centre_mask()
        if mask is None:
            raise LiftDataError("no object mask: pass mask= or give the light field masks (lf.masks)")
    mask = np.asarray(mask)
    if mask.shape != (lf.H, lf.W):
        raise LiftDataError(f"mask must have the centre view's shape ({lf.H}, {lf.W}), got {mask.shape}")
    mask = mask.astype(bool)
    if not mask.any():
        raise LiftDataError("the object mask of the centre view is empty")
    return mask


def depth_point_cloud(lf: LightField, mask: np.ndarray | None = None) -> PointCloud:
    """Unproject the centre-view depth inside the object mask (one point per masked pixel).

    Args:
        lf: light field with `depth` (metres, 0 = missing).
        mask: (H, W) bool centre-view object mask; default `lf.masks` at the centre.

    Returns:
        PointCloud in raster order of the masked pixels with valid depth.

    Raises:
        LiftDataError: when the light field has no depth or no masked pixel has depth.
    """
    if lf.depth is None:
        raise LiftDataError("the light field has no depth (lf.depth) to unproject; give points= instead")
    mask = centre_mask_or_raise(lf, mask)
    valid = mask & np.isfinite(lf.depth) & (lf.depth > 0)
    ys, xs = np.nonzero(valid)
    if len(xs) == 0:
        raise LiftDataError("no pixel of the object mask has a valid depth")
    pixels = np.stack([xs, ys], -1)
    X = unproject(pixels, lf.depth[ys, xs], lf.K)
    return PointCloud(X, lf.centre_view()[ys, xs], pixels, "depth")


def disparity_available() -> bool:
    """Whether the disparity stage's `object_point_cloud` can be imported."""
    try:
        from ..disparity import object_point_cloud  # noqa: F401
    except ImportError:
        return False
    return True


def object_points(lf: LightField, mask: np.ndarray | None = None, source: str = "auto") -> PointCloud:
    """The object's point cloud from the chosen source ("auto", "depth" or "disparity").

    "auto" uses the disparity stage when it is installed (the paper's route: light-field disparity,
    no depth sensor) and otherwise `lf.depth`.
    """
    if source == "auto":
        source = "disparity" if disparity_available() else "depth"
    if source == "depth":
        return depth_point_cloud(lf, mask)
    if source == "disparity":
        if not disparity_available():
            raise LiftDataError("point_source='disparity' needs lift_nb.disparity.object_point_cloud, "
                                "which is not installed in this checkout")
        from ..disparity import object_point_cloud

        return object_point_cloud(lf, centre_mask_or_raise(lf, mask)).cloud
    raise LiftDataError(f"point source must be 'auto', 'depth' or 'disparity', got {source!r}")


def as_point_cloud(points) -> PointCloud:
    """Accept a PointCloud, a result holding one as `.cloud` (the disparity stage's), anything with
    `.points` (and optional `.colors`, `.pixels`), or an (N, 3) array."""
    if isinstance(points, PointCloud):
        return points
    if isinstance(getattr(points, "cloud", None), PointCloud):
        return points.cloud
    if hasattr(points, "points"):
        return PointCloud(points.points, getattr(points, "colors", None), getattr(points, "pixels", None), "given")
    arr = np.asarray(points)
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise LiftDataError(f"points must be an (N, 3) array or a point-cloud result, got shape {arr.shape}")
    return PointCloud(arr, None, None, "given")


def subsample_indices(n: int, cap: int, seed: int = 0) -> np.ndarray:
    """Indices of at most `cap` of `n` points: all of them when n ≤ cap, else a seeded uniform draw
    without replacement, returned sorted (so raster order is kept).

    Returns:
        (min(n, cap),) int64.
    """
    if n <= cap:
        return np.arange(n, dtype=np.int64)
    rng = np.random.default_rng(seed)
    return np.sort(rng.choice(n, size=cap, replace=False)).astype(np.int64)


def depth_inliers(z: np.ndarray, k: float) -> np.ndarray:
    """(N,) bool: |z − median(z)| ≤ k · 1.4826 · MAD(z) (all true when k ≤ 0 or the MAD is 0)."""
    z = np.asarray(z, dtype=np.float64)
    if k <= 0 or len(z) < 3:
        return np.ones(len(z), bool)
    med = np.median(z)
    sigma = 1.4826 * np.median(np.abs(z - med))
    if sigma <= 0:
        return np.ones(len(z), bool)
    return np.abs(z - med) <= k * sigma


def stratified_indices(pixels: np.ndarray, cap: int, seed: int = 0) -> np.ndarray:
    """Indices of at most `cap` points spread evenly over the image: one point per square cell of
    side c = sqrt(N / cap) pixels (a seeded random choice inside each cell), c grown by 2 % until at
    most `cap` cells are occupied. All points when N ≤ cap.

    Args:
        pixels: (N, 2) (x, y) centre-view pixel of each point.

    Returns:
        (≤ cap,) int64 sorted indices.
    """
    n = len(pixels)
    if n <= cap:
        return np.arange(n, dtype=np.int64)
    rng = np.random.default_rng(seed)
    order = rng.permutation(n)
    px = np.asarray(pixels, dtype=np.float64)[order]
    c = np.sqrt(n / cap)
    while True:
        cells = np.floor(px / c).astype(np.int64)
        key = cells[:, 1] * (int(cells[:, 0].max()) + 1) + cells[:, 0]
        _, first = np.unique(key, return_index=True)
        if len(first) <= cap:
            return np.sort(order[first]).astype(np.int64)
        c *= 1.02


def centre_pixels(cloud: PointCloud, K: np.ndarray) -> np.ndarray:
    """(N, 2) centre-view pixel positions of the points: `cloud.pixels` when known, else projected with K."""
    if cloud.pixels is not None:
        return cloud.pixels.astype(np.float64)
    P = cloud.points.astype(np.float64)
    uv = P @ np.asarray(K, dtype=np.float64).T
    return uv[:, :2] / uv[:, 2:3]
