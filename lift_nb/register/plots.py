"""Figures of the registration stage (notebook 05): downsampled clouds, FPFH matches, overlays.

Plot functions only: they take arrays or results and return a matplotlib figure; nothing here is
part of the method. Points are in the centre-camera frame, metres (docs/conventions.md); with a
pinhole `K` they are drawn where the centre view sees them (pixels, y down), otherwise as camera
x/y in millimetres. Frame t is drawn in blue, frame t+1 in orange throughout.
"""

from __future__ import annotations

import numpy as np

from ..errors import LiftDataError

SOURCE_COLOUR = "tab:blue"  # frame t (registration source, the fixed Gaussians G_t)
TARGET_COLOUR = "tab:orange"  # frame t+1 (registration target, G_{t+1})


def _points(P, what: str = "points") -> np.ndarray:
    P = np.asarray(P, dtype=np.float64)
    if P.ndim != 2 or P.shape[1] != 3:
        raise LiftDataError(f"{what} must be (N, 3), got {P.shape}")
    return P


def _apply(T, P: np.ndarray) -> np.ndarray:
    T = np.asarray(T, dtype=np.float64)
    return P @ T[:3, :3].T + T[:3, 3]


def _image_plane(P: np.ndarray, K) -> np.ndarray:
    """(N, 2): pixels in the centre view when K is given, else camera (x, y) in millimetres."""
    if K is None:
        return 1000.0 * P[:, :2]
    K = np.asarray(K, dtype=np.float64)
    z = np.where(np.abs(P[:, 2]) > 1e-9, P[:, 2], 1e-9)
    return np.stack([K[0, 0] * P[:, 0] / z + K[0, 1] * P[:, 1] / z + K[0, 2], K[1, 1] * P[:, 1] / z + K[1, 2]], 1)


def _label_image_axes(ax, K) -> None:
    ax.set_xlabel("x (px)" if K is not None else "x (mm)")
    ax.set_ylabel("y (px)" if K is not None else "y (mm)")
    ax.invert_yaxis()  # camera y points down in both cases
    ax.set_aspect("equal")


def _mutual_matches(src_features: np.ndarray, tgt_features: np.ndarray, mutual: bool) -> np.ndarray:
    """(M, 2) index pairs of nearest neighbours in feature space (kept only if mutual)."""
    from scipy.spatial import cKDTree

    fwd = cKDTree(tgt_features).query(src_features, k=1)[1]
    pairs = np.stack([np.arange(len(src_features)), fwd], 1)
    if mutual:
        back = cKDTree(src_features).query(tgt_features, k=1)[1]
        pairs = pairs[back[fwd] == pairs[:, 0]]
    return pairs


def downsample_figure(full: list, down: list, normals: list | None = None, K=None, names: list[str] | None = None,
                      normal_length: float = 0.01):
    """Full clouds (grey) and their voxel-downsampled points (coloured), one panel per cloud.

    Args:
        full: list of (N_i, 3) point arrays, metres.
        down: list of (M_i, 3) downsampled point arrays, metres (same length as `full`).
        normals: optional list of (M_i, 3) unit normals of the downsampled points, drawn as short
            line segments `normal_length` metres long.
        K: (3, 3) pinhole matrix for drawing in the centre view's pixels, or None.
        names: panel titles.

    Returns:
        The figure; one axis per cloud.
    """
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection

    if len(full) != len(down):
        raise LiftDataError(f"full and down must have the same length, got {len(full)} and {len(down)}")
    n = len(full)
    fig, axes = plt.subplots(1, n, figsize=(4.2 * n, 3.6), squeeze=False)
    colours = [SOURCE_COLOUR, TARGET_COLOUR]
    for i, ax in enumerate(axes[0]):
        F, D = _points(full[i], "full cloud"), _points(down[i], "downsampled cloud")
        f2, d2 = _image_plane(F, K), _image_plane(D, K)
        ax.scatter(f2[:, 0], f2[:, 1], s=1, c="0.75", label=f"{len(F)} points")
        ax.scatter(d2[:, 0], d2[:, 1], s=14, c=colours[i % 2], label=f"{len(D)} after downsampling")
        if normals is not None and normals[i] is not None:
            N = _points(normals[i], "normals")
            tips = _image_plane(D + normal_length * N, K)
            ax.add_collection(LineCollection(np.stack([d2, tips], 1), colors="k", linewidths=0.6))
        ax.set_title(names[i] if names else f"cloud {i}")
        ax.legend(loc="lower left", fontsize=7)
        _label_image_axes(ax, K)
    fig.tight_layout()
    return fig


