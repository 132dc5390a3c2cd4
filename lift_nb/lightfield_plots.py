"""Figures and the interactive explorer of the light-field data model (notebook 00).

Beside `lightfield.py`, whose `LightField` they draw. Pure functions first (:func:`refocus`,
:func:`epi_slope_disparity`, :func:`scene_points`), then static matplotlib figures (saved by headless
runs), then the ipywidgets explorers for JupyterLab (subviews, EPIs picked by row/column or by a
click, synthetic refocus with an aperture). Widget images are PNGs drawn off screen (matplotlib's
Agg canvas), so they never depend on the notebook's matplotlib backend. The 3D view of
:func:`scene_points` is a :class:`lift_nb.view3d.View3D`.
"""

from __future__ import annotations

import numpy as np

from .lightfield import LightField


def subview_grid(lf: LightField, max_views: int = 5, mask_overlay: bool = False):
    """A figure of an evenly spaced max_views × max_views selection of subviews (row s, column t)."""
    import matplotlib.pyplot as plt

    ss = np.unique(np.linspace(0, lf.S - 1, min(max_views, lf.S)).round().astype(int))
    ts = np.unique(np.linspace(0, lf.T - 1, min(max_views, lf.T)).round().astype(int))
    aspect = lf.H / lf.W
    fig, axes = plt.subplots(len(ss), len(ts), figsize=(1.8 * len(ts), 1.8 * len(ss) * aspect + 0.4),
                             squeeze=False)
    for i, s in enumerate(ss):
        for j, t in enumerate(ts):
            ax = axes[i, j]
            img = lf.images[s, t]
            if mask_overlay and lf.masks is not None:
                img = img.copy()
                img[~lf.masks[s, t]] *= 0.35
            ax.imshow(img)
            ax.set_xticks([])
            ax.set_yticks([])
            if j == 0:
                ax.set_ylabel(f"s={s}", fontsize=8)
            if i == 0:
                ax.set_title(f"t={t}", fontsize=8)
    fig.suptitle("subviews (s: view row, t: view column)", fontsize=9)
    fig.tight_layout()
    return fig


def epi_figure(lf: LightField, y: int | None = None, x: int | None = None, disparity: np.ndarray | None = None):
    """Centre view with the chosen row/column, its horizontal EPI (T × W) and vertical EPI (S × H).

    When a centre-view disparity map is given, a few lines x(t) = x_c − (t − t_c)·d are drawn on the
    EPIs: if the convention is right they follow the EPI stripes.
    """
    import matplotlib.pyplot as plt

    y = lf.H // 2 if y is None else y
    x = lf.W // 2 if x is None else x
    sc, tc = lf.centre_index
    fig = plt.figure(figsize=(9, 6))
    gs = fig.add_gridspec(2, 2, width_ratios=[lf.W, max(lf.S * 8, 40)], height_ratios=[lf.H, max(lf.T * 8, 40)])
    ax0 = fig.add_subplot(gs[0, 0])
    ax0.imshow(lf.centre_view())
    ax0.axhline(y, color="yellow", lw=0.8)
    ax0.axvline(x, color="cyan", lw=0.8)
    ax0.set_title("centre view")
    axh = fig.add_subplot(gs[1, 0])
    axh.imshow(lf.epi_horizontal(y), aspect="auto", interpolation="nearest")
    axh.set_ylabel("t")
    axh.set_xlabel("x (pixels)")
    axh.set_title(f"horizontal EPI at y={y} (view row s={sc})", fontsize=9)
    axv = fig.add_subplot(gs[0, 1])
    axv.imshow(np.swapaxes(lf.epi_vertical(x), 0, 1), aspect="auto", interpolation="nearest")
    axv.set_xlabel("s")
    axv.set_ylabel("y (pixels)")
    axv.set_title(f"vertical EPI at x={x}", fontsize=9)
    if disparity is not None:
        t = np.arange(lf.T)
        s = np.arange(lf.S)
        for xc in np.linspace(0.1 * lf.W, 0.9 * lf.W, 7).astype(int):
            d = disparity[y, xc]
            axh.plot(xc - (t - tc) * d, t, "w--", lw=0.7)
        for yc in np.linspace(0.1 * lf.H, 0.9 * lf.H, 7).astype(int):
            d = disparity[yc, x]
            axv.plot(s, yc - (s - sc) * d, "w--", lw=0.7)
        axh.set_xlim(-0.5, lf.W - 0.5)
        axv.set_ylim(lf.H - 0.5, -0.5)
    fig.tight_layout()
    return fig


