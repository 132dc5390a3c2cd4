"""Shading of ray hits: area lights with GGX highlights and clear coats, ambient light, reflections.

See materials.py for the reflectance model and kernels.shade_kernel for the per-sample arithmetic.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import kernels
from .environment import Room
from .scene import EPS_OFFSET, Hits, SceneGeometry


def _normalize(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)


def _f32(x) -> np.ndarray:
    return np.ascontiguousarray(x, dtype=np.float32)


@dataclass
class Lighting:
    """What lights a shading pass: point-like lights (centre-camera frame) and the room around.

    Attributes:
        pos: (L, 3) light centres, metres; rgb: (L, 3) radiant intensity; radius: (L,) disk radii.
        room: the environment (RGB for the subviews, a grey copy for the infrared sensor).
        albedo: optional f(albedo (n, 3), part (n,)) -> (n, 3) applied to every looked-up albedo
            (the infrared pass turns colours into near-infrared reflectance).
        secondary_weight: optional f(points (m, 3)) -> (m, L) weights of the lights at the hits of
            reflected rays (the dot pattern of the projector); 1 when absent.
    """

    pos: np.ndarray
    rgb: np.ndarray
    radius: np.ndarray
    room: Room
    albedo: object = None
    secondary_weight: object = None

    @staticmethod
    def of(geom: "SceneGeometry") -> "Lighting":
        return Lighting(geom.light_pos, geom.light_rgb, geom.light_radius, geom.room)


def _albedo(geom: SceneGeometry, h: Hits, footprint: np.ndarray, lighting: Lighting) -> np.ndarray:
    alb = geom.albedo(h, footprint)
    if lighting.albedo is not None:
        alb = lighting.albedo(alb, h.part)
    return alb


def _simple_radiance(geom: SceneGeometry, h: Hits, O: np.ndarray, D: np.ndarray, footprint: np.ndarray,
                     lighting: Lighting) -> np.ndarray:
    """Cheap radiance for reflected rays: Lambert under the (unshadowed) lights + ambient; room on a miss."""
    alb = _albedo(geom, h, footprint, lighting)
    alb *= np.where(h.hit, 1 - geom.mat_metal[np.maximum(h.part, 0)], 0)[:, None]
    P = np.where(h.hit[:, None], h.P, np.broadcast_to(O, h.P.shape))
    if lighting.secondary_weight is not None:
        light_w = lighting.secondary_weight(P)
    else:
        light_w = np.ones((len(h.t), len(lighting.pos)), np.float32)
    lv, rl, irr, lo, hi, c = lighting.room.kernel_args()
    R = geom.cam_to_base
    return kernels.simple_kernel(_f32(P), _f32(h.Ns), _f32(alb), h.hit, _f32(D), _f32(lighting.pos),
                                 _f32(lighting.rgb), _f32(light_w), R[:3, :3].copy(), R[:3, 3].copy(),
                                 lv, rl, irr, lo, hi, c, 1.0)


def shade(geom: SceneGeometry, h: Hits, O: np.ndarray, D: np.ndarray, footprint: np.ndarray,
          vis: np.ndarray, ao: np.ndarray, reflections: bool = True, lighting: Lighting | None = None) -> np.ndarray:
    """(n, 3) linear radiance towards the ray origins.

    Model (per hit; kernels.shade_kernel): for each light, irradiance × visibility ×
    [(Lambert + GGX(α widened by the light's angular radius)·Smith·Schlick)·(1 − F_coat) + coat lobe],
    + Lambert × ambient room light × AO, + reflection × split-sum BRDF (the coat's share separately).
    Reflections of mirror-like materials are ray traced once (sharp), others use the prefiltered room.

    Args:
        h: hits of rays O + t·D; O (n, 3) or (3,), D (n, 3) (any length).
        footprint: (n,) pixel footprint at the hit, metres (texture filtering).
        vis: (n, L) light visibility; ao: (n,) ambient occlusion.
        lighting: default: the scene's area lights and room.
    """
    lighting = Lighting.of(geom) if lighting is None else lighting
    n = len(h.t)
    out = np.zeros((n, 3), np.float32)
    miss = ~h.hit
    Dn = _normalize(np.asarray(D, dtype=np.float64))
    if np.any(miss):
        Ob = np.broadcast_to(O, D.shape)[miss]
        out[miss] = lighting.room.radiance(geom.to_base_point(Ob), geom.to_base_dir(Dn[miss]))
    if not np.any(h.hit):
        return out
    sel = h.hit
    s = h.take(sel)
    p = s.part
    alb = _albedo(geom, s, footprint[sel], lighting)
    V = -Dn[sel]
    m = len(p)
    refl = np.zeros((m, 3), np.float32)
    ok_base = np.zeros(m, bool)
    ok_cc = np.zeros(m, bool)
    mirror = geom.mat_mirror[p] & reflections
    if np.any(mirror):
        N = s.Ns[mirror]
        Vm = V[mirror]
        R = 2 * np.sum(N * Vm, axis=1, keepdims=True) * N - Vm
        Om = s.P[mirror] + s.Ng[mirror] * EPS_OFFSET
        hr = geom.cast(Om, R)
        refl[mirror] = _simple_radiance(geom, hr, Om, R, footprint[sel][mirror] * 2, lighting)
        ok_base[mirror] = geom.mat_rough[p[mirror]] < 0.25
        ok_cc[mirror] = geom.mat_cc_rough[p[mirror]] < 0.25
    lv, rl, irr, lo, hi, c = lighting.room.kernel_args()
    T = geom.cam_to_base
    out[sel] = kernels.shade_kernel(
        _f32(s.P), _f32(s.Ns), _f32(V), _f32(alb), geom.mat_rough[p], geom.mat_metal[p], geom.mat_spec[p],
        geom.mat_cc[p], geom.mat_cc_rough[p], _f32(vis[sel]), _f32(ao[sel]), _f32(lighting.pos),
        _f32(lighting.rgb), _f32(lighting.radius), T[:3, :3].copy(), T[:3, 3].copy(),
        lv, rl, irr, lo, hi, c, refl, ok_base, ok_cc, 1.0)
    return out
