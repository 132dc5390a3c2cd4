"""Views of a reconstructed object from outside the rig: cameras orbiting the object, and the
ground-truth mesh ray-cast into the same cameras (the paper's reference-model figure puts the two side
by side). Not used by the tracker."""

from __future__ import annotations

import numpy as np

from ..errors import LiftDataError
from ..geometry import check_rigid, rotvec_to_matrix, unproject


def orbit_poses(centre, angles_deg, axis=(0.0, 1.0, 0.0)) -> np.ndarray:
    """Camera-to-centre poses of the centre camera swung about `centre` by each angle.

    Camera k is the centre camera (origin, identity orientation) rotated by angles_deg[k] about the
    line through `centre` along `axis` (both in the centre-camera frame), so it keeps looking at the
    object from the same distance. Angle 0 is the centre camera itself.

    Args:
        centre: (3,) metres, centre-camera frame (e.g. the object centre).
        angles_deg: (C,) degrees; positive turns the camera about `axis` by the right-hand rule.
        axis: (3,) rotation axis direction (normalised here), centre-camera frame.

    Returns:
        (C, 4, 4) float64 camera-to-centre poses.
    """
    c = np.asarray(centre, dtype=np.float64).reshape(-1)
    a = np.asarray(axis, dtype=np.float64).reshape(-1)
    angles = np.atleast_1d(np.asarray(angles_deg, dtype=np.float64))
    if c.shape != (3,) or a.shape != (3,) or not np.all(np.isfinite(c)) or not np.linalg.norm(a) > 0:
        raise LiftDataError(f"orbit_poses needs a finite (3,) centre and a non-zero (3,) axis, got {c} and {a}")
    a = a / np.linalg.norm(a)
    out = np.tile(np.eye(4), (len(angles), 1, 1))
    for k, ang in enumerate(angles):
        R = rotvec_to_matrix(a * np.deg2rad(ang))
        out[k, :3, :3] = R
        out[k, :3, 3] = c - R @ c  # x ↦ R(x − c) + c
    return out


def render_mesh(vertices: np.ndarray, triangles: np.ndarray, K: np.ndarray, width: int, height: int,
                cam_to_centre: np.ndarray, vertex_colors: np.ndarray | None = None,
                obj_to_cam: np.ndarray | None = None) -> dict:
    """Ray-cast a triangle mesh into pinhole cameras (Open3D), with head-light Lambert shading.

    Args:
        vertices: (V, 3) metres, object frame (or the centre-camera frame when obj_to_cam is None).
        triangles: (F, 3) int vertex indices.
        K: (3, 3) pinhole matrix, OpenCV pixel centres (docs/conventions.md).
        width, height: image size, pixels.
        cam_to_centre: (C, 4, 4) or (4, 4) camera-to-centre poses.
        vertex_colors: optional (V, 3) colours in [0, 1], interpolated barycentrically; grey if None.
        obj_to_cam: optional (4, 4) object-to-centre-camera pose applied to the vertices.

    Returns:
        dict with "rgb" (C, H, W, 3) float32 in [0, 1] (black background), "depth" (C, H, W) float32
        metres along the optical axis (0 where the ray misses), "mask" (C, H, W) bool.
    """
    import open3d as o3d

    V = np.asarray(vertices, dtype=np.float64)
    F = np.asarray(triangles)
    if V.ndim != 2 or V.shape[1] != 3 or F.ndim != 2 or F.shape[1] != 3 or len(F) == 0:
        raise LiftDataError(f"render_mesh needs (V, 3) vertices and (F, 3) triangles, got {V.shape} and {F.shape}")
    if vertex_colors is not None and np.asarray(vertex_colors).shape != V.shape:
        raise LiftDataError(f"vertex_colors must be {V.shape}, got {np.asarray(vertex_colors).shape}")
    if obj_to_cam is not None:
        T = check_rigid(obj_to_cam, "obj_to_cam")
        V = V @ T[:3, :3].T + T[:3, 3]
    poses = np.asarray(cam_to_centre, dtype=np.float64)
    poses = poses[None] if poses.ndim == 2 else poses
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(V.astype(np.float32)), o3d.core.Tensor(F.astype(np.uint32)))
    K = np.asarray(K, dtype=np.float64)
    u, v = np.meshgrid(np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64))
    d_cam = unproject(np.stack([u, v], -1), 1.0, K)  # z = 1
    colors = None if vertex_colors is None else np.asarray(vertex_colors, dtype=np.float64)
    rgb = np.zeros((len(poses), height, width, 3), np.float32)
    depth = np.zeros((len(poses), height, width), np.float32)
    poses = check_rigid(poses, "cam_to_centre")
    for k, P in enumerate(poses):
        dirs = d_cam @ P[:3, :3].T
        rays = np.concatenate([np.broadcast_to(P[:3, 3], dirs.shape), dirs], -1).astype(np.float32)
        hit = scene.cast_rays(o3d.core.Tensor(rays.reshape(-1, 6)))
        t = hit["t_hit"].numpy().reshape(height, width)
        ok = np.isfinite(t)
        tri = hit["primitive_ids"].numpy().reshape(height, width)
        n = hit["primitive_normals"].numpy().reshape(height, width, 3)
        view = dirs / np.linalg.norm(dirs, axis=-1, keepdims=True)
        shade = np.abs(np.sum(n * view, -1))  # light at the camera
        if colors is None:
            albedo = np.full((height, width, 3), 0.8)
        else:
            uv = hit["primitive_uvs"].numpy().reshape(height, width, 2)
            idx = F[np.where(ok, tri, 0)]  # (H, W, 3) vertex ids
            w = np.stack([1.0 - uv[..., 0] - uv[..., 1], uv[..., 0], uv[..., 1]], -1)
            albedo = np.einsum("hwk,hwkc->hwc", w, colors[idx])
        rgb[k] = np.where(ok[..., None], np.clip(albedo * (0.25 + 0.75 * shade[..., None]), 0, 1), 0)
        depth[k] = np.where(ok, t, 0.0)  # z = 1 directions: t is the depth along the optical axis
    return {"rgb": rgb, "depth": depth, "mask": depth > 0}