def parallax_figure(lf: LightField):
    """Absolute difference between the centre view and the four corner views: where parallax is."""
    import matplotlib.pyplot as plt

    c = lf.centre_view()
    corners = [(0, 0), (0, lf.T - 1), (lf.S - 1, 0), (lf.S - 1, lf.T - 1)]
    fig, axes = plt.subplots(1, 4, figsize=(12, 3))
    for ax, (s, t) in zip(axes, corners):
        ax.imshow(np.abs(lf.images[s, t] - c).mean(-1), cmap="magma", vmin=0, vmax=0.3)
        ax.set_title(f"|view({s},{t}) − centre|", fontsize=9)
        ax.axis("off")
    fig.tight_layout()
    return fig


# --- pure functions ------------------------------------------------------------------------------
def aperture_views(S: int, T: int, aperture: float | None = None) -> np.ndarray:
    """(N, 2) view indices (s, t) inside a circular aperture of radius `aperture` view steps around
    the centre view, (s − s_c)² + (t − t_c)² ≤ aperture²; None: every view; 0: the centre view."""
    sc, tc = S // 2, T // 2
    ds, dt = np.meshgrid(np.arange(S) - sc, np.arange(T) - tc, indexing="ij")
    keep = np.ones((S, T), bool) if aperture is None else (ds * ds + dt * dt <= float(aperture) ** 2 + 1e-9)
    return np.argwhere(keep)


def refocus(lf: LightField | np.ndarray, d: float, aperture: float | None = None) -> np.ndarray:
    """Synthetic refocus by shift-and-add.

    Every view (s, t) inside the aperture is sampled at (x − (t − t_c)·d, y − (s − s_c)·d) — where a
    centre-view point of disparity d appears in it (docs/conventions.md) — and the samples are
    averaged. Points of disparity d come out sharp; a point of disparity d' is blurred over
    ≈ 2·r·|d' − d| pixels for an aperture of radius r. Bilinear sampling, borders replicated.

    Args:
        lf: a LightField or its (S, T, H, W, C) images.
        d: focus disparity, px per view step.
        aperture: radius in view steps (see :func:`aperture_views`); None: all views.

    Returns:
        (H, W, C) float32 image.
    """
    import cv2

    images = lf.images if isinstance(lf, LightField) else np.asarray(lf, dtype=np.float32)
    S, T, H, W = images.shape[:4]
    sc, tc = S // 2, T // 2
    views = aperture_views(S, T, aperture)
    acc = np.zeros(images.shape[2:], np.float64)
    for s, t in views:
        dx, dy = -(t - tc) * float(d), -(s - sc) * float(d)
        if dx == 0 and dy == 0:
            acc += images[s, t]
            continue
        M = np.array([[1.0, 0.0, dx], [0.0, 1.0, dy]])  # with WARP_INVERSE_MAP: out(x, y) = view(x + dx, y + dy)
        out = cv2.warpAffine(np.ascontiguousarray(images[s, t]), M, (W, H),
                             flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP, borderMode=cv2.BORDER_REPLICATE)
        acc += out.reshape(images.shape[2:])
    return (acc / len(views)).astype(np.float32)


def epi_slope_disparity(lf: LightField, x: int, y: int, half: int = 24,
                        disparity_range: tuple[float, float] | None = None) -> dict:
    """Disparity of centre-view pixel (x, y) read off the slope of its EPI lines.

    The structure tensor of lift_nb.disparity (the sparse D_s estimator, centre cross of views) runs
    on a (2·half + 1)² window around the point; its horizontal-EPI slope, vertical-EPI slope and
    their confidence-weighted fusion at (x, y) are returned.

    Returns:
        {"disparity", "confidence", "horizontal", "vertical"} (floats; NaN / 0 where the window is
        textureless), plus "window" (x0, y0, w, h).
    """
    from .disparity import StructureTensorConfig, structure_tensor_disparity
    from .errors import LiftDataError

    x, y = int(x), int(y)
    w, h = min(2 * half + 1, lf.W), min(2 * half + 1, lf.H)
    x0 = int(np.clip(x - half, 0, lf.W - w))
    y0 = int(np.clip(y - half, 0, lf.H - h))
    sub = lf.crop(x0, y0, w, h)
    nan = {"disparity": float("nan"), "confidence": 0.0, "horizontal": float("nan"), "vertical": float("nan"),
           "window": (x0, y0, w, h)}
    try:
        res = structure_tensor_disparity(sub, StructureTensorConfig(views="cross", disparity_range=disparity_range))
    except LiftDataError:  # no texture in the window
        return nan
    j, i = y - y0, x - x0
    return {"disparity": float(res.disparity[j, i]), "confidence": float(res.confidence[j, i]),
            "horizontal": float(res.info["horizontal"].disparity[j, i]),
            "vertical": float(res.info["vertical"].disparity[j, i]), "window": (x0, y0, w, h)}


