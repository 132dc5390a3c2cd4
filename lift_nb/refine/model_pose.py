"""Pose-only photometric tracking against a fixed model: render the object model's Gaussians at a
candidate pose into the frame's subviews and compare with them (the tracking half of
Gaussian-splatting SLAM — SplaTAM, MonoGS — on a light field's many views).

    loss(P) = mean |render_rgb(P · G_model) − L·M| + w_mask · (1 − Dice(render_alpha, M))

over object crops of the frame's subviews, ambient colour only (SH degree 0, as the paper's
refinement). Nothing of the model changes: only the pose does, so a frame needs no Gaussians of its
own. Parametrisation: P(ξ) = C · exp(ξ) · C⁻¹ · P₀, C the translation to the model's centre at P₀
(rotation about the object's centre), ξ = (ρ, ω) as in lift_nb.refine.se3.

Two solvers (``TrackRefineConfig.solver``), measured in benchmarks/frame_cost.py:

* ``"lm"`` (the default): Levenberg–Marquardt on the residual vector (rgb − L·M per pixel,
  √w_mask · (alpha − M)), its Jacobian columns by forward differences of renders (a render is cheap:
  forward only, no backward pass); a step is kept only when it lowers the cost, else the damping
  grows. Without ``along_ray`` it solves for 5 parameters, the rotation and the translation across
  the viewing ray through the object: the small rig barely constrains the depth, and an unconstrained
  LM slid along it.
* ``"adam"``: Adam on ξ through the rasterizer's backward pass, the lowest-loss step kept.

Both stop once a step moves the pose less than ``converged_deg`` and ``converged_mm``.
Frames: P maps object points into the centre camera frame (obj_to_cam, metres; docs/conventions.md).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch

from ..config import ConfigNode, check_number, one_of
from ..errors import LiftDataError
from ..gaussians import Gaussians, transform
from ..geometry import rotation_angle_deg
from ..render import render
from ..timing import timed
from ..views import ViewSet
from .pose import masked_l1_dice, masked_l1_dice_per_view
from .se3 import se3_exp

SOLVERS = ("lm", "adam")
DEFAULT_ITERATIONS = {"lm": 3, "adam": 20}  # track.iterations None: the solver's own
CANDIDATES = ("model", "prediction", "centroid", "local", "global", "dense")  # the tracker's candidates against the model


@dataclass
class TrackRefineConfig(ConfigNode):
    """Pose refinement against the object model (node ``track``; see the module docstring).

    Attributes:
        candidates: the coarse poses ranked before the refinement (lift_nb.method.tracker): "model"
            (the model's points registered onto the frame's from the prediction) and any of the
            frame-to-frame hypotheses of lift_nb.method.pipeline.motion_hypotheses, from the
            previous frame's points: "dense" (full-density ICP), "local" (colored ICP), "global"
            (FPFH + RANSAC + colored ICP: the large rotations of a throw), "centroid", "prediction"
            (the constant-velocity pose itself; left out by default,
            lift_nb/method/design.md#tracking-and-mapping).
        solver: "lm" (Levenberg–Marquardt, forward-difference Jacobian; the default) or "adam". LM
            reached the same or smaller errors in a third to a half of Adam's CPU time
            (lift_nb/method/design.md#pose-solver).
        iterations: LM iterations or Adam steps; None: the solver's own default (LM 3, Adam 20).
        views: subviews of the frame used to refine (evenly spread over the grid, the objective's
            selection views left out).
        max_side: longest side of the object crops, pixels.
        mask_weight: weight of the coverage term (1 − soft Dice; LM: √weight · (alpha − mask)).
        lr: Adam's learning rate on the rotation (radians); translation at lr × translation_lr_scale.
        translation_lr_scale: see lr.
        damping: LM's starting damping λ (the step solves (JᵀJ + λ·diag(JᵀJ)) δ = −Jᵀr).
        step_deg: forward-difference step of the rotation columns, degrees.
        step_mm: forward-difference step of the translation columns, millimetres.
        converged_deg: stop once a kept step rotates the pose less than this ...
        converged_mm: ... and moves it less than this (millimetres).
        along_ray: the solver may translate along the centre camera's viewing ray through the object
            (False: only across it, as ``refine.ray_translation_scale = 0`` does frame to frame; the
            tracker re-fits the depth on the model's surface either way). Why False:
            lift_nb/method/design.md#tracking-and-mapping (alone, one bench: suite mean ADD AUC
            0.933 against 0.918, the long tea box's drift 2.73 → 4.54 mm against 3.07 → 9.95 mm).
        refine_top: how many candidates are refined: the one the objective decided on and, for k > 1,
            the next admissible ones by the photometric term, up to k, each from its own pose; the
            objective then chooses among the refined poses and the decided one as it was. Ranked
            unrefined, a candidate with the right rotation but a rough translation can lose to a
            worse one that ICP fitted closely (lift_nb/method/design.md#refine-the-best-few).
        backend: rasterizer backend.
    """

    candidates: tuple[str, ...] = ("model", "centroid", "local", "global", "dense")
    solver: str = "lm"
    iterations: int | None = None
    views: int = 12
    max_side: int = 96
    mask_weight: float = 0.5
    lr: float = 2e-3
    translation_lr_scale: float = 0.3
    damping: float = 1e-3
    step_deg: float = 0.05
    step_mm: float = 0.1
    converged_deg: float = 0.005
    converged_mm: float = 0.01
    along_ray: bool = False
    refine_top: int = 1
    backend: str = "auto"

    def check(self) -> None:
        one_of("track.solver", self.solver, SOLVERS)
        bad = [c for c in self.candidates if c not in CANDIDATES]
        if bad or "model" not in self.candidates:
            raise LiftDataError(f"track.candidates must include 'model' and be a subset of {CANDIDATES}, "
                                f"got {self.candidates!r}")
        if (self.iterations is not None and self.iterations < 0) or self.views < 1:
            raise LiftDataError("track.iterations must be >= 0 and track.views >= 1")
        if self.refine_top < 1:
            raise LiftDataError(f"track.refine_top must be >= 1, got {self.refine_top}")
        if self.max_side < 8:
            raise LiftDataError(f"track.max_side must be >= 8, got {self.max_side}")
        for name in ("lr", "damping", "step_deg", "step_mm", "translation_lr_scale"):
            check_number(f"track.{name}", getattr(self, name))
        check_number("track.mask_weight", self.mask_weight, positive=False)


@dataclass
class TrackRefineResult:
    """pose: (4, 4) refined obj_to_cam; losses: the loss (L1 + w·(1 − Dice)) of the iterates scored
    (Adam: every step; LM: the start and the end), losses[0] the start's; iterations: solver steps
    taken; stopped: "iterations" or "converged"."""

    pose: np.ndarray
    initial_loss: float
    best_loss: float
    losses: list = field(default_factory=list)
    iterations: int = 0
    stopped: str = "iterations"


def _render(model: Gaussians, pose: torch.Tensor, views: ViewSet, backend: str):
    # ambient colour only: the DC band, which a rotation leaves as it is, so the higher bands are not rotated
    return render(transform(model.with_sh_degree(0), pose), views.cam_to_centre, views.K, views.width, views.height,
                  sh_degree=0, backend=backend)


def render_loss(model: Gaussians, pose: torch.Tensor, views: ViewSet, mask_weight: float = 0.5,
                backend: str = "auto") -> torch.Tensor:
    """The loss of the module docstring, differentiable in the model and the pose.

    Args:
        model: Gaussians, object frame.
        pose: (4, 4) obj_to_cam tensor.
        views: the subviews to compare with (object crops with their masks).
        mask_weight: weight of the coverage term.
        backend: rasterizer backend.
    """
    return masked_l1_dice(_render(model, pose, views, backend), views, mask_weight)


def model_loss(model: Gaussians, pose: np.ndarray, views: ViewSet, mask_weight: float = 0.5,
               backend: str = "auto", per_view: bool = False):
    """The loss of the module docstring at one pose, without gradients.

    Args:
        model: the model's Gaussians, object frame.
        pose: (4, 4) obj_to_cam.
        views: the frame's subviews (object crops; their masks are the frame's).
        mask_weight: weight of the coverage term.
        backend: rasterizer backend.
        per_view: also return each view's own loss.

    Returns:
        The loss (float); with per_view, (the loss, (V,) float64 numpy: each view's loss).
    """
    pose = _check_pose(pose)
    with torch.no_grad():
        out = _render(model.detach().to(dtype=torch.float32), torch.as_tensor(pose, dtype=torch.float32), views,
                      backend)
        loss = float(masked_l1_dice(out, views, mask_weight))
        if per_view:
            return loss, masked_l1_dice_per_view(out, views, mask_weight).double().numpy()
    return loss


def _check_pose(pose) -> np.ndarray:
    pose = np.asarray(pose, dtype=np.float64)
    if pose.shape != (4, 4) or not np.all(np.isfinite(pose)):
        raise LiftDataError(f"a pose must be a finite (4, 4) matrix, got shape {pose.shape}")
    return pose


def _centred(pose0: np.ndarray, centre_obj: np.ndarray):
    """ξ ↦ P(ξ) = C · exp(ξ) · C⁻¹ · P₀ (float64 numpy in, float64 torch out), C at the model's centre."""
    c = torch.as_tensor(pose0[:3, :3] @ centre_obj + pose0[:3, 3], dtype=torch.float64)
    C, Ci = torch.eye(4, dtype=torch.float64), torch.eye(4, dtype=torch.float64)
    C[:3, 3], Ci[:3, 3] = c, -c
    P0 = torch.as_tensor(pose0, dtype=torch.float64)
    return lambda xi: C @ se3_exp(xi) @ Ci @ P0


def _residuals(model: Gaussians, pose: torch.Tensor, views: ViewSet, cfg: TrackRefineConfig, with_loss: bool = False):
    """The least-squares residuals at a pose (and, with_loss, the L1 + Dice loss of the same render:
    what model_loss returns there, without rendering again)."""
    out = _render(model, pose.to(torch.float32), views, cfg.backend)
    rgb = (out.rgb - views.images * views.masks[..., None]).reshape(-1)
    cover = (out.alpha - views.masks.to(out.alpha.dtype)).reshape(-1) * cfg.mask_weight ** 0.5
    r = torch.cat([rgb, cover]).double()
    return (r, float(masked_l1_dice(out, views, cfg.mask_weight))) if with_loss else r


def _iterations(cfg: TrackRefineConfig) -> int:
    return DEFAULT_ITERATIONS[cfg.solver] if cfg.iterations is None else cfg.iterations


def _moved_less(a: np.ndarray, b: np.ndarray, cfg: TrackRefineConfig) -> bool:
    d = np.linalg.inv(a) @ b
    return rotation_angle_deg(d[:3, :3]) < cfg.converged_deg and np.linalg.norm(d[:3, 3]) * 1000 < cfg.converged_mm


def _viewing_ray(pose0: np.ndarray, centre_obj: np.ndarray) -> np.ndarray:
    """(3,) unit vector: the centre camera's viewing ray through the object's centre at pose0."""
    ray = pose0[:3, :3] @ centre_obj + pose0[:3, 3]
    return ray / max(np.linalg.norm(ray), 1e-12)


def _ray_basis(pose0: np.ndarray, centre_obj: np.ndarray, along_ray: bool) -> torch.Tensor:
    """(6, k) float64 B with ξ = B·u: every direction (k = 6), or without along_ray only the translations
    across the centre camera's viewing ray through the object, with every rotation (k = 5)."""
    if along_ray:
        return torch.eye(6, dtype=torch.float64)
    ray = _viewing_ray(pose0, centre_obj)
    a = np.cross(ray, [1.0, 0.0, 0.0] if abs(ray[0]) < 0.9 else [0.0, 1.0, 0.0])
    a /= np.linalg.norm(a)
    B = np.zeros((6, 5))
    B[:3, 0], B[:3, 1], B[3:, 2:] = a, np.cross(ray, a), np.eye(3)
    return torch.as_tensor(B)


def _solve_lm(model, views, pose0, cfg: TrackRefineConfig):
    centre = model.means.double().mean(0).numpy()
    at, B = _centred(pose0, centre), _ray_basis(pose0, centre, cfg.along_ray)
    k = B.shape[1]
    steps = torch.as_tensor(np.r_[np.full(k - 3, cfg.step_mm / 1000), np.full(3, np.radians(cfg.step_deg))])
    u, unit = torch.zeros(k, dtype=torch.float64), torch.eye(k, dtype=torch.float64)
    start = at(B @ u)
    r, loss = _residuals(model, start, views, cfg, with_loss=True)
    cost, lam, poses, stopped = float(r @ r), cfg.damping, [start.numpy()], "iterations"
    losses = [loss, loss]  # the L1 + Dice loss of the start and of the last kept iterate
    for _ in range(_iterations(cfg)):
        J = torch.stack([(_residuals(model, at(B @ (u + steps[j] * unit[j])), views, cfg) - r) / steps[j]
                         for j in range(k)], 1)
        H, g = J.T @ J, J.T @ r
        while True:  # a step that does not lower the cost is not taken: more damping (Marquardt: λ · diag(JᵀJ))
            delta = -torch.linalg.solve(H + lam * torch.diag(H.diagonal().clamp_min(1e-12)), g)
            r_new, loss_new = _residuals(model, at(B @ (u + delta)), views, cfg, with_loss=True)
            if float(r_new @ r_new) < cost or lam > 1e6:
                break
            lam *= 10
        if not float(r_new @ r_new) < cost:
            stopped = "converged"
            break
        u, r, cost, lam, losses[1] = u + delta, r_new, float(r_new @ r_new), lam / 10, loss_new
        poses.append(at(B @ u).numpy())
        if _moved_less(poses[-2], poses[-1], cfg):
            stopped = "converged"
            break
    # the least-squares cost falls at every kept step, so the last iterate is the solver's answer; the
    # start and the end are scored on the L1 + Dice loss the tracker's objective uses (from the renders
    # the residuals were taken from)
    return [poses[0], poses[-1]], losses, len(poses) - 1, stopped


def _solve_adam(model, views, pose0, cfg: TrackRefineConfig):
    centre = model.means.double().mean(0).numpy()
    at = _centred(pose0, centre)
    ray = torch.as_tensor(_viewing_ray(pose0, centre))
    rho = torch.zeros(3, dtype=torch.float64, requires_grad=True)
    omega = torch.zeros(3, dtype=torch.float64, requires_grad=True)
    opt = torch.optim.Adam([{"params": [omega], "lr": cfg.lr},
                            {"params": [rho], "lr": cfg.lr * cfg.translation_lr_scale}], betas=(0.9, 0.99))
    poses, losses, stopped = [], [], "iterations"
    iterations = _iterations(cfg)
    for step in range(iterations + 1):
        # the rig resolves depth along the viewing ray far worse than across it: without along_ray the
        # depth is left to the geometry (lift_nb/refine/design.md#depth-along-the-ray)
        rho_used = rho if cfg.along_ray else rho - (rho @ ray) * ray
        P = at(torch.cat([rho_used, omega]))
        loss = render_loss(model, P.to(torch.float32), views, cfg.mask_weight, cfg.backend)
        poses.append(P.detach().numpy())
        losses.append(float(loss.detach()))
        if step == iterations or (step > 0 and _moved_less(poses[-2], poses[-1], cfg)):
            stopped = "iterations" if step == iterations else "converged"
            break
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
    return poses, losses, len(poses) - 1, stopped


@timed("track_refine")
def refine_pose_against_model(model: Gaussians, views: ViewSet, pose_init: np.ndarray,
                              config: TrackRefineConfig | None = None) -> TrackRefineResult:
    """Refine obj_to_cam so that the model rendered at it reproduces `views` (module docstring).

    Args:
        model: the object model's Gaussians (object frame), fixed.
        views: the frame's subviews used to refine (object crops with the frame's masks).
        pose_init: (4, 4) starting obj_to_cam (from the coarse registration).
        config: settings.

    Returns:
        TrackRefineResult with the pose of the lowest loss among the solver's iterates (the start
        included, so the result never scores worse than the start on these views).

    Raises:
        LiftDataError: an empty model or a non-finite / non-(4, 4) pose.
    """
    cfg = config or TrackRefineConfig()
    pose0 = _check_pose(pose_init)
    if len(model) == 0:
        raise LiftDataError("pose refinement against the model needs a non-empty model")
    g = model.detach().to(dtype=torch.float32)
    from ..fitting.threads import torch_threads

    with torch_threads(1):
        poses, losses, iterations, stopped = (_solve_lm if cfg.solver == "lm" else _solve_adam)(g, views, pose0, cfg)
    best = int(np.argmin(losses))
    return TrackRefineResult(pose=poses[best], initial_loss=losses[0], best_loss=losses[best], losses=losses,
                             iterations=iterations, stopped=stopped)


__all__ = ["CANDIDATES", "SOLVERS", "TrackRefineConfig", "TrackRefineResult", "model_loss", "refine_pose_against_model",
           "render_loss"]
