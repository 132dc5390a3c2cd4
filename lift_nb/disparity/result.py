"""The result type every disparity estimator returns.

Disparity is in pixels per view column step (the horizontal disparity), in the sign convention of
docs/conventions.md: a centre-view point at (x, y) appears at (x − (t − t_c)·d, y − (s − s_c)·d·r) in
view (s, t), r = LightField.vertical_step_ratio (1 for a square rig). For a sheared rig (HCI,
`meta["disparity_offset"]`) this is the image-space disparity; depth is f_x·b_x / (d + offset).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from ..errors import LiftDataError


@dataclass
class DisparityResult:
    """A centre-view disparity map with a per-pixel confidence.

    Attributes:
        disparity: (H, W) float32, pixels per view step (docs/conventions.md). NaN marks pixels
            without an estimate (e.g. after :meth:`thresholded`, or missing sensor depth).
        confidence: (H, W) float32 in [0, 1]; 0 wherever disparity is NaN.
        info: free-form extras (method, parameters, timings, per-stage maps).
    """

    disparity: np.ndarray
    confidence: np.ndarray
    info: dict = field(default_factory=dict)

    def __post_init__(self):
        self.disparity = np.asarray(self.disparity, dtype=np.float32)
        self.confidence = np.asarray(self.confidence, dtype=np.float32)
        if self.disparity.ndim != 2:
            raise LiftDataError(f"disparity must be an (H, W) map, got shape {self.disparity.shape}")
        if self.confidence.shape != self.disparity.shape:
            raise LiftDataError(
                f"confidence shape {self.confidence.shape} differs from disparity shape {self.disparity.shape}")
        conf = np.nan_to_num(self.confidence, nan=0.0)
        conf = np.clip(conf, 0.0, 1.0)
        conf[~np.isfinite(self.disparity)] = 0.0
        self.confidence = conf

    @property
    def shape(self) -> tuple[int, int]:
        return self.disparity.shape

    def valid(self, min_confidence: float = 0.0) -> np.ndarray:
        """(H, W) bool: finite disparity with confidence >= min_confidence (and > 0)."""
        return np.isfinite(self.disparity) & (self.confidence >= min_confidence) & (self.confidence > 0)

    def coverage(self, min_confidence: float) -> float:
        """Share of pixels that :meth:`valid` keeps at this threshold."""
        return float(self.valid(min_confidence).mean())

    def thresholded(self, min_confidence: float) -> DisparityResult:
        """The sparse map D_s: a copy with NaN where confidence < min_confidence."""
        keep = self.valid(min_confidence)
        d = np.where(keep, self.disparity, np.nan).astype(np.float32)
        return replace(self, disparity=d, confidence=np.where(keep, self.confidence, 0.0),
                       info={**self.info, "min_confidence": float(min_confidence)})

    def confidence_for_coverage(self, coverage: float) -> float:
        """The threshold that keeps (about) the given share of all pixels, most confident first."""
        if not 0 < coverage <= 1:
            raise LiftDataError(f"coverage must be in (0, 1], got {coverage}")
        c = self.confidence[np.isfinite(self.disparity)].ravel()
        if c.size == 0:
            return float("inf")
        k = int(np.ceil(coverage * self.disparity.size))
        if k >= c.size:
            return float(max(c.min(), np.finfo(np.float32).tiny))
        return float(np.partition(c, c.size - k)[c.size - k])