def ground_truth_disparity(lf: LightField) -> np.ndarray | None:
    """The centre view's true disparity when the input has it (HCI's map, or depth with a baseline)."""
    d = lf.meta.get("gt_disparity")
    if d is None and lf.depth is not None and np.isfinite(lf.baseline) and lf.baseline > 0:
        d = lf.depth_to_disparity(lf.depth)
    return None if d is None else np.asarray(d, dtype=np.float32)


def disparity_range(lf: LightField) -> tuple[float, float]:
    """(lo, hi) disparity of the scene, px per view step: the 1st/99th percentiles of the true map
    when there is one, else lift_nb.disparity's quick estimate, else (−2, 2)."""
    gt = ground_truth_disparity(lf)
    if gt is not None and np.isfinite(gt).any():
        lo, hi = np.nanpercentile(gt[np.isfinite(gt)], [1, 99])
        return float(lo), float(hi)
    from .disparity import estimate_disparity_range
    from .errors import LiftDataError

    try:
        return estimate_disparity_range(lf)
    except LiftDataError:
        return -2.0, 2.0


def scene_points(lf: LightField, max_points: int = 20000, object_only: bool = True, seed: int = 0):
    """The centre view as a coloured point cloud in the centre camera frame (metres).

    Depth: `lf.depth` (>0), else the true disparity with the rig's offset (HCI). With masks and
    `object_only`, only the object's pixels. At most `max_points` (a fixed random subset).

    Returns:
        (points (N, 3) float64, colours (N, 3) float32), N = 0 when the input has no depth.
    """
    from .geometry import unproject

    depth = lf.depth
    if depth is None and lf.meta.get("gt_disparity") is not None and np.isfinite(lf.baseline):
        d = lf.meta["gt_disparity"] + float(np.nan_to_num(lf.meta.get("disparity_offset", 0.0)))
        depth = np.where(d > 0, lf.focal * lf.baseline / np.maximum(d, 1e-9), 0.0)
    if depth is None:
        return np.zeros((0, 3)), np.zeros((0, 3), np.float32)
    valid = np.isfinite(depth) & (depth > 0)
    if object_only and lf.masks is not None and (valid & lf.centre_mask()).any():
        valid &= lf.centre_mask()
    ys, xs = np.nonzero(valid)
    if len(ys) > max_points:
        keep = np.sort(np.random.default_rng(seed).choice(len(ys), max_points, replace=False))
        ys, xs = ys[keep], xs[keep]
    pts = unproject(np.stack([xs, ys], -1).astype(np.float64), depth[ys, xs].astype(np.float64), lf.K)
    return pts, lf.centre_view()[ys, xs].astype(np.float32)


# --- static figures --------------------------------------------------------------------------------
def refocus_figure(lf: LightField, disparities=None, apertures=(None, 1.0)):
    """Refocused images: one row per aperture, one column per focus disparity (default: the near
    end, the middle and the far end of the scene's disparity range)."""
    import matplotlib.pyplot as plt

    if disparities is None:
        lo, hi = disparity_range(lf)
        disparities = [hi, 0.5 * (lo + hi), lo]
    fig, axes = plt.subplots(len(apertures), len(disparities),
                             figsize=(3.0 * len(disparities), 3.0 * len(apertures) * lf.H / lf.W + 0.5), squeeze=False)
    for r, a in enumerate(apertures):
        n = len(aperture_views(lf.S, lf.T, a))
        for c, d in enumerate(disparities):
            ax = axes[r, c]
            ax.imshow(np.clip(refocus(lf, d, a), 0, 1))
            ax.set_title(f"d = {d:+.2f} px, {'all' if a is None else f'r = {a:g}:'} {n} views", fontsize=8)
            ax.axis("off")
    fig.suptitle("synthetic refocus (shift-and-add): sharp where the scene's disparity is d", fontsize=9)
    fig.tight_layout()
    return fig


