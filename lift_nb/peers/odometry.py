"""Dense RGB-D odometry peers on the object only: Open3D (`rgbd-odometry`) and OpenCV 5 (`cv-odometry`).

Camera odometry estimates the rigid motion taking frame-t points onto frame-t+1 points. With the
depth masked to the object (zero elsewhere) and a static camera, that motion is the object's
rel = obj_to_cam[t+1] @ inv(obj_to_cam[t]) (both libraries return it in this direction: Open3D's
`compute_rgbd_odometry` maps source to target, OpenCV's `Odometry.compute` returns Rt with
Rt · src = dst; tests/peers check both on known motions).

* `rgbd-odometry`: Open3D's hybrid (photometric + geometric) term, Steinbrücker/Park style, on a
  3-level pyramid, started from the constant-velocity prediction.
* `cv-odometry`: OpenCV's `cv2.Odometry(ODOMETRY_TYPE_RGB_DEPTH)` (RGB-D ICP). Its Python API takes
  no initial guess, so the frame-t observation is first moved by the prediction (its masked points
  are transformed and re-projected with a z-buffer) and the residual motion is estimated.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..harness.registry import register_method
from .common import Observation, PeerConfig, PeerTracker


@dataclass
class OdometryConfig(PeerConfig):
    """PeerConfig plus the odometry settings.

    Attributes:
        iterations: Open3D's iterations per pyramid level, coarse to fine (OpenCV keeps its default
            4-level schedule; see OpenCvOdometry).
        depth_diff_fraction: largest depth difference of a correspondence, as a fraction of the
            object size.
        max_rotation_deg, max_translation_m: OpenCV's per-frame motion limits (beyond: failure). They
            bound the camera-frame transform, whose translation includes the lever arm of the
            object's rotation about the camera (20° at 0.45 m is 0.16 m), hence the loose default.
    """

    iterations: tuple = (30, 20, 10)
    depth_diff_fraction: float = 0.25
    max_rotation_deg: float = 60.0
    max_translation_m: float = 0.5


def _depth_range(obs_a: Observation, obs_b: Observation, margin: float) -> tuple[float, float]:
    z = np.concatenate([obs_a.points[:, 2], obs_b.points[:, 2]])
    return max(float(z.min()) - margin, 0.05), float(z.max()) + margin


@register_method
class Open3dRgbdOdometry(PeerTracker):
    """Open3D hybrid RGB-D odometry on the object's masked RGB-D frames."""

    name = "rgbd-odometry"
    help = "Open3D RGB-D odometry (hybrid photometric+geometric term), object-masked, multi-scale"
    config_class = OdometryConfig

    @staticmethod
    def _rgbd(obs: Observation):
        import open3d as o3d

        if "rgbd" not in obs.cache:
            colour = np.ascontiguousarray(np.clip(np.rint(obs.rgb * 255), 0, 255).astype(np.uint8))
            obs.cache["rgbd"] = o3d.geometry.RGBDImage.create_from_color_and_depth(
                o3d.geometry.Image(colour), o3d.geometry.Image(np.ascontiguousarray(obs.depth)),
                depth_scale=1.0, depth_trunc=100.0, convert_rgb_to_intensity=True)
        return obs.cache["rgbd"]

    def register(self, prev, curr, init):
        import open3d as o3d

        cfg = self.config
        H, W = prev.depth.shape
        K = prev.K
        intr = o3d.camera.PinholeCameraIntrinsic(W, H, K[0, 0], K[1, 1], K[0, 2], K[1, 2])
        zmin, zmax = _depth_range(prev, curr, self.size)
        opt = o3d.pipelines.odometry.OdometryOption(
            iteration_number_per_pyramid_level=o3d.utility.IntVector([int(i) for i in cfg.iterations]),
            depth_diff_max=cfg.depth_diff_fraction * self.size, depth_min=zmin, depth_max=zmax)
        ok, T, _ = o3d.pipelines.odometry.compute_rgbd_odometry(
            self._rgbd(prev), self._rgbd(curr), intr, np.asarray(init, dtype=np.float64),
            o3d.pipelines.odometry.RGBDOdometryJacobianFromHybridTerm(), opt)
        T = np.asarray(T, dtype=np.float64)
        return T, {"success": bool(ok)}, bool(ok and np.all(np.isfinite(T)))


