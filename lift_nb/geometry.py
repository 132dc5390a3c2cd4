"""Small rigid-geometry helpers on numpy arrays (see docs/conventions.md, "Camera frames and poses")."""

from __future__ import annotations

import numpy as np

from .errors import LiftDataError


def invert_rigid(T: np.ndarray) -> np.ndarray:
    """Inverse of rigid transforms.

    Args:
        T: (..., 4, 4) rigid transforms.

    Returns:
        (..., 4, 4) inverses, computed as [Rᵀ, −Rᵀt] (exact for rigid input).
    """
    T = np.asarray(T, dtype=np.float64)
    R = T[..., :3, :3]
    t = T[..., :3, 3]
    out = np.zeros_like(T)
    Rt = np.swapaxes(R, -1, -2)
    out[..., :3, :3] = Rt
    out[..., :3, 3] = -np.einsum("...ij,...j->...i", Rt, t)
    out[..., 3, 3] = 1.0
    return out


def rigid_error(T: np.ndarray) -> float:
    """Largest deviation of T from a rigid transform (orthonormality, det, last row)."""
    T = np.asarray(T, dtype=np.float64)
    R = T[..., :3, :3]
    eye = np.eye(3)
    ortho = np.abs(np.einsum("...ji,...jk->...ik", R, R) - eye).max()
    det = np.abs(np.linalg.det(R) - 1.0).max()
    last = np.abs(T[..., 3, :] - np.array([0.0, 0.0, 0.0, 1.0])).max()
    return float(max(ortho, det, last))


def check_rigid(T: np.ndarray, what: str, path=None, tol: float = 1e-4) -> np.ndarray:
    """Return T as float64 after checking it is a (stack of) finite rigid 4×4 transform(s).

    Raises:
        LiftDataError: naming `what` (and `path`) when T has the wrong shape, NaNs, or is not rigid.
    """
    T = np.asarray(T, dtype=np.float64)
    if T.shape[-2:] != (4, 4):
        raise LiftDataError(f"{what} must be 4x4 matrices, got shape {T.shape}", path)
    if not np.all(np.isfinite(T)):
        raise LiftDataError(f"{what} contains NaN or infinite values", path)
    err = rigid_error(T)
    if err > tol:
        raise LiftDataError(
            f"{what} is not a rigid transform (rotation not orthonormal with det +1, or last row "
            f"not [0 0 0 1]; deviation {err:.2e} > {tol:.0e})",
            path,
        )
    return T


def transform_points(T: np.ndarray, X: np.ndarray) -> np.ndarray:
    """Apply a 4×4 transform to (N, 3) points: returns (N, 3) = R X + t."""
    T = np.asarray(T, dtype=np.float64)
    return np.asarray(X, dtype=np.float64) @ T[:3, :3].T + T[:3, 3]


def rotation_angle_deg(R: np.ndarray) -> np.ndarray:
    """Rotation angle of (..., 3, 3) rotation matrices in degrees, arccos((tr R − 1)/2) clamped."""
    R = np.asarray(R, dtype=np.float64)
    c = (np.trace(R, axis1=-2, axis2=-1) - 1.0) / 2.0
    return np.degrees(np.arccos(np.clip(c, -1.0, 1.0)))


def rotvec_to_matrix(w: np.ndarray) -> np.ndarray:
    """Rodrigues: (3,) axis-angle (radians) → (3, 3) rotation matrix."""
    w = np.asarray(w, dtype=np.float64)
    theta = np.linalg.norm(w)
    if theta < 1e-12:
        return np.eye(3)
    k = w / theta
    Kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(theta) * Kx + (1 - np.cos(theta)) * Kx @ Kx


def make_pose(R: np.ndarray | None = None, t=None) -> np.ndarray:
    """Build a 4×4 transform from a (3, 3) rotation (default identity) and a (3,) translation."""
    T = np.eye(4)
    if R is not None:
        T[:3, :3] = R
    if t is not None:
        T[:3, 3] = t
    return T