def _draw_epi_pick(fig, lf: LightField, x: int, y: int, d: float | None = None, gt: float | None = None):
    """Centre view with the picked row y and column x, and the two EPIs through them: the row of the
    centre view (dashed) and, for disparity d, the line x(t) = x − (t − t_c)·d through the point."""
    sc, tc = lf.centre_index
    gs = fig.add_gridspec(2, 2, width_ratios=[lf.W, max(lf.H // 3, 8 * lf.S)],
                          height_ratios=[lf.H, max(lf.W // 3, 8 * lf.T)])
    ax0 = fig.add_subplot(gs[0, 0])
    ax0.imshow(lf.centre_view(), interpolation="nearest")
    ax0.axhline(y, color="yellow", lw=0.8)
    ax0.axvline(x, color="cyan", lw=0.8)
    ax0.plot([x], [y], "o", mfc="none", mec="red", ms=8)
    ax0.set_title(f"centre view ({sc}, {tc}); point ({x}, {y})", fontsize=9)
    ax0.set_xticks([])
    ax0.set_yticks([])
    axh = fig.add_subplot(gs[1, 0], sharex=ax0)
    axh.imshow(lf.epi_horizontal(y), aspect="auto", interpolation="nearest",
               extent=(-0.5, lf.W - 0.5, lf.T - 0.5, -0.5))
    axh.axhline(tc, color="yellow", lw=0.8, ls="--")
    axh.set_ylabel("view column t", fontsize=8)
    axh.set_xlabel(f"x (px) — horizontal EPI of row y = {y}", fontsize=8)
    axv = fig.add_subplot(gs[0, 1], sharey=ax0)
    axv.imshow(np.swapaxes(lf.epi_vertical(x), 0, 1), aspect="auto", interpolation="nearest",
               extent=(-0.5, lf.S - 0.5, lf.H - 0.5, -0.5))
    axv.axvline(sc, color="cyan", lw=0.8, ls="--")
    axv.set_xlabel("view row s", fontsize=8)
    axv.set_title(f"vertical EPI, x = {x}", fontsize=8)
    axv.tick_params(labelleft=False)
    for dd, colour in ((gt, "white"), (d, "red")):
        if dd is None or not np.isfinite(dd):
            continue
        t = np.array([-0.5, lf.T - 0.5])
        s = np.array([-0.5, lf.S - 0.5])
        axh.plot(x - (t - tc) * dd, t, color=colour, lw=1.0)
        axv.plot(s, y - (s - sc) * dd, color=colour, lw=1.0)
    axh.set_xlim(-0.5, lf.W - 0.5)
    axh.set_ylim(lf.T - 0.5, -0.5)
    axv.set_xlim(-0.5, lf.S - 0.5)
    axv.set_ylim(lf.H - 0.5, -0.5)
    label = []
    if d is not None and np.isfinite(d):
        label.append(f"EPI slope: d = {d:+.3f} px/view (red)")
    if gt is not None and np.isfinite(gt):
        label.append(f"true d = {gt:+.3f} (white)")
    if label:
        axh.set_title("; ".join(label), fontsize=8)
    return ax0


def epi_pick_figure(lf: LightField, x: int, y: int, d: float | None = None, gt: float | None = None):
    """The figure of :func:`_draw_epi_pick` (pyplot, for notebooks and saved reports)."""
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(8, 8 * (lf.H + lf.W / 3) / (lf.W + lf.H / 3)))
    _draw_epi_pick(fig, lf, x, y, d, gt)
    fig.tight_layout()
    return fig


def image_figure(image: np.ndarray, title: str = ""):
    """An image (e.g. a 3D render) as a pyplot figure, for nb.savefig."""
    import matplotlib.pyplot as plt

    h, w = image.shape[:2]
    fig, ax = plt.subplots(figsize=(6, 6 * h / w))
    ax.imshow(image)
    ax.set_title(title, fontsize=9)
    ax.axis("off")
    fig.tight_layout()
    return fig


# --- widgets (JupyterLab) --------------------------------------------------------------------------
def png_bytes(image: np.ndarray) -> bytes:
    """PNG of an (H, W, 3) image (float in [0, 1] or uint8)."""
    import cv2

    img = np.asarray(image)
    if img.dtype != np.uint8:
        img = (np.clip(img, 0, 1) * 255 + 0.5).astype(np.uint8)
    ok, buf = cv2.imencode(".png", np.ascontiguousarray(img[..., ::-1]))
    return buf.tobytes()


def figure_png(draw, size=(8, 6), dpi: int = 90) -> bytes:
    """PNG of a matplotlib figure drawn by draw(fig) on an off-screen Agg canvas (never pyplot, so the
    notebook's backend does not show it a second time)."""
    import io

    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=size, dpi=dpi)
    FigureCanvasAgg(fig)
    draw(fig)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", bbox_inches="tight")
    return buf.getvalue()


def _widgets():
    try:
        import ipywidgets as widgets
    except ImportError:
        return None
    return widgets


def _image_widget(widgets, png: bytes, width: str = "512px", name: str = ""):
    img = widgets.Image(value=png, format="png", layout=widgets.Layout(width=width))
    if name:
        img.add_class(f"lift-{name}")
    return img


def _slider(widgets, description: str, value, lo, hi, step=None, name: str = ""):
    kind = widgets.IntSlider if step is None else widgets.FloatSlider
    kw = {} if step is None else {"step": step, "readout_format": ".2f"}
    s = kind(value=value, min=lo, max=hi, description=description, continuous_update=False,
             style={"description_width": "initial"}, layout=widgets.Layout(width="420px"), **kw)
    if name:
        s.add_class(f"lift-{name}")
    return s


def subview_widget(lf: LightField, width: str = "512px"):
    """Subview explorer: view row s and column t sliders over the displayed view (None without ipywidgets)."""
    widgets = _widgets()
    if widgets is None:
        return None
    sc, tc = lf.centre_index
    s_slider = _slider(widgets, "view row s", sc, 0, lf.S - 1, name="subview-s")
    t_slider = _slider(widgets, "view column t", tc, 0, lf.T - 1, name="subview-t")
    image = _image_widget(widgets, png_bytes(lf.images[sc, tc]), width, "subview-image")
    title = widgets.HTML()

    def draw(*_):
        s, t = s_slider.value, t_slider.value
        image.value = png_bytes(lf.images[s, t])
        title.value = f"<b>view ({s}, {t})</b>: offset ({s - sc:+d}, {t - tc:+d}) view steps from the centre"

    s_slider.observe(draw, "value")
    t_slider.observe(draw, "value")
    draw()
    return widgets.VBox([widgets.HBox([s_slider, t_slider]), title, image])


def epi_widget(lf: LightField, x: int | None = None, y: int | None = None, width: str = "620px"):
    """EPI explorer: pick a centre-view point by its row / column sliders, or by clicking it (with
    ipympl); the horizontal and vertical EPIs through it show the centre-view row and the line of the
    point's disparity read off its EPI slope (:func:`epi_slope_disparity`; the true one in white)."""
    widgets = _widgets()
    if widgets is None:
        return None
    gt = ground_truth_disparity(lf)
    rng = disparity_range(lf)
    pad = 0.5 + 0.1 * (rng[1] - rng[0])
    rng = (rng[0] - pad, rng[1] + pad)
    x = lf.W // 2 if x is None else int(x)
    y = lf.H // 2 if y is None else int(y)
    x_slider = _slider(widgets, "EPI column x", x, 0, lf.W - 1, name="epi-x")
    y_slider = _slider(widgets, "EPI row y", y, 0, lf.H - 1, name="epi-y")
    readout = widgets.HTML()
    readout.add_class("lift-epi-readout")
    image = _image_widget(widgets, b"", width, "epi-image")
    aspect = (lf.H + lf.W / 3) / (lf.W + lf.H / 3)
    state = {"last": None}

    def draw(*_):
        if state.get("hold"):
            return
        px, py = x_slider.value, y_slider.value
        est = epi_slope_disparity(lf, px, py, disparity_range=rng)
        g = None if gt is None else float(gt[py, px])
        state["last"] = est
        image.value = figure_png(lambda fig: _draw_epi_pick(fig, lf, px, py, est["disparity"], g),
                                 size=(7.0, 7.0 * aspect))
        text = (f"point ({px}, {py}): EPI-slope disparity <b>{est['disparity']:+.3f}</b> px/view "
                f"(horizontal {est['horizontal']:+.3f}, vertical {est['vertical']:+.3f}, confidence "
                f"{est['confidence']:.2f})")
        if g is not None:
            text += f"; true {g:+.3f}"
        if lf.depth is not None and np.isfinite(est["disparity"]) and est["disparity"] > 0 and np.isfinite(lf.baseline):
            off = float(np.nan_to_num(lf.meta.get("disparity_offset", 0.0)))
            text += f"; depth ≈ {lf.focal * lf.baseline / (est['disparity'] + off):.3f} m"
        readout.value = text

    x_slider.observe(draw, "value")
    y_slider.observe(draw, "value")
    draw()
    def pick(px: int, py: int) -> None:  # a click moves both sliders, then draws once
        state["hold"] = True
        try:
            x_slider.value, y_slider.value = px, py
        finally:
            state["hold"] = False
        draw()

    picker = _click_picker(lf, x_slider, y_slider, pick)
    top = [widgets.HBox([y_slider, x_slider])]
    if picker is not None:
        top.append(widgets.HTML("click a point in the small centre view to move both sliders there"))
        top.append(picker)
    return widgets.VBox(top + [readout, image])


def _click_picker(lf: LightField, x_slider, y_slider, pick):
    """A small clickable centre view (ipympl's canvas widget) that calls pick(x, y) on a click and
    follows the sliders; None without ipympl."""
    try:
        from ipympl.backend_nbagg import Canvas, FigureManager
        from matplotlib.figure import Figure
    except Exception:  # noqa: BLE001 - ipympl missing or incompatible: sliders only
        return None
    try:
        fig = Figure(figsize=(3.2, 3.2 * lf.H / lf.W), dpi=80)
        canvas = Canvas(fig)
        FigureManager(canvas, 0)
        canvas.header_visible = False
        canvas.footer_visible = False
        canvas.toolbar_visible = False
        canvas.resizable = False
        ax = fig.add_axes([0, 0, 1, 1])
        ax.imshow(lf.centre_view(), interpolation="nearest")
        ax.axis("off")
        (marker,) = ax.plot([x_slider.value], [y_slider.value], "+", color="red", ms=12, mew=2)

        def on_click(event):
            if event.inaxes is ax and event.xdata is not None:
                pick(int(np.clip(round(event.xdata), 0, lf.W - 1)), int(np.clip(round(event.ydata), 0, lf.H - 1)))

        def follow(*_):
            marker.set_data([x_slider.value], [y_slider.value])
            canvas.draw_idle()

        canvas.mpl_connect("button_press_event", on_click)
        x_slider.observe(follow, "value")
        y_slider.observe(follow, "value")
        canvas.add_class("lift-epi-picker")
        return canvas
    except Exception:  # noqa: BLE001
        return None


def refocus_widget(lf: LightField, width: str = "512px"):
    """Synthetic refocus: a focus-disparity slider and an aperture-radius slider (view steps) over
    the shift-and-add image (:func:`refocus`)."""
    widgets = _widgets()
    if widgets is None:
        return None
    lo, hi = disparity_range(lf)
    pad = 0.25 * max(hi - lo, 0.5)
    step = float(max(round((hi - lo + 2 * pad) / 100, 3), 0.01))
    r_max = float(np.hypot(lf.S // 2, lf.T // 2))
    d_slider = _slider(widgets, "focus disparity d (px/view)", round(0.5 * (lo + hi), 2), round(lo - pad, 2),
                       round(hi + pad, 2), step, name="refocus-d")
    a_slider = _slider(widgets, "aperture radius (views)", round(r_max, 2), 0.0, round(r_max, 2), 0.5,
                       name="refocus-aperture")
    info = widgets.HTML()
    image = _image_widget(widgets, b"", width, "refocus-image")

    def draw(*_):
        d, a = d_slider.value, a_slider.value
        n = len(aperture_views(lf.S, lf.T, a))
        image.value = png_bytes(refocus(lf, d, a))
        info.value = f"focused at d = {d:+.2f} px/view, aperture radius {a:.1f} ({n} of {lf.n_views} views)"

    d_slider.observe(draw, "value")
    a_slider.observe(draw, "value")
    draw()
    return widgets.VBox([widgets.HBox([d_slider, a_slider]), info, image])
