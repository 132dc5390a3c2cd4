"""Figures of the splat stage for notebooks 03/04 (matplotlib, imported lazily; the 3D view is lift_nb.view3d)."""

from __future__ import annotations


import numpy as np

from ..gaussians.container import Gaussians
from ..gaussians.sh import C0
from .sh_init import SHInitResult


def _grid(values: np.ndarray, S: int, T: int) -> np.ndarray:
    return values.reshape(S, T, *values.shape[1:])


def ray_fit_figure(result: SHInitResult, point_ids, S: int, T: int):
    """Per point (rows): observed colour of every ray on the S×T view grid, the fit's colour along the
    same rays, the DC-only colour, the ray weights (black = occluded / outside the mask / unused), and
    the observed (dots) against fitted (lines) R, G, B over the flat view index k = s·T + t."""
    import matplotlib.pyplot as plt

    point_ids = list(point_ids)
    fitted = np.clip(result.fitted_colors(), 0, 1)
    fig, axes = plt.subplots(len(point_ids), 5, figsize=(11.5, 2.1 * len(point_ids)), squeeze=False,
                             gridspec_kw={"width_ratios": [1, 1, 1, 1, 2.2]})
    for row, i in enumerate(point_ids):
        w = result.rays.weights[i]
        obs = np.where(w[:, None] > 0, result.rays.colors[i], 0.0)
        dc = np.clip(0.5 + C0 * result.coeffs[i, 0].numpy(), 0, 1)
        panels = [(_grid(obs, S, T), "observed Π(X) per view"), (_grid(fitted[i], S, T), "fit 0.5 + Σc·Y(d)"),
                  (np.broadcast_to(dc, (S, T, 3)), "DC only"), (_grid(w, S, T), "weight W_v")]
        for col, (img, title) in enumerate(panels):
            ax = axes[row, col]
            ax.imshow(img, cmap="gray" if img.ndim == 2 else None, vmin=0, vmax=1, interpolation="nearest")
            ax.set_xticks([])
            ax.set_yticks([])
            if row == 0:
                ax.set_title(title, fontsize=8)
        ax = axes[row, 4]
        k = np.arange(len(w))
        seen = w > 0
        for c, colour in enumerate(("tab:red", "tab:green", "tab:blue")):
            ax.plot(k[seen], result.rays.colors[i, seen, c], ".", color=colour, ms=3)
            ax.plot(k, fitted[i, :, c], "-", color=colour, lw=0.8)
        ax.tick_params(labelsize=6)
        if row == 0:
            ax.set_title("observed (dots) vs fit (lines) over view k", fontsize=8)
        err = np.abs(fitted[i] - result.rays.colors[i])[seen].mean() if seen.any() else np.nan
        axes[row, 0].set_ylabel(f"point {i}\n|fit − obs| {err:.3f}", fontsize=7)
    axes[-1, 4].set_xlabel("view k = s·T + t", fontsize=7)
    fig.tight_layout()
    return fig


