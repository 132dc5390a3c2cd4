"""What every peer tracker shares: the masked RGB-D observation and the frame-to-frame loop.

The camera is static, so the object's motion between frames t and t+1 is the rigid transform that
moves its frame-t points onto its frame-t+1 points in the camera frame:
rel = obj_to_cam[t+1] @ inv(obj_to_cam[t]), chained as obj_to_cam[t+1] = rel @ obj_to_cam[t]
(docs/conventions.md). Each peer estimates rel from the centre view's masked depth (and colour),
starting from a constant-velocity prediction (the previous frame's rel). Thresholds (voxel sizes,
correspondence distances, depth bands) are set from the object's size, measured on frame 0.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..config import ConfigNode
from ..errors import LiftDataError
from ..flags import FALLBACK_TO_PREDICTION, REGISTRATION_ERROR, TOO_FEW_POINTS
from ..geometry import bounding_box_diagonal, rotation_angle_deg, unproject
from ..harness.base import Frame, Method


@dataclass
class PeerConfig(ConfigNode):
    """Settings shared by the peers.

    Attributes:
        constant_velocity: start each registration from the previous frame's motion (else identity).
        erode_px: shrink the mask by this many pixels before use (mixed depth at silhouettes);
            None: 1 px per 160 px of image width.
        depth_band: keep points within this distance (metres) of the median object depth; 0: 0.75 x
            the object's size (at least 5 cm).
        outlier_neighbours, outlier_std: statistical outlier removal (Open3D) on the masked cloud.
        min_points: fewer valid object points than this and the frame is not registered (the
            prediction is used and the frame flagged).
        max_jump_deg, max_jump_m: a result this far from the prediction (rotation; displacement of
            the object's centre) is rejected as a failure.
    """

    constant_velocity: bool = True
    erode_px: int | None = None
    depth_band: float = 0.0
    outlier_neighbours: int = 20
    outlier_std: float = 2.0
    min_points: int = 60
    max_jump_deg: float = 60.0
    max_jump_m: float = 0.1

    def check(self) -> None:
        if self.min_points < 3 or self.outlier_neighbours < 1:
            raise LiftDataError("min_points must be >= 3 and outlier_neighbours >= 1")
        if not (self.max_jump_deg > 0 and self.max_jump_m > 0 and self.outlier_std > 0 and self.depth_band >= 0):
            raise LiftDataError("max_jump_deg, max_jump_m and outlier_std must be > 0 and depth_band >= 0")


@dataclass
class Observation:
    """The object as one RGB-D frame shows it (centre view, camera frame).

    Attributes:
        points: (N, 3) float64 metres; colors: (N, 3) float64 RGB in [0, 1]; pixels: (N, 2) int (x, y).
        depth: (H, W) float32 masked depth (0 off the object); rgb: (H, W, 3) float32; mask: (H, W) bool
            (the pixels kept); K: (3, 3).
        cache: per-peer derived data (downsampled clouds, prepared frames).
    """

    points: np.ndarray
    colors: np.ndarray
    pixels: np.ndarray
    depth: np.ndarray
    rgb: np.ndarray
    mask: np.ndarray
    K: np.ndarray
    cache: dict = field(default_factory=dict)


def object_size(points: np.ndarray) -> float:
    """A robust size of a point set: the diagonal of its 5–95 % percentile box, metres (0.1 for
    fewer than 10 points). Trimmed, unlike the full box of `bounding_box_diagonal(points)` used by
    registration and training, so that a few stray depth points do not inflate it."""
    if len(points) < 10:
        return 0.1
    return bounding_box_diagonal(points, trim_percent=5)


def observe(frame: Frame, cfg: PeerConfig, size: float | None) -> Observation:
    """Masked, filtered point cloud of a frame's object (size: the object's size, None on frame 0)."""
    import cv2

    if frame.depth is None or frame.mask is None:
        raise LiftDataError(f"frame {frame.index}: the peers need the centre view's depth and mask")
    W, H = frame.size
    erode = cfg.erode_px if cfg.erode_px is not None else max(1, int(round(W / 160)))
    mask = frame.mask.astype(np.uint8)
    if erode > 0:
        mask = cv2.erode(mask, np.ones((2 * erode + 1, 2 * erode + 1), np.uint8))
    mask = mask.astype(bool) & (frame.depth > 0)
    z = frame.depth[mask]
    if z.size:
        band = cfg.depth_band or (max(0.05, 0.75 * size) if size else 0.2)
        mask &= np.abs(frame.depth - np.median(z)) < band
    ys, xs = np.nonzero(mask)
    z = frame.depth[ys, xs].astype(np.float64)
    K = frame.K
    pts = unproject(np.stack([xs, ys], 1), z, K)
    cols = frame.rgb[ys, xs].astype(np.float64)
    if len(pts) >= max(cfg.min_points, cfg.outlier_neighbours + 1) and cfg.outlier_neighbours > 0:
        import open3d as o3d

        pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
        _, keep = pcd.remove_statistical_outlier(cfg.outlier_neighbours, cfg.outlier_std)
        keep = np.asarray(keep, dtype=np.int64)
        drop = np.ones(len(pts), bool)
        drop[keep] = False
        mask[ys[drop], xs[drop]] = False
        pts, cols, ys, xs = pts[keep], cols[keep], ys[keep], xs[keep]
    depth = np.where(mask, frame.depth, 0.0).astype(np.float32)
    return Observation(pts, cols, np.stack([xs, ys], 1), depth, frame.rgb, mask, np.asarray(K, dtype=np.float64))


def motion_distance(a: np.ndarray, b: np.ndarray, centre: np.ndarray) -> tuple[float, float]:
    """How far apart two frame-to-frame motions (camera frame) put the object: (degrees between
    their rotations, metres between where they move the object's centre `centre` (3,))."""
    d = a @ np.linalg.inv(b)
    c = np.append(np.asarray(centre, dtype=np.float64), 1.0)
    return float(rotation_angle_deg(d[:3, :3])), float(np.linalg.norm((a @ c - b @ c)[:3]))


class PeerTracker(Method):
    """Frame-to-frame RGB-D tracking with a constant-velocity prediction (subclasses: `register`)."""

    config_class = PeerConfig

    def __init__(self, config=None):
        super().__init__(config)
        self.pose: np.ndarray | None = None
        self.last_rel = np.eye(4)
        self.prev: Observation | None = None
        self.size: float | None = None

    # --- the part each peer implements ---------------------------------------------------------------
    def register(self, prev: Observation, curr: Observation, init: np.ndarray) -> tuple[np.ndarray, dict, bool]:
        """Motion (4, 4) taking prev's points onto curr's (camera frame), info, and whether it worked."""
        raise NotImplementedError

    # --- the loop ----------------------------------------------------------------------------------
    def init(self, frame: Frame, pose0: np.ndarray) -> dict:
        first = observe(frame, self.config, None)
        self.size = object_size(first.points)
        self.prev = observe(frame, self.config, self.size)
        self.pose = np.asarray(pose0, dtype=np.float64)
        self.last_rel = np.eye(4)
        return {"points": len(self.prev.points), "object_size_m": self.size, "state": self.state_dict()}

    def state_dict(self) -> dict:
        return {"object_size_m": self.size}

    def resume(self, frame: Frame, pose: np.ndarray, last_rel: np.ndarray | None, state: dict | None = None) -> None:
        if state and state.get("object_size_m"):
            self.size = float(state["object_size_m"])
        else:
            self.size = object_size(observe(frame, self.config, None).points)
        self.prev = observe(frame, self.config, self.size)
        self.pose = np.asarray(pose, dtype=np.float64)
        self.last_rel = np.eye(4) if last_rel is None else np.asarray(last_rel, dtype=np.float64)

    def step(self, frame: Frame) -> tuple[np.ndarray, dict]:
        if self.prev is None:
            raise LiftDataError(f"{self.name}: step() before init()")
        cfg = self.config
        curr = observe(frame, cfg, self.size)
        pred = self.last_rel if cfg.constant_velocity else np.eye(4)
        info: dict = {"points": len(curr.points), "flags": []}
        if len(curr.points) < cfg.min_points or len(self.prev.points) < cfg.min_points:
            rel, ok = pred, False
            info["flags"].append(TOO_FEW_POINTS)
        else:
            try:
                rel, reg_info, ok = self.register(self.prev, curr, pred)
            except _library_errors() as exc:  # degenerate input (no correspondences): a lost frame
                rel, reg_info, ok = pred, {"error": str(exc).strip()[:200]}, False
                info["flags"].append(REGISTRATION_ERROR)
            info.update(reg_info)
            if ok:
                dr, dt = motion_distance(rel, pred, self.prev.points.mean(axis=0))
                if dr > cfg.max_jump_deg or dt > cfg.max_jump_m:
                    ok = False
                    info["flags"].append("implausible_jump")
            if not ok:
                info["flags"].append(FALLBACK_TO_PREDICTION)
                rel = pred
        info["registered"] = bool(ok)
        self.pose = rel @ self.pose
        self.last_rel = rel
        if len(curr.points) >= cfg.min_points:  # a frame without the object (occlusion) is no reference
            self.prev = curr
        info["state"] = self.state_dict()
        return self.pose.copy(), info


def _library_errors() -> tuple:
    """The exception types Open3D and OpenCV raise for degenerate registration input."""
    import cv2

    return (RuntimeError, cv2.error)

