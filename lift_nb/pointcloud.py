"""The package's one point-cloud type: the object's points as seen by the centre view.

Made by `lift_nb.fitting.points.depth_point_cloud` (a depth map), by
`lift_nb.disparity.object_point_cloud` (light-field disparity; its result holds one as `.cloud`),
or from given points; used by the Gaussian fit and the tracker. Conventions: docs/conventions.md.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import LiftDataError


@dataclass
class PointCloud:
    """Object points seen by the centre view.

    Attributes:
        points: (N, 3) float32, metres, centre camera frame (OpenCV axes).
        colors: (N, 3) float32 RGB in [0, 1], the centre view's colour of each point (None: grey 0.5).
        pixels: (N, 2) int64 (x, y) centre-view pixel of each point (OpenCV pixel centres), or None.
        source: where the points came from ("depth", "disparity", "given").
        disparity: (N,) float32 disparity of each point, px per view step, or None (only the
            disparity stage knows it).

    Raises:
        LiftDataError: on construction, when a field has the wrong shape or points are not finite.
    """

    points: np.ndarray
    colors: np.ndarray | None = None
    pixels: np.ndarray | None = None
    source: str = "given"
    disparity: np.ndarray | None = None

    def __post_init__(self):
        self.points = np.asarray(self.points, dtype=np.float32)
        if self.points.ndim != 2 or self.points.shape[1] != 3:
            raise LiftDataError(f"points must have shape (N, 3), got {self.points.shape}")
        if not np.all(np.isfinite(self.points)):
            raise LiftDataError("points contain NaN or infinite values")
        if self.colors is None:
            self.colors = np.full_like(self.points, 0.5)
        self.colors = np.asarray(self.colors, dtype=np.float32)
        if self.colors.shape != self.points.shape:
            raise LiftDataError(f"colors must have shape {self.points.shape}, got {self.colors.shape}")
        if self.pixels is not None:
            self.pixels = np.asarray(self.pixels, dtype=np.int64)
            if self.pixels.shape != (len(self.points), 2):
                raise LiftDataError(f"pixels must have shape ({len(self.points)}, 2), got {self.pixels.shape}")
        if self.disparity is not None:
            self.disparity = np.asarray(self.disparity, dtype=np.float32)
            if self.disparity.shape != (len(self.points),):
                raise LiftDataError(f"disparity must have shape ({len(self.points)},), got {self.disparity.shape}")

    @property
    def depth(self) -> np.ndarray:
        """(N,) float32 camera z of each point, metres (a view of points[:, 2])."""
        return self.points[:, 2]

    def __len__(self) -> int:
        return len(self.points)

    def subset(self, index: np.ndarray) -> "PointCloud":
        """The points at `index` (a boolean mask or integer indices), all fields alike."""
        return PointCloud(self.points[index], self.colors[index],
                          None if self.pixels is None else self.pixels[index], self.source,
                          None if self.disparity is None else self.disparity[index])


__all__ = ["PointCloud"]
