"""The per-frame pipeline end to end, `lift splat` on top of it, and the parity of `lift splat` with
the tracker's own frame model (one frame, one pipeline)."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
import torch

from lift_nb.cli import main
from lift_nb.fitting import heldout_views
from lift_nb.fitting.views import prepare_views
from lift_nb.gaussians import load_ply
from lift_nb.harness import Frame
from lift_nb.io import LiftSequence
from lift_nb.method import FrameContext, LiftTracker, build_config, frame_gaussians, frame_points, segment_frame
from lift_nb.render import render
from lift_nb.synthetic.procedural import ProceduralScene, procedural_trajectory, write_procedural_sequence

SMALL = {"gaussians.train.steps": 6, "gaussians.train.views_per_step": 4, "gaussians.init.max_gaussians": 400,
         "refine.steps": 3, "refine.views_per_step": 3, "refine.max_side": 48}


@pytest.fixture(scope="module")
def tiny_seq(tmp_path_factory):
    root = tmp_path_factory.mktemp("seq") / "box"
    return write_procedural_sequence(root, 3, ProceduralScene(size=(48, 36), views=(5, 5)),
                                     procedural_trajectory(3, step_t=(0.003, 0.0, 0.0), step_rotvec=(0.0, 0.03, 0.0)))


def test_stages_with_held_out_views(tiny_seq):
    """segment → points → Gaussians with 8 held-out views: they are left out of the fit, and the
    reported held-out PSNR is what rendering the returned Gaussians into them gives."""
    lf = LiftSequence(tiny_seq)[0]
    cfg = build_config(overrides={"points.source": "sensor", "gaussians.train.steps": 15,
                                  "gaussians.train.views_per_step": 4, "gaussians.train.n_heldout": 8,
                                  "gaussians.train.eval_every": 0, "gaussians.train.device": "cpu",
                                  "gaussians.train.max_side": None}).resolved()
    ctx = FrameContext(lf, cfg)
    masks, seg = segment_frame(ctx)
    assert seg["backend"] == "gt" and np.array_equal(masks, lf.masks)
    cloud, pts = frame_points(ctx)
    assert pts["n"] == len(cloud) > 100 and pts["source"].startswith("sensor")
    fit, info = frame_gaussians(ctx, cloud)
    g = fit.trained
    assert info["heldout_views"] == heldout_views(5, 5, 8).tolist()
    assert info["n_gaussians"] == len(g) <= info["n_gaussians_init"] <= info["n_points"]
    assert info["dc_share_median"] == pytest.approx(1.0, abs=1e-6)
    assert info["train"]["heldout_psnr"] > info["train"]["heldout_psnr_init"]
    # the views every stage read: the frame's with each view's black level removed (lift_nb.response)
    vs = prepare_views(ctx.lf, np.array(info["heldout_views"]), True, cfg.gaussians.train.crop_margin, None)
    with torch.no_grad():
        out = render(g, vs.cam_to_centre, vs.K, vs.width, vs.height, backend="cpu")
    m = vs.masks.unsqueeze(-1).float()
    mse = float((((out.rgb - vs.images) ** 2) * m).sum() / (3 * m.sum()))
    assert info["train"]["heldout_psnr"] == pytest.approx(-10 * np.log10(mse), abs=1e-3)


@pytest.mark.parametrize("depth", ["sensor", "lightfield"])
def test_lift_splat_builds_the_trackers_frame_model(tiny_seq, tmp_path, depth):
    """`lift splat --frame k` writes exactly the Gaussians the tracker builds for frame k with the
    same settings (the PLY holds float32, as the model does): the frame-to-frame tracker, which builds
    Gaussians on every frame (against the model, only keyframes get them). Without the disparity window:
    from frame 1 on the tracker searches disparity where its prediction puts the object, which a lone
    frame has no prediction for (tracking.disparity_window = 0 is the lone frame's whole-range search)."""
    window_off = {"tracking.disparity_window": 0.0}
    sets = [f"{k}={v}" for k, v in {**SMALL, "points.source": depth, **window_off}.items()]
    out = tmp_path / "frame1.ply"
    rc = main(["splat", str(tiny_seq), "--frame", "1", "--out", str(out), "--depth-source", "gt",
               *sum((["--set", s] for s in sets), [])])
    assert rc == 0
    seq = LiftSequence(tiny_seq, depth_source="gt")
    tracker = LiftTracker(build_config(overrides={**SMALL, "points.source": depth, "tracking.mode": "frame",
                                                  **window_off}))
    tracker.init(Frame.from_sequence(seq, 0, "gt").lightfield(), seq.obj_to_cam[0])
    tracker.step(Frame.from_sequence(seq, 1, "gt").lightfield())
    model = tracker.prev  # frame 1's model
    written = load_ply(out)
    assert len(written) == len(model.gaussians)
    for name in ("means", "quats", "log_scales", "opacity_logits", "sh"):
        assert torch.equal(getattr(written, name), getattr(model.gaussians, name).to(torch.float32)), name


def test_cli_prints_its_report_and_reports_bad_input(tiny_seq, tmp_path, capsys):
    rc = main(["splat", str(tiny_seq), "--out", str(tmp_path / "a.ply"), "--depth", "sensor", "--train-steps", "3",
               "--set", "gaussians.train.n_heldout=8"])
    text = capsys.readouterr().out
    assert rc == 0 and "held-out PSNR" in text and "seconds" in text
    psnr = float(text.split("held-out PSNR")[1].split("dB")[0])
    assert 10 < psnr < 60
    copy = tmp_path / "nomasks"
    shutil.copytree(tiny_seq, copy)
    for m in copy.glob("LF_*/masks"):
        shutil.rmtree(m)
    rc = main(["splat", str(copy), "--out", str(tmp_path / "x.ply"), "--depth", "sensor", "--segmentation", "gt"])
    assert rc == 2 and "masks" in capsys.readouterr().err
    # the default segmentation, "auto", falls back to the weight-free backend without masks
    rc = main(["splat", str(copy), "--out", str(tmp_path / "auto.ply"), "--depth", "sensor", "--json",
               "--train-steps", "2"])
    report = json.loads(capsys.readouterr().out)
    assert rc == 0 and report["segment"]["backend"] == "lf-grabcut" and report["n_gaussians"] > 50
    rc = main(["splat", str(tiny_seq), "--out", str(tmp_path / "x.ply"), "--frame", "7"])
    assert rc == 2 and "out of range" in capsys.readouterr().err
    rc = main(["splat", str(tiny_seq), "--out", str(tmp_path / "x.ply"), "--set", "gaussians.train.stepz=3"])
    err = capsys.readouterr().err
    assert rc == 2 and "gaussians.train.steps" in err  # the close match is named


def test_sensor_points_at_a_reflections_virtual_depth_are_cut(tiny_seq):
    """A depth sensor triangulates a mirror's reflection at its virtual depth, behind the surface: the
    reflection depth band drops those points from a sensor's cloud too. Kept: exactly the points on the
    object (0.44-0.53 m here); the scene's background plane (0.9 m), which this small render's mask
    edge also holds, goes with the reflections."""
    from lift_nb.lightfield import LightField

    lf = LiftSequence(tiny_seq)[0]
    mask = lf.masks[lf.centre_index]
    ys, xs = np.nonzero(mask)
    mirror = (xs < np.median(xs)) & (ys < np.median(ys))  # a quarter of the object shows the room
    depth = lf.depth.copy()
    on_object = depth[ys, xs] < 0.7
    depth[ys[mirror], xs[mirror]] += 0.6
    lf = LightField(lf.images, lf.K, lf.baseline, lf.poses, masks=lf.masks, depth=depth, meta=lf.meta)
    clouds = {}
    for band in (0.75, 0.0):
        cfg = build_config(overrides={"points.source": "sensor", "points.lightfield.depth_band": band}).resolved()
        clouds[band], info = frame_points(FrameContext(lf, cfg))
    kept = {tuple(p) for p in clouds[0.75].pixels.tolist()}
    has_depth = np.isfinite(depth[ys, xs]) & (depth[ys, xs] > 0)
    assert len(clouds[0.0]) == has_depth.sum()
    assert kept == {(x, y) for x, y, m, d, o in zip(xs, ys, mirror, has_depth, on_object) if d and o and not m}
    assert info["depth_band"]["kept"] == len(clouds[0.0])  # band 0: everything kept
    # with masks the tracker computed itself the band is off (design.md#reflection-depth-band)
    cfg = build_config(overrides={"points.source": "sensor"}).resolved()
    ctx = FrameContext(lf, cfg)
    ctx.cache["segment_backend"] = "lf-grabcut"
    assert len(frame_points(ctx)[0]) == len(clouds[0.0])
