"""One interface for all backends: `segment_lightfield` for a frame, `segment_sequence` for a sequence.

Backends:
  * "gt" — the dataset's masks (`lf.masks`).
  * "lf-grabcut" — weight-free default (`lf_grabcut`): GrabCut in the centre view, propagated through
    the per-pixel disparity and refined per view.
  * "foundation" — Grounding DINO + SAM2 from local weights (`foundation`).

A frame is seeded either by a prompt or by the previous frame's masks; `segment_sequence` runs the
prompt on the first frame and seeds every later frame from the one before it (lazily, frame by frame).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field

import numpy as np

from ..errors import LiftDataError, ObjectNotVisible
from .foundation import FoundationConfig, segment_foundation
from .lf_grabcut import LFGrabCutConfig, segment_lf_grabcut
from .prompts import mask_to_box, parse_prompt

BACKENDS = ("gt", "lf-grabcut", "foundation")
DISPARITY_SOURCES = ("auto", "estimate", "depth", "match")


@dataclass
class SegmentationResult:
    """Object masks of one light-field frame.

    Attributes:
        masks: (S, T, H, W) bool, one mask per subview.
        info: backend, seed ("box", "point", "auto", "text", "previous", "gt"), centre box, disparity
            source, flags ("empty_views", "full_views": lists of (s, t)), timings in seconds, and
            backend-specific details.
    """

    masks: np.ndarray
    info: dict = field(default_factory=dict)

    @property
    def centre_mask(self) -> np.ndarray:
        """(H, W) bool mask of the centre view."""
        S, T = self.masks.shape[:2]
        return self.masks[S // 2, T // 2]

    def box(self, s: int | None = None, t: int | None = None):
        """Tight (x0, y0, x1, y1) box of view (s, t) (default centre), None when that mask is empty."""
        S, T = self.masks.shape[:2]
        return mask_to_box(self.masks[S // 2 if s is None else s, T // 2 if t is None else t])

    @property
    def ok(self) -> bool:
        """True when no view is empty or full."""
        return not self.info.get("empty_views") and not self.info.get("full_views")


# --- disparity ------------------------------------------------------------------------------------
def _fill_non_finite(d: np.ndarray, what: str) -> tuple[np.ndarray, int]:
    bad = ~np.isfinite(d)
    if not bad.any():
        return d, 0
    if bad.all():
        raise LiftDataError(f"{what} has no finite value")
    from scipy.ndimage import distance_transform_edt

    iy, ix = distance_transform_edt(bad, return_distances=False, return_indices=True)
    return d[iy, ix], int(bad.sum())


def disparity_from_depth(lf) -> np.ndarray:
    """Centre-view disparity from the dataset's geometry: `meta["gt_disparity"]` (HCI) when present,
    else f·b/Z from `lf.depth` minus `meta["disparity_offset"]` (a sheared rig's focus plane).
    Missing depth (0) is filled from the nearest valid pixel."""
    if lf.meta.get("gt_disparity") is not None:
        d = np.asarray(lf.meta["gt_disparity"], dtype=np.float64)
        if d.shape != (lf.H, lf.W):
            raise LiftDataError(f"meta['gt_disparity'] has shape {d.shape}, views are {(lf.H, lf.W)}")
        return _fill_non_finite(d, "ground-truth disparity")[0]
    if lf.depth is None:
        raise LiftDataError("disparity_source='depth' needs depth in the light field, and it has none",
                            lf.meta.get("path"))
    if not np.isfinite(lf.baseline) or lf.baseline <= 0:
        raise LiftDataError("disparity_source='depth' needs a known baseline", lf.meta.get("path"))
    valid = lf.depth > 0
    if not valid.any():
        raise LiftDataError("the light field's depth map has no valid (positive) pixel", lf.meta.get("path"))
    d = np.where(valid, lf.depth_to_disparity(lf.depth), np.nan)
    offset = lf.meta.get("disparity_offset", 0.0)
    if offset is not None and np.isfinite(offset):
        d = d - offset
    return _fill_non_finite(d, "depth-derived disparity")[0]


def _estimate(lf) -> np.ndarray:
    try:
        from ..disparity import dense_disparity
    except ImportError as exc:
        raise LiftDataError("disparity_source='estimate' needs lift_nb.disparity.dense_disparity, which is not "
                            f"available ({exc}); pass disparity= or use disparity_source='depth'") from None
    return dense_disparity(lf)


def _at_range_limits(disparity, d: np.ndarray) -> np.ndarray:
    """`d` with NaN where a plane sweep's estimate sits on a limit of its search range.

    A pixel the sweep could not match (dark glass, a textureless patch) often wins at the first or
    last candidate, i.e. exactly at the range's floor (farther than the whole scene) or ceiling; such
    a value is no measurement. Only for results that report `info["disparity_range"]`
    (`lift_nb.disparity`); NaN pixels are then filled from the nearest valid one.
    """
    info = getattr(disparity, "info", None)
    rng = info.get("disparity_range") if isinstance(info, dict) else None
    if rng is None or len(rng) != 2:
        return d
    lo, hi = float(rng[0]), float(rng[1])
    tol = 1e-3 * max(hi - lo, 1e-6)
    bad = (d <= lo + tol) | (d >= hi - tol)
    if not bad.any() or bad.all():
        return d
    return np.where(bad, np.nan, d)


def resolve_disparity(lf, disparity=None, source: str = "auto", need_map: bool = True, return_unknown: bool = False):
    """The centre-view disparity a backend works with.

    Args:
        lf: LightField.
        disparity: an explicit (H, W) disparity (pixels per view step), or an object with a
            `.disparity` attribute (e.g. the result of `lift_nb.disparity.dense_disparity`; pixels
            on a limit of its `info["disparity_range"]` are refilled from their nearest valid
            neighbour, see `_at_range_limits`).
        source: where to get it when `disparity` is None: "estimate" (`dense_disparity(lf)`),
            "depth" (the dataset's geometry, `disparity_from_depth`), "match" (no map; the foundation
            backend then matches one disparity for the object), or "auto": estimate when
            `lift_nb.disparity` is installed, else depth when the light field has it, else match.
        need_map: the caller cannot work without a map (lf-grabcut).
        return_unknown: also return the (H, W) bool pixels that had no value (non-finite, or on a
            limit of the sweep's range) and were filled from their nearest valid neighbour.

    Returns:
        ((H, W) float64 or None, name of the source used), plus the unknown pixels (or None) when
        `return_unknown`.
    """
    out = _resolve(lf, disparity, source, need_map)
    return out if return_unknown else out[:2]


def _resolve(lf, disparity, source: str, need_map: bool):
    if source not in DISPARITY_SOURCES:
        raise LiftDataError(f"disparity_source must be one of {DISPARITY_SOURCES}, got {source!r}")
    if disparity is not None:
        d = np.asarray(getattr(disparity, "disparity", disparity), dtype=np.float64)
        if d.shape != (lf.H, lf.W):
            raise LiftDataError(f"disparity must have shape (H, W) = {(lf.H, lf.W)}, got {d.shape}")
        d = _at_range_limits(disparity, d)
        return _fill_non_finite(d, "the given disparity")[0], "given", ~np.isfinite(d)
    if source == "auto":
        try:
            import importlib

            importlib.import_module("lift_nb.disparity").dense_disparity  # noqa: B018
            source = "estimate"
        except (ImportError, AttributeError):
            has_geometry = lf.depth is not None or lf.meta.get("gt_disparity") is not None
            source = "depth" if has_geometry else "match"
    if source == "estimate":
        est = _estimate(lf)
        d = np.asarray(getattr(est, "disparity", est), dtype=np.float64)
        if d.shape != (lf.H, lf.W):
            raise LiftDataError(f"dense_disparity returned shape {d.shape}, expected {(lf.H, lf.W)}")
        d = _at_range_limits(est, d)
        return _fill_non_finite(d, "the estimated disparity")[0], "estimate", ~np.isfinite(d)
    if source == "depth":
        return disparity_from_depth(lf), "depth", None
    if need_map:
        raise LiftDataError("lf-grabcut needs a per-pixel disparity: pass disparity=, install lift_nb.disparity, "
                            "or use a light field with depth (disparity_source='depth')")
    return None, "match", None


# --- one frame ------------------------------------------------------------------------------------
def _check_previous(previous, lf) -> np.ndarray | None:
    if previous is None:
        return None
    m = previous.masks if isinstance(previous, SegmentationResult) else previous
    m = np.asarray(m)
    if m.shape != (lf.S, lf.T, lf.H, lf.W):
        raise LiftDataError(f"previous masks must have shape {(lf.S, lf.T, lf.H, lf.W)}, got {m.shape}")
    return m.astype(bool)


def _flags(masks: np.ndarray) -> dict:
    frac = masks.mean(axis=(2, 3))
    S, T = frac.shape
    return {"empty_views": [(s, t) for s in range(S) for t in range(T) if frac[s, t] == 0.0],
            "full_views": [(s, t) for s in range(S) for t in range(T) if frac[s, t] == 1.0],
            "foreground_fraction": frac}


def segment_lightfield(lf, backend: str = "lf-grabcut", prompt=None, config=None, previous=None,
                       disparity=None, models=None) -> SegmentationResult:
    """Object masks in every subview of one light field.

    Args:
        lf: LightField (S, T, H, W).
        backend: "gt", "lf-grabcut" or "foundation".
        prompt: for the centre view (see `prompts.parse_prompt`): None (lf-grabcut: the nearest compact
            disparity layer; foundation: `lf.meta["prompt"]` when present), a box (x0, y0, x1, y1),
            a point (x, y) (lf-grabcut) or a text (foundation). Ignored when `previous` is given.
        config: LFGrabCutConfig or FoundationConfig for that backend (None = defaults).
        previous: masks of the previous frame, or the model's silhouettes rendered at the predicted
            pose ((S, T, H, W) bool or a SegmentationResult); they seed this frame (lf-grabcut: the
            centre mask grown by a motion band plus the matching disparity layer, see
            `lf_grabcut.centre_trimap`; foundation: each view's box). Check the result against them
            with `quality.plausibility`.
        disparity: optional (H, W) centre-view disparity or an object with `.disparity`.
        models: foundation only: preloaded FoundationModels.

    Returns:
        SegmentationResult.

    Raises:
        LiftDataError: unknown backend, wrong config type, a bad prompt, missing ground truth, an empty
            previous centre mask, no detection, or an empty or full centre mask.
    """
    if backend not in BACKENDS:
        raise LiftDataError(f"unknown segmentation backend {backend!r}; choose one of {BACKENDS}")
    t0 = time.perf_counter()
    prev = _check_previous(previous, lf)
    if backend == "gt":
        if lf.masks is None:
            raise LiftDataError("backend 'gt' needs ground-truth masks, and this light field has none",
                                lf.meta.get("path"))
        masks = lf.masks.copy()
        if not masks.any():
            raise ObjectNotVisible("the ground-truth masks are empty in every view", lf.meta.get("path"))
        info = {"seed": "gt"}
    elif backend == "lf-grabcut":
        cfg = config if config is not None else LFGrabCutConfig()
        if not isinstance(cfg, LFGrabCutConfig):
            raise LiftDataError(f"backend 'lf-grabcut' takes an LFGrabCutConfig, got {type(cfg).__name__}")
        cfg.validate()
        p = parse_prompt(prompt, lf.W, lf.H) if prev is None else parse_prompt(None, lf.W, lf.H)
        d, src, unknown = resolve_disparity(lf, disparity, cfg.disparity_source, need_map=True, return_unknown=True)
        masks, info = segment_lf_grabcut(lf, p, d, cfg, None if prev is None else prev[lf.centre_index], unknown)
        info["disparity_source"] = src
    else:
        cfg = config if config is not None else FoundationConfig()
        if not isinstance(cfg, FoundationConfig):
            raise LiftDataError(f"backend 'foundation' takes a FoundationConfig, got {type(cfg).__name__}")
        cfg.validate()
        text, box = None, None
        if prev is None:
            p = parse_prompt(prompt if prompt is not None else lf.meta.get("prompt"), lf.W, lf.H)
            if p.kind == "text":
                text = p.text
            elif p.kind == "box":
                box = p.box
            else:
                raise LiftDataError(f"the foundation backend takes a text prompt or a box, not {p.kind!r} "
                                    "(no prompt given and the sequence has none)")
        d, src = resolve_disparity(lf, disparity, cfg.disparity_source, need_map=False)
        masks, info = segment_foundation(lf, text, cfg, d, prev, box, models)
        info["disparity_source"] = src
    info.update(_flags(masks))
    info["backend"] = backend
    info["time_s"] = time.perf_counter() - t0
    return SegmentationResult(masks=masks, info=info)


# --- a sequence -----------------------------------------------------------------------------------
def segment_sequence(seq: Iterable, backend: str = "lf-grabcut", prompt=None, config=None,
                     disparity: Callable | None = None, frames: Iterable[int] | None = None,
                     reseed_on_failure: bool = False) -> Iterator[SegmentationResult]:
    """Segment a sequence frame by frame, each frame seeded by the one before.

    Frames are loaded only when reached (`seq[i]`), so a long sequence never sits in memory.

    Args:
        seq: a LiftSequence, or any indexable sequence / iterable of LightFields.
        backend, prompt, config: as in `segment_lightfield`; `prompt` seeds the first frame only
            (foundation: None falls back to the sequence's `prompt`, i.e. gdino_prompt.txt).
        disparity: optional callable `lf -> (H, W) disparity` (or an object with `.disparity`) per frame.
        frames: frame indices to visit in order (default all); seeding follows this order.
        reseed_on_failure: when seeding from the previous frame fails with a LiftDataError, run the
            prompt again instead of raising.

    Yields:
        SegmentationResult per frame; `info["frame"]` is its index.
    """
    if prompt is None and backend == "foundation":
        prompt = getattr(seq, "prompt", None)
    models = None
    if backend == "foundation":
        from .foundation import load_foundation_models

        models = load_foundation_models(config if config is not None else FoundationConfig())
    if frames is None:
        frames = range(len(seq)) if hasattr(seq, "__len__") and hasattr(seq, "__getitem__") else None
    items = ((i, seq[i]) for i in frames) if frames is not None else enumerate(seq)
    previous = None
    for i, lf in items:
        d = None if disparity is None else disparity(lf)
        try:
            res = segment_lightfield(lf, backend, prompt, config, previous, d, models)
        except LiftDataError:
            if previous is None or not reseed_on_failure:
                raise
            res = segment_lightfield(lf, backend, prompt, config, None, d, models)
            res.info["reseeded"] = True
        res.info["frame"] = i
        yield res
        previous = res
