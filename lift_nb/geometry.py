"""Small rigid-geometry helpers on numpy arrays (see docs/conventions.md, "Camera frames and poses")."""

from __future__ import annotations

import numpy as np

from .errors import LiftDataError


def invert_rigid(T: np.ndarray) -> np.ndarray:
    """Inverse of rigid transforms.

    Args:
        T: (..., 4, 4) rigid transforms.

    Returns:
        (..., 4, 4) float64 inverses, computed as [Rᵀ, −Rᵀt] (exact for rigid input).

    >>> import numpy as np
    >>> T = make_pose(rotvec_to_matrix([0.0, 0.0, np.pi / 2]), [1.0, 2.0, 3.0])
    >>> (np.round(invert_rigid(T)[:3, 3], 9) + 0.0).tolist()  # −Rᵀt
    [-2.0, 1.0, -3.0]
    >>> bool(np.allclose(invert_rigid(T) @ T, np.eye(4)))
    True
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


def nearest_rigid(T: np.ndarray) -> np.ndarray:
    """The rigid transform nearest to T: its rotation block replaced by the nearest rotation in the
    Frobenius norm (the orthogonal polar factor, U Vᵀ of its SVD, det +1), its translation kept.

    Why: motions composed frame after frame, some from float32 optimisers, drift off SO(3); on
    teabox_diffuse_long the chained pose was 1.1e-4 off by frame 90, past the 1e-4 at which a
    logged pose is no longer accepted as rigid.

    Args:
        T: (..., 4, 4) near-rigid transforms.

    Returns:
        (..., 4, 4) float64 rigid transforms.
    """
    T = np.asarray(T, dtype=np.float64)
    U, _, Vt = np.linalg.svd(T[..., :3, :3])
    flip = np.where(np.linalg.det(U @ Vt) < 0, -1.0, 1.0)
    U = U.copy()
    U[..., :, 2] *= flip[..., None]
    out = np.zeros(T.shape)
    out[..., :3, :3] = U @ Vt
    out[..., :3, 3] = T[..., :3, 3]
    out[..., 3, 3] = 1.0
    return out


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


def rotation_angle_deg(R: np.ndarray) -> np.ndarray:
    """Rotation angle of (..., 3, 3) rotation matrices in degrees, arccos((tr R − 1)/2) clamped.

    Returns:
        (...) float64 angles in [0, 180] degrees (a numpy scalar for one matrix).

    >>> import numpy as np
    >>> Rs = np.stack([np.eye(3), rotvec_to_matrix([0.0, 0.0, np.pi / 2]), rotvec_to_matrix([np.pi, 0.0, 0.0])])
    >>> np.round(rotation_angle_deg(Rs), 9).tolist()
    [0.0, 90.0, 180.0]
    """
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


def unproject(pixels: np.ndarray, depth, K: np.ndarray) -> np.ndarray:
    """Back-project pixels with depth into their camera's frame: X = Z · K⁻¹ [u, v, 1]ᵀ.

    The package's one unprojection (depth maps, the disparity stage's cloud, the peers' RGB-D
    points, the synthetic renderers' pixel rays). K is inverted by back substitution,
    y = (v − c_y) / f_y, x = (u − c_x − s·y) / f_x (s = K[0, 1], the skew), then scaled by Z.

    Args:
        pixels: (..., 2) (u, v) = (x, y) pixel coordinates in the OpenCV convention: integer (x, y)
            is the centre of pixel column x, row y (docs/conventions.md, "Light fields").
        depth: (...,) camera z of each pixel (not the ray length), metres; anything that broadcasts
            to pixels.shape[:-1] (the scalar 1.0 gives the ray directions with unit z).
        K: (3, 3) pinhole intrinsics, pixels: upper triangular with last row [0, 0, 1] (checked
            with np.allclose, then taken as exact).

    Returns:
        (..., 3) float64 points in that camera's frame (OpenCV axes: x right, y down, z forward),
        metres; the z column is `depth` exactly.

    Raises:
        LiftDataError: when pixels is not (..., 2), depth does not broadcast to pixels.shape[:-1],
            or K is not an upper-triangular (3, 3) pinhole matrix with K[2, 2] = 1.
    """
    K = np.asarray(K, dtype=np.float64)
    if K.shape != (3, 3) or not np.allclose([K[1, 0], K[2, 0], K[2, 1], K[2, 2]], [0, 0, 0, 1]):
        raise LiftDataError("K must be a (3, 3) pinhole matrix [[fx, s, cx], [0, fy, cy], [0, 0, 1]], "
                            f"got {K.tolist()}")
    px = np.asarray(pixels, dtype=np.float64)
    if px.ndim == 0 or px.shape[-1] != 2:
        raise LiftDataError(f"pixels must have shape (..., 2) (x, y), got {px.shape}")
    y = (px[..., 1] - K[1, 2]) / K[1, 1]
    x = (px[..., 0] - K[0, 2] - K[0, 1] * y) / K[0, 0]
    try:
        Z = np.broadcast_to(np.asarray(depth, dtype=np.float64), x.shape)
    except ValueError:
        raise LiftDataError(f"depth of shape {np.shape(depth)} does not fit pixels of shape {px.shape}") from None
    return np.stack([x * Z, y * Z, Z], -1)


def bounding_box_diagonal(points, trim_percent: float = 0.0) -> float:
    """Length of the diagonal of the axis-aligned bounding box of a point set (an object's size).

    Args:
        points: (N, 3) numpy array or torch tensor, metres (any frame). A tensor is reduced with
            torch on its own device and dtype (no copy to the CPU).
        trim_percent: 0 for the full box (min to max per axis); p > 0 for the robust box from the
            p-th to the (100 − p)-th percentile per axis (linear interpolation), which ignores
            stray points.

    Returns:
        The diagonal, metres (a Python float).

    Raises:
        LiftDataError: when there are no points or they are not (N, 3).
    """
    if hasattr(points, "detach") and trim_percent == 0:  # torch.Tensor
        P = points.detach()
        if P.ndim != 2 or P.shape[0] == 0 or P.shape[1] != 3:
            raise LiftDataError(f"the bounding box needs (N ≥ 1, 3) points, got shape {tuple(P.shape)}")
        return float((P.amax(0) - P.amin(0)).norm())
    if hasattr(points, "detach"):
        points = points.detach().cpu().numpy()
    P = np.asarray(points)
    if P.ndim != 2 or P.shape[0] == 0 or P.shape[1] != 3:
        raise LiftDataError(f"the bounding box needs (N ≥ 1, 3) points, got shape {P.shape}")
    if trim_percent > 0:
        lo, hi = np.percentile(P, [trim_percent, 100 - trim_percent], axis=0)
    else:
        lo, hi = P.min(0), P.max(0)
    return float(np.linalg.norm(hi - lo))
