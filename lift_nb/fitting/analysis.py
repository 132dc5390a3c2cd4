"""Numbers about the SH fit and training that the notebooks and the benchmark report (no plotting)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from ..gaussians.container import Gaussians
from ..gaussians.sh import C0, sh_basis
from ..lightfield import LightField
from ..render import render
from .sh_init import RayObservations, condition_numbers, ridge_weights
from .threads import torch_threads
from .views import ViewSet, prepare_views


def ray_mean_colors(rays: RayObservations) -> np.ndarray:
    """(N, 3) weighted mean of each point's observed colours (nan for unseen points)."""
    w = rays.weights
    with np.errstate(invalid="ignore", divide="ignore"):
        return (rays.colors * w[..., None]).sum(1) / w.sum(1)[:, None]


def ridge_sweep(rays: RayObservations, degrees=(1, 2, 3), lambdas=(1e-6, 1e-4, 1e-2, 1.0),
                dc_weights=(0.0, 1.0)) -> list[dict]:
    """Refit the same rays for every (degree, λ, DC weight) and measure the fit.

    Returns:
        One dict per setting: degree, lam, dc_weight, fit_rms (RMS colour error along the visible
        rays), dc_error (mean |DC-only colour − the rays' mean colour|), dc_share (median share of a
        constant colour that lands in DC), cond (median condition number of YᵀW_vY + λW),
        cond_gram (median condition number of YᵀW_vY), max_coeff (largest |c| of degree ≥ 1).
    """
    with torch_threads(1):
        return _ridge_sweep(rays, degrees, lambdas, dc_weights)


def _ridge_sweep(rays, degrees, lambdas, dc_weights) -> list[dict]:
    seen = rays.weights.sum(1) > 0
    w = rays.weights[seen]
    dirs, cols = rays.dirs[seen], rays.colors[seen]
    mean = ray_mean_colors(rays)[seen]
    target = torch.as_tensor(cols, dtype=torch.float64) - 0.5
    rows = []
    for degree in degrees:
        Y = sh_basis(degree, torch.as_tensor(dirs, dtype=torch.float64))  # (N, V, K), once per degree
        YtW = (Y * torch.as_tensor(w)[..., None]).transpose(1, 2)
        gram = YtW @ Y
        rhs = torch.cat([YtW @ target, YtW.sum(-1, keepdim=True)], dim=-1)  # colours and a constant 1
        cond_gram = float(np.median(condition_numbers(gram).numpy()))
        for dcw in dc_weights:
            for lam in lambdas:
                A = gram + lam * torch.diag(ridge_weights(degree, dcw))
                X = torch.linalg.solve(A, rhs)
                c = X[..., :3]
                pred = (Y @ c).numpy() + 0.5
                rms = float(np.sqrt((((pred - cols) ** 2).sum(-1) * w).sum() / (3 * w.sum())))
                dc = 0.5 + C0 * c[:, 0].numpy()
                rows.append(dict(degree=degree, lam=lam, dc_weight=dcw, fit_rms=rms,
                                 dc_error=float(np.abs(dc - mean).mean()),
                                 dc_share=float(np.median((C0 * X[:, 0, 3]).numpy())),
                                 cond=float(np.median(condition_numbers(A).numpy())),
                                 cond_gram=cond_gram,
                                 max_coeff=float(c[:, 1:].abs().max()) if c.shape[1] > 1 else 0.0))
    return rows


def ray_cone_half_angle_deg(rays: RayObservations) -> np.ndarray:
    """(N,) largest angle (degrees) between a point's visible rays and their mean direction."""
    w = rays.weights > 0
    mean = (rays.dirs * w[..., None]).sum(1)
    mean /= np.linalg.norm(mean, axis=-1, keepdims=True).clip(1e-12)
    cos = np.einsum("nvc,nc->nv", rays.dirs, mean)
    ang = np.degrees(np.arccos(np.clip(cos, -1, 1)))
    return np.where(w, ang, 0).max(1)


@torch.no_grad()
def render_views(gaussians: Gaussians, views: ViewSet, sh_degree: int | None = None, backend: str = "auto"):
    """(rgb (V, H, W, 3), alpha (V, H, W)) numpy renders of a view set (black background)."""
    with torch_threads(1):
        out = render(gaussians, views.cam_to_centre, views.K, views.width, views.height, sh_degree=sh_degree,
                     backend=backend)
    return out.rgb.clamp(0, 1).numpy(), out.alpha.numpy()


