"""Figures of tracking results (notebooks 07, 08): pose overlays, trajectories, per-frame errors.

Poses are object-to-camera (4, 4), metres (docs/conventions.md); matplotlib is imported lazily.
"""

from __future__ import annotations

import numpy as np


def _project(K: np.ndarray, P: np.ndarray, X: np.ndarray) -> np.ndarray:
    Xc = X @ P[:3, :3].T + P[:3, 3]
    uv = Xc @ np.asarray(K).T
    return uv[:, :2] / uv[:, 2:3]


def box_corners(vertices: np.ndarray) -> np.ndarray:
    """(8, 3) corners of the axis-aligned bounding box of model vertices (object frame)."""
    lo, hi = np.min(vertices, 0), np.max(vertices, 0)
    return np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])


_BOX_EDGES = [(0, 1), (0, 2), (0, 4), (1, 3), (1, 5), (2, 3), (2, 6), (3, 7), (4, 5), (4, 6), (5, 7), (6, 7)]


def draw_pose(ax, K: np.ndarray, pose: np.ndarray, vertices: np.ndarray, color: str, label: str | None = None,
              axes_length: float | None = None) -> None:
    """Draw the model's bounding box and its object axes (x red, y green, z blue) at `pose` on `ax`."""
    corners = _project(K, pose, box_corners(vertices))
    for i, (a, b) in enumerate(_BOX_EDGES):
        ax.plot(*corners[[a, b]].T, color=color, lw=1.2, label=label if i == 0 else None)
    L = axes_length or 0.5 * float(np.max(np.ptp(vertices, 0)))
    origin_axes = _project(K, pose, np.array([[0, 0, 0], [L, 0, 0], [0, L, 0], [0, 0, L]]))
    for j, c in zip(range(1, 4), ("r", "g", "b")):
        ax.plot(*origin_axes[[0, j]].T, color=c, lw=1.5)


def pose_overlay_figure(images: list[np.ndarray], K: np.ndarray, vertices: np.ndarray, gt: np.ndarray,
                        estimates: dict[str, np.ndarray], frames: list[int], colors: dict | None = None):
    """Centre views of several frames with the GT box (white) and each method's estimate drawn on top."""
    import matplotlib.pyplot as plt

    colors = colors or {}
    palette = ["#ffb000", "#00c0ff", "#ff4080", "#80ff40"]
    fig, axes = plt.subplots(1, len(frames), figsize=(3.2 * len(frames), 3.2 * images[0].shape[0] / images[0].shape[1] + 0.6),
                             squeeze=False)
    for ax, i, img in zip(axes[0], frames, images):
        ax.imshow(img)
        draw_pose(ax, K, gt[i], vertices, "white", "ground truth")
        for j, (name, est) in enumerate(estimates.items()):
            draw_pose(ax, K, est[i], vertices, colors.get(name, palette[j % len(palette)]), name)
        ax.set_xlim(0, img.shape[1] - 1)
        ax.set_ylim(img.shape[0] - 1, 0)
        ax.set_title(f"frame {i}", fontsize=9)
        ax.axis("off")
    axes[0, 0].legend(fontsize=7, loc="lower left")
    fig.tight_layout()
    return fig


def trajectory_figure(gt: np.ndarray, estimates: dict[str, np.ndarray]):
    """Object position (x, y, z in the camera frame) against frame: ground truth and estimates."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(12, 3.2))
    n = np.arange(len(gt))
    for k, (ax, name) in enumerate(zip(axes, "xyz")):
        ax.plot(n, gt[:, k, 3] * 1000, "k-", lw=2, label="ground truth")
        for m, est in estimates.items():
            ax.plot(np.arange(len(est)), est[:, k, 3] * 1000, ".-", label=m)
        ax.set_xlabel("frame")
        ax.set_ylabel(f"{name} (mm)")
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    return fig


def per_frame_error_figure(metrics: dict[str, dict]):
    """Per-frame ADD (mm) and absolute rotation error (deg) of each method (metrics.json dicts)."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.2))
    for name, m in metrics.items():
        pf = m.get("per_frame", {})
        if "ADD_m" in pf:
            axes[0].plot(np.array(pf["ADD_m"]) * 1000, ".-", label=name)
        axes[1].plot(pf.get("R_abs_deg", []), ".-", label=name)
    axes[0].set_ylabel("ADD (mm)")
    axes[1].set_ylabel("ΔR_abs (deg)")
    for ax in axes:
        ax.set_xlabel("frame")
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    return fig