def ridge_sweep_figure(rows: list[dict]):
    """Fit residual and DC error against λ, per degree, for the paper's DC weight and ours."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(11, 3.2))
    for dcw, style in ((0.0, "-"), (1.0, "--")):
        for degree in sorted({r["degree"] for r in rows}):
            sel = [r for r in rows if r["degree"] == degree and r["dc_weight"] == dcw]
            lam = [r["lam"] for r in sel]
            label = f"L={degree}, w0={dcw:g}"
            axes[0].semilogx(lam, [r["fit_rms"] for r in sel], style, marker="o", label=label)
            axes[1].semilogx(lam, [r["dc_error"] for r in sel], style, marker="o", label=label)
            axes[2].loglog(lam, [r["cond"] for r in sel], style, marker="o", label=label)
    axes[0].set_title("RMS colour error along the rays", fontsize=9)
    axes[1].set_title("|DC-only colour − mean ray colour|", fontsize=9)
    axes[2].set_title("cond(YᵀW_vY + λW)", fontsize=9)
    for ax in axes:
        ax.set_xlabel("λ")
        ax.grid(alpha=0.3)
    axes[1].set_yscale("log")
    axes[0].legend(fontsize=6)
    fig.tight_layout()
    return fig


def image_row_figure(images: list[np.ndarray], titles: list[str], mask: np.ndarray | None = None):
    """Images side by side (optionally darkening outside a mask)."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(images), figsize=(2.6 * len(images), 2.6 * images[0].shape[0] / images[0].shape[1]
                                                      + 0.5), squeeze=False)
    for ax, img, title in zip(axes[0], images, titles):
        img = np.clip(np.asarray(img, dtype=np.float32), 0, 1)
        if mask is not None:
            img = np.where(mask[..., None], img, img * 0.3)
        ax.imshow(img, interpolation="nearest")
        ax.set_title(title, fontsize=8)
        ax.set_xticks([])
        ax.set_yticks([])
    fig.tight_layout()
    return fig


def training_curves_figure(history: dict, title: str = ""):
    """Loss and PSNR (training views per step, held-out views at the evaluation steps)."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(9, 3.2))
    axes[0].plot(history["step"], history["loss"], lw=0.8)
    axes[0].set_title("loss (0.5·L1 + 0.5·mask term)", fontsize=9)
    axes[0].set_xlabel("step")
    axes[1].plot(history["step"], history["psnr"], lw=0.6, alpha=0.6, label="training views of the step")
    axes[1].plot(history["eval_step"], history["eval_psnr"], "o-", label="held-out views")
    axes[1].set_title("masked PSNR (dB)", fontsize=9)
    axes[1].set_xlabel("step")
    axes[1].legend(fontsize=7)
    for ax in axes:
        ax.grid(alpha=0.3)
    if title:
        fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    return fig


def gaussian_colors(gaussians: Gaussians) -> np.ndarray:
    """(N, 3) DC colour of every Gaussian, clipped to [0, 1]."""
    return np.clip((0.5 + C0 * gaussians.sh[:, 0]).detach().cpu().numpy(), 0, 1)


def reference_model_figure(renders: dict, crop: bool = True, title: str = ""):
    """Two rows: the Gaussians (top) and the ground-truth mesh (bottom) from each orbit angle of
    :func:`lift_nb.fitting.analysis.reference_model_renders`, cropped to the mesh's extent."""
    import matplotlib.pyplot as plt

    top, bottom, mask = renders["gaussians"], renders["mesh"], renders["mesh_mask"]
    if crop and mask.any():
        any_mask = mask.any(0) | (renders["alpha"] > 0.5).any(0)
        rows, cols = np.where(any_mask.any(1))[0], np.where(any_mask.any(0))[0]
        pad = 6
        r0, r1 = max(rows[0] - pad, 0), min(rows[-1] + pad + 1, mask.shape[1])
        c0, c1 = max(cols[0] - pad, 0), min(cols[-1] + pad + 1, mask.shape[2])
        top, bottom = top[:, r0:r1, c0:c1], bottom[:, r0:r1, c0:c1]
    C = len(top)
    aspect = top.shape[1] / top.shape[2]
    fig, axes = plt.subplots(2, C, figsize=(2.2 * C, 2.2 * 2 * aspect + 0.6), squeeze=False)
    for k in range(C):
        for row, (img, name) in enumerate(((top[k], "Gaussians"), (bottom[k], "mesh"))):
            ax = axes[row, k]
            ax.imshow(np.clip(img, 0, 1), interpolation="nearest")
            ax.set_xticks([])
            ax.set_yticks([])
            if row == 0:
                ax.set_title(f"{renders['angles_deg'][k]:+.0f}° (covers {100 * renders['coverage'][k]:.0f}%)",
                             fontsize=8)
            if k == 0:
                ax.set_ylabel(name, fontsize=9)
    if title:
        fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    return fig
