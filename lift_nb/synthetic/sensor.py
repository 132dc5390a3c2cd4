"""An active-stereo RGB-D sensor beside the rig, simulated: what `depth/` holds.

Like an Intel RealSense D4xx, the sensor has two infrared cameras `baseline` apart and a dot
projector between them. Both infrared images are rendered with the same geometry and materials as
the subviews, lit by the projector (a point light whose irradiance is the dot pattern) and by the
room's infrared ambient light. Diffuse surfaces show the dots; glossy and metallic ones reflect them
away, show the projector's specular glint (different in the two cameras), or mirror the surroundings
(which triangulate at the depth of the reflection). Depth comes from OpenCV's semi-global block
matching on the pair, then is re-projected into the centre subview with a z-buffer, so occlusion
shadows, holes and wrong depth follow from the physics rather than from a noise model.

Frames: the left infrared camera is the sensor frame (x right, y down, z forward); its pose in the
centre camera's frame is `SensorConfig.position` with the optical axis aimed at (0, 0, aim_depth).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..config import ConfigNode
from ..geometry import unproject
from .environment import dot_pattern
from .render import Camera
from .scene import EPS_OFFSET, SceneGeometry
from .shading import Lighting, shade


@dataclass
class SensorConfig(ConfigNode):
    """Active-stereo sensor parameters (metres unless stated).

    Attributes:
        baseline: distance between the two infrared cameras.
        position: left infrared camera in the centre camera's frame (beside the rig).
        aim_depth: the sensor is toed in so its axis passes through (0, 0, aim_depth).
        fov_scale: the infrared field of view is this much wider and taller than a subview's.
        focal_scale: infrared focal length relative to the subviews' (coarser pixels, like a real
            sensor's wide-angle infrared cameras).
        projector_at: projector position along the baseline (fraction from the left camera).
        projector_power: radiant intensity of the dot projector (relative units).
        dot_density: dots per projector pixel.
        ambient_ir: gain on the room's luminance as the infrared cameras see it.
        exposure: gain before 8-bit quantisation; noise_std: read noise (display units).
        supersample: rays per pixel side for the infrared images; blur_sigma: lens blur, pixels.
        block_size, uniqueness, speckle_window, speckle_range, disp12_max_diff: StereoSGBM settings.
        min_depth, max_depth: valid range; depth outside becomes 0 (missing).
    """

    SIGNED = ("position",)  # a point in space (every other number is >= 0)
    baseline: float = 0.05
    position: tuple = (0.075, -0.01, 0.0)
    aim_depth: float = 0.5
    fov_scale: float = 1.35
    focal_scale: float = 0.8
    projector_at: float = 0.5
    projector_power: float = 1.2
    dot_density: float = 0.09
    ambient_ir: float = 0.3
    exposure: float = 1.0
    noise_std: float = 0.01
    supersample: int = 1
    blur_sigma: float = 0.6
    block_size: int = 7
    uniqueness: int = 10
    speckle_window: int = 80
    speckle_range: int = 2
    disp12_max_diff: int = 1
    min_depth: float = 0.3
    max_depth: float = 2.0


def _look_at(position: np.ndarray, target: np.ndarray) -> np.ndarray:
    """(4, 4) camera-to-centre pose at `position` with z towards `target` and x close to the centre's x."""
    z = target - position
    z /= np.linalg.norm(z)
    x = np.cross([0.0, 1.0, 0.0], z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, :3] = np.stack([x, y, z], 1)
    T[:3, 3] = position
    return T


