"""3D views you turn with the mouse: point clouds, Gaussians, trajectories and poses in one scene.

A :class:`View3D` is a list of layers in the centre camera's frame (OpenCV axes, metres). It draws
two ways from the same layers and the same framing:

* :meth:`View3D.figure` — a plotly WebGL figure. JupyterLab renders it with the plotly extension
  that ships in the plotly wheel (no server, no port, no kernel round trip): drag to orbit, scroll to
  zoom, click a legend entry to hide a layer, hover for a point's coordinates. Why plotly and not
  pyvista-trame, k3d or viser: environment.md, "3D views".
* :meth:`View3D.still` — an (H, W, 3) image rendered off screen (pyvista through EGL; matplotlib
  when VTK cannot open a context), the view papermill, `lift reports` and CI save.

Displayed axes: x to the right, z (depth) away from the rig, −y up, so "up" on screen is up in
the scene and a turntable drag turns the object about the vertical. The framing is robust to
outliers (:func:`robust_box`): a few stray points (a reflection's virtual depth, a mis-matched
pixel) neither shrink the object to a corner nor pull the camera away; points (and trajectory or
triad vertices) outside the frame are counted in the title, not silently dropped.

    view = View3D("frame 0")
    view.add_points("object", xyz, rgb)
    view.add_trajectory("estimate", poses[:, :3, 3])
    nb.show3d(view, "scene_3d")      # WebGL in Lab; the still PNG saved (and shown) headless
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .errors import LiftDataError

# The display frame: (x, y, z)_camera -> (x, z, −y), so the display's z is up.
_TO_DISPLAY = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
AXIS_TITLES = ("x (m)", "z, depth (m)", "−y, up (m)")
_AXIS_COLOURS = ("#d62728", "#2ca02c", "#1f77b4")  # x, y, z of a pose


@dataclass
class Layer:
    """One thing drawn: `kind` "points" (xyz (N, 3)), "line" (a polyline through xyz) or
    "segments" (xyz (2M, 3): M separate segments, one colour each).

    colours: (N, 3) in [0, 1] per point (per segment for "segments"), or None for `colour`.
    """

    name: str
    kind: str
    xyz: np.ndarray
    colours: np.ndarray | None = None
    colour: str = "#1f77b4"
    size: float = 2.0
    visible: bool = True
    labels: list[str] | None = None


def _as_xyz(xyz, what: str) -> np.ndarray:
    arr = np.asarray(xyz, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise LiftDataError(f"{what}: expected (N, 3) points in metres, got shape {arr.shape}")
    return arr


def _hex(rgb: np.ndarray) -> list[str]:
    c = (np.clip(np.nan_to_num(rgb, nan=0.5), 0, 1) * 255 + 0.5).astype(np.uint8)
    return [f"#{r:02x}{g:02x}{b:02x}" for r, g, b in c]


def robust_box(xyz: np.ndarray, quantile: float = 0.01, margin: float = 0.15,
               min_side: float = 0.005) -> tuple[np.ndarray, float]:
    """A cube that frames the bulk of the points: per axis the [q, 1 − q] quantile range, widened by
    `margin` of itself on both sides; the cube's side is the widest axis (so proportions stay true).

    Args:
        xyz: (N, 3) points (any frame), N ≥ 1.
        quantile: share of points on each side of each axis allowed to fall outside.
        margin: padding, as a fraction of the quantile range.
        min_side: the smallest side, metres (a single point or a flat cloud still gets a frame).

    Returns:
        (centre (3,), half side) — points p with all(|p − centre| ≤ half) are in the frame.
    """
    xyz = np.asarray(xyz, dtype=np.float64)
    xyz = xyz[np.isfinite(xyz).all(1)]
    if not len(xyz):
        return np.zeros(3), min_side / 2
    lo, hi = np.quantile(xyz, quantile, axis=0), np.quantile(xyz, 1 - quantile, axis=0)
    pad = margin * (hi - lo)
    lo, hi = lo - pad, hi + pad
    return (lo + hi) / 2, max(float((hi - lo).max()), min_side) / 2


@dataclass
class View3D:
    """A 3D scene of layers in the centre camera frame (see the module docstring).

    max_points: a points layer with more points is drawn from a fixed random subset (the WebGL
    figure stays a few MB at most); the layer's name (its legend entry) says so.
    """

    title: str = ""
    max_points: int = 40000
    layers: list[Layer] = field(default_factory=list)

    # --- building ------------------------------------------------------------------------------
    def add_points(self, name: str, xyz, colours=None, colour: str = "#1f77b4", size: float = 2.0,
                   visible: bool = True, seed: int = 0) -> "View3D":
        """Points (N, 3) metres, camera frame; colours (N, 3) in [0, 1] or one `colour`."""
        pts = _as_xyz(xyz, name)
        cols = None if colours is None else np.asarray(colours, dtype=np.float64).reshape(-1, 3)
        if cols is not None and len(cols) != len(pts):
            raise LiftDataError(f"{name}: {len(pts)} points but {len(cols)} colours")
        if len(pts) > self.max_points:
            keep = np.sort(np.random.default_rng(seed).choice(len(pts), self.max_points, replace=False))
            pts, cols = pts[keep], None if cols is None else cols[keep]
            name = f"{name} ({self.max_points} of {len(np.asarray(xyz))})"
        self.layers.append(Layer(name, "points", pts, cols, colour, size, visible))
        return self

    def add_values(self, name: str, xyz, values, cmap: str = "viridis", vmax: float | None = None,
                   size: float = 2.0, visible: bool = True) -> "View3D":
        """Points coloured by a value per point (e.g. an error in mm) through a matplotlib colour map,
        from 0 to vmax (default: the 95th percentile, so a few large values do not wash it out)."""
        from matplotlib import colormaps

        v = np.asarray(values, dtype=np.float64).reshape(-1)
        top = float(np.nanpercentile(v, 95)) if vmax is None and np.isfinite(v).any() else (vmax or 1.0)
        rgb = colormaps[cmap](np.clip(np.nan_to_num(v) / max(top, 1e-12), 0, 1))[:, :3]
        rgb[~np.isfinite(v)] = 0.6  # no value: grey, not the colour of 0
        return self.add_points(f"{name} (0 … {top:.3g})", xyz, rgb, size=size, visible=visible)

    def add_gaussians(self, name: str, gaussians, min_opacity: float = 0.05, size: float = 3.0,
                      visible: bool = True) -> "View3D":
        """A Gaussians container's means (camera frame), coloured by the DC band of their SH; the
        nearly transparent ones (opacity < min_opacity) left out."""
        from .gaussians.sh import C0

        means = gaussians.means.detach().cpu().double().numpy()
        rgb = np.clip((0.5 + C0 * gaussians.sh[:, 0]).detach().cpu().double().numpy(), 0, 1)
        keep = gaussians.opacities.detach().cpu().double().numpy().reshape(-1) >= min_opacity
        return self.add_points(f"{name} ({int(keep.sum())} Gaussians)", means[keep], rgb[keep], size=size,
                               visible=visible)

    def add_trajectory(self, name: str, positions, colour: str = "#ff7f0e", size: float = 3.0,
                       labels: list[str] | None = None, visible: bool = True) -> "View3D":
        """A polyline through positions (T, 3) metres (e.g. poses[:, :3, 3]); labels: hover text per point."""
        pts = _as_xyz(positions, name)
        self.layers.append(Layer(name, "line", pts, None, colour, size, visible,
                                 labels or [f"frame {i}" for i in range(len(pts))]))
        return self

    def add_poses(self, name: str, poses, length: float = 0.02, visible: bool = True) -> "View3D":
        """Each rigid transform into the camera frame (K, 4, 4) — an object-to-camera pose, or a
        subview's camera-to-centre pose — as a triad at its origin: its x, y, z axes in red, green
        and blue, `length` metres long."""
        P = np.asarray(poses, dtype=np.float64)
        if P.ndim != 3 or P.shape[1:] != (4, 4):
            raise LiftDataError(f"{name}: expected (K, 4, 4) poses, got shape {P.shape}")
        starts = np.repeat(P[:, :3, 3], 3, axis=0)
        ends = starts + length * np.concatenate([P[k, :3, :3].T for k in range(len(P))])
        seg = np.stack([starts, ends], 1).reshape(-1, 3)
        cols = np.tile(np.array([[0.84, 0.15, 0.16], [0.17, 0.63, 0.17], [0.12, 0.47, 0.71]]), (len(P), 1))
        self.layers.append(Layer(name, "segments", seg, cols, "#333333", 3.0, visible))
        return self

    # --- framing -------------------------------------------------------------------------------
    def box(self) -> tuple[np.ndarray, float]:
        """The display-frame cube (centre, half side) of every visible layer (:func:`robust_box`)."""
        shown = [L.xyz for L in self.layers if L.visible and len(L.xyz)]
        if not shown:
            return np.zeros(3), 0.0025
        return robust_box(np.concatenate(shown) @ _TO_DISPLAY.T)

    def _framed(self):
        """(layer, display xyz, in-frame mask) per layer, and the number of points outside the frame."""
        centre, half = self.box()
        out, outside = [], 0
        for L in self.layers:
            d = L.xyz @ _TO_DISPLAY.T
            inside = np.isfinite(d).all(1) & (np.abs(d - centre) <= half).all(1)
            if L.kind == "segments":  # keep or drop whole segments
                inside = np.repeat(inside.reshape(-1, 2).all(1), 2)
            if L.visible:  # points, and trajectory / triad vertices: none leaves the frame uncounted
                outside += int((~inside).sum())
            out.append((L, d, inside))
        return out, outside, centre, half

    def _title(self, outside: int) -> str:
        if not outside:
            return self.title
        return self.title + f" ({outside} outlying point{'s' if outside > 1 else ''} outside the frame)"

    # --- drawing -------------------------------------------------------------------------------
    def figure(self, height: int = 520):
        """The plotly figure (WebGL scatter3d traces; see the module docstring)."""
        import plotly.graph_objects as go

        framed, outside, centre, half = self._framed()
        fig = go.Figure()
        for L, d, inside in framed:
            d = d[inside]
            common = {"name": L.name, "visible": True if L.visible else "legendonly", "showlegend": True}
            if L.kind == "points":
                colour = _hex(L.colours[inside]) if L.colours is not None else L.colour
                fig.add_trace(go.Scatter3d(x=d[:, 0], y=d[:, 1], z=d[:, 2], mode="markers",
                                           marker={"size": L.size, "color": colour}, hoverinfo="x+y+z+name",
                                           **common))
            elif L.kind == "line":
                labels = [t for t, k in zip(L.labels or [], inside) if k] or None
                fig.add_trace(go.Scatter3d(x=d[:, 0], y=d[:, 1], z=d[:, 2], mode="lines+markers",
                                           line={"color": L.colour, "width": L.size},
                                           marker={"size": L.size, "color": L.colour}, text=labels,
                                           hoverinfo="text+name", **common))
            else:  # segments, grouped by colour (one trace per axis colour, gaps between segments)
                seg = d.reshape(-1, 2, 3)
                keep = inside.reshape(-1, 2)[:, 0]
                cols = _hex(L.colours) if L.colours is not None else [L.colour] * len(seg)
                for i, c in enumerate(dict.fromkeys(cols)):
                    pick = [j for j in range(len(seg)) if keep[j] and cols[j] == c]
                    xyz = np.full((3 * len(pick), 3), np.nan)
                    xyz[0::3], xyz[1::3] = seg[pick, 0], seg[pick, 1]
                    fig.add_trace(go.Scatter3d(x=xyz[:, 0], y=xyz[:, 1], z=xyz[:, 2], mode="lines",
                                               line={"color": c, "width": 4}, hoverinfo="name",
                                               legendgroup=L.name, **{**common, "showlegend": i == 0}))
        axes = {}
        for key, title, c in zip(("xaxis", "yaxis", "zaxis"), AXIS_TITLES, centre):
            axes[key] = {"title": {"text": title}, "range": [c - half, c + half], "backgroundcolor": "white",
                         "gridcolor": "#dddddd", "zerolinecolor": "#bbbbbb"}
        fig.update_layout(
            title={"text": self._title(outside), "font": {"size": 13}}, height=height,
            margin={"l": 0, "r": 0, "t": 36, "b": 0}, legend={"itemsizing": "constant"},
            # the camera looks from the rig's side (−depth), a little from the right and above
            scene={**axes, "aspectmode": "cube", "dragmode": "turntable",
                   "camera": {"eye": {"x": 0.5, "y": -1.6, "z": 0.55}, "up": {"x": 0, "y": 0, "z": 1}}},
            uirevision="lift-view3d")
        return fig

    def still(self, azimuth: float = 20.0, elevation: float = 18.0,
              size: tuple[int, int] = (640, 480)) -> tuple[np.ndarray, str]:
        """An off-screen render of the same framed layers, seen from `azimuth` degrees right of the
        rig and `elevation` above it.

        Returns:
            ((H, W, 3) uint8 image, "pyvista" or "matplotlib").
        """
        framed, outside, centre, half = self._framed()
        az, el = np.radians(azimuth), np.radians(elevation)
        towards_eye = np.array([np.sin(az) * np.cos(el), -np.cos(az) * np.cos(el), np.sin(el)])
        try:
            return _still_pyvista(framed, centre, half, towards_eye, size, self._title(outside)), "pyvista"
        except Exception:  # noqa: BLE001 - no EGL / VTK context here: matplotlib draws it instead
            return _still_matplotlib(framed, centre, half, azimuth, elevation, size, self._title(outside)), \
                "matplotlib"


def _still_pyvista(framed, centre, half, towards_eye, size, title) -> np.ndarray:
    import os
    import sys

    if "vtkmodules" not in sys.modules:  # headless: EGL, not an X window (as the Makefile sets)
        os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")
    import pyvista as pv

    plotter = pv.Plotter(off_screen=True, window_size=size)
    try:
        plotter.set_background("white")
        for L, d, inside in framed:
            if not L.visible or not inside.any():
                continue
            d = d[inside]
            if L.kind == "points":
                cloud = pv.PolyData(d)
                if L.colours is not None:
                    cloud["rgb"] = (np.clip(L.colours[inside], 0, 1) * 255).astype(np.uint8)
                    plotter.add_points(cloud, scalars="rgb", rgb=True, point_size=max(2.0, 1.5 * L.size))
                else:
                    plotter.add_points(cloud, color=L.colour, point_size=max(2.0, 1.5 * L.size))
            elif L.kind == "line":
                plotter.add_mesh(pv.lines_from_points(d), color=L.colour, line_width=L.size)
                plotter.add_points(pv.PolyData(d), color=L.colour, point_size=2 * L.size)
            else:
                lines = pv.line_segments_from_points(d)
                cols = L.colours[inside.reshape(-1, 2)[:, 0]] if L.colours is not None else None
                if cols is not None:
                    lines.cell_data["rgb"] = (np.clip(cols, 0, 1) * 255).astype(np.uint8)
                    plotter.add_mesh(lines, scalars="rgb", rgb=True, line_width=3)
                else:
                    plotter.add_mesh(lines, color=L.colour, line_width=3)
        lo, hi = centre - half, centre + half
        plotter.add_mesh(pv.Box(bounds=(lo[0], hi[0], lo[1], hi[1], lo[2], hi[2])).outline(), color="#cccccc")
        plotter.camera.focal_point = tuple(centre)
        plotter.camera.position = tuple(centre + towards_eye * 8 * half)
        plotter.camera.up = (0.0, 0.0, 1.0)
        plotter.reset_camera(bounds=(lo[0], hi[0], lo[1], hi[1], lo[2], hi[2]))
        plotter.camera.zoom(1.2)
        if title:
            plotter.add_text(title, font_size=9, color="black")
        return np.asarray(plotter.screenshot(return_img=True))[..., :3].copy()
    finally:
        plotter.close()


def _still_matplotlib(framed, centre, half, azimuth, elevation, size, title) -> np.ndarray:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(size[0] / 100, size[1] / 100), dpi=100)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(projection="3d")
    for L, d, inside in framed:
        if not L.visible or not inside.any():
            continue
        d = d[inside]
        if L.kind == "points":
            c = np.clip(L.colours[inside], 0, 1) if L.colours is not None else L.colour
            ax.scatter(d[:, 0], d[:, 1], d[:, 2], c=c, s=L.size, depthshade=False, label=L.name)
        elif L.kind == "line":
            ax.plot(d[:, 0], d[:, 1], d[:, 2], "-o", color=L.colour, ms=L.size, label=L.name)
        else:
            cols = L.colours[inside.reshape(-1, 2)[:, 0]] if L.colours is not None else [L.colour] * (len(d) // 2)
            for seg, c in zip(d.reshape(-1, 2, 3), cols):
                ax.plot(seg[:, 0], seg[:, 1], seg[:, 2], color=c, lw=1.5)
    for setter, c in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), centre):
        setter(c - half, c + half)
    ax.set_box_aspect((1, 1, 1))
    for setter, t in zip((ax.set_xlabel, ax.set_ylabel, ax.set_zlabel), AXIS_TITLES):
        setter(t, fontsize=7)
    ax.view_init(elev=elevation, azim=-90 + azimuth)  # azimuth 0: looking along +depth from the rig
    if title:
        ax.set_title(title, fontsize=8)
    fig.canvas.draw()
    return np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()
