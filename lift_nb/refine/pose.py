"""Photometric pose refinement by joint rasterisation (paper §3.3, supplementary).

The current frame's Gaussians G_{t+1} are moved back into frame t by A(ξ) = inv(rel) and rendered
together with the previous frame's Gaussians G_t. When the motion is right the two sets coincide and
the union reproduces the subviews L_t; a wrong motion shows as a ghosted double image and a coverage
error. We minimise

    loss(ξ) = mean |render_rgb(G_t ∪ A(ξ) G_{t+1}) − L_t·M_t| + w_mask · (1 − Dice(render_alpha, M_t))

over the subviews (ambient colour only: SH degree 0), and keep the pose of the minimum-loss step.

Parametrisation: A(ξ) = C · exp(ξ) · C⁻¹ · A₀, with C the translation to G_t's centroid (rotation about
the object's centre) and ξ = (ρ, ω) the se(3) vector of lift_nb.refine.se3; the coarse estimate A₀ is
the start (ξ = 0). Frames: every motion is in the centre-camera frame (metres); rel maps frame-t points
onto frame-t+1 points (docs/conventions.md).

Departures from the paper / reference code (lift6dof-paper-and-code.md §2.8), one line each; the
reasons and the measured numbers are in lift_nb/refine/design.md:

* the start is not randomly perturbed, so runs repeat. Why: lift_nb/refine/design.md#parametrisation
* `supervision="both"` (L_t and L_{t+1}, like the code; the paper's equation is "t").
  Why: lift_nb/refine/design.md#supervision
* appearance (SH DC, log-scales, opacities, quaternions) is optimised, as the paper says, at the code's
  configured rates (the code updates only ξ: `optimise_appearance=False`). Why: lift_nb/refine/design.md#appearance
* the learning rate really decays ×0.1 every 20 steps. Why: lift_nb/refine/design.md#learning-rate-decay
* no per-image standardisation; the soft Dice is against the true masks. Why: lift_nb/refine/design.md#loss
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import torch

from ..config import ConfigNode, one_of, seed_of
from ..errors import LiftDataError
from ..gaussians import Gaussians, transform
from ..render import render
from ..views import ViewSet
from .se3 import se3_exp

SUPERVISION = ("t", "t+1", "both")


@dataclass
class RefineConfig(ConfigNode):
    """Pose refinement settings (node ``refine`` of the method's tree; presets in lift_nb.method.presets).

    Why each default: lift_nb/refine/design.md.

    Attributes:
        max_side: longest side of the refinement views (object crop of both frames), pixels; None:
            the full subviews.
    """

    steps: int = 400  # optimisation steps (paper 400)
    lr: float = 1e-3  # base learning rate (rotation)
    translation_lr_scale: float = 0.1  # translation lr = lr × this
    opacity_lr_scale: float = 0.5  # opacity lr = lr × this
    appearance_lr_scale: float = 0.1  # colour, scale, quaternion lr = lr × this (the reference's intended 1e-4)
    decay_every: int = 20  # StepLR period in steps ...
    decay_gamma: float = 0.1  # ... and factor
    supervision: str = "both"  # "both" (L_t + L_{t+1}), "t" (the paper's equation), "t+1"; see design.md#supervision
    optimise_appearance: bool = True  # paper: also colour, scales, opacities, quats; False: pose only
    mask_weight: float = 0.5  # weight of the soft-Dice coverage term
    views_per_step: int | None = None  # random subviews per step (None: all)
    backend: str = "auto"  # rasterizer backend
    torch_threads: int | None = 1  # torch intra-op threads while refining (None: leave alone); see design.md#threads
    max_side: int | None = None
    stop_below: float | None = 1e-6  # on fixed views: stop once the decayed rates bound all later pose updates below this
    select_every: int = 5  # with selection views: the pose is scored on them every this many steps (and at the end)
    converged_deg: float | None = 0.01  # with selection views: stop when a check moved the pose less than this ...
    converged_mm: float = 0.02  # ... in rotation (degrees) and this in translation (mm), and did not lower the score
    ray_translation_scale: float = 1.0  # translation along the viewing ray to the object × this (0: depth from the coarse pose)
    seed: int | None = None

    def check(self) -> None:
        one_of("refine.supervision", self.supervision, SUPERVISION)
        if self.steps < 0:
            raise LiftDataError(f"refine.steps must be >= 0, got {self.steps}")
        if self.views_per_step is not None and self.views_per_step < 1:
            raise LiftDataError(f"refine.views_per_step must be >= 1 or None, got {self.views_per_step}")
        if self.max_side is not None and self.max_side < 8:
            raise LiftDataError(f"refine.max_side must be >= 8 or None, got {self.max_side}")
        if not self.lr > 0 or self.decay_every < 1 or not 0 < self.decay_gamma <= 1:
            raise LiftDataError("refine.lr must be > 0, decay_every >= 1 and decay_gamma in (0, 1]")
        if not 0 <= self.ray_translation_scale <= 1:
            raise LiftDataError(f"refine.ray_translation_scale must be in [0, 1], got {self.ray_translation_scale}")
        if self.select_every < 1:
            raise LiftDataError(f"refine.select_every must be >= 1, got {self.select_every}")


@dataclass
class RefineResult:
    """rel: (4, 4) refined frame-t → frame-t+1 motion (centre-camera frame). losses: per step (on
    that step's views); best_step: the step whose pose was kept (0 = the coarse pose itself).

    With selection views: selection_losses {step: loss of that step's pose on the fixed selection
    views}; the kept step is the one with the lowest of those, and initial_loss / best_loss are
    selection losses. stopped: "steps" (ran them all), "settled" (the decayed rates could no longer
    move the pose) or "converged" (a check moved the pose less than converged_deg / converged_mm
    without lowering the selection loss)."""

    rel: np.ndarray
    losses: list[float]
    best_step: int
    initial_loss: float
    best_loss: float
    seconds: float
    rel_history: list[np.ndarray] = field(default_factory=list, repr=False)
    selection_losses: dict = field(default_factory=dict)
    stopped: str = "steps"


def _translation(c: torch.Tensor) -> torch.Tensor:
    T = torch.eye(4, dtype=c.dtype)
    T[:3, 3] = c
    return T


def masked_l1_dice(out, views: ViewSet, mask_weight: float) -> torch.Tensor:
    """mean |rgb − L·M| + w_mask · (1 − soft Dice(alpha, M)) of a render against the views (the
    refinement's loss; also the pose against the model's and the model's at keyframes)."""
    target = views.images * views.masks[..., None]
    l1 = (out.rgb - target).abs().mean()
    inter = (out.alpha * views.masks).sum()
    dice = 1 - 2 * inter / (out.alpha.sum() + views.masks.sum() + 1e-6)
    return l1 + mask_weight * dice


def masked_l1_dice_per_view(out, views: ViewSet, mask_weight: float) -> torch.Tensor:
    """(V,) the loss of :func:`masked_l1_dice` of each view on its own. Their spread is what the
    objective reads as its own noise (lift_nb/method/design.md#knife-edges): the views of one frame
    see the same pose through independent pixels, gains and calibration errors."""
    masks = views.masks.to(out.alpha.dtype)
    target = views.images * masks[..., None]
    l1 = (out.rgb - target).abs().mean(dim=(1, 2, 3))
    inter = (out.alpha * masks).sum(dim=(1, 2))
    dice = 1 - 2 * inter / (out.alpha.sum(dim=(1, 2)) + masks.sum(dim=(1, 2)) + 1e-6)
    return l1 + mask_weight * dice


def _joint_loss(fixed: Gaussians, moving: Gaussians, A: torch.Tensor, views: ViewSet, cfg: RefineConfig,
                per_view: bool = False):
    union = Gaussians.cat([fixed, transform(moving, A)])
    out = render(union, views.cam_to_centre, views.K, views.width, views.height, sh_degree=0, backend=cfg.backend)
    if per_view:
        return masked_l1_dice(out, views, cfg.mask_weight), masked_l1_dice_per_view(out, views, cfg.mask_weight)
    return masked_l1_dice(out, views, cfg.mask_weight)


def _supervised_parts(prev: Gaussians, curr: Gaussians, views_prev: ViewSet | None, views_curr: ViewSet | None,
                      rel: np.ndarray, cfg: RefineConfig) -> list[tuple]:
    """(fixed set, moving set, A, views) per frame the supervision scores, float32 and detached:
    frame t's views with G_t fixed and G_{t+1} moved by A = inv(rel) ("t", "both"), frame t+1's
    with the roles swapped, A = rel ("t+1", "both"). Shared by :func:`joint_loss` and
    :func:`apart_loss`.

    Raises:
        LiftDataError: an unknown supervision, missing views for it, or a non-finite / non-(4, 4) `rel`.
    """
    if cfg.supervision not in SUPERVISION:
        raise LiftDataError(f"supervision must be one of {SUPERVISION}, got {cfg.supervision!r}")
    need_prev, need_curr = cfg.supervision in ("t", "both"), cfg.supervision in ("t+1", "both")
    if (need_prev and views_prev is None) or (need_curr and views_curr is None):
        raise LiftDataError(f"supervision {cfg.supervision!r} needs the views of both frames it names")
    rel = np.asarray(rel, dtype=np.float64)
    if rel.shape != (4, 4) or not np.all(np.isfinite(rel)):
        raise LiftDataError(f"rel must be a finite (4, 4) motion, got shape {rel.shape}")
    fixed, moving = prev.detach().to(dtype=torch.float32), curr.detach().to(dtype=torch.float32)
    A = torch.as_tensor(np.linalg.inv(rel), dtype=torch.float32)
    return ([(fixed, moving, A, views_prev)] if need_prev else []) + \
        ([(moving, fixed, torch.linalg.inv(A), views_curr)] if need_curr else [])


def _apart_loss_per_view(moving: Gaussians, A: torch.Tensor, views: ViewSet, cfg: RefineConfig) -> torch.Tensor:
    """(V,) one frame's Gaussians moved by A and rendered alone into the other frame's views: the L1
    of colour where they land on the object, Σ M·|rgb − alpha·L| / Σ alpha·M (rgb is premultiplied,
    on a black background). A view they miss altogether scores 1, the largest L1. No coverage term:
    with the share of alpha off the mask added, a tumble's frame ranked a motion 11° off above one
    2° off (lift_nb/method/design.md#fast-tumbles); the objective's geometric term keeps a set from
    being moved off the object."""
    out = render(transform(moving, A), views.cam_to_centre, views.K, views.width, views.height, sh_degree=0,
                 backend=cfg.backend)
    m = views.masks.to(out.alpha.dtype)
    covered = (out.alpha * m).sum(dim=(1, 2))
    err = (out.rgb - out.alpha[..., None] * views.images).abs().mean(-1)
    return torch.where(covered > 1e-6, (m * err).sum(dim=(1, 2)) / covered.clamp_min(1e-6), torch.ones_like(covered))


def apart_loss(prev: Gaussians, curr: Gaussians, views_prev: ViewSet | None, views_curr: ViewSet | None,
               rel: np.ndarray, config: RefineConfig | None = None, per_view: bool = False):
    """A motion scored with each frame's Gaussians rendered alone into the other frame's views:
    inv(rel)·G_{t+1} into frame t's and, for supervision "t+1"/"both", rel·G_t into frame t+1's.

    Unlike :func:`joint_loss` (the union G_t ∪ inv(rel)·G_{t+1}, what the refinement minimises), no
    set can hide behind the other: on a fast tumble the union preferred motions 10–20° short of the
    true one and the truth scored worst of the near candidates, while this term ranked the truth
    first on every frame measured (lift_nb/method/design.md#fast-tumbles).

    Args and returns: as :func:`joint_loss` (the loss of :func:`_apart_loss_per_view`, the views'
    mean summed over the supervised frames; per_view as there).
    """
    from ..fitting.threads import torch_threads

    cfg = config or RefineConfig()
    parts = _supervised_parts(prev, curr, views_prev, views_curr, rel, cfg)
    with torch.no_grad(), torch_threads(cfg.torch_threads):
        results = [_apart_loss_per_view(moving, A, views, cfg) for _, moving, A, views in parts]
    total = float(sum(float(r.mean()) for r in results))
    if not per_view:
        return total
    return total, len(results) * np.concatenate([r.double().numpy() for r in results])


def joint_loss(prev: Gaussians, curr: Gaussians, views_prev: ViewSet | None, views_curr: ViewSet | None,
               rel: np.ndarray, config: RefineConfig | None = None, per_view: bool = False):
    """The refinement objective at one motion, without gradients: how well G_t ∪ inv(rel)·G_{t+1}
    (and, for supervision "t+1"/"both", rel·G_t ∪ G_{t+1}) reproduce the given subviews.

    Used to rank motion hypotheses (e.g. the constant-velocity prediction against the registration
    results) by the quantity the refinement minimises. Same arguments as :func:`refine_relative_pose`;
    every given view is used (pass a fixed subset for speed: the ranking must not depend on sampling).

    Returns:
        The loss (L1 + w_mask·(1 − Dice)), summed over the supervised frames; with per_view, the pair
        (that loss, (V,) float64 numpy: each supervised view's own loss × the number of supervised
        frames, frame t's views first). The factor puts the views' mean on the scale of the summed
        loss, so that a gap between two summed losses and the standard error of the views' mean
        difference (method.objective.blend_weights) are in one unit with one frame or two.

    Raises:
        LiftDataError: an unknown supervision, missing views for it, or a non-finite / non-(4, 4) `rel`.
    """
    from ..fitting.threads import torch_threads

    cfg = config or RefineConfig()
    parts = _supervised_parts(prev, curr, views_prev, views_curr, rel, cfg)
    with torch.no_grad(), torch_threads(cfg.torch_threads):
        results = [_joint_loss(*part, cfg, per_view=per_view) for part in parts]
    if not per_view:
        return float(sum(float(r) for r in results))
    return (float(sum(float(r[0]) for r in results)),
            len(results) * np.concatenate([r[1].double().numpy() for r in results]))


def refine_relative_pose(prev: Gaussians, curr: Gaussians, views_prev: ViewSet, views_curr: ViewSet | None,
                         rel_init: np.ndarray, config: RefineConfig | None = None,
                         callback=None, selection: tuple[ViewSet | None, ViewSet | None] | None = None) -> RefineResult:
    """Refine the relative motion rel (frame t → t+1) by joint rasterisation.

    Args:
        prev: G_t, frame-t Gaussians (kept fixed), centre-camera frame.
        curr: G_{t+1}, frame-t+1 Gaussians (ambient colour and shape optimised on a copy).
        views_prev: subviews of frame t (needed for supervision "t"/"both").
        views_curr: subviews of frame t+1 (needed for "t+1"/"both"; may be None for "t").
        rel_init: (4, 4) coarse motion, e.g. from registration.
        config: settings (default: the paper preset).
        callback: optional f(step, loss, rel (4, 4) numpy) called after every step.
        selection: (frame-t views, frame-t+1 views) kept out of the optimisation (pass views that
            `views_prev` / `views_curr` do not contain). When given, the pose is scored on them with
            :func:`joint_loss` (the original appearance of `curr`, so scores compare poses only)
            every ``select_every`` steps and at the last step; the lowest-scoring pose is kept and
            the run stops on convergence (see RefineResult.stopped). When None, the kept pose is
            the one of the lowest step loss (the paper).

    Returns:
        RefineResult with the kept motion (centre-camera frame, frame t → t+1).

    Raises:
        LiftDataError: an unknown supervision, missing views for it, or an empty Gaussian set.

    Torch runs with ``config.torch_threads`` intra-op threads (default 1). Why: lift_nb/refine/design.md#threads
    """
    from ..fitting.threads import torch_threads

    with torch_threads((config or RefineConfig()).torch_threads):
        return _refine(prev, curr, views_prev, views_curr, rel_init, config or RefineConfig(), callback, selection)


ADAM_BETAS = (0.9, 0.99)


def adam_step_bound(betas: tuple[float, float] = ADAM_BETAS) -> float:
    """The most one Adam step can move a coordinate, in units of its learning rate.

    |m_t| ≤ (1 − β1) Σ β1^i |g_{t−i}| and, by Cauchy–Schwarz against v_t = (1 − β2) Σ β2^i g², the
    ratio |m_t| / sqrt(v_t) is at most (1 − β1) / sqrt((1 − β2)(1 − β1²/β2)); the bias corrections
    only shrink it after the first steps. About 2.35 for (0.9, 0.99).

    >>> round(adam_step_bound(), 3)
    2.345
    """
    b1, b2 = betas
    return (1 - b1) / ((1 - b2) * (1 - b1 * b1 / b2)) ** 0.5


def remaining_pose_update(step: int, cfg: RefineConfig) -> float:
    """An upper bound on how far all later steps can still move any pose coordinate (rad or m):
    the scheduled pose learning rates from `step` to the last step, times :func:`adam_step_bound`.

    >>> cfg = RefineConfig(steps=400, lr=1e-3, decay_every=20, decay_gamma=0.1, translation_lr_scale=0.1)
    >>> remaining_pose_update(80, cfg) > 1e-6 > remaining_pose_update(100, cfg)
    True
    """
    scale = max(1.0, cfg.translation_lr_scale) * adam_step_bound()
    return float(sum(cfg.lr * scale * cfg.decay_gamma ** (j // cfg.decay_every) for j in range(step, cfg.steps)))


def _settled(step: int, cfg: RefineConfig, n_views: int) -> bool:
    """Whether the remaining steps cannot change the result by more than ``cfg.stop_below``.

    Only when every step renders the same views (``views_per_step`` None or all of them, as the
    paper does): later steps then move the pose, and with the same decayed rates the appearance, so
    little that their losses equal the last one's up to near-ties, and the min-loss pose is the same
    to ``stop_below``. With random view subsets the losses of later steps differ by which views they
    drew, so every step is run.
    """
    same_views = cfg.views_per_step is None or cfg.views_per_step >= n_views
    return cfg.stop_below is not None and same_views and remaining_pose_update(step, cfg) < cfg.stop_below


def _pose_change(a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
    """(degrees, mm) between two motions."""
    from ..geometry import rotation_angle_deg

    d = np.linalg.inv(a) @ b
    return float(rotation_angle_deg(d[:3, :3])), float(np.linalg.norm(d[:3, 3]) * 1000)


def _refine(prev, curr, views_prev, views_curr, rel_init, cfg: RefineConfig, callback, selection=None) -> RefineResult:
    if cfg.supervision not in SUPERVISION:
        raise LiftDataError(f"supervision must be one of {SUPERVISION}, got {cfg.supervision!r}")
    if cfg.supervision in ("t+1", "both") and views_curr is None:
        raise LiftDataError(f"supervision {cfg.supervision!r} needs the current frame's views")
    if len(prev) == 0 or len(curr) == 0:
        raise LiftDataError("pose refinement needs non-empty Gaussian sets")
    t_start = time.perf_counter()
    dtype = torch.float32
    gen = torch.Generator().manual_seed(seed_of(cfg.seed))
    fixed = prev.detach().to(dtype=dtype)
    moving = curr.detach().to(dtype=dtype).clone()
    A0 = torch.as_tensor(np.linalg.inv(np.asarray(rel_init, dtype=np.float64)), dtype=dtype)
    c = fixed.means.mean(0).detach()
    Cm, Ci = _translation(c), _translation(-c)
    ray = c / c.norm().clamp_min(1e-9)  # the centre camera's viewing ray through the object's centre
    keep_ray = float(cfg.ray_translation_scale)

    rho = torch.zeros(3, dtype=dtype, requires_grad=True)
    omega = torch.zeros(3, dtype=dtype, requires_grad=True)
    groups = [{"params": [omega], "lr": cfg.lr}, {"params": [rho], "lr": cfg.lr * cfg.translation_lr_scale}]
    if cfg.optimise_appearance:
        dc = moving.sh[:, :1].clone().requires_grad_(True)
        rest = moving.sh[:, 1:].clone()
        moving.log_scales.requires_grad_(True)
        moving.quats.requires_grad_(True)
        moving.opacity_logits.requires_grad_(True)
        groups += [{"params": [dc, moving.log_scales, moving.quats], "lr": cfg.lr * cfg.appearance_lr_scale},
                   {"params": [moving.opacity_logits], "lr": cfg.lr * cfg.opacity_lr_scale}]
    opt = torch.optim.AdamW(groups, betas=ADAM_BETAS, weight_decay=0.0)
    sched = torch.optim.lr_scheduler.StepLR(opt, step_size=cfg.decay_every, gamma=cfg.decay_gamma)

    def current_moving() -> Gaussians:
        if not cfg.optimise_appearance:
            return moving
        return Gaussians(moving.means, moving.quats, moving.log_scales, moving.opacity_logits,
                         torch.cat([dc, rest], 1))

    def pick(vs: ViewSet) -> ViewSet:
        if cfg.views_per_step is None or cfg.views_per_step >= len(vs):
            return vs
        return vs.subset(torch.randperm(len(vs), generator=gen)[: cfg.views_per_step])

    def score(rel: np.ndarray) -> float:
        return joint_loss(prev, curr, selection[0], selection[1], rel, cfg)

    scores: dict = {}
    stopped = "steps"
    losses, history = [], []
    for step in range(cfg.steps + 1):
        # The rig resolves depth along the viewing ray far worse than across it (design.md#depth-along-the-ray)
        rho_used = rho if keep_ray == 1.0 else rho - (1.0 - keep_ray) * (rho @ ray) * ray
        A = Cm @ se3_exp(torch.cat([rho_used, omega])) @ Ci @ A0
        loss = torch.zeros((), dtype=dtype)
        g = current_moving()
        if cfg.supervision in ("t", "both"):
            loss = loss + _joint_loss(fixed, g, A, pick(views_prev), cfg)
        if cfg.supervision in ("t+1", "both"):
            # The same alignment seen from frame t+1: move G_t forward by rel = inv(A).
            loss = loss + _joint_loss(g, fixed, torch.linalg.inv(A), pick(views_curr), cfg)
        losses.append(float(loss.detach()))
        history.append(torch.linalg.inv(A.detach()).double().numpy())
        if callback is not None:
            callback(step, losses[-1], history[-1])
        last = step == cfg.steps
        if selection is not None and (step % cfg.select_every == 0 or last):
            best_before = min(scores.values()) if scores else np.inf
            previous = max(scores) if scores else None
            scores[step] = score(history[-1])
            if previous is not None and cfg.converged_deg is not None and scores[step] >= best_before:
                deg, mm = _pose_change(history[previous], history[-1])
                if deg < cfg.converged_deg and mm < cfg.converged_mm:
                    stopped = "converged"
                    break
        if last:
            break
        if _settled(step, cfg, len(views_prev)):
            if selection is not None and step not in scores:
                scores[step] = score(history[-1])
            stopped = "settled"
            break  # the last pose is evaluated, not stepped past
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        sched.step()
        if cfg.optimise_appearance:
            with torch.no_grad():
                moving.quats /= moving.quats.norm(dim=-1, keepdim=True).clamp_min(1e-12)
    if selection is not None:
        best = min(scores, key=scores.get)
        initial, best_loss = scores[0], scores[best]
    else:
        best = int(np.argmin(losses))
        initial, best_loss = losses[0], losses[best]
    return RefineResult(rel=history[best], losses=losses, best_step=best, initial_loss=initial,
                        best_loss=best_loss, seconds=time.perf_counter() - t_start, rel_history=history,
                        selection_losses=scores, stopped=stopped)
