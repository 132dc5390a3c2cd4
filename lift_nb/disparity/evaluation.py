"""Disparity and point-cloud error measures used by the tests, the benchmark and the notebook.

HCI 4D benchmark metrics (Honauer et al. 2016): MSE×100 = 100·mean((d − d_gt)²) and
BadPix(τ) = share of pixels with |d − d_gt| > τ (τ = 0.07 px), on the pixels given by a mask.
"""

from __future__ import annotations

import numpy as np

from ..errors import LiftDataError
from .result import DisparityResult


def _masked_errors(disparity: np.ndarray, gt: np.ndarray, mask: np.ndarray | None) -> np.ndarray:
    d = np.asarray(disparity, dtype=np.float64)
    g = np.asarray(gt, dtype=np.float64)
    if d.shape != g.shape:
        raise LiftDataError(f"disparity {d.shape} and ground truth {g.shape} differ in shape")
    m = np.isfinite(g) if mask is None else (np.asarray(mask, bool) & np.isfinite(g))
    return (d - g)[m]


def mse_x100(disparity: np.ndarray, gt: np.ndarray, mask: np.ndarray | None = None) -> float:
    """100·mean squared error over `mask` (NaN estimates count as errors of +inf → returned inf)."""
    e = _masked_errors(disparity, gt, mask)
    return float(100.0 * np.mean(np.where(np.isfinite(e), e, np.inf) ** 2)) if e.size else float("nan")


def badpix(disparity: np.ndarray, gt: np.ndarray, threshold: float = 0.07, mask: np.ndarray | None = None) -> float:
    """Share (0–1) of `mask` pixels whose absolute error exceeds `threshold` (NaN estimates are bad)."""
    e = _masked_errors(disparity, gt, mask)
    return float(np.mean(~(np.abs(e) <= threshold))) if e.size else float("nan")


def coverage_metrics(result: DisparityResult, gt: np.ndarray, coverages=(0.25, 0.5, 0.75, 1.0),
                     threshold: float = 0.07, mask: np.ndarray | None = None) -> list[dict]:
    """MSE×100 and BadPix of the most confident pixels at several coverages.

    For coverage c the confidence threshold is chosen so that a share c of all pixels is kept
    (1.0 keeps every pixel, confident or not).

    Returns:
        One dict per coverage: coverage asked, coverage kept, threshold, mse_x100, badpix.
    """
    out = []
    base = np.ones(result.shape, bool) if mask is None else np.asarray(mask, bool)
    for c in coverages:
        if c >= 1.0:
            keep, th = base & np.isfinite(result.disparity), 0.0
        else:
            th = result.confidence_for_coverage(c)
            keep = base & result.valid(th)
        out.append({"coverage": c, "kept": float(keep.mean()), "threshold": th,
                    "mse_x100": mse_x100(result.disparity, gt, keep),
                    "badpix": badpix(result.disparity, gt, threshold, keep)})
    return out


def box_surface_distance(points: np.ndarray, obj_to_cam: np.ndarray, box_size) -> np.ndarray:
    """Exact distance (metres) of camera-frame points to the surface of a centred box.

    Args:
        points: (N, 3) camera frame, metres.
        obj_to_cam: (4, 4) box pose.
        box_size: (3,) edge lengths, metres.

    Returns:
        (N,) |signed distance| to the box surface.
    """
    T = np.asarray(obj_to_cam, dtype=np.float64)
    P = (np.asarray(points, dtype=np.float64) - T[:3, 3]) @ T[:3, :3]  # into the object frame
    h = np.asarray(box_size, dtype=np.float64) / 2
    q = np.abs(P) - h
    outside = np.linalg.norm(np.maximum(q, 0), axis=1)
    inside = np.minimum(q.max(axis=1), 0)
    return np.abs(outside + inside)


def mesh_surface_distance(points: np.ndarray, vertices: np.ndarray, triangles: np.ndarray,
                          obj_to_cam: np.ndarray | None = None) -> np.ndarray:
    """Distance (metres) of camera-frame points to a triangle mesh (Open3D raycasting scene).

    Args:
        points: (N, 3) camera frame, metres.
        vertices, triangles: the mesh in its object frame.
        obj_to_cam: (4, 4) mesh pose (identity when None).
    """
    import open3d as o3d

    V = np.asarray(vertices, dtype=np.float64)
    if obj_to_cam is not None:
        T = np.asarray(obj_to_cam, dtype=np.float64)
        V = V @ T[:3, :3].T + T[:3, 3]
    mesh = o3d.t.geometry.TriangleMesh()
    mesh.vertex.positions = o3d.core.Tensor(V.astype(np.float32))
    mesh.triangle.indices = o3d.core.Tensor(np.asarray(triangles, dtype=np.int32))
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(mesh)
    q = o3d.core.Tensor(np.asarray(points, dtype=np.float32))
    return scene.compute_distance(q).numpy().astype(np.float64)