@dataclass
class SnapshotRecorder:
    """A `train_gaussians` callback that renders fixed views at chosen steps.

    Attributes:
        views: the ViewSet to render (e.g. ``prepare_views(lf, [k], True, 6, None)``).
        steps: steps after which to render.
        frames: filled in: {step: rgb (V, H, W, 3)}.
    """

    views: ViewSet
    steps: tuple[int, ...]
    frames: dict | None = None

    @staticmethod
    def for_lightfield(lf: LightField, view_index, steps, margin: int = 6) -> "SnapshotRecorder":
        return SnapshotRecorder(prepare_views(lf, np.atleast_1d(view_index), True, margin, None), tuple(steps))

    def record(self, step: int, gaussians: Gaussians) -> None:
        if self.frames is None:
            self.frames = {}
        self.frames[step] = render_views(gaussians.detach().to("cpu"), self.views, backend="cpu")[0]

    def __call__(self, step, gaussians, info) -> None:
        if step + 1 in self.steps:
            self.record(step + 1, gaussians)


def reference_model_renders(gaussians: Gaussians, vertices: np.ndarray, triangles: np.ndarray, obj_to_cam: np.ndarray,
                            K: np.ndarray, width: int, height: int, angles_deg=(-40.0, -20.0, 0.0, 20.0, 40.0),
                            vertex_colors: np.ndarray | None = None, backend: str = "auto") -> dict:
    """Render one frame's Gaussians and the ground-truth mesh from cameras orbiting the object.

    The cameras swing about the vertical (camera y) axis through the mesh's centre, so angle 0 is
    the rig's centre view and ±40° look at sides the 5 mm rig barely sees (that is where a one-frame
    reference model is expected to break).

    Args:
        gaussians: the frame's Gaussians, centre-camera frame.
        vertices: (V, 3) mesh vertices, metres, object frame; triangles: (F, 3) int.
        obj_to_cam: (4, 4) the frame's ground-truth object pose.
        K: (3, 3) pinhole matrix of the subviews; width, height: pixels.
        angles_deg: (C,) orbit angles.
        vertex_colors: optional (V, 3) mesh colours in [0, 1].

    Returns:
        dict: "gaussians" (C, H, W, 3) float32 renders (black background), "alpha" (C, H, W),
        "mesh" (C, H, W, 3), "mesh_mask" (C, H, W) bool, "angles_deg" (C,), "cam_to_centre" (C, 4, 4),
        "coverage" (C,) fraction of mesh pixels the Gaussians cover with alpha > 0.5.
    """
    from ..geometry import check_rigid
    from ..render.mesh_view import orbit_poses, render_mesh

    T = check_rigid(obj_to_cam, "obj_to_cam")
    V = np.asarray(vertices, dtype=np.float64)
    centre = T[:3, :3] @ (0.5 * (V.min(0) + V.max(0))) + T[:3, 3]
    poses = orbit_poses(centre, angles_deg)
    mesh = render_mesh(V, triangles, K, width, height, poses, vertex_colors=vertex_colors, obj_to_cam=T)
    dtype, device = gaussians.dtype, gaussians.device
    with torch.no_grad(), torch_threads(1):
        out = render(gaussians, torch.as_tensor(poses, dtype=dtype, device=device),
                     torch.as_tensor(np.asarray(K), dtype=dtype, device=device), width, height, backend=backend)
    rgb = out.rgb.clamp(0, 1).cpu().numpy().astype(np.float32)
    alpha = out.alpha.cpu().numpy().astype(np.float32)
    m = mesh["mask"]
    coverage = np.array([float((alpha[k][m[k]] > 0.5).mean()) if m[k].any() else float("nan") for k in range(len(m))])
    return {"gaussians": rgb, "alpha": alpha, "mesh": mesh["rgb"], "mesh_mask": m,
            "angles_deg": np.atleast_1d(np.asarray(angles_deg, dtype=np.float64)), "cam_to_centre": poses,
            "coverage": coverage}
