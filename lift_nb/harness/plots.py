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


# --- the tracking viewer: scrub the frames of a run folder ----------------------------------------
class RunView:
    """A run folder (lift track --out) with its sequence, ready to draw frame by frame.

    Attributes:
        run_dir, seq (lift_nb.io.LiftSequence), method (name from run.json), records (frames.jsonl),
        poses (N, 4, 4) predicted obj_to_cam of the logged frames, gt (N, 4, 4) or None,
        vertices (model points for the boxes), errors {name: (N,) per-frame values} (from
        metrics.json when the run is complete, else computed here), flags [list of str per frame].
    """

    def __init__(self, run_dir, seq=None):
        import json
        from pathlib import Path

        from ..errors import LiftDataError
        from ..io import LiftSequence
        from ..io.results import FrameLog

        self.run_dir = Path(run_dir)
        run_json = self.run_dir / "run.json"
        if not run_json.is_file():
            raise LiftDataError("not a run folder (no run.json): give the --out of a `lift track` run", self.run_dir)
        self.settings = json.loads(run_json.read_text())
        self.method = self.settings.get("method", "?")
        seq_path = seq if seq is not None else self.settings.get("sequence")
        if isinstance(seq_path, LiftSequence) or hasattr(seq_path, "perturb"):
            self.seq = seq_path
        else:  # a noise-seed run shows the frames the tracker saw: the same perturbation
            from ..synthetic.perturb import PerturbConfig
            from .run import open_sequence

            perturb = self.settings.get("perturb")
            self.seq = open_sequence(seq_path, self.settings.get("depth_source", "sensor"),
                                     None if perturb is None else PerturbConfig.from_dict(perturb))
        self.records = FrameLog(self.run_dir).read()
        if not self.records:
            raise LiftDataError("the run has no logged frame yet (frames.jsonl is empty)", self.run_dir)
        self.poses = np.stack([np.array(r["pose"], dtype=np.float64).reshape(4, 4) for r in self.records])
        n = len(self.poses)
        self.gt = None if self.seq.obj_to_cam is None else self.seq.obj_to_cam[:n]
        pts = self.seq.mesh_points()
        self.vertices = pts if pts is not None else np.array([[-0.05, -0.05, -0.05], [0.05, 0.05, 0.05]])
        self.flags = [list((r.get("info") or {}).get("flags") or []) for r in self.records]
        self.errors = self._errors()
        self._views: dict[int, np.ndarray] = {}

    def __len__(self) -> int:
        return len(self.poses)

    def _errors(self) -> dict:
        import json

        m = self.run_dir / "metrics.json"
        if m.is_file():
            pf = json.loads(m.read_text()).get("per_frame", {})
            if pf and len(next(iter(pf.values()))) == len(self):
                return {k: np.asarray(v, dtype=np.float64) for k, v in pf.items()}
        if self.gt is None:
            return {}
        from ..metrics import evaluate

        return {k: np.asarray(v, dtype=np.float64) for k, v in evaluate(self.poses, self.gt, self.vertices)
                .get("per_frame", {}).items()}

    def centre_view(self, i: int) -> np.ndarray:
        if i not in self._views:
            self._views[i] = self.seq.read_view(i, self.seq.centre_index)
        return self._views[i]


def draw_tracking_frame(fig, view: RunView, i: int, show_time: bool = True) -> None:
    """Frame i of a run on `fig`: the centre view with the GT box (white) and the predicted one
    (orange) on the left; per-frame ADD and rotation error with frame i marked, and the frame's
    errors, timing and flags on the right."""
    img = view.centre_view(i)
    gs = fig.add_gridspec(2, 3, width_ratios=[1.25, 1, 0.42], height_ratios=[1, 1])
    ax = fig.add_subplot(gs[:, 0])
    ax.imshow(img)
    if view.gt is not None:
        draw_pose(ax, view.seq.K, view.gt[i], view.vertices, "white", "ground truth")
    draw_pose(ax, view.seq.K, view.poses[i], view.vertices, "#ffb000", view.method)
    ax.set_xlim(0, img.shape[1] - 1)
    ax.set_ylim(img.shape[0] - 1, 0)
    ax.axis("off")
    ax.legend(fontsize=7, loc="lower left")
    ax.set_title(f"{view.seq.root.name}: frame {i} of {len(view.seq)} ({len(view)} tracked)", fontsize=9)
    n = np.arange(len(view))
    for k, (key, scale, label) in enumerate((("ADD_m", 1000.0, "ADD (mm)"), ("R_abs_deg", 1.0, "ΔR_abs (°)"))):
        a = fig.add_subplot(gs[k, 1])
        if key in view.errors:
            v = view.errors[key] * scale
            a.plot(n, v, ".-", color="#ffb000", lw=1)
            a.plot([i], [v[i]], "o", color="red")
        flagged = [j for j, f in enumerate(view.flags) if f]
        for j in flagged:
            a.axvspan(j - 0.5, j + 0.5, color="red", alpha=0.12, lw=0)
        a.axvline(i, color="k", lw=0.6)
        a.set_ylabel(label, fontsize=8)
        a.tick_params(labelsize=7)
        if k == 1:
            a.set_xlabel("frame (red bands: flagged)", fontsize=8)
    rec = view.records[i]
    lines = [f"frame {i}"]
    for key, scale, unit in (("ADD_m", 1000, "mm ADD"), ("R_abs_deg", 1, "° ΔR"), ("t_abs_m", 1000, "mm Δt")):
        if key in view.errors:
            lines.append(f"{view.errors[key][i] * scale:.2f} {unit}")
    if show_time and rec.get("step_s") is not None:
        lines.append(f"{rec['step_s']:.2f} s")
    lines += ["flags:"] + ([f" {f}" for f in view.flags[i]] or [" none"])
    t = fig.add_subplot(gs[:, 2])
    t.axis("off")
    t.text(0.0, 1.0, "\n".join(lines), ha="left", va="top", fontsize=8, family="monospace", transform=t.transAxes)


