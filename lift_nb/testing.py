"""Fixtures shared by the tests and benchmarks (and handy in notebooks): an ideal light-field rig, a
pinhole K, objects made of Gaussians, random Gaussians and poses, a small procedural light field.

Not part of the method; everything is seeded and deterministic.
"""

from __future__ import annotations

import math

import numpy as np
import torch

from .gaussians.container import Gaussians
from .gaussians.sh import num_sh_bases, rgb_to_sh_dc
from .geometry import make_pose, rotvec_to_matrix
from .lightfield import LightField


def rig_poses(rows: int = 9, cols: int = 9, baseline: float = 0.005, dtype=torch.float32,
              y_spacing: float | None = None) -> torch.Tensor:
    """Camera-to-centre poses of an ideal light-field rig (docs/conventions.md, "Light fields").

    Subview (s, t) sits at ((t − t_c)·b_x, (s − s_c)·b_y, 0) with the centre camera's orientation,
    (s_c, t_c) = (rows // 2, cols // 2), b_x = baseline, b_y = y_spacing (default: the baseline).

    Returns:
        (rows·cols, 4, 4) poses in flat row-major order k = s·cols + t.
    """
    by = baseline if y_spacing is None else y_spacing
    s, t = torch.meshgrid(torch.arange(rows), torch.arange(cols), indexing="ij")
    poses = torch.eye(4, dtype=dtype).repeat(rows * cols, 1, 1)
    poses[:, 0, 3] = ((t - cols // 2) * baseline).reshape(-1).to(dtype)
    poses[:, 1, 3] = ((s - rows // 2) * by).reshape(-1).to(dtype)
    return poses


def pinhole(focal: float, width: int, height: int, dtype=torch.float32) -> torch.Tensor:
    """(3, 3) K with the principal point at the image centre in OpenCV pixel coordinates."""
    return torch.tensor(
        [[focal, 0.0, (width - 1) / 2.0], [0.0, focal, (height - 1) / 2.0], [0.0, 0.0, 1.0]], dtype=dtype
    )


def object_gaussians(
    n: int,
    sh_degree: int = 3,
    size: float = 0.10,
    distance: float = 0.5,
    seed: int = 0,
    dtype=torch.float32,
) -> Gaussians:
    """Gaussians covering the surface of a bumpy, textured blob of diameter ≈ `size` metres.

    The surface is a sphere with low-frequency radial bumps, centred `distance` metres in front of
    the centre camera. Gaussians are flattened along the surface normal (σ_normal = 0.25·σ_tangent),
    σ_tangent ≈ 0.6 × the mean point spacing, opacities in [0.35, 0.95], colours a smooth pattern
    plus noise, and small random higher-order SH (a view-dependent sheen).

    Returns:
        N Gaussians in the centre-camera frame.
    """
    gen = torch.Generator().manual_seed(seed)
    radius = size / 2
    # Fibonacci sphere, jittered: even coverage like a trained splat of a convex object.
    i = torch.arange(n, dtype=torch.float64) + 0.5
    z = 1 - 2 * i / n
    phi = i * math.pi * (3 - math.sqrt(5)) + 0.3 * torch.rand(n, generator=gen, dtype=torch.float64)
    r = torch.sqrt((1 - z * z).clamp_min(0))
    normal = torch.stack([r * torch.cos(phi), r * torch.sin(phi), z], dim=-1)
    bump = 1 + 0.12 * torch.sin(3 * normal[:, 0]) * torch.cos(2 * normal[:, 1]) + 0.08 * torch.sin(4 * normal[:, 2])
    means = normal * (radius * bump)[:, None] + torch.tensor([0.0, 0.0, distance], dtype=torch.float64)
    spacing = math.sqrt(4 * math.pi * radius**2 / max(n, 1))
    sigma_t = 0.6 * spacing * torch.exp(0.2 * torch.randn(n, generator=gen, dtype=torch.float64))
    log_scales = torch.log(torch.stack([sigma_t, sigma_t, 0.25 * sigma_t], dim=-1))
    # Rotation taking the Gaussian's local z axis to the normal (so the flat axis is the normal).
    zaxis = torch.tensor([0.0, 0.0, 1.0], dtype=torch.float64)
    axis = torch.cross(zaxis.expand_as(normal), normal, dim=-1)
    half = 0.5 * torch.atan2(axis.norm(dim=-1), normal[:, 2])
    axis = torch.nn.functional.normalize(axis, dim=-1, eps=1e-12)
    quats = torch.cat([torch.cos(half)[:, None], torch.sin(half)[:, None] * axis], dim=-1)
    opacity = 0.35 + 0.6 * torch.rand(n, generator=gen, dtype=torch.float64)
    pattern = 0.5 + 0.35 * torch.stack(
        [torch.sin(7 * normal[:, 0]), torch.sin(5 * normal[:, 1] + 1), torch.cos(6 * normal[:, 2])], dim=-1
    )
    rgb = (pattern + 0.05 * torch.randn(n, 3, generator=gen, dtype=torch.float64)).clamp(0.02, 0.98)
    sh = 0.05 * torch.randn(n, num_sh_bases(sh_degree), 3, generator=gen, dtype=torch.float64)
    sh[:, 0] = rgb_to_sh_dc(rgb)
    return Gaussians(
        means=means.to(dtype),
        quats=quats.to(dtype),
        log_scales=log_scales.to(dtype),
        opacity_logits=torch.logit(opacity).to(dtype),
        sh=sh.to(dtype),
    )


def random_gaussians(
    n: int, sh_degree: int = 3, seed: int = 0, depth: float = 1.0, spread: float = 0.25, dtype=torch.float64
) -> Gaussians:
    """Randomly placed, rotated and sized Gaussians around (0, 0, depth) for tests.

    Means ~ N((0, 0, depth), spread²·I), log-scales uniform in [ln 0.01, ln 0.06]·spread/0.25,
    random (unnormalised) quaternions, opacities in [0.2, 0.9], SH ~ N(0, 0.3²) with DC around 0.
    """
    gen = torch.Generator().manual_seed(seed)
    centre = torch.tensor([0.0, 0.0, depth], dtype=torch.float64)
    means = torch.randn(n, 3, generator=gen, dtype=torch.float64) * spread + centre
    quats = torch.randn(n, 4, generator=gen, dtype=torch.float64)
    log_scales = math.log(spread / 0.25) + torch.empty(n, 3, dtype=torch.float64).uniform_(
        math.log(0.01), math.log(0.06), generator=gen
    )
    opacity = 0.2 + 0.7 * torch.rand(n, generator=gen, dtype=torch.float64)
    sh = 0.3 * torch.randn(n, num_sh_bases(sh_degree), 3, generator=gen, dtype=torch.float64)
    return Gaussians(
        means.to(dtype), quats.to(dtype), log_scales.to(dtype), torch.logit(opacity).to(dtype), sh.to(dtype)
    )


def normal_gaussians(
    n: int,
    sh_degree: int = 3,
    seed: int = 0,
    log_scale_mean: float = -3.0,
    log_scale_std: float = 0.3,
    dtype=torch.float64,
) -> Gaussians:
    """Gaussians whose fields are all standard normal draws (container, I/O and transform tests).

    Drawn from one seeded generator in the order means, quats, log-scales, opacity logits, SH; the
    log-scales are N(log_scale_mean, log_scale_std²). Unlike :func:`random_gaussians` they are not
    placed in front of a camera.
    """
    gen = torch.Generator().manual_seed(seed)
    return Gaussians(
        means=torch.randn(n, 3, generator=gen, dtype=dtype),
        quats=torch.randn(n, 4, generator=gen, dtype=dtype),
        log_scales=torch.randn(n, 3, generator=gen, dtype=dtype) * log_scale_std + log_scale_mean,
        opacity_logits=torch.randn(n, generator=gen, dtype=dtype),
        sh=torch.randn(n, num_sh_bases(sh_degree), 3, generator=gen, dtype=dtype),
    )


def random_poses(
    n: int,
    seed: int | np.random.Generator = 0,
    rot_std: float = 1.0,
    trans_std: float = 0.1,
    centre=(0.0, 0.0, 0.0),
) -> np.ndarray:
    """(n, 4, 4) random rigid poses: rotation vector ~ N(0, rot_std²·I) (radians), translation ~
    N(centre, trans_std²·I) (metres), drawn pose after pose (rotation first) from `seed` (an int,
    or a numpy Generator that is advanced)."""
    rng = np.random.default_rng(seed)
    return np.stack([make_pose(rotvec_to_matrix(rng.normal(0, rot_std, 3)), rng.normal(0, trans_std, 3) + centre)
                     for _ in range(n)])


def small_procedural_lightfield(size: tuple[int, int] = (48, 36), views: tuple[int, int] = (5, 5),
                                **scene) -> LightField:
    """The procedural box (lift_nb.synthetic.procedural) at its default pose, small enough for tests.

    Args:
        size: (W, H) pixels per subview.
        views: (S, T) grid.
        **scene: other ProceduralScene fields (e.g. supersample=1, fov_deg=26).
    """
    from .synthetic.procedural import ProceduralScene, default_pose

    return ProceduralScene(size=size, views=views, **scene).render(default_pose())


def random_directions(n: int, seed: int = 0, dtype=torch.float64) -> torch.Tensor:
    """(n, 3) unit vectors, normalised standard normal draws (uniform on the sphere)."""
    gen = torch.Generator().manual_seed(seed)
    return torch.nn.functional.normalize(torch.randn(n, 3, generator=gen, dtype=dtype), dim=-1)


def load_benchmark(name: str):
    """The module of ``benchmarks/<name>.py`` in this checkout (the scripts are not a package), for
    tests that call their functions."""
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "benchmarks" / f"{name}.py"
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module
