"""CPU ray casting and shading of the set for every subview (Open3D `RaycastingScene`).

Per frame the whole set is placed in the centre camera's frame (docs/conventions.md) and ray cast:

1. one ray per pixel through its centre (OpenCV pixel centres);
2. pixels on an edge (a change of surface, part or depth among their neighbours, or a strong
   change of shaded brightness) are re-cast with `supersample`² stratified rays and averaged; the
   object's anti-aliased coverage is the share of those rays that hit it (mask = coverage ≥ 0.5);
3. shading = area lights (GGX specular with the light's size widening the lobe, Lambert diffuse,
   clear coat) × soft shadows, + ambient room light × ambient occlusion, + reflections: ray traced
   for mirror-like materials, the prefiltered room map otherwise. The specular and reflection terms
   depend on the viewpoint, so highlights and reflections move across the 81 subviews.

Soft shadows and ambient occlusion depend only on the surface point, not on the viewpoint: they
are computed once per frame for the centre view's surface points (on a grid a little wider than the
view) and looked up by the other views (a point is re-projected into the centre view and accepted
when the centre view sees the same surface within a few footprints; otherwise its rays are cast).

The camera and the set are static, so :class:`LightFieldRenderer` renders the empty set once per
sequence and, per frame, re-renders only the pixels the object can change: where it may be seen
(its projected bounding box, widened) and background points whose shadows or ambient occlusion it
may change (a conservative cone-versus-bounding-sphere test). Background surfaces are not
mirror-like, so the object cannot appear anywhere else; the result equals a full render.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import kernels
from .environment import DEFAULT_LIGHTS, AreaLight, Room
from .objects import SceneObject, Surface
from .textures import linear_to_srgb

EPS_OFFSET = 2e-4  # metres: ray origins are pushed off the surface by this much along the normal


@dataclass
class RenderConfig:
    """How the RGB subviews are rendered.

    Attributes:
        supersample: rays per side on edge pixels (supersample² rays each).
        shadow_samples: rays per area light for soft shadows.
        ao_samples: rays for ambient occlusion; ao_radius: their length, metres.
        reflections: ray trace reflections of mirror-like materials.
        exposure: linear gain before the sRGB curve.
        noise_std: Gaussian camera noise (display units, before 8-bit quantisation).
        colour_edge: brightness step (display units) that also triggers supersampling.
        lights: the area lights (base frame).
    """

    supersample: int = 3
    shadow_samples: int = 6
    ao_samples: int = 6
    ao_radius: float = 0.04
    reflections: bool = True
    exposure: float = 0.85
    noise_std: float = 0.004
    colour_edge: float = 0.12
    lights: tuple = DEFAULT_LIGHTS


@dataclass
class Hits:
    """Ray-cast results for n rays.

    Attributes:
        t: (n,) ray parameter (inf on a miss); P: (n, 3) hit points, centre-camera frame, metres.
        geom: (n,) geometry index (-1 on a miss); tri: (n,) global triangle index.
        part: (n,) global part index (-1 on a miss).
        Ng, Ns: (n, 3) geometric and shading normals, both facing the ray origin.
    """

    t: np.ndarray
    P: np.ndarray
    geom: np.ndarray
    tri: np.ndarray
    part: np.ndarray
    Ng: np.ndarray
    Ns: np.ndarray

    @property
    def hit(self) -> np.ndarray:
        return self.geom >= 0

    def take(self, sel) -> "Hits":
        return Hits(self.t[sel], self.P[sel], self.geom[sel], self.tri[sel], self.part[sel], self.Ng[sel], self.Ns[sel])


class SceneGeometry:
    """The set and the object placed in the centre camera frame for one frame, ready to ray cast.

    Args:
        surfaces: static set surfaces (base frame) followed by the object surfaces.
        surface_to_cam: one (4, 4) transform per surface (its frame → centre camera).
        cam_to_base: (4, 4) centre camera → base frame (for the room and the lights).
        room, lights: lighting (base frame).
    """

    def __init__(self, surfaces: list[Surface], surface_to_cam: list[np.ndarray], cam_to_base: np.ndarray,
                 room: Room, lights: tuple[AreaLight, ...]):
        import open3d as o3d

        self.o3d = o3d
        self.scene = o3d.t.geometry.RaycastingScene()
        self.cam_to_base = np.asarray(cam_to_base, dtype=np.float64)
        self.room = room
        self.object_scene = None  # the tracked object alone (to find what it shadows)
        V, N, F, tri_part, part_list, local_from_cam, is_obj = [], [], [], [], [], [], []
        voff = 0
        for surf, T in zip(surfaces, surface_to_cam):
            m = surf.mesh.transformed(T)
            verts = o3d.core.Tensor(m.vertices.astype(np.float32))
            tris = o3d.core.Tensor(m.triangles.astype(np.uint32))
            gid = self.scene.add_triangles(verts, tris)
            assert gid == len(F), "Open3D geometry ids are expected to count up from 0"
            if surf.is_object:
                if self.object_scene is None:
                    self.object_scene = o3d.t.geometry.RaycastingScene()
                self.object_scene.add_triangles(verts, tris)
            V.append(m.vertices)
            N.append(m.normals)
            F.append(m.triangles + voff)
            voff += len(m.vertices)
            tri_part.append(m.part + len(part_list))
            cam_to_surface = np.linalg.inv(T)
            for p in surf.parts:
                part_list.append(p)
                local_from_cam.append(p.local_from_surface @ cam_to_surface)
                is_obj.append(surf.is_object)
        self.V = np.concatenate(V)
        self.N = np.concatenate(N)
        self.N32 = np.ascontiguousarray(self.N, dtype=np.float32)
        self.F = np.concatenate(F)
        self.tri_offset = np.cumsum([0] + [len(f) for f in F[:-1]])
        self.tri_part = np.concatenate(tri_part)
        self.parts = part_list
        self.local_from_cam = np.stack(local_from_cam)
        self.part_is_object = np.asarray(is_obj, dtype=bool)
        mats = [p.material for p in part_list]
        self.mat_rough = np.array([m.roughness for m in mats], np.float32)
        self.mat_metal = np.array([m.metallic for m in mats], np.float32)
        self.mat_spec = np.array([m.specular for m in mats], np.float32)
        self.mat_cc = np.array([m.clearcoat for m in mats], np.float32)
        self.mat_cc_rough = np.array([m.clearcoat_roughness for m in mats], np.float32)
        self.mat_ir = np.array([m.ir_reflectance for m in mats], np.float32)
        self.mat_mirror = np.array([m.mirror_like for m in mats], bool)
        base_to_cam = np.linalg.inv(self.cam_to_base)
        self.lights = lights
        self.light_pos = np.array([base_to_cam[:3, :3] @ np.asarray(l.position) + base_to_cam[:3, 3] for l in lights])
        self.light_rgb = np.array([np.asarray(l.colour) * l.power for l in lights], np.float32)
        self.light_radius = np.array([l.radius for l in lights], np.float32)
        self.object_corners: np.ndarray | None = None   # (8, 3) box corners of the object, set by object_geometry
        self.object_sphere: tuple | None = None         # (centre (3,), radius) bounding the object
        self.object_vertices: np.ndarray | None = None  # (n, 3) object mesh vertices, centre-camera frame

    # --- ray casting ----------------------------------------------------------------------------
    def cast(self, O: np.ndarray, D: np.ndarray) -> Hits:
        """Cast rays O + t·D (O (n, 3) or (3,), D (n, 3)); normals are turned to face the origin."""
        o3d = self.o3d
        D = np.asarray(D, dtype=np.float32)
        O = np.broadcast_to(np.asarray(O, dtype=np.float32), D.shape)
        r = self.scene.cast_rays(o3d.core.Tensor(np.ascontiguousarray(np.concatenate([O, D], 1))))
        t = r["t_hit"].numpy().astype(np.float64)
        gid = r["geometry_ids"].numpy().astype(np.int64)
        hit = np.isfinite(t) & (gid != int(o3d.t.geometry.RaycastingScene.INVALID_ID))
        gid = np.where(hit, gid, -1)
        prim = np.where(hit, r["primitive_ids"].numpy().astype(np.int64), 0)
        uv = r["primitive_uvs"].numpy()
        tri = np.where(hit, self.tri_offset[np.maximum(gid, 0)] + prim, 0)
        P = (O + D * np.where(hit, t, 0.0)[:, None]).astype(np.float64)
        Ng = np.ascontiguousarray(r["primitive_normals"].numpy(), dtype=np.float32)
        Ns = np.empty_like(Ng)
        kernels.interpolate_normals(self.N32, self.F, tri, np.ascontiguousarray(uv, dtype=np.float32), hit, Ng,
                                    np.ascontiguousarray(D, dtype=np.float32), Ns)
        part = np.where(hit, self.tri_part[tri], -1)
        return Hits(np.where(hit, t, np.inf), P, gid, tri, part, Ng, Ns)

    def occluded(self, O: np.ndarray, D: np.ndarray, tfar: float = 0.999, object_only: bool = False) -> np.ndarray:
        """(n,) bool: is anything (only the object, with object_only) hit along O + t·D for t in (0, tfar)?"""
        o3d = self.o3d
        scene = self.object_scene if object_only else self.scene
        if scene is None:
            return np.zeros(len(D), bool)
        rays = np.ascontiguousarray(np.concatenate([np.broadcast_to(O, D.shape), D], 1), dtype=np.float32)
        return scene.test_occlusions(o3d.core.Tensor(rays), tnear=0.0, tfar=tfar).numpy().astype(bool)

    # --- surface properties ---------------------------------------------------------------------
    def albedo(self, h: Hits, footprint: np.ndarray) -> np.ndarray:
        """(n, 3) linear albedo of hits (zeros on misses)."""
        out = np.zeros((len(h.t), 3), np.float32)
        order = np.argsort(h.part, kind="stable")
        parts = h.part[order]
        bounds = np.searchsorted(parts, np.arange(len(self.parts) + 1))
        for p in range(len(self.parts)):
            a, b = bounds[p], bounds[p + 1]
            if a == b:
                continue
            idx = order[a:b]
            T = self.local_from_cam[p]
            P = h.P[idx] @ T[:3, :3].T + T[:3, 3]
            N = h.Ns[idx].astype(np.float64) @ T[:3, :3].T
            out[idx] = self.parts[p].texture.albedo(P, N, footprint[idx])
        return out

    def to_base_dir(self, d: np.ndarray) -> np.ndarray:
        return d @ self.cam_to_base[:3, :3].T

    def to_base_point(self, P: np.ndarray) -> np.ndarray:
        return P @ self.cam_to_base[:3, :3].T + self.cam_to_base[:3, 3]

    def is_object(self, h: Hits) -> np.ndarray:
        return np.where(h.part >= 0, self.part_is_object[np.maximum(h.part, 0)], False)


# --- light visibility (soft shadows) and ambient occlusion ------------------------------------------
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


def visibility_and_ao(geom: SceneGeometry, h: Hits, cfg: RenderConfig, rng: np.random.Generator,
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


# --- shading ------------------------------------------------------------------------------------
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


# --- the light field ------------------------------------------------------------------------------
@dataclass
class Camera:
    """A pinhole camera in the centre-camera frame: K (3, 3), size (W, H), pose cam_from_view (4, 4)."""

    K: np.ndarray
    size: tuple
    pose: np.ndarray = field(default_factory=lambda: np.eye(4))
    _dirs: np.ndarray | None = field(default=None, repr=False)

    @property
    def origin(self) -> np.ndarray:
        return self.pose[:3, 3].copy()

    def pixel_rays(self, xs: np.ndarray, ys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Origin (3,) and directions (n, 3) (unit z in the view frame) through pixel coordinates."""
        K = self.K
        d = np.stack([(xs - K[0, 2]) / K[0, 0], (ys - K[1, 2]) / K[1, 1], np.ones_like(xs)], -1)
        return self.origin, d @ self.pose[:3, :3].T

    def dirs(self) -> np.ndarray:
        """(H·W, 3) directions through all pixel centres, row-major (computed once)."""
        if self._dirs is None:
            W, H = self.size
            ys, xs = np.mgrid[0:H, 0:W].astype(np.float64)
            self._dirs = self.pixel_rays(xs.reshape(-1), ys.reshape(-1))[1]
        return self._dirs

    def project(self, P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pixel coordinates (n, 2) and depths (n,) of centre-camera points P (n, 3)."""
        inv = np.linalg.inv(self.pose)
        X = P @ inv[:3, :3].T + inv[:3, 3]
        z = X[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            uv = np.stack([self.K[0, 0] * X[:, 0] / z + self.K[0, 2], self.K[1, 1] * X[:, 1] / z + self.K[1, 2]], 1)
        return uv, z


@dataclass
class ViewState:
    """Per-pixel state of one rendered view (flat, row-major): linear radiance (H·W, 3), object
    coverage, and, of the pixel-centre ray, the radiance, surface part and ray parameter (edges are
    always detected on these one-sample values, so a re-rendered region decides exactly as a full
    render would)."""

    radiance: np.ndarray
    coverage: np.ndarray
    part: np.ndarray
    t: np.ndarray
    radiance_1spp: np.ndarray

    def copy(self) -> "ViewState":
        return ViewState(self.radiance.copy(), self.coverage.copy(), self.part.copy(), self.t.copy(),
                         self.radiance_1spp.copy())


def _edge_pixels(part: np.ndarray, t: np.ndarray, radiance: np.ndarray, H: int, W: int, colour_edge: float) -> np.ndarray:
    """(H, W) bool: pixels whose 3x3 neighbourhood changes part or depth (2 %), or brightness."""
    part = part.reshape(H, W)
    t = np.where(np.isfinite(t), t, 1e3).reshape(H, W)
    lum = linear_to_srgb(radiance @ np.array([0.3, 0.59, 0.11], np.float32)).reshape(H, W)
    edge = np.zeros((H, W), bool)
    pp = np.pad(part, 1, mode="edge")
    tp = np.pad(t, 1, mode="edge")
    lp = np.pad(lum, 1, mode="edge")
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            if dy == 0 and dx == 0:
                continue
            nb = (slice(1 + dy, 1 + dy + H), slice(1 + dx, 1 + dx + W))
            edge |= pp[nb] != part
            edge |= np.abs(tp[nb] - t) > 0.02 * t
            if colour_edge > 0 and abs(dy) + abs(dx) == 1:
                edge |= np.abs(lp[nb] - lum) > colour_edge
    return edge


def _footprint(h: Hits, D: np.ndarray, f: float, ss: int = 1) -> np.ndarray:
    dist = np.where(h.hit, h.t * np.linalg.norm(D, axis=1), 1.0)
    cosv = np.abs(np.sum(h.Ns * _normalize(D), axis=1))
    return (dist / f / np.maximum(cosv, 0.3) / ss).astype(np.float32)


def render_pixels(geom: SceneGeometry, cam: Camera, idx: np.ndarray, cfg: RenderConfig, rng: np.random.Generator,
                  cache: "LightCache | None", base: ViewState | None) -> tuple[ViewState, int]:
    """Re-render the pixels `idx` (flat indices) of a view on top of `base` (None: an empty view).

    Edge pixels inside `idx` are supersampled. Returns the new state and the number of edge pixels.
    """
    W, H = cam.size
    n_pix = W * H
    st = ViewState(np.zeros((n_pix, 3), np.float32), np.zeros(n_pix, np.float32), np.full(n_pix, -1, np.int64),
                   np.full(n_pix, np.inf), np.zeros((n_pix, 3), np.float32)) if base is None else base.copy()
    if len(idx) == 0:
        return st, 0
    O, D = cam.origin, cam.dirs()[idx]
    h = geom.cast(O, D)
    f = float(cam.K[0, 0])
    vis, ao = visibility_and_ao(geom, h, cfg, rng, cache)
    st.radiance[idx] = st.radiance_1spp[idx] = shade(geom, h, O, D, _footprint(h, D, f), vis, ao, cfg.reflections)
    st.coverage[idx] = geom.is_object(h)
    st.part[idx] = h.part
    st.t[idx] = h.t
    ss = cfg.supersample
    if ss <= 1:
        return st, 0
    region = np.zeros(n_pix, bool)
    region[idx] = True
    edge = _edge_pixels(st.part, st.t, st.radiance_1spp, H, W, cfg.colour_edge).reshape(-1) & region
    e = np.nonzero(edge)[0]
    if len(e):
        offs = (np.arange(ss) + 0.5) / ss - 0.5
        oy, ox = np.meshgrid(offs, offs, indexing="ij")
        sx = (e % W)[:, None] + ox.reshape(1, -1)
        sy = (e // W)[:, None] + oy.reshape(1, -1)
        Os, Ds = cam.pixel_rays(sx.reshape(-1).astype(np.float64), sy.reshape(-1).astype(np.float64))
        hs = geom.cast(Os, Ds)
        vs, aos = visibility_and_ao(geom, hs, cfg, rng, cache)
        rs = shade(geom, hs, Os, Ds, _footprint(hs, Ds, f, ss), vs, aos, cfg.reflections)
        st.radiance[e] = rs.reshape(len(e), ss * ss, 3).mean(axis=1)
        st.coverage[e] = geom.is_object(hs).reshape(len(e), ss * ss).mean(axis=1)
    return st, len(e)


def to_display(radiance: np.ndarray, cfg: RenderConfig, rng: np.random.Generator) -> np.ndarray:
    """Linear radiance → display RGB in [0, 1] (exposure, sRGB curve, clipping, camera noise)."""
    img = linear_to_srgb(radiance * cfg.exposure)
    if cfg.noise_std > 0:
        img = img + rng.normal(0, cfg.noise_std, img.shape).astype(np.float32)
    return np.clip(img, 0, 1).astype(np.float32)


@dataclass
class LightFieldRender:
    """A rendered frame: images (S, T, H, W, 3) display RGB, masks (S, T, H, W) bool (coverage ≥ 0.5),
    coverage (S, T, H, W), exact centre depth (H, W) metres (z; 0 = nothing hit), the geometry, stats."""

    images: np.ndarray
    masks: np.ndarray
    coverage: np.ndarray
    depth_gt: np.ndarray
    geometry: SceneGeometry
    stats: dict


def object_geometry(obj: SceneObject | None, set_surfaces: list[Surface], cam_to_base: np.ndarray,
                    obj_to_base: np.ndarray | None, room: Room, lights=DEFAULT_LIGHTS) -> SceneGeometry:
    """The SceneGeometry of one frame: the set (base frame) and the object at obj_to_base (or none)."""
    base_to_cam = np.linalg.inv(cam_to_base)
    surfaces = list(set_surfaces)
    transforms = [base_to_cam] * len(set_surfaces)
    if obj is not None:
        surfaces.append(Surface(obj.mesh, obj.parts, is_object=True))
        transforms.append(base_to_cam @ obj_to_base)
    geom = SceneGeometry(surfaces, transforms, cam_to_base, room, lights)
    if obj is not None:
        lo, hi = obj.mesh.bounds()
        corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
        T = base_to_cam @ obj_to_base
        geom.object_corners = corners @ T[:3, :3].T + T[:3, 3]
        geom.object_vertices = obj.mesh.vertices @ T[:3, :3].T + T[:3, 3]
        geom.object_sphere = (0.5 * (lo + hi) @ T[:3, :3].T + T[:3, 3], 0.5 * float(np.linalg.norm(hi - lo)))
    else:
        geom.object_corners = None
        geom.object_sphere = None
    return geom


def _box_region(cam: Camera, corners: np.ndarray, pad: int) -> np.ndarray:
    """(H·W,) bool: the padded bounding box of the projected corners (everything if any is behind)."""
    W, H = cam.size
    uv, z = cam.project(corners)
    out = np.zeros((H, W), bool)
    if np.any(z <= 1e-3):
        out[:] = True
        return out.reshape(-1)
    x0, y0 = np.floor(uv.min(axis=0)).astype(int) - pad
    x1, y1 = np.ceil(uv.max(axis=0)).astype(int) + pad
    out[max(y0, 0):max(min(y1 + 1, H), 0), max(x0, 0):max(min(x1 + 1, W), 0)] = True
    return out.reshape(-1)


def _hull_region(cam: Camera, vertices: np.ndarray, pad: int) -> np.ndarray:
    """(H·W,) bool: the filled convex hull of the projected vertices (n, 3), widened by `pad` pixels."""
    import cv2

    W, H = cam.size
    uv, z = cam.project(vertices)
    if np.any(z <= 1e-3):
        return np.ones(W * H, bool)
    out = np.zeros((H, W), np.uint8)
    hull = cv2.convexHull(np.round(uv).astype(np.int32))
    cv2.fillConvexPoly(out, hull, 1)
    if pad > 0:
        out = cv2.dilate(out, np.ones((2 * pad + 1, 2 * pad + 1), np.uint8))
    return out.reshape(-1).astype(bool)


def _points_region(cam: Camera, P: np.ndarray, pad: int) -> np.ndarray:
    """(H·W,) bool: pixels within `pad` of the projections of points P (n, 3)."""
    import cv2

    W, H = cam.size
    out = np.zeros((H, W), np.uint8)
    if len(P):
        uv, z = cam.project(P)
        ok = (z > 1e-3) & np.all(np.isfinite(uv), axis=1)
        x = np.rint(uv[ok, 0]).astype(np.int64)
        y = np.rint(uv[ok, 1]).astype(np.int64)
        inside = (x >= 0) & (x < W) & (y >= 0) & (y < H)
        out[y[inside], x[inside]] = 1
        if pad > 0:
            out = cv2.dilate(out, np.ones((2 * pad + 1, 2 * pad + 1), np.uint8))
    return out.reshape(-1).astype(bool)


class LightFieldRenderer:
    """Renders the light field of the set with one object, frame by frame (see the module docstring).

    Args:
        set_surfaces: the static set (base frame); room: its environment.
        cam_to_base: (4, 4) centre camera → base.
        K: (3, 3) intrinsics; size: (W, H); rig_poses: (S, T, 4, 4) camera-to-centre.
        cfg: RenderConfig; seed: for the shadow/AO sample rotations and the camera noise.
    """

    def __init__(self, set_surfaces: list[Surface], room: Room, cam_to_base: np.ndarray, K: np.ndarray, size: tuple,
                 rig_poses: np.ndarray, cfg: RenderConfig | None = None, seed: int = 0):
        self.set_surfaces = set_surfaces
        self.room = room
        self.cam_to_base = np.asarray(cam_to_base, dtype=np.float64)
        self.K = np.asarray(K, dtype=np.float64)
        self.size = tuple(size)
        self.rig_poses = np.asarray(rig_poses, dtype=np.float64)
        self.cfg = cfg or RenderConfig()
        self.seed = seed
        S, T = self.rig_poses.shape[:2]
        self.cams = [[Camera(self.K, self.size, self.rig_poses[s, t]) for t in range(T)] for s in range(S)]
        sc, tc = S // 2, T // 2
        # The widest shift of a near point (0.25 m) between the centre and an outer view.
        reach = np.abs(self.rig_poses[..., :2, 3] - self.rig_poses[sc, tc, :2, 3]).max()
        self.margin = int(np.ceil(self.K[0, 0] * reach / 0.25)) + 2
        W, H = self.size
        Kc = self.K.copy()
        Kc[0, 2] += self.margin
        Kc[1, 2] += self.margin
        self.cache_cam = Camera(Kc, (W + 2 * self.margin, H + 2 * self.margin), self.rig_poses[sc, tc])
        self._background: list | None = None
        self._bg_cache: LightCache | None = None
        n_grid = self.cache_cam.size[0] * self.cache_cam.size[1]
        grid_rng = np.random.default_rng([seed, 3])
        self._grid_angles = grid_rng.uniform(0, 2 * np.pi, (n_grid, len(self.cfg.lights)))
        self._grid_rot = grid_rng.uniform(0, 2 * np.pi, n_grid)
        for srf in set_surfaces:
            for p in srf.parts:
                if p.material.mirror_like and self.cfg.reflections:
                    raise ValueError(f"set part {p.name!r} is mirror-like: the background could not be reused")

    @property
    def S(self) -> int:
        return self.rig_poses.shape[0]

    @property
    def T(self) -> int:
        return self.rig_poses.shape[1]

    def _cache_lighting(self, geom: SceneGeometry, h: Hits, idx: np.ndarray):
        """Shadow and AO rays of cache-grid points idx (rotated by the grid's fixed per-point angles,
        so a point's rays are the same in every frame): (occ (n, L, k), ao_occ (n, k), vis, ao)."""
        cfg = self.cfg
        occ = light_occlusion(geom, h, cfg.shadow_samples, self._grid_angles[idx])
        ao_occ = ao_occlusion(geom, h, cfg.ao_samples, cfg.ao_radius, self._grid_rot[idx])
        vis = (1.0 - occ.mean(axis=2)) if cfg.shadow_samples > 0 else np.ones((len(h.t), len(cfg.lights)))
        ao = (1.0 - ao_occ.mean(axis=1)) if cfg.ao_samples > 0 else np.ones(len(h.t))
        return occ, ao_occ, np.where(h.hit[:, None], vis, 1.0), np.where(h.hit, ao, 1.0)

    def _cache_from_hits(self, h: Hits, vis: np.ndarray, ao: np.ndarray) -> LightCache:
        Wc, Hc = self.cache_cam.size
        P = np.where(h.hit[:, None], h.P, np.nan)
        return LightCache(self.cache_cam.K, Hc, Wc, P, h.geom.copy(), vis, ao)

    def background(self) -> list:
        """Per-view ViewStates of the empty set (rendered once)."""
        if self._background is None:
            rng = np.random.default_rng([self.seed, 1 << 20])
            geom = object_geometry(None, self.set_surfaces, self.cam_to_base, None, self.room, self.cfg.lights)
            h = geom.cast(self.cache_cam.origin, self.cache_cam.dirs())
            cfg = self.cfg
            # Keep which shadow / AO rays are blocked, so that a frame only has to test the same rays
            # against the object.
            self._bg_occ, self._bg_ao_occ, vis, ao = self._cache_lighting(geom, h, np.arange(len(h.t)))
            self._bg_cache = self._cache_from_hits(h, vis, ao)
            self._bg_hits = h
            W, H = self.size
            states = []
            for s in range(self.S):
                row = []
                for t in range(self.T):
                    st, _ = render_pixels(geom, self.cams[s][t], np.arange(W * H), self.cfg, rng, self._bg_cache, None)
                    row.append(st)
                states.append(row)
            self._background = states
        return self._background

    def render(self, obj: SceneObject, obj_to_base: np.ndarray, frame: int = 0, full: bool = False) -> LightFieldRender:
        """Render all subviews of one frame with the object at obj_to_base (4, 4).

        full=True renders every pixel from scratch instead of re-using the empty set (slower; the
        same images up to the random rotation of shadow and AO samples; used to check and time the
        re-use).
        """
        import time

        if full:
            return self._render_full(obj, obj_to_base, frame)
        t0 = time.perf_counter()
        bg = self.background()
        t_bg = time.perf_counter() - t0
        rng = np.random.default_rng([self.seed, frame])
        cfg = self.cfg
        geom = object_geometry(obj, self.set_surfaces, self.cam_to_base, obj_to_base, self.room, cfg.lights)
        # 1. The frame's light cache: re-cast where the object may be seen, recompute shadows/AO where
        #    it may change them; keep the empty set's values elsewhere.
        cc = self.cache_cam
        region = _hull_region(cc, geom.object_vertices, 3)
        ridx = np.nonzero(region)[0]
        hr = geom.cast(cc.origin, cc.dirs()[ridx])
        bgc, bgh = self._bg_cache, self._bg_hits
        P = bgh.P.copy()
        P[ridx] = hr.P
        geom_ids = bgh.geom.copy()
        geom_ids[ridx] = hr.geom
        # Background points: test their stored shadow / AO rays against the object alone.
        cand = np.nonzero(bgh.hit & ~region)[0]
        sub = bgh.take(cand)
        vis = bgc.vis.copy()
        ao = bgc.ao.copy()
        occ_o = light_occlusion(geom, sub, cfg.shadow_samples, self._grid_angles[cand], object_only=True)
        aoo_o = ao_occlusion(geom, sub, cfg.ao_samples, cfg.ao_radius, self._grid_rot[cand], object_only=True)
        if cfg.shadow_samples > 0:
            vis[cand] = 1.0 - (occ_o | self._bg_occ[cand]).mean(axis=2)
        if cfg.ao_samples > 0:
            ao[cand] = 1.0 - (aoo_o | self._bg_ao_occ[cand]).mean(axis=1)
        touched = occ_o.reshape(len(cand), -1).any(axis=1) | aoo_o.any(axis=1)
        aidx = cand[touched]
        # Where the object may be seen: everything recomputed.
        _, _, v, a = self._cache_lighting(geom, hr, ridx)
        vis[ridx], ao[ridx] = v, a
        # Background points the object now hides from the centre view may still be seen by other
        # views, right beside the object: they are re-rendered too.
        hidden = ridx[geom.is_object(hr)]
        todo = np.concatenate([ridx, aidx])
        cache = LightCache(cc.K, cc.size[1], cc.size[0], np.where(np.isfinite(P), P, np.nan), geom_ids, vis, ao)
        changed_P = np.concatenate([P[todo], bgh.P[hidden][bgh.hit[hidden]]])
        t_cache = time.perf_counter() - t0 - t_bg
        # 2. Every view: re-render the object's box and the changed background on top of the empty set.
        S, T = self.S, self.T
        W, H = self.size
        images = np.zeros((S, T, H, W, 3), np.float32)
        cov = np.zeros((S, T, H, W), np.float32)
        n_edge = n_px = 0
        centre_state = None
        for s in range(S):
            for t in range(T):
                cam = self.cams[s][t]
                reg = _hull_region(cam, geom.object_vertices, 3) | _points_region(cam, changed_P, 2)
                idx = np.nonzero(reg)[0]
                st, ne = render_pixels(geom, cam, idx, cfg, rng, cache, bg[s][t])
                images[s, t] = to_display(st.radiance.reshape(H, W, 3), cfg, rng)
                cov[s, t] = st.coverage.reshape(H, W)
                n_edge += ne
                n_px += len(idx)
                if (s, t) == (S // 2, T // 2):
                    centre_state = st
        # Exact depth of the centre view: z of the pixel-centre hit (the centre camera is the frame).
        Dz = self.cams[S // 2][T // 2].dirs()[:, 2]
        depth = np.where(np.isfinite(centre_state.t), centre_state.t * Dz, 0.0).reshape(H, W)
        stats = {"background_s": t_bg, "cache_s": t_cache, "frame_s": time.perf_counter() - t0 - t_bg,
                 "rerendered_fraction": n_px / float(S * T * H * W), "edge_fraction": n_edge / float(S * T * H * W)}
        return LightFieldRender(images, cov >= 0.5, cov, depth.astype(np.float32), geom, stats)

    def _render_full(self, obj: SceneObject, obj_to_base: np.ndarray, frame: int) -> LightFieldRender:
        import time

        t0 = time.perf_counter()
        rng = np.random.default_rng([self.seed, frame])
        cfg = self.cfg
        geom = object_geometry(obj, self.set_surfaces, self.cam_to_base, obj_to_base, self.room, cfg.lights)
        h = geom.cast(self.cache_cam.origin, self.cache_cam.dirs())
        _, _, vis, ao = self._cache_lighting(geom, h, np.arange(len(h.t)))
        cache = self._cache_from_hits(h, vis, ao)
        t_cache = time.perf_counter() - t0
        S, T = self.S, self.T
        W, H = self.size
        images = np.zeros((S, T, H, W, 3), np.float32)
        cov = np.zeros((S, T, H, W), np.float32)
        n_edge = 0
        centre_state = None
        for s in range(S):
            for t in range(T):
                st, ne = render_pixels(geom, self.cams[s][t], np.arange(W * H), cfg, rng, cache, None)
                images[s, t] = to_display(st.radiance.reshape(H, W, 3), cfg, rng)
                cov[s, t] = st.coverage.reshape(H, W)
                n_edge += ne
                if (s, t) == (S // 2, T // 2):
                    centre_state = st
        Dz = self.cams[S // 2][T // 2].dirs()[:, 2]
        depth = np.where(np.isfinite(centre_state.t), centre_state.t * Dz, 0.0).reshape(H, W)
        stats = {"background_s": 0.0, "cache_s": t_cache, "frame_s": time.perf_counter() - t0,
                 "rerendered_fraction": 1.0, "edge_fraction": n_edge / float(S * T * H * W)}
        return LightFieldRender(images, cov >= 0.5, cov, depth.astype(np.float32), geom, stats)