class StereoSensor:
    """The simulated sensor for one rig.

    Args:
        K: (3, 3) subview intrinsics; size: (W, H) of a subview.
        cfg: SensorConfig; seed: fixes the dot pattern (a physical property of the projector).
    """

    def __init__(self, K: np.ndarray, size: tuple, cfg: SensorConfig | None = None, seed: int = 0):
        self.cfg = cfg or SensorConfig()
        c = self.cfg
        self.K_rgb = np.asarray(K, dtype=np.float64)
        self.size_rgb = tuple(size)
        W, H = size
        self.size_ir = (int(round(W * c.fov_scale * c.focal_scale)), int(round(H * c.fov_scale * c.focal_scale)))
        f = self.K_rgb[0, 0] * c.focal_scale
        Wi, Hi = self.size_ir
        self.K_ir = np.array([[f, 0, (Wi - 1) / 2], [0, f, (Hi - 1) / 2], [0, 0, 1.0]])
        self.left = _look_at(np.asarray(c.position, dtype=np.float64), np.array([0.0, 0.0, c.aim_depth]))
        shift = np.eye(4)
        shift[0, 3] = c.baseline
        self.right = self.left @ shift
        shift[0, 3] = c.baseline * c.projector_at
        self.projector = self.left @ shift
        rng = np.random.default_rng([seed, 7])
        self.pattern = dot_pattern(rng, Wi, Hi, c.dot_density)
        self._room_ir = None

    # --- infrared rendering -----------------------------------------------------------------------
    def _pattern_at(self, P: np.ndarray) -> np.ndarray:
        """(n,) dot-pattern irradiance factor at centre-camera points P (n, 3) (0 outside the cone)."""
        inv = np.linalg.inv(self.projector)
        X = P @ inv[:3, :3].T + inv[:3, 3]
        z = X[:, 2]
        ok = z > 1e-3
        K = self.K_ir
        Hh, Ww = self.pattern.shape
        with np.errstate(divide="ignore", invalid="ignore"):
            x = np.where(ok, K[0, 0] * X[:, 0] / z + K[0, 2], -10)
            y = np.where(ok, K[1, 1] * X[:, 1] / z + K[1, 2], -10)
        inside = ok & (x >= 0) & (x <= Ww - 1) & (y >= 0) & (y <= Hh - 1)
        x0 = np.clip(np.floor(x).astype(np.int64), 0, Ww - 2)
        y0 = np.clip(np.floor(y).astype(np.int64), 0, Hh - 2)
        fx, fy = np.clip(x - x0, 0, 1), np.clip(y - y0, 0, 1)
        p = self.pattern
        v = (p[y0, x0] * (1 - fx) * (1 - fy) + p[y0, x0 + 1] * fx * (1 - fy)
             + p[y0 + 1, x0] * (1 - fx) * fy + p[y0 + 1, x0 + 1] * fx * fy)
        return np.where(inside, v, 0.0).astype(np.float32)

    def _lighting(self, geom: SceneGeometry) -> Lighting:
        if self._room_ir is None or self._room_ir[0] is not geom.room:
            self._room_ir = (geom.room, geom.room.grey(self.cfg.ambient_ir))
        ir_refl = geom.mat_ir
        lum_w = np.array([0.2126, 0.7152, 0.0722], np.float32)

        def to_ir(alb: np.ndarray, part: np.ndarray) -> np.ndarray:
            # Near-infrared reflectance: higher and flatter than visible luminance (many inks and dyes
            # are nearly transparent in the infrared), scaled per material.
            lum = np.sqrt(np.clip(alb @ lum_w, 0, 1))
            r = (0.3 + 0.6 * lum) * ir_refl[np.maximum(part, 0)]
            return np.repeat(r[:, None], 3, axis=1).astype(np.float32)

        power = self.cfg.projector_power
        return Lighting(pos=self.projector[:3, 3][None].astype(np.float32),
                        rgb=np.full((1, 3), power, np.float32), radius=np.full(1, 0.002, np.float32),
                        room=self._room_ir[1], albedo=to_ir, secondary_weight=lambda P: self._pattern_at(P)[:, None])

    def render_ir(self, geom: SceneGeometry, which: str, rng: np.random.Generator) -> np.ndarray:
        """(H_ir, W_ir) uint8 image of the 'left' or 'right' infrared camera."""
        c = self.cfg
        pose = self.left if which == "left" else self.right
        cam = Camera(self.K_ir, self.size_ir, pose)
        Wi, Hi = self.size_ir
        ss = max(1, c.supersample)
        offs = (np.arange(ss) + 0.5) / ss - 0.5
        ys, xs = np.mgrid[0:Hi, 0:Wi].astype(np.float64)
        oy, ox = np.meshgrid(offs, offs, indexing="ij")
        sx = (xs.reshape(-1, 1) + ox.reshape(1, -1)).reshape(-1)
        sy = (ys.reshape(-1, 1) + oy.reshape(1, -1)).reshape(-1)
        O, D = cam.pixel_rays(sx, sy)
        h = geom.cast(O, D)
        lighting = self._lighting(geom)
        vis = np.zeros((len(h.t), 1), np.float32)
        if np.any(h.hit):
            s = h.take(h.hit)
            Ob = s.P + s.Ng * EPS_OFFSET
            to_proj = self.projector[:3, 3][None] - Ob
            lit = ~geom.occluded(Ob, to_proj)
            vis[h.hit, 0] = self._pattern_at(s.P) * lit
        dist = np.where(h.hit, h.t * np.linalg.norm(D, axis=1), 1.0)
        fp = (dist / self.K_ir[0, 0] / ss).astype(np.float32)
        rad = shade(geom, h, O, D, fp, vis, np.ones(len(h.t), np.float32), True, lighting)
        img = rad[:, 0].reshape(Hi, Wi, ss * ss).mean(axis=2) * c.exposure
        if c.blur_sigma > 0:
            import cv2

            img = cv2.GaussianBlur(img.astype(np.float32), (0, 0), c.blur_sigma)
        img = img + rng.normal(0, c.noise_std, img.shape) + rng.normal(0, 1, img.shape) * 0.01 * np.sqrt(np.clip(img, 0, 1))
        return np.clip(np.rint(img * 255), 0, 255).astype(np.uint8)

    # --- depth ------------------------------------------------------------------------------------
    def disparity(self, left: np.ndarray, right: np.ndarray) -> np.ndarray:
        """(H_ir, W_ir) float32 disparity in pixels from StereoSGBM (≤ 0 where invalid)."""
        import cv2

        c = self.cfg
        f = self.K_ir[0, 0]
        d_max = f * c.baseline / c.min_depth
        num = int(np.ceil(d_max / 16.0)) * 16
        bs = c.block_size
        sgbm = cv2.StereoSGBM_create(minDisparity=0, numDisparities=num, blockSize=bs, P1=8 * bs * bs,
                                     P2=32 * bs * bs, disp12MaxDiff=c.disp12_max_diff, uniquenessRatio=c.uniqueness,
                                     speckleWindowSize=c.speckle_window, speckleRange=c.speckle_range,
                                     mode=cv2.STEREO_SGBM_MODE_SGBM)
        return sgbm.compute(left, right).astype(np.float32) / 16.0

    def depth_in_centre_view(self, disp: np.ndarray) -> np.ndarray:
        """Re-project the left camera's depth into the centre subview: (H, W) float32 metres, 0 = missing.

        Every valid infrared pixel becomes a 3D point that is splatted onto the (up to four) subview
        pixels around its projection, keeping the nearest (z-buffer)."""
        c = self.cfg
        f = self.K_ir[0, 0]
        valid = disp > 0.5
        Z = np.where(valid, f * c.baseline / np.maximum(disp, 1e-6), 0.0)
        valid &= (Z >= c.min_depth) & (Z <= c.max_depth)
        Hi, Wi = disp.shape
        v, u = np.nonzero(valid)
        z = Z[v, u]
        K = self.K_ir
        X = unproject(np.stack([u, v], 1), z, K)
        Xc = X @ self.left[:3, :3].T + self.left[:3, 3]
        W, H = self.size_rgb
        Kr = self.K_rgb
        zc = Xc[:, 2]
        ok = zc > 1e-3
        x = Kr[0, 0] * Xc[ok, 0] / zc[ok] + Kr[0, 2]
        y = Kr[1, 1] * Xc[ok, 1] / zc[ok] + Kr[1, 2]
        zc = zc[ok]
        depth = np.full(H * W, np.inf)
        for xi in (np.floor(x), np.floor(x) + 1):
            for yi in (np.floor(y), np.floor(y) + 1):
                # A point covers the pixels whose centres are within half a pixel of its footprint.
                near = (np.abs(xi - x) < 0.75) & (np.abs(yi - y) < 0.75)
                xi_, yi_ = xi.astype(np.int64), yi.astype(np.int64)
                inside = near & (xi_ >= 0) & (xi_ < W) & (yi_ >= 0) & (yi_ < H)
                np.minimum.at(depth, yi_[inside] * W + xi_[inside], zc[inside])
        depth = np.where(np.isfinite(depth), depth, 0.0).reshape(H, W)
        return depth.astype(np.float32)

    def measure(self, geom: SceneGeometry, rng: np.random.Generator) -> dict:
        """Render both infrared images, match them, and return the centre-view depth.

        Returns:
            dict with 'depth' (H, W) float32 metres (0 = missing), 'left', 'right' uint8 infrared
            images and 'disparity' (H_ir, W_ir) float32.
        """
        left = self.render_ir(geom, "left", rng)
        right = self.render_ir(geom, "right", rng)
        disp = self.disparity(left, right)
        return {"depth": self.depth_in_centre_view(disp), "left": left, "right": right, "disparity": disp}


