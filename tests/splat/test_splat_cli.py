"""`splat_frame` end to end and the `lift splat` command on a tiny procedural LiFT sequence."""

from __future__ import annotations

import shutil

import numpy as np
import pytest
import torch

from lift_nb.cli import main
from lift_nb.gaussians import load_ply
from lift_nb.io import LiftSequence
from lift_nb.procedural import ProceduralScene, write_procedural_sequence
from lift_nb.render import render
from lift_nb.splat import SplatConfig, heldout_views, splat_frame
from lift_nb.splat.views import prepare_views


@pytest.fixture(scope="module")
def tiny_seq(tmp_path_factory):
    root = tmp_path_factory.mktemp("seq") / "box"
    return write_procedural_sequence(root, n_frames=1, scene=ProceduralScene(size=(48, 36), views=(5, 5)))


def test_splat_frame_end_to_end(tiny_seq):
    lf = LiftSequence(tiny_seq)[0]
    cfg = SplatConfig.preset("fast", steps=15, views_per_step=4, eval_every=0, device="cpu")
    cfg.init.point_source = "depth"
    g, report = splat_frame(lf, cfg)
    assert report.heldout_views == heldout_views(5, 5, 8).tolist()
    assert report.n_gaussians == len(g) <= report.n_gaussians_init <= report.n_points
    assert report.point_source == "depth" and report.preset == "fast"
    assert report.dc_share_median == pytest.approx(1.0, abs=1e-6)
    assert report.heldout_psnr > report.heldout_psnr_init
    # The report's held-out PSNR is what rendering the returned Gaussians into those views gives.
    vs = prepare_views(lf, np.array(report.heldout_views), True, cfg.train.crop_margin, None)
    with torch.no_grad():
        out = render(g, vs.cam_to_centre, vs.K, vs.width, vs.height, backend="cpu")
    m = vs.masks.unsqueeze(-1).float()
    mse = float((((out.rgb - vs.images) ** 2) * m).sum() / (3 * m.sum()))
    assert report.heldout_psnr == pytest.approx(-10 * np.log10(mse), abs=1e-3)


def test_cli_writes_a_ply_and_prints_psnr(tiny_seq, tmp_path, capsys):
    out = tmp_path / "frame0.ply"
    rc = main(["splat", str(tiny_seq), "--frame", "0", "--out", str(out), "--steps", "5", "--points", "depth",
               "--depth", "gt"])
    text = capsys.readouterr().out
    assert rc == 0 and "held-out PSNR" in text and "seconds" in text
    g = load_ply(out)
    assert len(g) > 100 and g.sh_degree == 3 and torch.isfinite(g.means).all()
    psnr = float(text.split("held-out PSNR")[1].split("dB")[0])
    assert 10 < psnr < 60


def test_cli_reports_missing_masks(tiny_seq, tmp_path, capsys):
    copy = tmp_path / "nomasks"
    shutil.copytree(tiny_seq, copy)
    for m in copy.glob("LF_*/masks"):
        shutil.rmtree(m)
    rc = main(["splat", str(copy), "--out", str(tmp_path / "x.ply"), "--steps", "1", "--points", "depth"])
    err = capsys.readouterr().err
    assert rc == 2 and "masks" in err and str(copy) in err
    rc = main(["splat", str(tiny_seq), "--out", str(tmp_path / "x.ply"), "--frame", "7", "--points", "depth"])
    assert rc == 2 and "out of range" in capsys.readouterr().err