def warp_observation(obs: Observation, T: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Move an observation's points by T (4, 4) and re-project them: (depth float32, grey uint8,
    mask uint8) of the same size, nearest point winning; one-pixel cracks are filled from neighbours."""
    import cv2

    H, W = obs.depth.shape
    K = obs.K
    P = obs.points @ T[:3, :3].T + T[:3, 3]
    z = P[:, 2]
    ok = z > 1e-3
    x = np.rint(K[0, 0] * P[ok, 0] / z[ok] + K[0, 2]).astype(np.int64)
    y = np.rint(K[1, 1] * P[ok, 1] / z[ok] + K[1, 2]).astype(np.int64)
    grey_pts = (np.clip(obs.colors[ok] @ np.array([0.299, 0.587, 0.114]), 0, 1) * 255).astype(np.uint8)
    zz = z[ok]
    inside = (x >= 0) & (x < W) & (y >= 0) & (y < H)
    x, y, zz, grey_pts = x[inside], y[inside], zz[inside], grey_pts[inside]
    order = np.argsort(-zz)  # far first, so the nearest point is written last and wins
    depth = np.zeros((H, W), np.float32)
    grey = np.zeros((H, W), np.uint8)
    depth[y[order], x[order]] = zz[order]
    grey[y[order], x[order]] = grey_pts[order]
    hole = depth == 0
    n_valid = cv2.filter2D((~hole).astype(np.float32), -1, np.ones((3, 3), np.float32),
                           borderType=cv2.BORDER_CONSTANT)
    fill = hole & (n_valid >= 3)  # cracks between re-projected points, not the background
    if np.any(fill):
        # Take the nearest valid neighbour: a max-filter of inverse depth.
        d_near = cv2.dilate(np.where(hole, 0, 1.0 / np.maximum(depth, 1e-6)).astype(np.float32), np.ones((3, 3), np.uint8))
        g_near = cv2.dilate(grey, np.ones((3, 3), np.uint8))
        depth[fill] = 1.0 / d_near[fill]
        grey[fill] = g_near[fill]
    mask = (depth > 0).astype(np.uint8) * 255
    return depth, grey, mask


@register_method
class OpenCvOdometry(PeerTracker):
    """OpenCV 5 `cv2.Odometry` (RGB-D type) on the object's masked frames."""

    name = "cv-odometry"
    help = "OpenCV 5 cv2.Odometry (RGB_DEPTH), object-masked, prediction applied by re-projection"
    config_class = OdometryConfig

    def _odometry(self, zmin: float, zmax: float):
        import cv2

        cfg = self.config
        s = cv2.OdometrySettings()
        s.setCameraMatrix(self.prev.K.astype(np.float32))
        # The pyramid keeps OpenCV's default (4 levels, 7/7/7/10 iterations): from Python,
        # setIterCounts can only set a single level (it reads a vector of Mats, one per level).
        s.setMinDepth(zmin)
        s.setMaxDepth(zmax)
        s.setMaxDepthDiff(cfg.depth_diff_fraction * self.size)
        s.setMaxPointsPart(1.0)  # the object is small: use all of its pixels
        s.setMaxRotation(cfg.max_rotation_deg)
        s.setMaxTranslation(cfg.max_translation_m)
        return cv2.Odometry(cv2.ODOMETRY_TYPE_RGB_DEPTH, s, cv2.ODOMETRY_ALGO_TYPE_COMMON)

    def register(self, prev, curr, init):
        import cv2

        zmin, zmax = _depth_range(prev, curr, self.size)
        odo = self._odometry(zmin, zmax)
        d0, g0, m0 = warp_observation(prev, init)
        grey1 = (np.clip(curr.rgb @ np.array([0.299, 0.587, 0.114], np.float32), 0, 1) * 255).astype(np.uint8)
        src = cv2.OdometryFrame(d0, g0, m0)
        dst = cv2.OdometryFrame(np.ascontiguousarray(curr.depth), grey1, curr.mask.astype(np.uint8) * 255)
        odo.prepareFrames(src, dst)
        ok, Rt = odo.compute(src, dst)
        Rt = np.asarray(Rt, dtype=np.float64)
        if not ok or Rt.shape != (4, 4) or not np.all(np.isfinite(Rt)):
            return init, {"success": False}, False
        return Rt @ init, {"success": True}, True