def fpfh_matches_figure(src_points, tgt_points, src_features, tgt_features, K=None, true_transform=None,
                        inlier_distance: float | None = None, mutual: bool = True, max_lines: int = 400,
                        seed: int = 0):
    """Nearest-neighbour FPFH matches as lines between the two clouds, drawn side by side.

    The source (frame t) is drawn on the left, the target (frame t+1) shifted to the right of it.
    Each line joins a source point to the target point whose feature is nearest (with `mutual`, only
    pairs that are each other's nearest neighbour, as Open3D's mutual filter keeps). With the true
    motion, a match is *correct* (green) when the moved source point lies within `inlier_distance`
    of its target point, else red: RANSAC has to find the green ones among all of them.

    Args:
        src_points, tgt_points: (N, 3), (M, 3) downsampled points, metres.
        src_features, tgt_features: (N, F), (M, F) descriptors (FPFH: F = 33).
        K: (3, 3) pinhole matrix (draw in the centre view's pixels), or None (camera x/y, mm).
        true_transform: (4, 4) source→target motion, or None (all lines grey).
        inlier_distance: metres; needed with `true_transform`.
        mutual: keep only mutual nearest neighbours.
        max_lines: draw at most this many matches (a seeded random subset).

    Returns:
        The figure; its title gives the number of matches (and how many are correct).
    """
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection

    S, T = _points(src_points, "source points"), _points(tgt_points, "target points")
    fs, ft = np.asarray(src_features, dtype=np.float64), np.asarray(tgt_features, dtype=np.float64)
    if fs.shape[0] != len(S) or ft.shape[0] != len(T) or fs.ndim != 2 or ft.ndim != 2 or fs.shape[1] != ft.shape[1]:
        raise LiftDataError(f"features must be (N, F) and (M, F) for {len(S)} and {len(T)} points, "
                         f"got {fs.shape} and {ft.shape}")
    pairs = _mutual_matches(fs, ft, mutual)
    s2, t2 = _image_plane(S, K), _image_plane(T, K)
    both = np.concatenate([s2, t2])
    shift = np.array([1.15 * (both[:, 0].max() - both[:, 0].min()) + 1e-9, 0.0])
    t2 = t2 + shift
    if true_transform is not None:
        if inlier_distance is None:
            raise LiftDataError("inlier_distance is needed to judge matches against true_transform")
        dist = np.linalg.norm(_apply(true_transform, S[pairs[:, 0]]) - T[pairs[:, 1]], axis=1)
        correct = dist <= inlier_distance
    else:
        correct = None
    shown = np.arange(len(pairs))
    if len(shown) > max_lines:
        shown = np.sort(np.random.default_rng(seed).choice(len(pairs), max_lines, replace=False))
    fig, ax = plt.subplots(figsize=(9, 4))
    ax.scatter(s2[:, 0], s2[:, 1], s=8, c=SOURCE_COLOUR, label=f"frame t ({len(S)})")
    ax.scatter(t2[:, 0], t2[:, 1], s=8, c=TARGET_COLOUR, label=f"frame t+1 ({len(T)}), shifted")
    segments = np.stack([s2[pairs[shown, 0]], t2[pairs[shown, 1]]], 1)
    colours = "0.5" if correct is None else np.where(correct[shown, None], [[0.1, 0.6, 0.1, 0.7]],
                                                     [[0.85, 0.1, 0.1, 0.5]])
    ax.add_collection(LineCollection(segments, colors=colours, linewidths=0.7))
    kind = "mutual nearest-neighbour" if mutual else "nearest-neighbour"
    title = f"{len(pairs)} {kind} FPFH matches"
    if correct is not None:
        title += f": {int(correct.sum())} correct ({100 * correct.mean() if len(correct) else 0:.0f} %)"
    ax.set_title(title)
    ax.legend(loc="lower left", fontsize=7)
    _label_image_axes(ax, K)
    fig.tight_layout()
    return fig


def registration_overlay_figure(source, target, transforms: dict, K=None, max_points: int = 4000, seed: int = 0):
    """The moved source over the target after each stage: image plane (top row) and top view (bottom).

    The top view (camera x against depth z) shows depth errors that the image plane hides.

    Args:
        source, target: (N, 3), (M, 3) points, metres, centre-camera frame.
        transforms: stage name → (4, 4) source→target estimate (e.g. identity, RANSAC, ICP).
        K: (3, 3) pinhole matrix for the top row (pixels), or None (camera x/y, mm).
        max_points: draw at most this many points per cloud (seeded subset).

    Returns:
        The figure; 2 × len(transforms) axes.
    """
    import matplotlib.pyplot as plt

    S, T = _points(source, "source"), _points(target, "target")
    rng = np.random.default_rng(seed)
    if len(S) > max_points:
        S = S[rng.choice(len(S), max_points, replace=False)]
    if len(T) > max_points:
        T = T[rng.choice(len(T), max_points, replace=False)]
    n = len(transforms)
    if n == 0:
        raise LiftDataError("transforms is empty")
    fig, axes = plt.subplots(2, n, figsize=(3.6 * n, 6.4), squeeze=False)
    t_img = _image_plane(T, K)
    for j, (name, M) in enumerate(transforms.items()):
        moved = _apply(M, S)
        top, bottom = axes[0, j], axes[1, j]
        m_img = _image_plane(moved, K)
        top.scatter(t_img[:, 0], t_img[:, 1], s=2, c=TARGET_COLOUR, alpha=0.6, label="frame t+1")
        top.scatter(m_img[:, 0], m_img[:, 1], s=2, c=SOURCE_COLOUR, alpha=0.6, label="frame t, moved")
        top.set_title(name)
        _label_image_axes(top, K)
        bottom.scatter(1000 * T[:, 0], 1000 * T[:, 2], s=2, c=TARGET_COLOUR, alpha=0.6)
        bottom.scatter(1000 * moved[:, 0], 1000 * moved[:, 2], s=2, c=SOURCE_COLOUR, alpha=0.6)
        bottom.set_xlabel("x (mm)")
        bottom.set_ylabel("z, depth (mm)")
        bottom.set_aspect("equal")
        bottom.set_title("top view")
    axes[0, 0].legend(loc="lower left", fontsize=7, markerscale=4)
    fig.tight_layout()
    return fig
