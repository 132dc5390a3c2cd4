"""Full-density ICP and the truncated point-to-plane residual (lift_nb.register.dense)."""

import numpy as np
import pytest

from lift_nb.errors import LiftDataError
from lift_nb.geometry import rotvec_to_matrix
from lift_nb.register.dense import multiscale_icp, point_to_plane_residual, surface_index


def _box_surface(n: int = 4000, seed: int = 0) -> np.ndarray:
    """Points on the surface of a 10 × 7 × 5 cm box 0.5 m in front of the camera (faces visible
    from the camera and the sides)."""
    rng = np.random.default_rng(seed)
    half = np.array([0.05, 0.035, 0.025])
    face = rng.integers(0, 6, n)
    p = rng.uniform(-1, 1, (n, 3)) * half
    axis = face % 3
    p[np.arange(n), axis] = np.where(face < 3, -1, 1) * half[axis]
    return p + [0.0, 0.0, 0.5]


def _motion(rotvec, t) -> np.ndarray:
    M = np.eye(4)
    M[:3, :3] = rotvec_to_matrix(np.asarray(rotvec, dtype=np.float64))
    M[:3, 3] = t
    return M


def test_residual_matches_an_independent_computation():
    P = _box_surface(3000)
    surf = surface_index(P)
    rng = np.random.default_rng(1)
    src = P[:500] + rng.normal(0, 0.001, (500, 3))
    tau = 0.004
    out = point_to_plane_residual(src, surf, np.eye(4), tau)
    # independent: brute-force nearest neighbour, then distance along that neighbour's normal
    d2 = ((src[:, None, :] - P[None, :, :]) ** 2).sum(-1)
    j = d2.argmin(1)
    near = np.sqrt(d2[np.arange(len(src)), j]) <= tau
    r = np.where(near, np.minimum(np.abs(((src - P[j]) * surf.normals[j]).sum(1)), tau), tau)
    assert out["rms"] == pytest.approx(np.sqrt(np.mean(r ** 2)), rel=1e-12)
    assert out["overlap"] == pytest.approx(near.mean())


def test_residual_is_zero_on_the_surface_and_grows_with_misalignment():
    P = _box_surface(3000)
    surf = surface_index(P)
    assert point_to_plane_residual(P, surf, np.eye(4), 0.01)["rms"] < 1e-9
    small = point_to_plane_residual(P, surf, _motion([0, 0, 0], [0, 0, 0.002]), 0.01)["rms"]
    large = point_to_plane_residual(P, surf, _motion([0, 0, 0], [0, 0, 0.006]), 0.01)["rms"]
    assert 0 < small < large
    far = point_to_plane_residual(P, surf, _motion([0, 0, 0], [0.5, 0, 0]), 0.01)
    assert far["overlap"] == 0 and far["rms"] == pytest.approx(0.01)


def test_multiscale_icp_recovers_a_known_motion():
    P = _box_surface(6000)
    truth = _motion([0.02, -0.05, 0.03], [0.006, -0.004, 0.003])
    Q = P @ truth[:3, :3].T + truth[:3, 3]
    T, info = multiscale_icp(P, Q, np.eye(4), 0.13)
    assert info["ok"] and info["fitness"] > 0.9
    err = np.linalg.inv(truth) @ T
    assert np.linalg.norm(err[:3, 3]) < 5e-4
    assert np.degrees(np.arccos(np.clip((np.trace(err[:3, :3]) - 1) / 2, -1, 1))) < 0.2


def test_bad_input_is_a_clear_error():
    with pytest.raises(LiftDataError, match="at least 4"):
        surface_index(np.zeros((2, 3)))
    surf = surface_index(_box_surface(100))
    with pytest.raises(LiftDataError, match="tau"):
        point_to_plane_residual(_box_surface(10), surf, np.eye(4), 0.0)
