"""The tracker's own silhouette of the object: its points projected into every subview.

From frame 1 on, segmentation is prompted by where the tracker expects the object (the fused model,
or the previous frame's cloud, moved by the predicted motion), and it is the fallback when the
segmentation of a frame fails. Projecting points, not rasterising Gaussians, costs milliseconds for
81 views; the footprint is closed with a disk of the points' projected spacing.
"""

from __future__ import annotations

import numpy as np

from ..lightfield import LightField


def project_silhouette(points_cam: np.ndarray, lf: LightField, close_px: int | None = None) -> np.ndarray:
    """(S, T, H, W) bool: pixels of every subview covered by the points' footprint.

    Args:
        points_cam: (N, 3) float64 points in the centre camera frame, metres (points behind a
            camera are ignored).
        lf: the frame (K, subview poses, image size).
        close_px: radius of the morphological closing, pixels; None: from the median projected
            spacing of the points in the centre view (at least 2).

    Returns:
        The masks; all False when no point projects into the image.
    """
    import cv2

    P = np.asarray(points_cam, dtype=np.float64)
    S, T, H, W = lf.S, lf.T, lf.H, lf.W
    out = np.zeros((S, T, H, W), dtype=bool)
    if len(P) == 0:
        return out
    K = lf.K
    if close_px is None:
        z = np.median(P[:, 2]) if np.any(P[:, 2] > 0) else 1.0
        from scipy.spatial import cKDTree

        d, _ = cKDTree(P).query(P[:: max(1, len(P) // 2000)], k=2)
        close_px = int(np.clip(np.ceil(2 * K[0, 0] * np.median(d[:, 1]) / max(z, 1e-6)), 2, 15))
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * close_px + 1, 2 * close_px + 1))
    for s in range(S):
        for t in range(T):
            cam_to_centre = lf.poses[s, t]
            centre_to_cam = np.linalg.inv(cam_to_centre)
            Q = P @ centre_to_cam[:3, :3].T + centre_to_cam[:3, 3]
            front = Q[:, 2] > 1e-6
            if not np.any(front):
                continue
            uv = Q[front, :2] / Q[front, 2:3] @ K[:2, :2].T + K[:2, 2]
            x, y = np.round(uv[:, 0]).astype(np.int64), np.round(uv[:, 1]).astype(np.int64)
            inside = (x >= 0) & (x < W) & (y >= 0) & (y < H)
            img = np.zeros((H, W), dtype=np.uint8)
            img[y[inside], x[inside]] = 1
            img = cv2.morphologyEx(img, cv2.MORPH_CLOSE, kernel)
            out[s, t] = img.astype(bool)
    return out


__all__ = ["project_silhouette"]
