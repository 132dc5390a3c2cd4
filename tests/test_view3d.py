"""lift_nb.view3d: the outlier-robust framing, the display axes, the layers a WebGL figure carries,
the still it renders headless (pyvista, and the matplotlib fallback), bad input, and nb.show3d."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from lift_nb.errors import LiftDataError
from lift_nb.view3d import View3D, robust_box


def _cloud(n=2000, seed=0, centre=(0.02, -0.01, 0.45), half=0.03):
    r = np.random.default_rng(seed)
    return np.asarray(centre) + r.uniform(-half, half, (n, 3)), r.uniform(0, 1, (n, 3))


def test_robust_box_frames_the_bulk_not_the_outliers():
    pts, _ = _cloud()
    far = np.array([[5.0, 0.0, 9.0], [-3.0, 2.0, 0.01], [0.0, -4.0, 7.0]])
    centre, half = robust_box(np.concatenate([pts, far]))
    # the bulk spans ±0.03 m about its centre: the cube is that, widened by the margin, not metres
    assert np.allclose(centre, [0.02, -0.01, 0.45], atol=0.003)
    assert 0.03 <= half <= 0.03 * 1.3 + 0.003
    naive = (np.concatenate([pts, far]).max(0) - np.concatenate([pts, far]).min(0)).max() / 2
    assert naive > 50 * half
    # a single point and an empty input still get a frame of the minimum side
    c1, h1 = robust_box(np.array([[0.1, 0.2, 0.3]]))
    assert np.allclose(c1, [0.1, 0.2, 0.3]) and h1 == pytest.approx(0.0025)
    assert robust_box(np.zeros((0, 3)))[1] > 0


def test_figure_uses_the_display_axes_and_counts_what_it_leaves_out():
    pts, cols = _cloud(500)
    far = np.array([[0.0, 0.0, 30.0], [9.0, 9.0, 9.0]])
    view = View3D("cloud").add_points("object", np.concatenate([pts, far]), np.concatenate([cols, [[1, 0, 0]] * 2]))
    fig = view.figure()
    (trace,) = fig.data
    assert len(trace.x) == 500  # the two outliers are not drawn ...
    assert "2 outlying points outside the frame" in fig.layout.title.text  # ... and the title says so
    # camera (x, y, z) is shown as (x, z, −y): depth away from the rig, up on screen is −y
    xyz = np.stack([trace.x, trace.y, trace.z], 1)
    assert np.allclose(xyz, pts @ np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]]), atol=1e-12)
    centre, half = view.box()
    for axis, c in zip((fig.layout.scene.xaxis, fig.layout.scene.yaxis, fig.layout.scene.zaxis), centre):
        assert axis.range == pytest.approx((c - half, c + half))
    assert fig.layout.scene.aspectmode == "cube" and fig.layout.scene.camera.up.z == 1
    assert trace.marker.color[0] == "#{:02x}{:02x}{:02x}".format(*(np.round(cols[0] * 255).astype(int)))
    # a trajectory vertex far out is counted too, not dropped silently
    view.add_trajectory("path", np.concatenate([pts[:3], [[0.0, 0.0, 40.0]]]))
    assert "3 outlying points outside the frame" in view.figure().layout.title.text


def test_layers_subsample_hide_and_carry_poses_and_trajectories():
    pts, cols = _cloud(3000)
    view = View3D("t", max_points=1000).add_points("dense", pts, cols)
    again = View3D("t", max_points=1000).add_points("dense", pts, cols)
    assert len(view.layers[0].xyz) == 1000 and "1000 of 3000" in view.layers[0].name
    assert np.array_equal(view.layers[0].xyz, again.layers[0].xyz)  # a fixed subset
    R = np.array([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]])
    P = np.eye(4)
    P[:3, :3], P[:3, 3] = R, [0.01, 0.0, 0.45]
    view.add_poses("pose", P[None], length=0.02)
    view.add_trajectory("path", np.array([[0.0, 0, 0.44], [0.01, 0, 0.45], [0.02, 0, 0.46]]))
    view.add_values("error", pts[:10], np.r_[np.arange(9.0), np.nan], visible=False)
    assert np.allclose(view.layers[-1].colours[-1], 0.6)  # no value is grey, not "no error"
    fig = view.figure()
    names = [t.name for t in fig.data]
    assert names[0].startswith("dense") and names[-2] == "path" and names[-1].startswith("error")
    assert fig.data[-1].visible == "legendonly"  # hidden layers are a legend click away
    assert list(fig.data[-2].text) == ["frame 0", "frame 1", "frame 2"]
    # the triad's x axis (red) runs from the origin along R's first column, 2 cm
    red = next(t for t in fig.data if t.name == "pose")
    seg = np.stack([red.x[:2], red.y[:2], red.z[:2]], 1)
    to_display = np.array([[1, 0, 0], [0, 0, 1], [0, -1, 0]])
    assert np.allclose(seg[0], to_display @ P[:3, 3]) and np.allclose(seg[1] - seg[0], to_display @ (0.02 * R[:, 0]))
    # a hidden layer does not set the framing
    assert np.allclose(view.box()[0], View3D(max_points=1000).add_points("d", pts, cols)
                       .add_poses("pose", P[None], length=0.02)
                       .add_trajectory("path", np.array([[0.0, 0, 0.44], [0.01, 0, 0.45], [0.02, 0, 0.46]])).box()[0])


def test_gaussians_layer_leaves_out_the_transparent_ones():
    from lift_nb.gaussians.container import Gaussians
    from lift_nb.gaussians.sh import C0

    means = torch.tensor([[0.0, 0, 0.4], [0.01, 0, 0.4], [0.0, 0.01, 0.41]])
    g = Gaussians.from_points(means, torch.full((3, 3), 0.5), opacity=torch.tensor([0.9, 0.01, 0.5]))
    layer = View3D().add_gaussians("G", g).layers[0]
    assert len(layer.xyz) == 2 and "(2 Gaussians)" in layer.name
    assert np.allclose(layer.colours, np.clip(0.5 + C0 * g.sh[[0, 2], 0].numpy(), 0, 1), atol=1e-6)


def test_bad_input_is_one_clear_error():
    view = View3D()
    with pytest.raises(LiftDataError, match=r"object: expected \(N, 3\)"):
        view.add_points("object", np.zeros((5, 2)))
    with pytest.raises(LiftDataError, match="5 points but 4 colours"):
        view.add_points("object", np.zeros((5, 3)), np.zeros((4, 3)))
    with pytest.raises(LiftDataError, match=r"expected \(K, 4, 4\)"):
        view.add_poses("keyframes", np.eye(4))


def _content_bbox(img):
    ys, xs = np.nonzero((img < 235).any(-1))
    return xs.min(), xs.max(), ys.min(), ys.max()


@pytest.mark.parametrize("renderer", ["pyvista", "matplotlib"])
def test_still_keeps_the_object_in_view_despite_outliers(renderer, monkeypatch):
    import lift_nb.view3d as v3

    if renderer == "matplotlib":
        monkeypatch.setattr(v3, "_still_pyvista", lambda *a, **k: (_ for _ in ()).throw(RuntimeError("no EGL")))
    pts, cols = _cloud(3000)
    cols[:] = [0.1, 0.2, 0.8]
    outliers = np.array([[4.0, 0.0, 9.0], [-2.0, 1.0, 0.1]])
    view = View3D().add_points("object", np.concatenate([pts, outliers]), np.concatenate([cols, cols[:2]]))
    if renderer == "pyvista":  # a bug in our pyvista path must fail here, not fall back quietly
        try:
            import pyvista as pv

            pv.Plotter(off_screen=True, window_size=(8, 8)).close()
        except Exception as exc:  # noqa: BLE001
            pytest.skip(f"VTK cannot open an off-screen context here ({exc}); the matplotlib case covers it")
        monkeypatch.setattr(v3, "_still_matplotlib", lambda *a, **k: pytest.fail("fell back to matplotlib"))
    img, how = view.still(size=(320, 240))
    assert how == renderer and img.shape == (240, 320, 3) and img.dtype == np.uint8
    blue = (img[..., 2] > 150) & (img[..., 0] < 100)  # the object's colour
    ys, xs = np.nonzero(blue)
    assert blue.mean() > 0.03  # the object fills a real share of the picture, not a dot in a corner
    assert abs(xs.mean() - 160) < 60 and abs(ys.mean() - 120) < 50
    # turning the view changes the picture
    assert not np.array_equal(view.still(azimuth=70, size=(320, 240))[0], img)


def test_show3d_saves_the_still_and_its_caption_headless(tmp_path):
    import lift_nb.notebook as nb

    nb.setup(tmp_path / "out", interactive=False)
    pts, cols = _cloud(400)
    path = nb.show3d(View3D("x").add_points("object", pts, cols), "cloud_3d", caption="a cloud")
    assert path.name == "cloud_3d.png" and path.stat().st_size > 2000
    caption = json.loads((tmp_path / "out" / "captions.json").read_text())["cloud_3d.png"]
    assert caption.startswith("a cloud (3D, rendered by ")
