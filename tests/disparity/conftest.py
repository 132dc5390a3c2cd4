"""Fixtures of the disparity tests: exact synthetic light fields with known disparity."""

from __future__ import annotations

import numpy as np
import pytest

from lift_nb.lightfield import LightField


def textured_plane_views(d: float, S: int = 9, T: int = 9, H: int = 48, W: int = 64, seed: int = 0,
                         stripes: str | None = None) -> np.ndarray:
    """(S, T, H, W, 3) views of a fronto-parallel textured plane of disparity d, rendered exactly.

    View (s, t) shows the texture at (x + (t − t_c)·d, y + (s − s_c)·d), so a centre pixel (x, y)
    appears at (x − (t − t_c)·d, y − (s − s_c)·d) (docs/conventions.md). The texture is a sum of
    band-limited sinusoids, so sampling it at shifted positions is exact (no interpolation).
    stripes="vertical" varies only along x (only horizontal EPIs see parallax), "horizontal" only along y.
    """
    r = np.random.default_rng(seed)
    n = 10
    f = r.uniform(0.03, 0.17, (n, 2)) * r.choice([-1, 1], (n, 2))
    if stripes == "vertical":
        f[:, 1] = 0
    elif stripes == "horizontal":
        f[:, 0] = 0
    phase = r.uniform(0, 2 * np.pi, n)
    amp = r.uniform(0.2, 1.0, (n, 3))
    y, x = np.mgrid[0:H, 0:W].astype(np.float64)
    out = np.zeros((S, T, H, W, 3), np.float32)
    for s in range(S):
        for t in range(T):
            xs, ys = x + (t - T // 2) * d, y + (s - S // 2) * d
            arg = 2 * np.pi * (f[:, 0, None, None] * xs + f[:, 1, None, None] * ys) + phase[:, None, None]
            out[s, t] = 0.5 + 0.45 * np.tensordot(np.sin(arg), amp, axes=(0, 0)) / amp.sum(0)
    return out


def plane_lightfield(d: float, **kw) -> LightField:
    views = textured_plane_views(d, **kw)
    H, W = views.shape[2:4]
    K = np.array([[120.0, 0, (W - 1) / 2], [0, 120.0, (H - 1) / 2], [0, 0, 1]])
    return LightField(views, K, 0.005)


@pytest.fixture(scope="session")
def procedural_lf():
    from lift_nb.synthetic.procedural import ProceduralScene, procedural_lightfield

    scene = ProceduralScene()
    return scene, procedural_lightfield(scene)


@pytest.fixture(scope="session")
def make_plane():
    """plane_lightfield(d, **kw) as a fixture (test modules cannot import conftest under importlib mode)."""
    return plane_lightfield


@pytest.fixture(scope="session")
def make_plane_views():
    return textured_plane_views
