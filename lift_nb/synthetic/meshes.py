"""Triangle meshes built in code: faces, boxes, prisms, lathes, tubes, cylinders, spheres.

Every builder returns a :class:`Mesh` in its own frame, metres, with vertex normals for shading and a
per-triangle part index (which material and texture a triangle uses). Flat faces get their own
vertices so that normals stay sharp at edges; curved surfaces share vertices so normals are smooth.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class Mesh:
    """A triangle mesh with shading normals and part labels.

    Attributes:
        vertices: (N, 3) float64, metres.
        triangles: (M, 3) int64, counter-clockwise seen from outside.
        normals: (N, 3) float64 unit vertex normals (interpolated for shading).
        part: (M,) int32 part index of every triangle.
    """

    vertices: np.ndarray
    triangles: np.ndarray
    normals: np.ndarray
    part: np.ndarray

    def with_part(self, part: int) -> "Mesh":
        return Mesh(self.vertices, self.triangles, self.normals, np.full(len(self.triangles), part, np.int32))

    def transformed(self, T: np.ndarray) -> "Mesh":
        """The mesh moved by a (4, 4) rigid transform (normals rotated)."""
        T = np.asarray(T, dtype=np.float64)
        return Mesh(self.vertices @ T[:3, :3].T + T[:3, 3], self.triangles, self.normals @ T[:3, :3].T, self.part)

    def face_normals(self) -> np.ndarray:
        """(M, 3) unit geometric normals from the winding."""
        v = self.vertices[self.triangles]
        n = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])
        return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-30)

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        return self.vertices.min(axis=0), self.vertices.max(axis=0)


def merge(meshes: list[Mesh]) -> Mesh:
    """Concatenate meshes (part labels are kept as they are)."""
    offs = np.cumsum([0] + [len(m.vertices) for m in meshes[:-1]])
    return Mesh(np.concatenate([m.vertices for m in meshes]),
                np.concatenate([m.triangles + o for m, o in zip(meshes, offs)]),
                np.concatenate([m.normals for m in meshes]),
                np.concatenate([m.part for m in meshes]).astype(np.int32))


def area_weighted_normals(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """(N, 3) vertex normals: sum of the (area-weighted) normals of the incident triangles."""
    v = V[F]
    fn = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])
    n = np.zeros_like(V)
    for k in range(3):
        np.add.at(n, F[:, k], fn)
    return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-30)


def _grid_triangles(nu: int, nv: int, wrap_u: bool = False) -> np.ndarray:
    """Triangles of an (nu+1) x (nv+1) vertex grid (index u * (nv+1) + v); wrap_u joins the last column to the first."""
    idx = np.arange((nu + (0 if wrap_u else 1)) * (nv + 1)).reshape(-1, nv + 1)
    tris = []
    for i in range(nu):
        i1 = (i + 1) % idx.shape[0]
        a, b = idx[i, :-1], idx[i1, :-1]
        c, d = idx[i1, 1:], idx[i, 1:]
        tris.append(np.stack([a, b, c], 1))
        tris.append(np.stack([a, c, d], 1))
    return np.concatenate(tris).astype(np.int64)


def planar_face(origin, u_vec, v_vec, max_edge: float) -> Mesh:
    """A flat rectangle origin + a·u_vec + b·v_vec, a, b in [0, 1], facing cross(u_vec, v_vec)."""
    origin, u_vec, v_vec = (np.asarray(x, dtype=np.float64) for x in (origin, u_vec, v_vec))
    nu = max(1, int(np.ceil(np.linalg.norm(u_vec) / max_edge)))
    nv = max(1, int(np.ceil(np.linalg.norm(v_vec) / max_edge)))
    a, b = np.meshgrid(np.linspace(0, 1, nu + 1), np.linspace(0, 1, nv + 1), indexing="ij")
    V = origin + a.reshape(-1, 1) * u_vec + b.reshape(-1, 1) * v_vec
    F = _grid_triangles(nu, nv)
    n = np.cross(u_vec, v_vec)
    n /= np.linalg.norm(n)
    return Mesh(V, F, np.tile(n, (len(V), 1)), np.zeros(len(F), np.int32))


def box(size, max_edge: float = 0.01, centre=(0.0, 0.0, 0.0)) -> Mesh:
    """An axis-aligned box of edge lengths size = (sx, sy, sz), centred, outward normals, six flat faces."""
    h = np.asarray(size, dtype=np.float64) / 2
    c = np.asarray(centre, dtype=np.float64)
    ex, ey, ez = np.diag(2 * h)
    lo = c - h
    faces = [
        planar_face(lo + ex, ey, ez, max_edge),          # +x
        planar_face(lo, ez, ey, max_edge),               # -x
        planar_face(lo + ey, ez, ex, max_edge),          # +y
        planar_face(lo, ex, ez, max_edge),               # -y
        planar_face(lo + ez, ex, ey, max_edge),          # +z
        planar_face(lo, ey, ex, max_edge),               # -z
    ]
    return merge(faces)


def prism(polygon_xz, y0: float, y1: float, max_edge: float = 0.01) -> Mesh:
    """Extrude a convex polygon in the x-z plane along y from y0 to y1 (flat faces, outward normals).

    Args:
        polygon_xz: (K, 2) convex polygon vertices (x, z), in either orientation.
    """
    P = np.asarray(polygon_xz, dtype=np.float64)
    # Counter-clockwise in (x, z) seen from -y means the side normals (dz, -dx) point outwards.
    area = 0.5 * np.sum(P[:, 0] * np.roll(P[:, 1], -1) - np.roll(P[:, 0], -1) * P[:, 1])
    if area < 0:
        P = P[::-1]
    parts = []
    K = len(P)
    for k in range(K):
        a, b = P[k], P[(k + 1) % K]
        A = np.array([a[0], y1, a[1]])
        B = np.array([b[0], y1, b[1]])
        # Face spans A→B (along the edge) and y1→y0; orientation checked below.
        face = planar_face(A, B - A, np.array([0.0, y0 - y1, 0.0]), max_edge)
        centroid = np.array([P[:, 0].mean(), 0.5 * (y0 + y1), P[:, 1].mean()])
        if np.dot(face.normals[0], A - centroid) < 0:
            face = planar_face(B, A - B, np.array([0.0, y0 - y1, 0.0]), max_edge)
        parts.append(face)
    for y, sign in ((y1, 1.0), (y0, -1.0)):
        parts.append(_polygon_cap(P, y, sign, max_edge))
    return merge(parts)


def _polygon_cap(P: np.ndarray, y: float, sign: float, max_edge: float) -> Mesh:
    """Fan-triangulated convex polygon cap at height y facing sign·y, with rings for small triangles."""
    c = P.mean(axis=0)
    rings = max(1, int(np.ceil(np.max(np.linalg.norm(P - c, axis=1)) / max_edge)))
    K = len(P)
    per_edge = [max(1, int(np.ceil(np.linalg.norm(P[(k + 1) % K] - P[k]) / max_edge))) for k in range(K)]
    boundary = np.concatenate([P[k] + np.linspace(0, 1, n, endpoint=False)[:, None] * (P[(k + 1) % K] - P[k])
                               for k, n in enumerate(per_edge)])
    nb = len(boundary)
    pts = [c[None]]
    for r in range(1, rings + 1):
        pts.append(c + (boundary - c) * (r / rings))
    pts = np.concatenate(pts)
    tris = []
    for j in range(nb):  # centre fan
        tris.append([0, 1 + j, 1 + (j + 1) % nb])
    for r in range(1, rings):
        base0, base1 = 1 + (r - 1) * nb, 1 + r * nb
        for j in range(nb):
            j1 = (j + 1) % nb
            tris.append([base0 + j, base1 + j, base1 + j1])
            tris.append([base0 + j, base1 + j1, base0 + j1])
    F = np.asarray(tris, dtype=np.int64)
    V = np.stack([pts[:, 0], np.full(len(pts), y), pts[:, 1]], axis=1)
    m = Mesh(V, F, np.tile([0.0, sign, 0.0], (len(V), 1)), np.zeros(len(F), np.int32))
    if np.dot(m.face_normals()[0], [0.0, sign, 0.0]) < 0:
        m.triangles = m.triangles[:, ::-1].copy()
    return m


def lathe(profile_rz, n_seg: int = 64, radial_scale=None) -> Mesh:
    """Surface of revolution about z with smooth normals.

    Args:
        profile_rz: (K, 2) (radius, z) points, in order along the surface (the outward side is on the
            left walking up the profile for an outer wall).
        n_seg: segments around z.
        radial_scale: optional f(theta (n_seg,), z (K,)) -> (n_seg, K) factor on the radius, to break the
            rotational symmetry (a spout, a dent).

    Returns:
        Mesh whose normals are computed from the surface (area-weighted), so curved walls shade smoothly.
    """
    prof = np.asarray(profile_rz, dtype=np.float64)
    theta = np.arange(n_seg) * (2 * np.pi / n_seg)
    r = np.broadcast_to(prof[:, 0], (n_seg, len(prof))).copy()
    if radial_scale is not None:
        r = r * radial_scale(theta, prof[:, 1])
    V = np.stack([r * np.cos(theta)[:, None], r * np.sin(theta)[:, None],
                  np.broadcast_to(prof[:, 1], (n_seg, len(prof)))], axis=-1).reshape(-1, 3)
    F = _grid_triangles(n_seg, len(prof) - 1, wrap_u=True)
    # Grid order (theta, k) → triangles (a=θi,k  b=θi+1,k  c=θi+1,k+1) face outwards for an upward profile.
    m = Mesh(V, F, np.zeros_like(V), np.zeros(len(F), np.int32))
    m.normals = area_weighted_normals(V, F)
    return m


def disk(radius: float, z: float, up: bool, n_seg: int = 64, rings: int = 4) -> Mesh:
    """A flat disk at height z facing +z (up=True) or -z."""
    pts = [np.zeros((1, 2))]
    theta = np.arange(n_seg) * (2 * np.pi / n_seg)
    for r in range(1, rings + 1):
        pts.append(np.stack([np.cos(theta), np.sin(theta)], 1) * radius * r / rings)
    pts = np.concatenate(pts)
    tris = [[0, 1 + j, 1 + (j + 1) % n_seg] for j in range(n_seg)]
    for r in range(1, rings):
        b0, b1 = 1 + (r - 1) * n_seg, 1 + r * n_seg
        for j in range(n_seg):
            j1 = (j + 1) % n_seg
            tris += [[b0 + j, b1 + j, b1 + j1], [b0 + j, b1 + j1, b0 + j1]]
    F = np.asarray(tris, dtype=np.int64)
    if not up:
        F = F[:, ::-1].copy()
    V = np.concatenate([pts, np.full((len(pts), 1), z)], axis=1)
    return Mesh(V, F, np.tile([0.0, 0.0, 1.0 if up else -1.0], (len(V), 1)), np.zeros(len(F), np.int32))


def cylinder(radius: float, height: float, n_seg: int = 48, caps: bool = True) -> Mesh:
    """A cylinder about z from z = -height/2 to +height/2: smooth side, flat caps (sharp rim)."""
    k = max(2, int(np.ceil(height / 0.01)) + 1)
    side = lathe(np.stack([np.full(k, radius), np.linspace(-height / 2, height / 2, k)], 1), n_seg)
    # Exact radial normals for the side (the area-weighted ones tilt at the open rims).
    side.normals = np.concatenate([side.vertices[:, :2], np.zeros((len(side.vertices), 1))], 1) / radius
    parts = [side]
    if caps:
        parts += [disk(radius, height / 2, True, n_seg), disk(radius, -height / 2, False, n_seg)]
    return merge(parts)


def sphere(radius: float, n_lat: int = 32, n_lon: int = 64) -> Mesh:
    """A UV sphere centred at the origin with exact radial normals."""
    phi = np.linspace(0, np.pi, n_lat + 1)
    prof = np.stack([radius * np.sin(phi), -radius * np.cos(phi)], 1)
    m = lathe(prof, n_lon)
    m.normals = m.vertices / radius
    return m


def torus(major: float, minor: float, n_major: int = 64, n_minor: int = 24) -> Mesh:
    """A torus about z (ring in the x-y plane) with exact normals."""
    a = np.arange(n_minor + 1) * (2 * np.pi / n_minor)
    prof = np.stack([major + minor * np.cos(a), minor * np.sin(a)], 1)
    m = lathe(prof, n_major)
    ring = m.vertices[:, :2] / np.linalg.norm(m.vertices[:, :2], axis=1, keepdims=True) * major
    n = m.vertices - np.concatenate([ring, np.zeros((len(ring), 1))], 1)
    m.normals = n / np.linalg.norm(n, axis=1, keepdims=True)
    return m


def tube(path, radius: float, n_seg: int = 20) -> Mesh:
    """A circular tube swept along a 3D polyline (open ends), parallel-transport frames, exact normals."""
    path = np.asarray(path, dtype=np.float64)
    tang = np.gradient(path, axis=0)
    tang /= np.linalg.norm(tang, axis=1, keepdims=True)
    ref = np.array([0.0, 0.0, 1.0]) if abs(tang[0, 2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    n0 = np.cross(tang[0], ref)
    n0 /= np.linalg.norm(n0)
    normals, binormals = [n0], [np.cross(tang[0], n0)]
    for i in range(1, len(path)):
        n = normals[-1] - np.dot(normals[-1], tang[i]) * tang[i]
        n /= np.linalg.norm(n)
        normals.append(n)
        binormals.append(np.cross(tang[i], n))
    Nn, Bn = np.array(normals), np.array(binormals)
    a = np.arange(n_seg) * (2 * np.pi / n_seg)
    # Vertex (segment j, path i) at index j * len(path) + i, matching _grid_triangles.
    dirs = (np.cos(a)[:, None, None] * Nn[None] + np.sin(a)[:, None, None] * Bn[None])
    V = (path[None] + radius * dirs).reshape(-1, 3)
    F = _grid_triangles(n_seg, len(path) - 1, wrap_u=True)
    m = Mesh(V, F, dirs.reshape(-1, 3), np.zeros(len(F), np.int32))
    # Make the winding agree with the outward normals.
    if np.mean(np.sum(m.face_normals() * m.normals[F[:, 0]], axis=1)) < 0:
        m.triangles = F[:, ::-1].copy()
    return m
