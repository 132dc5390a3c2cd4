"""The rig's per-view response: each subview's black level, estimated and removed before any stage
reads the views.

The cameras of an array (or the sub-apertures of a plenoptic camera decoded without a dark frame)
do not share one black level: each adds its own small offset, a few digital numbers out of 255
(lift_nb.synthetic.perturb models it). The plane sweep compares every view with the centre view, so
in a weakly textured region — smooth shading, where the colour changes by little per pixel — an
offset of b shifts the best match by b / (colour gradient): one digital number moved 18 % of a
matte toy car's points more than 10 mm off its surface (lift_nb/disparity/design.md#view-black-levels).

Where the image is flat, parallax does not change the colour, so there the difference between a
view and the centre view *is* the offset. Per view and channel:

    b[s, t, c] = median over flat pixels of (I[s, t, c] − I[centre, c])

flat meaning: the gradient magnitude, taken over a neighbourhood of `margin_px`, is below the
`flat_share` quantile of the centre view's, in both images (so a pixel near an edge, which parallax
moves, does not count). The median ignores the flat pixels that parallax still pairs with another
surface. Gains are left alone: a per-view gain of a few percent did not move the points (measured),
and fitting one without parallax-free correspondences was biased on clean renders
(lift_nb/disparity/design.md#view-black-levels).
The centre view is the reference and never changes.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from .config import ConfigNode, check_number, one_of
from .errors import LiftDataError
from .lightfield import LightField

BLACK_LEVELS = ("estimate", "off")
_SATURATED = (0.01, 0.99)  # clipped pixels carry no offset


def _unclipped(img: np.ndarray) -> np.ndarray:
    """(h, w) bool: no channel of the pixel near 0 or 1."""
    lo = np.minimum(np.minimum(img[..., 0], img[..., 1]), img[..., 2])
    hi = np.maximum(np.maximum(img[..., 0], img[..., 1]), img[..., 2])
    return (lo > _SATURATED[0]) & (hi < _SATURATED[1])


@dataclass
class ResponseConfig(ConfigNode):
    """The views' response, corrected before segmentation (node ``response``; module docstring).

    Attributes:
        black_level: "estimate" (each view's black level relative to the centre view, removed) or
            "off" (the views as recorded; the paper's preset).
        flat_share: share of the centre view's pixels, smoothest first, that may count as flat.
        margin_px: radius, full-resolution pixels, of the neighbourhood that must be flat too.
        min_pixels: a view with fewer flat pixels than this keeps its offset at 0.
        detrend: remove the part of the offsets that is linear in the view's position on the grid.
            Where a flat region still has a slow shading gradient, parallax adds to a view's colour
            difference the gradient times its shift, which grows linearly with the view's offset
            from the centre; black levels are drawn per camera and have no such trend. Off by
            default: it did not improve the suite's points, and tracked it lost teabox_diffuse_rotate
            (0.957 → 0.906 over three noise seeds; lift_nb/disparity/design.md#view-black-levels).
    """

    black_level: str = "estimate"
    flat_share: float = 0.5
    margin_px: int = 3
    min_pixels: int = 200
    detrend: bool = False

    def check(self) -> None:
        one_of("response.black_level", self.black_level, BLACK_LEVELS)
        if not 0.0 < self.flat_share <= 1.0:
            raise LiftDataError(f"response.flat_share must be in (0, 1], got {self.flat_share}")
        check_number("response.margin_px", self.margin_px, positive=False)
        check_number("response.min_pixels", self.min_pixels, positive=False)


def _smoothed_and_roughness(img: np.ndarray, margin: int) -> tuple[np.ndarray, np.ndarray]:
    """(the image blurred by σ = 1 px, its colour gradient magnitude max-filtered over ±margin)."""
    import cv2

    b = cv2.GaussianBlur(img, (0, 0), 1.0)
    g = np.abs(cv2.Sobel(b, cv2.CV_32F, 1, 0)) + np.abs(cv2.Sobel(b, cv2.CV_32F, 0, 1))
    g = np.maximum(np.maximum(g[..., 0], g[..., 1]), g[..., 2])  # (a reduction over a last axis of 3 is slow)
    if margin > 0:
        g = cv2.dilate(g, cv2.getStructuringElement(cv2.MORPH_RECT, (2 * margin + 1, 2 * margin + 1)))
    return b, g


def estimate_black_levels(images: np.ndarray, config: ResponseConfig | None = None) -> tuple[np.ndarray, dict]:
    """Each view's black level relative to the centre view (module docstring).

    The estimate runs at half resolution (an area average, which is also the noise filter); flat
    regions are large, so nothing is lost.

    Args:
        images: (S, T, H, W, 3) float32 views in [0, 1] (display units).
        config: settings.

    Returns:
        ((S, T, 3) float32 offsets, display units; 0 at the centre view and where a view has fewer
        than ``min_pixels`` flat pixels, {"flat_pixels": (S, T) int flat pixels used}).

    Raises:
        LiftDataError: images of the wrong shape.
    """
    import cv2

    cfg = config or ResponseConfig()
    images = np.asarray(images)
    if images.ndim != 5 or images.shape[-1] != 3:
        raise LiftDataError(f"views must have shape (S, T, H, W, 3), got {images.shape}")
    S, T, H, W, _ = images.shape
    sc, tc = S // 2, T // 2
    half = (max(1, W // 2), max(1, H // 2))

    def small(img):
        return cv2.resize(np.ascontiguousarray(img, dtype=np.float32), half, interpolation=cv2.INTER_AREA)

    margin = (cfg.margin_px + 1) // 2
    centre, centre_rough = _smoothed_and_roughness(small(images[sc, tc]), margin)
    limit = np.quantile(centre_rough, cfg.flat_share)
    centre_flat = (centre_rough <= limit) & _unclipped(centre)
    offsets = np.zeros((S, T, 3), dtype=np.float32)
    counts = np.zeros((S, T), dtype=np.int64)
    for s in range(S):
        for t in range(T):
            if s == sc and t == tc:
                continue
            view, rough = _smoothed_and_roughness(small(images[s, t]), margin)
            flat = centre_flat & (rough <= limit) & _unclipped(view)
            counts[s, t] = int(flat.sum())
            if counts[s, t] >= cfg.min_pixels:
                offsets[s, t] = np.median(view[flat] - centre[flat], axis=0)
    if cfg.detrend:
        offsets = _without_parallax_trend(offsets, counts >= cfg.min_pixels)
    return offsets, {"flat_pixels": counts}


def _without_parallax_trend(offsets: np.ndarray, measured: np.ndarray) -> np.ndarray:
    """The offsets less their least-squares plane's slopes over the grid (the constant stays)."""
    S, T, _ = offsets.shape
    ds, dt = np.meshgrid(np.arange(S) - S // 2, np.arange(T) - T // 2, indexing="ij")
    A = np.stack([np.ones(S * T), ds.ravel(), dt.ravel()], 1)[measured.ravel()]
    if len(A) < 4:
        return offsets
    coef, *_ = np.linalg.lstsq(A, offsets.reshape(-1, 3)[measured.ravel()], rcond=None)
    trend = ds[..., None] * coef[1] + dt[..., None] * coef[2]
    return np.where(measured[..., None], offsets - trend, 0.0).astype(np.float32)


def align_view_response(lf: LightField, config: ResponseConfig | None = None) -> LightField:
    """The light field with each view's black level removed (``config.black_level == "estimate"``).

    A light field already corrected (``lf.meta["black_levels"]`` set) comes back as it is, so every
    stage that builds a frame context can call this.

    Args:
        lf: the frame.
        config: settings; "off" returns `lf` itself.

    Returns:
        A new LightField whose views are I − b (the centre view unchanged) and whose meta holds
        "black_levels": (S, T, 3) nested list of the offsets removed, display units.
    """
    cfg = config or ResponseConfig()
    if cfg.black_level == "off" or "black_levels" in lf.meta or lf.S * lf.T == 1:
        return lf
    offsets, _ = estimate_black_levels(lf.images, cfg)
    images = lf.images - offsets[:, :, None, None, :]
    return replace(lf, images=images, meta={**lf.meta, "black_levels": offsets.round(6).tolist()})


__all__ = ["BLACK_LEVELS", "ResponseConfig", "align_view_response", "estimate_black_levels"]
