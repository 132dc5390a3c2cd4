"""Online training of one frame's Gaussians against its subviews (paper §3.2 and supplementary).

Pure pieces first (losses, PSNR, the per-step constraints, the SH unfreezing rule), then
:class:`GaussianOptimizer` (parameter tensors + AdamW, with pruning that rebuilds the optimiser state)
and :func:`train_gaussians`, the loop.

The constraints act on whatever tensors the optimiser holds *now* (:meth:`GaussianOptimizer.params`);
pruning swaps the tensors in the optimiser and in ``params`` together, so the clamp keeps working (the
authors' code loses it after its first densification step). Why and the other departures (rates,
schedule, pruning without densification): lift_nb/fitting/design.md#training.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
import torch

from ..config import seed_of
from ..errors import LiftDataError
from ..gaussians.container import Gaussians
from ..gaussians.quaternion import normalize_quat
from ..geometry import bounding_box_diagonal
from ..lightfield import LightField
from ..render import render
from .config import GaussiansConfig, TrainConfig
from .threads import torch_threads
from .views import ViewSet, object_crop_box, prepare_views, split_views

GEOMETRY_FIELDS = ("means", "quats", "log_scales", "opacity_logits")


# ---- losses and metrics -------------------------------------------------------------------------
def masked_l1(rgb: torch.Tensor, target: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Mean |rgb − target| over the object pixels (all channels).

    Args:
        rgb, target: (V, H, W, 3); mask: (V, H, W) bool.
    """
    m = mask.unsqueeze(-1).to(rgb.dtype)
    return ((rgb - target).abs() * m).sum() / (3.0 * m.sum()).clamp_min(1.0)


def soft_dice_loss(alpha: torch.Tensor, mask: torch.Tensor, eps: float = 1e-6) -> torch.Tensor:
    """1 − 2·Σ(α·M) / (Σα + ΣM + eps) over all pixels of all views."""
    m = mask.to(alpha.dtype)
    return 1.0 - 2.0 * (alpha * m).sum() / (alpha.sum() + m.sum() + eps)


def alpha_bce_loss(alpha: torch.Tensor, mask: torch.Tensor, eps: float = 1e-4) -> torch.Tensor:
    """Mean binary cross-entropy of the rendered alpha (clamped to [eps, 1 − eps]) against the mask."""
    a = alpha.clamp(eps, 1.0 - eps)
    m = mask.to(alpha.dtype)
    return -(m * torch.log(a) + (1 - m) * torch.log(1 - a)).mean()


def training_loss(rgb, alpha, target, mask, config: TrainConfig) -> torch.Tensor:
    """l1_weight · masked L1 + mask_weight · (soft Dice or BCE of alpha against the mask)."""
    mask_term = soft_dice_loss(alpha, mask) if config.mask_loss == "dice" else alpha_bce_loss(alpha, mask)
    return config.l1_weight * masked_l1(rgb, target, mask) + config.mask_weight * mask_term


def masked_psnr(rgb: torch.Tensor, target: torch.Tensor, mask: torch.Tensor) -> float:
    """PSNR (dB, peak 1) of the squared error pooled over all object pixels and channels of all views."""
    m = mask.unsqueeze(-1).to(rgb.dtype)
    mse = float((((rgb - target) ** 2) * m).sum() / (3.0 * m.sum()).clamp_min(1.0))
    return float("inf") if mse == 0 else -10.0 * math.log10(mse)


# ---- the per-step constraints and schedules -----------------------------------------------------
def object_diagonal(means: torch.Tensor) -> float:
    """Length of the diagonal of the axis-aligned bounding box of the means, metres."""
    if len(means) == 0:
        raise LiftDataError("no Gaussians: the object diagonal is undefined")
    return bounding_box_diagonal(means)


def log_scale_bounds(diagonal: float, bounds: tuple[float, float]) -> tuple[float, float]:
    """(log lo·d, log hi·d): the clamp range of the log-scales."""
    d = max(diagonal, 1e-9)
    return math.log(bounds[0] * d), math.log(bounds[1] * d)


@torch.no_grad()
def apply_constraints_(params: dict[str, torch.Tensor], log_lo: float, log_hi: float) -> None:
    """In place, on the given (current) tensors: unit quaternions, log-scales clamped to [log_lo, log_hi]."""
    params["quats"].copy_(normalize_quat(params["quats"]))
    params["log_scales"].clamp_(log_lo, log_hi)


