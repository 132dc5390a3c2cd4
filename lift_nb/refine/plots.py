"""Figures of the pose-refinement stage (notebook 06): refinement curves and joint renders.

Plot functions only: they take arrays or results and return a matplotlib figure; nothing here is
part of the method.
"""

from __future__ import annotations

import numpy as np

from ..errors import LiftDataError


def refinement_curves_figure(runs: dict, error_label: str = "ADD (mm)", depth_label: str = "depth error (mm)"):
    """Loss and pose error against the refinement step, one line per run, the kept step marked.

    Args:
        runs: run name → dict with `losses` (steps + 1,), `errors` (steps + 1,) pose error (e.g.
            ADD in mm), optional `depth` (steps + 1,) signed depth error (mm), and `best_step`
            (the minimum-loss step the refinement keeps).
        error_label, depth_label: axis labels.

    Returns:
        The figure; 2 axes, or 3 when every run has `depth`.
    """
    import matplotlib.pyplot as plt

    if not runs:
        raise LiftDataError("runs is empty")
    with_depth = all(r.get("depth") is not None for r in runs.values())
    n = 3 if with_depth else 2
    fig, axes = plt.subplots(1, n, figsize=(4.3 * n, 3.4), squeeze=False)
    axes = axes[0]
    for i, (name, r) in enumerate(runs.items()):
        colour = f"C{i}"
        best = int(r["best_step"])
        curves = [("losses", "loss"), ("errors", error_label)] + ([("depth", depth_label)] if with_depth else [])
        for ax, (key, label) in zip(axes, curves):
            y = np.asarray(r[key], dtype=np.float64)
            ax.plot(np.arange(len(y)), y, color=colour, label=name)
            ax.plot([best], [y[best]], marker="*", ms=11, color=colour, mec="k", ls="none")
            ax.set_xlabel("step")
            ax.set_ylabel(label)
    if with_depth:
        axes[2].axhline(0.0, color="0.6", lw=0.8)
    axes[0].set_title("joint-rasterisation loss")
    axes[1].set_title("pose error (★ = kept min-loss step)")
    if with_depth:
        axes[2].set_title("signed depth error (+ = too far)")
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    return fig


def joint_render_figure(target, renders: dict, mask=None):
    """Target subview next to joint renders, with |render − target| below each render.

    Args:
        target: (H, W, 3) float RGB in [0, 1], the (masked) subview the loss compares with.
        renders: name → (H, W, 3) float RGB render of the Gaussian union (e.g. before / after).
        mask: optional (H, W) object mask shown under the target.

    Returns:
        The figure; 2 × (1 + len(renders)) axes. Titles give the mean absolute difference.
    """
    import matplotlib.pyplot as plt

    target = np.clip(np.asarray(target, dtype=np.float64), 0, 1)
    if target.ndim != 3 or target.shape[2] != 3:
        raise LiftDataError(f"target must be (H, W, 3), got {target.shape}")
    n = 1 + len(renders)
    H, W = target.shape[:2]
    fig, axes = plt.subplots(2, n, figsize=(2.8 * n, 2.8 * 2 * H / W + 0.8), squeeze=False, layout="constrained")
    axes[0, 0].imshow(target)
    axes[0, 0].set_title("target subview")
    if mask is not None:
        axes[1, 0].imshow(np.asarray(mask, dtype=float), cmap="gray", vmin=0, vmax=1)
        axes[1, 0].set_title("mask")
    else:
        axes[1, 0].axis("off")
    diffs = {}
    for name, img in renders.items():
        img = np.clip(np.asarray(img, dtype=np.float64), 0, 1)
        if img.shape != target.shape:
            raise LiftDataError(f"render {name!r} has shape {img.shape}, target {target.shape}")
        diffs[name] = (img, np.abs(img - target).mean(axis=2))
    # A shared scale, robust to the few edge pixels that anti-aliasing makes large.
    vmax = max([np.percentile(d, 99.5) for _, d in diffs.values()] + [1e-6])
    im = None
    for j, (name, (img, diff)) in enumerate(diffs.items(), start=1):
        axes[0, j].imshow(img)
        axes[0, j].set_title(name)
        im = axes[1, j].imshow(diff, cmap="magma", vmin=0, vmax=vmax)
        axes[1, j].set_title(f"|diff|, mean {diff.mean():.4f}")
    for ax in axes.ravel():
        ax.set_xticks([])
        ax.set_yticks([])
    if im is not None:
        fig.colorbar(im, ax=list(axes[1, 1:]), shrink=0.8)
    return fig
