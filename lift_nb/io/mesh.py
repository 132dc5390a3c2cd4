"""Object meshes (PLY/OBJ) through Open3D, with clear errors."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import LiftDataError


def _read_checked(path: str | Path):
    """(Open3D triangle mesh, (N, 3) float64 vertices) of a mesh file, after the checks every reader shares.
    A file with points but no faces (a point-cloud PLY) gives its points as vertices."""
    import open3d as o3d

    path = Path(path)
    if not path.is_file():
        raise LiftDataError("mesh file is missing", path)
    mesh = o3d.io.read_triangle_mesh(str(path))
    V = np.asarray(mesh.vertices, dtype=np.float64)
    if V.shape[0] == 0:
        V = np.asarray(o3d.io.read_point_cloud(str(path)).points, dtype=np.float64)
    if V.shape[0] == 0:
        raise LiftDataError("mesh has no vertices (empty or unreadable file)", path)
    if not np.all(np.isfinite(V)):
        raise LiftDataError("mesh vertices contain NaN or infinite values", path)
    return mesh, V


def read_mesh_vertices(path: str | Path) -> np.ndarray:
    """(N, 3) float64 vertices of a mesh file (PLY, OBJ, ... anything Open3D reads), metres."""
    return _read_checked(path)[1]


def read_mesh(path: str | Path):
    """(vertices (N, 3), triangles (M, 3) int) of a triangle mesh."""
    mesh, V = _read_checked(path)
    return V, np.asarray(mesh.triangles, dtype=np.int64)


def read_mesh_vertex_colors(path: str | Path) -> np.ndarray | None:
    """(N, 3) float64 vertex colours in [0, 1] of a mesh file, or None when it has none."""
    mesh, _ = _read_checked(path)
    return np.asarray(mesh.vertex_colors, dtype=np.float64) if mesh.has_vertex_colors() else None


def write_mesh_ply(path: str | Path, vertices: np.ndarray, triangles: np.ndarray,
                   colors: np.ndarray | None = None) -> Path:
    """Write a binary PLY triangle mesh (vertices in metres, optional (N, 3) colours in [0, 1])."""
    import open3d as o3d

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    mesh = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(np.asarray(vertices, dtype=np.float64)),
                                     o3d.utility.Vector3iVector(np.asarray(triangles, dtype=np.int32)))
    if colors is not None:
        mesh.vertex_colors = o3d.utility.Vector3dVector(np.clip(np.asarray(colors, dtype=np.float64), 0, 1))
    if not o3d.io.write_triangle_mesh(str(path), mesh, write_ascii=False):
        raise LiftDataError("Open3D could not write the mesh", path)
    return path