def sh_degree_trained(step: int, every: int, max_degree: int) -> int:
    """Highest SH degree whose coefficients train at `step` (−1: none yet): degree l from (l + 1)·every."""
    return min(max_degree, step // every - 1)


def lr_factor(step: int, steps: int, schedule: str) -> float:
    """Multiplier of every learning rate at `step`: 1 ("constant") or a cosine from 1 to 0.01."""
    if schedule == "constant" or steps <= 1:
        return 1.0
    return 0.01 + 0.99 * 0.5 * (1.0 + math.cos(math.pi * step / (steps - 1)))


def loss_converged(losses, window: int, rel_tol: float) -> bool:
    """Whether a loss curve has converged: mean(last `window`) ≥ (1 − rel_tol) · mean(the `window` before).

    Args:
        losses: the per-step losses of one stationary stretch of training (same SH degrees trained,
            no pruning in between), oldest first.
        window: W ≥ 1; fewer than 2W losses are never converged.
        rel_tol: relative improvement below which the curve counts as converged.

    The per-step losses are of random view subsets, hence noisy; averaging W of them on each side
    keeps one lucky or unlucky step from deciding (design.md#early-stopping).

    >>> loss_converged([1.0] * 20, 10, 0.01), loss_converged(list(range(20, 0, -1)), 10, 0.01)
    (True, False)
    """
    if window < 1 or len(losses) < 2 * window:
        return False
    before = float(np.mean(losses[-2 * window : -window]))
    last = float(np.mean(losses[-window:]))
    return before - last < rel_tol * abs(before)


# ---- parameters + optimiser ---------------------------------------------------------------------
@torch.no_grad()
def adamw_step_(param: torch.Tensor, grad: torch.Tensor, state: dict, lr: float, betas=(0.9, 0.99),
                eps: float = 1e-8, weight_decay: float = 0.0) -> None:
    """One AdamW update of `param` in place (Loshchilov & Hutter; torch.optim.AdamW's arithmetic).

    ``state`` holds "step" (int), "exp_avg" and "exp_avg_sq" (created on the first call). Why a
    function rather than ``torch.optim.AdamW``: lift_nb/fitting/design.md#adamw-as-a-function.
    """
    if "exp_avg" not in state:
        state["step"] = 0
        state["exp_avg"] = torch.zeros_like(param)
        state["exp_avg_sq"] = torch.zeros_like(param)
    b1, b2 = betas
    state["step"] += 1
    t = state["step"]
    if weight_decay:
        param.mul_(1.0 - lr * weight_decay)
    state["exp_avg"].lerp_(grad, 1.0 - b1)
    state["exp_avg_sq"].mul_(b2).addcmul_(grad, grad, value=1.0 - b2)
    denom = (state["exp_avg_sq"] / (1.0 - b2**t)).sqrt_().add_(eps)
    param.addcdiv_(state["exp_avg"], denom, value=-lr / (1.0 - b1**t))


class GaussianOptimizer:
    """The trainable tensors of one Gaussian set and their AdamW moments, per field and SH degree.

    ``params`` maps "means", "quats", "log_scales", "opacity_logits", "sh0", "sh1", ... to leaf
    tensors and ``state`` the AdamW moments of each; :meth:`prune` replaces both consistently.
    SH degree l is frozen (``requires_grad`` off, lr 0, moments untouched) until
    :meth:`set_trained_sh_degree` opens it.
    """

    def __init__(self, gaussians: Gaussians, config: TrainConfig, device=None):
        self.config = config
        g = gaussians.detach().to(device=device, dtype=torch.float32)
        self.sh_degree = g.sh_degree
        self.params: dict[str, torch.Tensor] = {name: getattr(g, name).clone() for name in GEOMETRY_FIELDS}
        for l in range(self.sh_degree + 1):
            self.params[f"sh{l}"] = g.sh[:, l * l : (l + 1) ** 2].clone()
        self.base_lr = {"means": config.lr_means, "quats": config.lr_quats, "log_scales": config.lr_log_scales,
                        "opacity_logits": config.lr_opacity}
        for l in range(self.sh_degree + 1):
            self.base_lr[f"sh{l}"] = config.lr_sh_dc if l == 0 else config.lr_sh_rest
        for name, t in self.params.items():
            t.requires_grad_(name in GEOMETRY_FIELDS)
        self.state: dict[str, dict] = {name: {} for name in self.params}
        self.trained_sh_degree = -1
        self.lr_factor = 1.0

    def gaussians(self) -> Gaussians:
        """The current Gaussians (differentiable views of the parameters)."""
        sh = torch.cat([self.params[f"sh{l}"] for l in range(self.sh_degree + 1)], dim=1)
        p = self.params
        return Gaussians(p["means"], p["quats"], p["log_scales"], p["opacity_logits"], sh)

    def __len__(self) -> int:
        return int(self.params["means"].shape[0])

    def set_trained_sh_degree(self, degree: int) -> None:
        """Train SH degrees 0..degree from now on (the others stay frozen)."""
        self.trained_sh_degree = degree
        for l in range(self.sh_degree + 1):
            self.params[f"sh{l}"].requires_grad_(l <= degree)

    def lr(self, name: str) -> float:
        """Current learning rate of a parameter (0 for frozen SH degrees); the schedule factor acts
        on the means only (position annealing, as 3DGS decays only its position learning rate)."""
        if name.startswith("sh") and int(name[2:]) > self.trained_sh_degree:
            return 0.0
        return self.base_lr[name] * (self.lr_factor if name == "means" else 1.0)

    def step(self) -> None:
        """AdamW update of every parameter that has a gradient, then clear the gradients."""
        betas = tuple(self.config.betas)
        for name, p in self.params.items():
            if p.grad is None:
                continue
            lr = self.lr(name)
            if lr > 0:
                adamw_step_(p, p.grad, self.state[name], lr, betas, weight_decay=self.config.weight_decay)
            p.grad = None

    @torch.no_grad()
    def prune(self, keep: torch.Tensor) -> int:
        """Keep only the Gaussians where `keep` (N,) bool is true; returns how many were removed.

        Every parameter tensor is replaced by its subset and the AdamW moments (exp_avg,
        exp_avg_sq) are subset row by row, so the survivors continue where they were.
        """
        keep = keep.to(device=self.params["means"].device, dtype=torch.bool)
        if keep.shape != (len(self),):
            raise LiftDataError(f"prune mask must have shape ({len(self)},), got {tuple(keep.shape)}")
        removed = int((~keep).sum())
        if removed == 0:
            return 0
        if not bool(keep.any()):
            raise LiftDataError("pruning would remove every Gaussian")
        for name, old in list(self.params.items()):
            self.params[name] = old[keep].clone().requires_grad_(old.requires_grad)
            self.state[name] = {k: (v[keep].clone() if torch.is_tensor(v) else v) for k, v in self.state[name].items()}
        return removed


# ---- the loop ------------------------------------------------------------------------------------
@dataclass
class TrainResult:
    """Outcome of :func:`train_gaussians`.

    Attributes:
        gaussians: trained Gaussians (float32, CPU, detached).
        history: per step "step", "loss", "psnr" (masked PSNR of that step's training views), "n"
            (Gaussians); and "eval_step", "eval_psnr", "eval_psnr_native": held-out PSNR every
            `eval_every` steps (step 0 = initial).
        heldout_psnr: final masked PSNR over the held-out views (dB; nan when none are held out),
            rendered like the training views (cropped, resized to `max_side`): what this run is
            trained to reproduce.
        heldout_psnr_native: the same at the input's native resolution (cropped only), comparable
            between runs with different training resolutions; below `heldout_psnr` when the
            training views were downscaled (detail the run never saw).
        seconds: wall-clock seconds of the training steps (excluding held-out evaluations).
        cpu_seconds: CPU time of this process over the same steps (all threads; on a shared
            machine a load-independent measure of the work).
        train_views, heldout_views: flat view indices.
        heldout_psnr_init, heldout_psnr_native_init: the same for the initial Gaussians.
        n_pruned: Gaussians removed by pruning.
        steps_run: steps actually run (below `steps` after an early stop).
    """

    gaussians: Gaussians
    history: dict = field(default_factory=dict)
    heldout_psnr: float = float("nan")
    seconds: float = 0.0
    train_views: np.ndarray | None = None
    heldout_views: np.ndarray | None = None
    heldout_psnr_init: float = float("nan")
    n_pruned: int = 0
    cpu_seconds: float = 0.0
    heldout_psnr_native: float = float("nan")
    heldout_psnr_native_init: float = float("nan")
    steps_run: int = 0


def resolve_device(name: str) -> torch.device:
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name == "cuda" and not torch.cuda.is_available():
        raise LiftDataError("device='cuda' requested but CUDA is not available")
    return torch.device(name)


def _train_config(config) -> TrainConfig:
    if config is None:
        return TrainConfig().validate()
    if isinstance(config, GaussiansConfig):
        return config.train.validate()
    if isinstance(config, TrainConfig):
        return config.validate()
    raise LiftDataError(f"config must be a TrainConfig or GaussiansConfig, got {type(config).__name__}")


@torch.no_grad()
def evaluate_views(gaussians: Gaussians, views: ViewSet, backend: str = "auto", chunk: int = 8):
    """Render a view set and return (masked PSNR over all of it, rgb (V, H, W, 3), alpha (V, H, W))."""
    rgbs, alphas = [], []
    for i in range(0, len(views.index), chunk):
        out = render(gaussians, views.cam_to_centre[i : i + chunk], views.K, views.width, views.height,
                     backend=backend)
        rgbs.append(out.rgb)
        alphas.append(out.alpha)
    rgb, alpha = torch.cat(rgbs), torch.cat(alphas)
    return masked_psnr(rgb, views.images, views.masks), rgb, alpha


def train_gaussians(
    lf: LightField,
    gaussians: Gaussians,
    config: TrainConfig | GaussiansConfig | None = None,
    callback=None,
) -> TrainResult:
    """Optimise a frame's Gaussians against its subviews.

    Per step: render `views_per_step` random training views (black background), loss =
    l1_weight·masked L1 + mask_weight·(soft Dice | BCE) of alpha against the masks, AdamW step,
    then unit quaternions and log-scales clamped to [log lo·d, log hi·d] (d = diagonal of the
    initial means' bounding box). SH degree l trains from step (l + 1)·sh_unfreeze_every. Every
    `prune_every` steps Gaussians with opacity < prune_opacity are removed (optimiser state kept
    for the survivors). With ``early_stop_window`` W > 0 the loop ends early once
    :func:`loss_converged` holds for the per-step losses since the run's last SH degree opened (and
    since the last pruning); ``TrainResult.steps_run`` says how many steps ran.

    Args:
        lf: the frame (images, K, poses, masks for every view).
        gaussians: initial Gaussians (e.g. :func:`lift_nb.fitting.build_gaussians`), centre frame.
        config: TrainConfig (or a GaussiansConfig, whose ``train`` is used); default TrainConfig().
        callback: optional ``callback(step, gaussians, info)`` after every step; ``info`` holds
            "loss", "psnr", "views" (flat indices rendered) and "trainer" (the GaussianOptimizer).

    Returns:
        TrainResult.

    Raises:
        LiftDataError: for a light field without masks, an empty Gaussian set or a bad config.
    """
    cfg = _train_config(config)
    with torch_threads(cfg.torch_threads):
        return _train(lf, gaussians, cfg, callback)


def _train(lf: LightField, gaussians: Gaussians, cfg: TrainConfig, callback) -> TrainResult:
    if not isinstance(gaussians, Gaussians) or len(gaussians) == 0:
        raise LiftDataError("train_gaussians needs a non-empty Gaussians set")
    if lf.masks is None:
        raise LiftDataError("training needs object masks for every subview (lf.masks is None)")
    device = resolve_device(cfg.device)
    train_idx, held_idx = split_views(lf, cfg.n_heldout)
    train_set = prepare_views(lf, train_idx, cfg.crop_to_object, cfg.crop_margin, cfg.max_side).to(device)
    # Held-out views are scored like the training views and at native resolution (cropped only: the
    # masked pixels are unchanged), so runs with different training resolutions compare on the same pixels.
    eval_set = eval_native = None
    if len(held_idx):
        eval_set = prepare_views(lf, held_idx, cfg.crop_to_object, cfg.crop_margin, cfg.max_side).to(device)
        size = object_crop_box(lf.masks, cfg.crop_margin)[2:] if cfg.crop_to_object else (lf.W, lf.H)
        if cfg.max_side is not None and max(size) > cfg.max_side:  # else both score the same pixels
            eval_native = prepare_views(lf, held_idx, True, cfg.crop_margin, None).to(device)

    trainer = GaussianOptimizer(gaussians, cfg, device)
    log_lo, log_hi = log_scale_bounds(object_diagonal(trainer.params["means"]), cfg.scale_bounds)
    apply_constraints_(trainer.params, log_lo, log_hi)
    rng = np.random.default_rng(seed_of(cfg.seed))
    n_train = len(train_idx)
    k = n_train if cfg.views_per_step is None else min(cfg.views_per_step, n_train)
    history = {"step": [], "loss": [], "psnr": [], "n": [], "eval_step": [], "eval_psnr": [], "eval_psnr_native": []}

    def evaluate(step):
        if eval_set is None:
            return float("nan"), float("nan")
        g = trainer.gaussians().detach()
        p = evaluate_views(g, eval_set, cfg.backend)[0]
        p_native = p if eval_native is None else evaluate_views(g, eval_native, cfg.backend)[0]
        history["eval_step"].append(step)
        history["eval_psnr"].append(p)
        history["eval_psnr_native"].append(p_native)
        return p, p_native

    psnr0, psnr0_native = evaluate(0)
    seconds, cpu_seconds, n_pruned = 0.0, 0.0, 0
    # Early stopping counts only once the run's last SH degree is open, and restarts after a pruning.
    final_degree = sh_degree_trained(cfg.steps - 1, cfg.sh_unfreeze_every, trainer.sh_degree) if cfg.steps else -1
    stretch: list[float] = []
    steps_run = 0
    for step in range(cfg.steps):
        t0, c0 = time.perf_counter(), time.process_time()
        degree = sh_degree_trained(step, cfg.sh_unfreeze_every, trainer.sh_degree)
        if degree != trainer.trained_sh_degree:
            trainer.set_trained_sh_degree(degree)
        trainer.lr_factor = lr_factor(step, cfg.steps, cfg.lr_schedule)
        rows = np.sort(rng.choice(n_train, size=k, replace=False)) if k < n_train else np.arange(n_train)
        images, masks, poses = train_set.select(rows)
        out = render(trainer.gaussians(), poses, train_set.K, train_set.width, train_set.height, backend=cfg.backend)
        loss = training_loss(out.rgb, out.alpha, images, masks, cfg)
        loss.backward()
        trainer.step()
        apply_constraints_(trainer.params, log_lo, log_hi)
        if cfg.prune_every and (step + 1) % cfg.prune_every == 0 and step + 1 < cfg.steps:
            with torch.no_grad():
                keep = torch.sigmoid(trainer.params["opacity_logits"]) >= cfg.prune_opacity
            if bool(keep.any()):
                removed = trainer.prune(keep)
                n_pruned += removed
                if removed:
                    stretch.clear()
        seconds += time.perf_counter() - t0
        cpu_seconds += time.process_time() - c0
        psnr = masked_psnr(out.rgb.detach(), images, masks)
        history["step"].append(step)
        history["loss"].append(float(loss.detach()))
        history["psnr"].append(psnr)
        history["n"].append(len(trainer))
        steps_run = step + 1
        stop = False
        if cfg.early_stop_window and trainer.trained_sh_degree == final_degree:
            stretch.append(history["loss"][-1])
            stop = loss_converged(stretch, cfg.early_stop_window, cfg.early_stop_rel_tol)
        if cfg.eval_every and (step + 1) % cfg.eval_every == 0 and step + 1 < cfg.steps and not stop:
            evaluate(step + 1)
        if callback is not None:
            callback(step, trainer.gaussians().detach(), {"loss": history["loss"][-1], "psnr": psnr,
                                                          "views": train_idx[rows], "trainer": trainer})
        if stop:
            break
    final, final_native = evaluate(steps_run)
    return TrainResult(
        gaussians=trainer.gaussians().detach().to("cpu"),
        history=history,
        heldout_psnr=final,
        seconds=seconds,
        train_views=train_idx,
        heldout_views=held_idx,
        heldout_psnr_init=psnr0,
        n_pruned=n_pruned,
        cpu_seconds=cpu_seconds,
        heldout_psnr_native=final_native,
        heldout_psnr_native_init=psnr0_native,
        steps_run=steps_run,
    )
