"""Soft shadows and ambient occlusion, and the per-frame cache that shares them between subviews.

Light visibility and ambient occlusion depend only on the surface point, not on the viewpoint: they
are computed for the centre view's surface points (on a grid a little wider than the view) and
looked up by the other subviews (`LightCache`); points the centre view does not see are cast.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import kernels
from .scene import EPS_OFFSET, Hits, SceneGeometry


def light_occlusion(geom: SceneGeometry, h: Hits, n_samples: int, angles: np.ndarray,
                    object_only: bool = False) -> np.ndarray:
    """(n, L, k) bool: which of the k shadow rays from each hit to each area light are blocked.

    Each point uses the same stratified disk samples, rotated about its line of sight to the light by
    its own angle (angles (n, L)), so the penumbra shows neither banding nor a repeated pattern.
    With object_only, only the tracked object is tested (same rays).
    """
    n = len(h.t)
    L = len(geom.lights)
    occ = np.zeros((n, L, max(n_samples, 0)), bool)
    if n == 0 or n_samples <= 0:
        return occ
    base_to_cam = np.linalg.inv(geom.cam_to_base)
    O32 = np.ascontiguousarray(h.P + h.Ng * EPS_OFFSET, dtype=np.float32)
    D = np.empty((n_samples, n, 3), np.float32)
    for li, light in enumerate(geom.lights):
        pts = light.samples(n_samples) @ base_to_cam[:3, :3].T + base_to_cam[:3, 3]  # (k, 3) cam frame
        c = geom.light_pos[li]
        axis = c - h.P
        axis /= np.linalg.norm(axis, axis=1, keepdims=True)
        kernels.disk_sample_rays(np.ascontiguousarray(pts - c), np.ascontiguousarray(axis, dtype=np.float32),
                                 np.ascontiguousarray(angles[:, li], dtype=np.float32), c, O32, D)
        o = geom.occluded(np.broadcast_to(O32, D.shape).reshape(-1, 3), D.reshape(-1, 3), object_only=object_only)
        occ[:, li, :] = o.reshape(n_samples, n).T
    return occ


def ao_occlusion(geom: SceneGeometry, h: Hits, n_samples: int, radius: float, rot: np.ndarray,
                 object_only: bool = False) -> np.ndarray:
    """(n, k) bool: which cosine-distributed rays of length `radius` (rotated by rot (n,)) hit something."""
    n = len(h.t)
    if n == 0 or n_samples <= 0:
        return np.zeros((n, max(n_samples, 0)), bool)
    N = h.Ng.astype(np.float64)
    a = np.cross(N, np.where(np.abs(N[:, 2:3]) < 0.9, [[0.0, 0.0, 1.0]], [[1.0, 0.0, 0.0]]))
    a /= np.linalg.norm(a, axis=1, keepdims=True)
    b = np.cross(N, a)
    O = h.P + N * EPS_OFFSET
    k = np.arange(n_samples)
    u = (k + 0.5) / n_samples
    r = np.sqrt(u)[:, None]
    phi = rot[None, :] + (k * np.pi * (3 - np.sqrt(5)))[:, None]  # (k, n)
    D = (a[None] * (r * np.cos(phi))[..., None] + b[None] * (r * np.sin(phi))[..., None]
         + N[None] * np.sqrt(1 - u)[:, None, None]) * radius
    occ = geom.occluded(np.broadcast_to(O, D.shape).reshape(-1, 3), D.reshape(-1, 3), tfar=1.0,
                        object_only=object_only)
    return occ.reshape(n_samples, n).T


def light_visibility(geom: SceneGeometry, h: Hits, n_samples: int, rng: np.random.Generator) -> np.ndarray:
    """(n, L) fraction of each area light's disk visible from the hit points (1 where n_samples = 0)."""
    if n_samples <= 0:
        return np.ones((len(h.t), len(geom.lights)), np.float32)
    occ = light_occlusion(geom, h, n_samples, rng.uniform(0, 2 * np.pi, (len(h.t), len(geom.lights))))
    return (1.0 - occ.mean(axis=2)).astype(np.float32)


def ambient_occlusion(geom: SceneGeometry, h: Hits, n_samples: int, radius: float,
                      rng: np.random.Generator) -> np.ndarray:
    """(n,) 1 − fraction of cosine-distributed rays of length `radius` that hit something."""
    if n_samples <= 0:
        return np.ones(len(h.t), np.float32)
    occ = ao_occlusion(geom, h, n_samples, radius, rng.uniform(0, 2 * np.pi, len(h.t)))
    return (1.0 - occ.mean(axis=1)).astype(np.float32)


@dataclass
class LightCache:
    """Visibility and ambient occlusion at the centre view's surface points (see module docstring)."""

    K: np.ndarray
    H: int
    W: int
    P: np.ndarray       # (H*W, 3) centre hit points (nan on a miss)
    geom: np.ndarray    # (H*W,)
    vis: np.ndarray     # (H*W, L)
    ao: np.ndarray      # (H*W,)

    def __post_init__(self):
        self.P32 = np.ascontiguousarray(np.nan_to_num(self.P, nan=1e6), dtype=np.float32)
        self.vis = np.ascontiguousarray(self.vis, dtype=np.float32)
        self.ao = np.ascontiguousarray(self.ao, dtype=np.float32)

    def lookup(self, h: Hits) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(found (n,), vis (n, L), ao (n,)) for hits seen from any view."""
        n = len(h.t)
        found = np.empty(n, bool)
        vis = np.empty((n, self.vis.shape[1]), np.float32)
        ao = np.empty(n, np.float32)
        kernels.cache_lookup(np.ascontiguousarray(h.P, dtype=np.float32), h.geom, h.hit, float(self.K[0, 0]),
                             float(self.K[1, 1]), float(self.K[0, 2]), float(self.K[1, 2]), self.W, self.H,
                             self.P32, self.geom, self.vis, self.ao, found, vis, ao)
        return found, vis, ao


def visibility_and_ao(geom: SceneGeometry, h: Hits, cfg, rng: np.random.Generator,
                      cache: LightCache | None) -> tuple[np.ndarray, np.ndarray]:
    """Per-hit light visibility (n, L) and AO (n,): from the cache where it applies, cast otherwise."""
    n = len(h.t)
    vis = np.ones((n, len(geom.lights)), np.float32)
    ao = np.ones(n, np.float32)
    todo = h.hit.copy()
    if cache is not None:
        found, v, a = cache.lookup(h)
        vis[found], ao[found] = v[found], a[found]
        todo &= ~found
    if np.any(todo):
        # Points the cache does not know (disocclusions, samples at silhouettes) are few and small:
        # half the samples are enough for them.
        k_vis = cfg.shadow_samples if cache is None else max(1, cfg.shadow_samples // 2)
        k_ao = cfg.ao_samples if cache is None else max(1, cfg.ao_samples // 2)
        sub = h.take(todo)
        vis[todo] = light_visibility(geom, sub, k_vis if cfg.shadow_samples else 0, rng)
        ao[todo] = ambient_occlusion(geom, sub, k_ao if cfg.ao_samples else 0, cfg.ao_radius, rng)
    return vis, ao
