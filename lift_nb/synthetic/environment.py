"""Lighting: a procedural room around the set (environment map with parallax-corrected lookups),
a few area lights, and the infrared dot projector of the simulated depth sensor.

Everything here lives in the **base frame** (z up, metres): the room is an axis-aligned box; the
environment map is an equirectangular image of the room seen from its centre, so a reflection ray
from a surface point is intersected with the room box and looked up in the direction of the hit
from the room centre. That gives reflections with parallax: nearby walls shift between the 81
subviews and between the two infrared cameras, as real reflections do.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .textures import fractal_noise


@dataclass(frozen=True)
class AreaLight:
    """A disk light facing `target`, radius metres; `power` scales its radiant intensity."""

    position: tuple
    radius: float
    colour: tuple
    power: float
    target: tuple = (0.0, 0.0, 0.05)

    def samples(self, n: int) -> np.ndarray:
        """(n, 3) points on the disk (Vogel spiral, stratified and deterministic)."""
        p = np.asarray(self.position, dtype=np.float64)
        axis = np.asarray(self.target, dtype=np.float64) - p
        axis /= np.linalg.norm(axis)
        a = np.cross(axis, [0.0, 0.0, 1.0] if abs(axis[2]) < 0.9 else [1.0, 0.0, 0.0])
        a /= np.linalg.norm(a)
        b = np.cross(axis, a)
        k = np.arange(n) + 0.5
        r = self.radius * np.sqrt(k / n)
        phi = k * np.pi * (3 - np.sqrt(5))
        return p + r[:, None] * (np.cos(phi)[:, None] * a + np.sin(phi)[:, None] * b)


DEFAULT_LIGHTS = (
    AreaLight((-0.40, -0.42, 0.78), 0.12, (1.00, 0.95, 0.87), 2.4),   # key: front left, high
    AreaLight((0.55, -0.30, 0.50), 0.20, (0.85, 0.90, 1.00), 0.9),    # fill: front right
    AreaLight((0.15, 0.20, 0.95), 0.10, (1.00, 1.00, 1.00), 0.9),     # top / rim
)


@dataclass
class Room:
    """The room around the set, as an environment map with parallax-corrected lookups.

    Attributes:
        lo, hi: (3,) corners of the room box, base frame, metres.
        levels: prefiltered equirectangular maps (rows = polar angle from +z, cols = azimuth from +x),
            one per roughness in `roughness_levels`, linear RGB radiance.
        irradiance: cosine-blurred map for diffuse ambient light (indexed by the normal).
    """

    lo: np.ndarray = field(default_factory=lambda: np.array([-1.6, -2.0, -0.75]))
    hi: np.ndarray = field(default_factory=lambda: np.array([1.6, 1.4, 1.7]))
    size: tuple = (512, 256)
    seed: int = 0
    roughness_levels: tuple = (0.0, 0.1, 0.2, 0.3, 0.45, 0.6, 0.8, 1.0)
    levels: list = field(default_factory=list, repr=False)
    irradiance: np.ndarray | None = field(default=None, repr=False)

    def __post_init__(self):
        self.lo = np.asarray(self.lo, dtype=np.float64)
        self.hi = np.asarray(self.hi, dtype=np.float64)
        self.centre = 0.5 * (self.lo + self.hi)
        base = self._paint()
        self.levels = [self._blur(base, self._sigma(r)) for r in self.roughness_levels]
        self.irradiance = self._blur(base, 0.9)
        self._pack()

    def _pack(self):
        # Packed float32 copies for the numba kernels (one dtype signature, no recompiles). Blurred
        # levels are stored smaller: at most ~1.5 texels per blur sigma, at least 32 x 16.
        import cv2

        W, H = self.size
        small = []
        for r, lv in zip(self.roughness_levels, self.levels):
            sigma_px = self._sigma(r) * W / (2 * np.pi)
            w = W
            while w > 32 and sigma_px * (w / W) > 3.0:
                w //= 2
            small.append(lv if w == W else cv2.resize(lv, (w, w * H // W), interpolation=cv2.INTER_AREA))
        flat = np.ascontiguousarray(np.concatenate([s.reshape(-1, 3) for s in small]), dtype=np.float32)
        offs = np.cumsum([0] + [s.shape[0] * s.shape[1] for s in small[:-1]]).astype(np.int64)
        self._levels_arr = (flat, offs, np.array([s.shape[0] for s in small], np.int64),
                            np.array([s.shape[1] for s in small], np.int64))
        self._rlev = np.asarray(self.roughness_levels, dtype=np.float32)
        self._irr = np.ascontiguousarray(self.irradiance, dtype=np.float32)
        self._box = (self.lo.astype(np.float64), self.hi.astype(np.float64), self.centre.astype(np.float64))

    def grey(self, gain: float) -> "Room":
        """A copy whose maps are luminance × gain (the room as an infrared camera sees it)."""
        import copy

        w = np.array([0.2126, 0.7152, 0.0722], np.float32)
        g = copy.copy(self)
        g.levels = [np.repeat((lv @ w)[..., None] * gain, 3, axis=2) for lv in self.levels]
        g.irradiance = np.repeat((self.irradiance @ w)[..., None] * gain, 3, axis=2)
        g._pack()
        return g

    def kernel_args(self) -> tuple:
        """(levels, roughness levels, irradiance, lo, hi, centre) as the kernels take them."""
        return (self._levels_arr, self._rlev, self._irr) + self._box

    # --- construction ---------------------------------------------------------------------------
    @staticmethod
    def _sigma(roughness: float) -> float:
        """Angular blur (radians) standing in for the GGX lobe of the reflected ray (≈ 1.2·α)."""
        return 1.2 * roughness * roughness

    def _directions(self, W: int, H: int) -> np.ndarray:
        theta = (np.arange(H) + 0.5) / H * np.pi
        phi = (np.arange(W) + 0.5) / W * 2 * np.pi
        th, ph = np.meshgrid(theta, phi, indexing="ij")
        return np.stack([np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)], -1)

    def _exit(self, origin: np.ndarray, d: np.ndarray) -> np.ndarray:
        """Distance along unit directions d (n, 3) from origin (n, 3) (inside the box) to its boundary."""
        with np.errstate(divide="ignore", invalid="ignore"):
            t_hi = (self.hi - origin) / d
            t_lo = (self.lo - origin) / d
        t = np.where(d > 0, t_hi, np.where(d < 0, t_lo, np.inf))
        return np.min(t, axis=-1)

    def _paint(self) -> np.ndarray:
        """The room's radiance seen from its centre: floor, ceiling panels, walls, a window, a door."""
        W, H = self.size
        d = self._directions(W, H).reshape(-1, 3)
        c = np.broadcast_to(self.centre, d.shape)
        Q = c + d * self._exit(c, d)[:, None]
        rng = np.random.default_rng(self.seed)
        noise = fractal_noise(rng, H, W, cells=8, octaves=4).reshape(-1)
        x, y, z = Q[:, 0], Q[:, 1], Q[:, 2]
        eps = 1e-6
        out = np.zeros((len(d), 3), np.float32)
        floor = z <= self.lo[2] + eps
        ceil = z >= self.hi[2] - eps
        walls = ~(floor | ceil)
        # Floor: dark planks.
        plank = (np.floor(x / 0.18) % 2)[floor]
        out[floor] = np.array([0.16, 0.12, 0.09]) * (0.8 + 0.3 * plank[:, None]) * (0.8 + 0.4 * noise[floor, None])
        # Ceiling: white with two bright light panels.
        out[ceil] = np.array([0.55, 0.55, 0.53])
        for (cx, cy, sx, sy) in ((-0.5, -0.6, 0.30, 0.15), (0.6, 0.3, 0.30, 0.15)):
            panel = ceil & (np.abs(x - cx) < sx) & (np.abs(y - cy) < sy)
            out[panel] = np.array([7.0, 6.8, 6.2])
        # Walls: warm paint with a vertical gradient (darker low down), then features.
        grad = np.clip((z - self.lo[2]) / (self.hi[2] - self.lo[2]), 0, 1)
        paint = np.array([0.52, 0.46, 0.38])
        out[walls] = paint * (0.55 + 0.5 * grad[walls, None]) * (0.85 + 0.3 * noise[walls, None])
        behind = walls & (y <= self.lo[1] + eps)          # the wall behind the camera
        window = behind & (x > -1.0) & (x < -0.15) & (z > 0.35) & (z < 1.35)
        frame = behind & (x > -1.05) & (x < -0.10) & (z > 0.30) & (z < 1.40) & ~window
        mullion = window & ((np.abs(x + 0.575) < 0.02) | (np.abs(z - 0.85) < 0.02))
        sky = np.array([2.6, 3.0, 3.6]) * (0.8 + 0.4 * np.clip((z - 0.35), 0, 1))[:, None]
        out[window] = sky[window]
        out[frame | mullion] = np.array([0.85, 0.85, 0.82])
        door = behind & (x > 0.45) & (x < 1.15) & (z < 1.2)
        out[door] = np.array([0.22, 0.13, 0.07]) * (0.8 + 0.4 * noise[door, None])
        for k, side in enumerate((self.lo[0], self.hi[0])):  # a picture and a lamp on each side wall
            wall = walls & (np.abs(x - side) < eps)
            pic = wall & (np.abs(y + 0.3 - 0.6 * k) < 0.35) & (np.abs(z - 0.9) < 0.25)
            out[pic] = np.array([[0.6, 0.15, 0.1], [0.1, 0.3, 0.55]][k]) * (0.6 + 0.8 * noise[pic, None])
            lamp = wall & ((y - (0.5 - 1.4 * k)) ** 2 + (z - 1.3) ** 2 < 0.12 ** 2)
            out[lamp] = np.array([4.0, 3.4, 2.5])
        far = walls & (y >= self.hi[1] - eps)             # shelves on the far wall
        shelf = far & ((np.floor(x / 0.25) + np.floor(z / 0.3)) % 3 == 0)
        out[shelf] *= np.array([1.4, 0.8, 0.6])
        return out.reshape(H, W, 3).astype(np.float32)

    def _blur(self, img: np.ndarray, sigma_rad: float) -> np.ndarray:
        """Gaussian blur on the sphere, approximated on the equirectangular grid (horizontal wrap)."""
        import cv2

        if sigma_rad <= 1e-4:
            return img.copy()
        H, W = img.shape[:2]
        scale = 1
        while sigma_rad * W / (2 * np.pi) / scale > 12 and W // (scale * 2) >= 32:
            scale *= 2
        small = cv2.resize(img, (W // scale, H // scale), interpolation=cv2.INTER_AREA) if scale > 1 else img
        h, w = small.shape[:2]
        s = sigma_rad * w / (2 * np.pi)
        pad = min(w, int(np.ceil(3 * s)) + 1)
        wrapped = np.concatenate([small[:, -pad:], small, small[:, :pad]], axis=1)
        wrapped = np.concatenate([wrapped[::-1][-pad:], wrapped, wrapped[::-1][:pad]], axis=0) if pad < h else wrapped
        out = cv2.GaussianBlur(wrapped, (0, 0), sigmaX=s, sigmaY=s, borderType=cv2.BORDER_REFLECT)
        out = out[pad:pad + h, pad:pad + w] if pad < h else out[:, pad:pad + w]
        return cv2.resize(out, (W, H), interpolation=cv2.INTER_LINEAR) if scale > 1 else out

    # --- lookups --------------------------------------------------------------------------------
    def radiance(self, P: np.ndarray, d: np.ndarray, roughness: np.ndarray | float = 0.0) -> np.ndarray:
        """(n, 3) radiance arriving at points P (n, 3) from unit directions d (n, 3), base frame,
        blurred for the given roughness (trilinear over the prefiltered levels)."""
        from . import kernels

        d = np.ascontiguousarray(d, dtype=np.float32)
        r = np.ascontiguousarray(np.broadcast_to(np.asarray(roughness, dtype=np.float32), (len(d),)))
        return kernels.room_radiance(self._levels_arr, self._rlev, *self._box,
                                     np.ascontiguousarray(P, dtype=np.float32), d, r)


def dot_pattern(rng: np.random.Generator, width: int, height: int, density: float = 0.09,
                sigma: float = 0.7) -> np.ndarray:
    """(height, width) float32 projector image of random Gaussian dots in [0, 1] (pseudo-random, like a
    diffractive-optics dot projector)."""
    import cv2

    up = 4
    big = np.zeros((height * up, width * up), np.float32)
    n = int(density * width * height)
    xs = rng.integers(0, width * up, n)
    ys = rng.integers(0, height * up, n)
    big[ys, xs] = 1.0
    big = cv2.GaussianBlur(big, (0, 0), sigma * up)
    small = cv2.resize(big, (width, height), interpolation=cv2.INTER_AREA)
    return (small / max(small.max(), 1e-6)).astype(np.float32)
