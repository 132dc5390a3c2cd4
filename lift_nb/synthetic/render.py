"""The light field of the set with one object, frame by frame (CPU ray casting, Open3D).

Per view:

1. one ray per pixel through its centre (OpenCV pixel centres);
2. pixels on an edge (a change of surface, part or depth among their neighbours, or a strong
   change of one-sample brightness) are re-cast with `supersample`² stratified rays and averaged;
   the object's anti-aliased coverage is the share of those rays that hit it (mask = coverage ≥ 0.5);
3. shading (shading.py): area lights with GGX highlights and a clear coat × soft shadows, ambient
   room light × ambient occlusion, reflections (ray traced for mirror-like materials). Specular and
   reflection terms depend on the viewpoint, so highlights and reflections move across the subviews;
   shadows and ambient occlusion are shared between the subviews through a cache (lighting.py).

The camera and the set are static, so :class:`LightFieldRenderer` renders the empty set once per
sequence and, per frame, re-renders only the pixels the object can change: where it may be seen
(the hull of its projected vertices, widened), background points whose shadow or ambient-occlusion
rays it blocks (the empty set's rays, re-tested against the object alone), and points it hides from
the centre view (other subviews see them beside it). Background surfaces are not mirror-like, so the
object cannot appear anywhere else; the result is the full render's (tests/synthetic).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..config import ConfigNode
from ..geometry import unproject
from .environment import DEFAULT_LIGHTS, Room
from .lighting import LightCache, ao_occlusion, light_occlusion, visibility_and_ao
from .objects import SceneObject, Surface
from .scene import EPS_OFFSET, Hits, SceneGeometry, object_geometry
from .shading import Lighting, _normalize, shade
from .textures import linear_to_srgb

__all__ = ["RenderConfig", "Camera", "ViewState", "LightFieldRender", "LightFieldRenderer", "render_pixels",
           "to_display", "object_geometry", "SceneGeometry", "Hits", "Lighting", "shade", "EPS_OFFSET"]


@dataclass
class RenderConfig(ConfigNode):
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
        d = unproject(np.stack([xs, ys], -1), 1.0, self.K)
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
        # The widest shift of a near point (0.25 m) between the centre and an outer view (in x and
        # in y: the rig's column and row spacings may differ, and so may f_x and f_y).
        reach = np.abs(self.rig_poses[..., :2, 3] - self.rig_poses[sc, tc, :2, 3]).reshape(-1, 2).max(axis=0)
        self.margin = int(np.ceil(max(self.K[0, 0] * reach[0], self.K[1, 1] * reach[1]) / 0.25)) + 2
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
        depth = self._centre_depth(centre_state)
        stats = {"background_s": t_bg, "cache_s": t_cache, "frame_s": time.perf_counter() - t0 - t_bg,
                 "rerendered_fraction": n_px / float(S * T * H * W), "edge_fraction": n_edge / float(S * T * H * W)}
        return LightFieldRender(images, cov >= 0.5, cov, depth, geom, stats)

    def _centre_depth(self, state: ViewState) -> np.ndarray:
        """(H, W) float32 exact depth of the centre view: z of the pixel-centre hit (the centre camera
        is the frame), 0 where nothing is hit."""
        W, H = self.size
        Dz = self.cams[self.S // 2][self.T // 2].dirs()[:, 2]
        return np.where(np.isfinite(state.t), state.t * Dz, 0.0).reshape(H, W).astype(np.float32)

    def render_empty(self, frame: int = 0) -> LightFieldRender:
        """Every subview of the empty set: a frame in which the object is out of sight (hidden); its
        masks are empty and its exact depth is the set's. The camera noise is the frame's own."""
        import time

        t0 = time.perf_counter()
        bg = self.background()
        rng = np.random.default_rng([self.seed, frame])
        W, H = self.size
        images = np.stack([np.stack([to_display(bg[s][t].radiance.reshape(H, W, 3), self.cfg, rng)
                                     for t in range(self.T)]) for s in range(self.S)]).astype(np.float32)
        depth = self._centre_depth(bg[self.S // 2][self.T // 2])
        geom = object_geometry(None, self.set_surfaces, self.cam_to_base, None, self.room, self.cfg.lights)
        coverage = np.zeros((self.S, self.T, H, W), np.float32)
        stats = {"background_s": 0.0, "cache_s": 0.0, "frame_s": time.perf_counter() - t0,
                 "rerendered_fraction": 0.0, "edge_fraction": 0.0, "hidden": True}
        return LightFieldRender(images, coverage > 0, coverage, depth, geom, stats)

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
        stats = {"background_s": 0.0, "cache_s": t_cache, "frame_s": time.perf_counter() - t0,
                 "rerendered_fraction": 1.0, "edge_fraction": n_edge / float(S * T * H * W)}
        return LightFieldRender(images, cov >= 0.5, cov, self._centre_depth(centre_state), geom, stats)