def tracking_viewer_figure(view: RunView, i: int | None = None):
    """One frame of the tracking viewer as a pyplot figure (notebooks and saved reports)."""
    import matplotlib.pyplot as plt

    i = len(view) // 2 if i is None else i
    fig = plt.figure(figsize=(11, 4.2))
    draw_tracking_frame(fig, view, i, show_time=False)  # no seconds: the saved figure is reproducible
    fig.tight_layout()
    return fig


def tracking_viewer(view: RunView, width: str = "900px"):
    """JupyterLab widget: a frame slider (with play button) over :func:`draw_tracking_frame`.
    None without ipywidgets."""
    try:
        import ipywidgets as widgets
    except ImportError:
        return None
    from ..lightfield_plots import figure_png

    frame = widgets.IntSlider(value=0, min=0, max=len(view) - 1, description="frame", continuous_update=False,
                              layout=widgets.Layout(width="420px"))
    frame.add_class("lift-track-frame")
    play = widgets.Play(value=0, min=0, max=len(view) - 1, interval=700)
    widgets.jslink((play, "value"), (frame, "value"))
    image = widgets.Image(value=b"", format="png", layout=widgets.Layout(width=width))
    image.add_class("lift-track-image")

    def draw(*_):
        image.value = figure_png(lambda fig: draw_tracking_frame(fig, view, frame.value), size=(11, 4.2))

    frame.observe(draw, "value")
    draw()
    return widgets.VBox([widgets.HBox([play, frame]), image])


def drift_figure(runs: dict[str, tuple[dict, list[int]]], title: str = ""):
    """Absolute translation (mm) and rotation (deg) error against frame for several runs of one
    sequence, each run's keyframes marked.

    Args:
        runs: {label: (metrics.json dict with "per_frame", keyframe frame indices)}.
        title: figure title (e.g. the sequence).
    """
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.2))
    for label, (m, keyframes) in runs.items():
        pf = m.get("per_frame", {})
        t = np.array(pf.get("t_abs_m", [])) * 1000
        r = np.array(pf.get("R_abs_deg", []))
        line = axes[0].plot(t, "-", label=label)[0]
        axes[1].plot(r, "-", color=line.get_color(), label=label)
        kf = [k for k in keyframes if k < len(t)]
        if kf:
            axes[0].plot(kf, t[kf], "v", color=line.get_color(), ms=5)
            axes[1].plot(kf, r[kf], "v", color=line.get_color(), ms=5)
    axes[0].set_ylabel("Δt_abs (mm)")
    axes[1].set_ylabel("ΔR_abs (deg)")
    for ax in axes:
        ax.set_xlabel("frame (▼ keyframe)")
    axes[0].legend(fontsize=7)
    if title:
        fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    return fig


def spread_figure(samples: dict[str, list[float]], ylabel: str = "ADD AUC", title: str = ""):
    """One bar per label at the mean of its samples (e.g. a method's ADD AUC over noise seeds), the
    error bar ± one standard deviation (ddof 1), and every sample as a dot: how far one run is from
    the next when only the capture noise changes.

    Args:
        samples: {label: values, one per seed}.
        ylabel, title: axis label and figure title.
    """
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(max(4.0, 1.1 * len(samples) + 1.5), 3.2))
    for i, (label, vals) in enumerate(samples.items()):
        v = np.asarray(vals, dtype=np.float64)
        sd = float(v.std(ddof=1)) if len(v) > 1 else 0.0
        ax.bar(i, v.mean(), 0.6, yerr=sd, capsize=4, color="C0", alpha=0.35)
        ax.plot(np.full(len(v), i) + np.linspace(-0.12, 0.12, len(v)), v, "o", color="C0", ms=4)
    ax.set_xticks(range(len(samples)), list(samples), rotation=20, ha="right", fontsize=8)
    lo = min(min(v) for v in samples.values()) if samples else 0.0
    ax.set_ylim(max(0.0, lo - 0.05), min(1.0, max(max(v) for v in samples.values()) + 0.02) if samples else 1.0)
    ax.set_ylabel(ylabel)
    ax.set_title(title or f"{ylabel}: mean ± std over the seeds (dots: each seed)", fontsize=9)
    fig.tight_layout()
    return fig
