"""The light-field data model: views, intrinsics, baseline and subview poses.

See docs/conventions.md ("Light fields", "Disparity and depth") for the axes and signs used here.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from .errors import LiftDataError


def ideal_rig_poses(S: int, T: int, baseline: float, y_spacing: float | None = None) -> np.ndarray:
    """Camera-to-centre poses of an ideal planar S×T rig.

    Args:
        S, T: number of view rows and columns (any counts; with an even count the centre view is
            the one at index S // 2, T // 2, just past the middle).
        baseline: spacing between neighbouring columns (x), metres.
        y_spacing: spacing between neighbouring rows (y), metres; the x spacing when None.

    Returns:
        (S, T, 4, 4) float64: identity rotation, centre of view (s, t) at
        ((t − T//2)·b_x, (s − S//2)·b_y, 0) in the centre camera frame.
    """
    by = baseline if y_spacing is None else y_spacing
    poses = np.tile(np.eye(4), (S, T, 1, 1))
    s = np.arange(S) - S // 2
    t = np.arange(T) - T // 2
    poses[..., 0, 3] = t[None, :] * baseline
    poses[..., 1, 3] = s[:, None] * by
    return poses


@dataclass
class LightField:
    """One light-field frame.

    Attributes:
        images: (S, T, H, W, 3) float32 RGB in [0, 1]; s = view row (vertical offset),
            t = view column (horizontal offset).
        K: (3, 3) float64 pinhole intrinsics in pixels, shared by all subviews (OpenCV pixel centres).
        baseline: distance between neighbouring view columns (the x spacing), metres (nan when
            unknown); the row spacing may differ and is read from the poses (:attr:`spacing`).
        poses: (S, T, 4, 4) float64 camera-to-centre-camera transforms (identity at the centre view
            (S // 2, T // 2), also for even counts); default: an ideal rig with equal spacings.
        masks: optional (S, T, H, W) bool object masks.
        depth: optional (H, W) float32 centre-view depth in metres (0 = missing).
        meta: free-form provenance (format, path, frame index, ...).
    """

    images: np.ndarray
    K: np.ndarray
    baseline: float
    poses: np.ndarray | None = None
    masks: np.ndarray | None = None
    depth: np.ndarray | None = None
    meta: dict = field(default_factory=dict)

    def __post_init__(self):
        self.images = np.asarray(self.images)
        if self.images.ndim != 5 or self.images.shape[-1] != 3:
            raise LiftDataError(f"light field images must have shape (S, T, H, W, 3), got {self.images.shape}")
        if self.images.dtype != np.float32:
            self.images = self.images.astype(np.float32)
        self.K = np.asarray(self.K, dtype=np.float64)
        if self.K.shape != (3, 3):
            raise LiftDataError(f"K must be 3x3, got shape {self.K.shape}")
        S, T = self.images.shape[:2]
        if self.poses is None:
            b = self.baseline if np.isfinite(self.baseline) else 0.0
            self.poses = ideal_rig_poses(S, T, b)
        self.poses = np.asarray(self.poses, dtype=np.float64)
        if self.poses.shape != (S, T, 4, 4):
            raise LiftDataError(f"poses must have shape ({S}, {T}, 4, 4), got {self.poses.shape}")
        if self.masks is not None:
            self.masks = np.asarray(self.masks).astype(bool)
            if self.masks.shape != self.images.shape[:4]:
                raise LiftDataError(f"masks must have shape {self.images.shape[:4]}, got {self.masks.shape}")
        if self.depth is not None:
            self.depth = np.asarray(self.depth, dtype=np.float32)
            if self.depth.shape != self.images.shape[2:4]:
                raise LiftDataError(f"depth must have shape {self.images.shape[2:4]}, got {self.depth.shape}")

    # --- shape -------------------------------------------------------------------------------
    @property
    def S(self) -> int:
        return self.images.shape[0]

    @property
    def T(self) -> int:
        return self.images.shape[1]

    @property
    def H(self) -> int:
        return self.images.shape[2]

    @property
    def W(self) -> int:
        return self.images.shape[3]

    @property
    def n_views(self) -> int:
        return self.S * self.T

    @property
    def centre_index(self) -> tuple[int, int]:
        """(s_c, t_c) = (S // 2, T // 2): the middle view for odd counts; for an even count the view
        just past the middle (index 2 of 4), as in docs/conventions.md."""
        return self.S // 2, self.T // 2

    def flat_index(self, s: int, t: int) -> int:
        """k = s·T + t."""
        return s * self.T + t

    def view_offsets(self) -> np.ndarray:
        """(S, T, 2) integer (s − s_c, t − t_c) offsets of every view."""
        sc, tc = self.centre_index
        ds, dt = np.meshgrid(np.arange(self.S) - sc, np.arange(self.T) - tc, indexing="ij")
        return np.stack([ds, dt], axis=-1)

    @property
    def spacing(self) -> tuple[float, float]:
        """(y_spacing, x_spacing): metres between neighbouring view rows and columns, read from the
        subview poses (median step); a grid with one row or column takes the other axis' spacing,
        and `baseline` is used when the poses carry no offsets (e.g. unknown baseline)."""
        bx = float(np.median(np.abs(np.diff(self.poses[..., 0, 3], axis=1)))) if self.T > 1 else np.nan
        by = float(np.median(np.abs(np.diff(self.poses[..., 1, 3], axis=0)))) if self.S > 1 else np.nan
        bx = bx if np.isfinite(bx) and bx > 0 else (by if np.isfinite(by) and by > 0 else self.baseline)
        by = by if np.isfinite(by) and by > 0 else bx
        return by, bx

    @property
    def vertical_step_ratio(self) -> float:
        """Pixels a point moves per view row over pixels it moves per view column: (f_y·b_y)/(f_x·b_x).

        1 for a square rig with square pixels. The disparity d of this package is always the
        horizontal one (px per column step); a view row shifts the image by d·ratio.
        """
        by, bx = self.spacing
        fx, fy = float(self.K[0, 0]), float(self.K[1, 1])
        pixels = fy / fx if np.isfinite(fx) and np.isfinite(fy) and fx > 0 and fy > 0 else 1.0
        if not (np.isfinite(by) and np.isfinite(bx) and bx > 0 and by > 0):
            return pixels  # uncalibrated grid: square rig assumed (and square pixels when K is unknown)
        return pixels * by / bx

    def disparity_shifts(self) -> np.ndarray:
        """(S, T, 2) float64 (dy, dx): the pixel displacement of a point of unit disparity in view
        (s, t) relative to the centre view, i.e. (−(s − s_c)·ratio, −(t − t_c)) with ratio =
        :attr:`vertical_step_ratio` (see epi_horizontal / epi_vertical for the sign)."""
        off = self.view_offsets().astype(np.float64)
        return np.stack([-off[..., 0] * self.vertical_step_ratio, -off[..., 1]], axis=-1)

    # --- access --------------------------------------------------------------------------------
    def subview(self, s: int, t: int) -> np.ndarray:
        """(H, W, 3) view at row s, column t."""
        if not (0 <= s < self.S and 0 <= t < self.T):
            raise IndexError(f"view ({s}, {t}) outside the {self.S}x{self.T} grid")
        return self.images[s, t]

    def centre_view(self) -> np.ndarray:
        """(H, W, 3) centre view."""
        return self.subview(*self.centre_index)

    def centre_mask(self) -> np.ndarray | None:
        return None if self.masks is None else self.masks[self.centre_index]

    def flat_images(self) -> np.ndarray:
        """(S·T, H, W, 3) views in flat order k = s·T + t."""
        return self.images.reshape(self.n_views, self.H, self.W, 3)

    def epi_horizontal(self, y: int, s: int | None = None) -> np.ndarray:
        """Horizontal EPI: image row y seen across the views of camera row s (default centre).

        Returns:
            (T, W, 3). A point of disparity d traces x(t) = x_c − (t − t_c)·d.
        """
        s = self.centre_index[0] if s is None else s
        return self.images[s, :, y, :, :]

    def epi_vertical(self, x: int, t: int | None = None) -> np.ndarray:
        """Vertical EPI: image column x seen across the views of camera column t (default centre).

        Returns:
            (S, H, 3). A point of disparity d traces y(s) = y_c − (s − s_c)·d·r, r =
            :attr:`vertical_step_ratio` (1 for a square rig).
        """
        t = self.centre_index[1] if t is None else t
        return self.images[:, t, :, x, :]

    # --- geometry ------------------------------------------------------------------------------
    @property
    def focal(self) -> float:
        return float(self.K[0, 0])

    def depth_to_disparity(self, Z: np.ndarray) -> np.ndarray:
        """d = f_x·b_x / Z in pixels per column step (0 where Z <= 0); a row step is d·ratio."""
        Z = np.asarray(Z, dtype=np.float64)
        with np.errstate(divide="ignore", invalid="ignore"):
            d = np.where(Z > 0, self.focal * self.baseline / Z, 0.0)
        return d

    def disparity_to_depth(self, d: np.ndarray) -> np.ndarray:
        """Z = f_x·b_x / d in metres (0 where d <= 0), d the horizontal disparity."""
        d = np.asarray(d, dtype=np.float64)
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(d > 0, self.focal * self.baseline / d, 0.0)

    # --- crop / resize -------------------------------------------------------------------------
    def crop(self, x0: int, y0: int, width: int, height: int, copy: bool = True) -> "LightField":
        """Crop every view to [y0, y0+height) × [x0, x0+width); K's principal point moves with it.

        `copy=False` returns views into this light field's arrays (no copy of the S×T views): for a
        reader that never writes them."""
        if width <= 0 or height <= 0 or x0 < 0 or y0 < 0 or x0 + width > self.W or y0 + height > self.H:
            raise LiftDataError(
                f"crop ({x0}, {y0}, {width}, {height}) does not fit in {self.W}x{self.H} views"
            )
        K = self.K.copy()
        K[0, 2] -= x0
        K[1, 2] -= y0
        sl = (slice(y0, y0 + height), slice(x0, x0 + width))

        def cut(a, index):
            return None if a is None else (a[index].copy() if copy else a[index])

        return replace(
            self,
            images=cut(self.images, (slice(None), slice(None)) + sl),
            K=K,
            masks=cut(self.masks, (slice(None), slice(None)) + sl),
            depth=cut(self.depth, sl),
            meta={**self.meta, "crop": (x0, y0, width, height)},
        )

    def resize(self, width: int, height: int) -> "LightField":
        """Resample every view to width × height (area for shrinking, linear for growing).

        K is rescaled for OpenCV pixel centres: x' = (x + 0.5)·sx − 0.5.
        Masks use nearest neighbour; depth uses nearest neighbour (no mixing of edges).
        """
        import cv2

        if width <= 0 or height <= 0:
            raise LiftDataError(f"resize target must be positive, got {width}x{height}")
        sx, sy = width / self.W, height / self.H
        interp = cv2.INTER_AREA if (sx < 1 and sy < 1) else cv2.INTER_LINEAR
        flat = self.flat_images()
        out = np.stack([cv2.resize(v, (width, height), interpolation=interp) for v in flat])
        K = self.K.copy()
        K[0, 0] *= sx
        K[1, 1] *= sy
        K[0, 1] *= sx
        K[0, 2] = (K[0, 2] + 0.5) * sx - 0.5
        K[1, 2] = (K[1, 2] + 0.5) * sy - 0.5
        masks = None
        if self.masks is not None:
            m = self.masks.reshape(self.n_views, self.H, self.W).astype(np.uint8)
            masks = np.stack([cv2.resize(v, (width, height), interpolation=cv2.INTER_NEAREST) for v in m])
            masks = masks.reshape(self.S, self.T, height, width).astype(bool)
        depth = None
        if self.depth is not None:
            depth = cv2.resize(self.depth, (width, height), interpolation=cv2.INTER_NEAREST)
        return replace(
            self,
            images=np.clip(out, 0, 1).reshape(self.S, self.T, height, width, 3),
            K=K,
            masks=masks,
            depth=depth,
            meta={**self.meta, "resized": (width, height)},
        )
