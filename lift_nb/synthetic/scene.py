"""The frame's geometry for ray casting: the set and the object in the centre camera's frame.

`object_geometry` places the static set (base frame) and the object (at its pose) in the centre
camera frame (docs/conventions.md) in one Open3D `RaycastingScene`, keeping per triangle which part
(material and texture) it belongs to; `SceneGeometry.cast` returns hit points with shading normals
interpolated from the vertex normals.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import kernels
from .environment import DEFAULT_LIGHTS, AreaLight, Room
from .objects import SceneObject, Surface

EPS_OFFSET = 2e-4  # metres: ray origins are pushed off the surface by this much along the normal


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
        T = base_to_cam @ obj_to_base
        geom.object_vertices = obj.mesh.vertices @ T[:3, :3].T + T[:3, 3]
    return geom
