"""Dense priors: sensor depth → disparity, Depth Anything through the real offline loading paths."""

from __future__ import annotations

import os

import numpy as np
import pytest

from lift_nb.disparity import DepthAnythingConfig, dense_prior, depth_anything_disparity, sensor_disparity
from lift_nb.disparity.prior import export_depth_anything_onnx, network_size, preprocess
from lift_nb.errors import LiftDataError
from lift_nb.lightfield import LightField


def _lf_with_depth(depth, offset=None):
    H, W = depth.shape
    K = np.array([[150.0, 0, (W - 1) / 2], [0, 150.0, (H - 1) / 2], [0, 0, 1]])
    rng = np.random.default_rng(1)
    meta = {} if offset is None else {"disparity_offset": offset}
    return LightField(rng.uniform(0, 1, (3, 3, H, W, 3)).astype(np.float32), K, 0.004, depth=depth, meta=meta)


def test_sensor_disparity_formula_and_missing_pixels(rng):
    Z = rng.uniform(0.3, 1.2, (20, 30)).astype(np.float32)
    Z[0, :5] = 0.0
    Z[3, 3] = np.nan
    Z[4, 4] = -1.0
    lf = _lf_with_depth(Z)
    r = sensor_disparity(lf)
    ok = np.isfinite(Z) & (Z > 0)
    assert np.allclose(r.disparity[ok], 150.0 * 0.004 / Z[ok], rtol=1e-6)
    assert np.isnan(r.disparity[~ok]).all() and (r.confidence[~ok] == 0).all() and (r.confidence[ok] == 1).all()
    assert r.info["valid_share"] == pytest.approx(ok.mean())


def test_sensor_disparity_on_sheared_rig_subtracts_offset(rng):
    Z = rng.uniform(3.5, 5.0, (10, 12)).astype(np.float32)
    r = sensor_disparity(_lf_with_depth(Z, offset=0.141))
    assert np.allclose(r.disparity, 150.0 * 0.004 / Z - 0.141, atol=1e-6)


def test_sensor_disparity_bad_input():
    with pytest.raises(LiftDataError, match="no depth map|needs a depth map"):
        sensor_disparity(LightField(np.zeros((3, 3, 8, 8, 3), np.float32), np.eye(3), 0.005))
    with pytest.raises(LiftDataError, match="valid pixels"):
        sensor_disparity(_lf_with_depth(np.zeros((8, 8), np.float32)))
    with pytest.raises(LiftDataError, match="valid pixels"):
        sensor_disparity(_lf_with_depth(np.full((8, 8), np.nan, np.float32)))
    lf = _lf_with_depth(np.ones((8, 8), np.float32))
    lf.baseline = float("nan")
    with pytest.raises(LiftDataError, match="baseline"):
        sensor_disparity(lf)


def test_network_size_and_preprocess():
    assert network_size(72, 96, 64, 16) == (64, 80)
    assert network_size(480, 640, 518, 14) == (518, 686)
    x = preprocess(np.full((10, 12, 3), 0.485, np.float32), 14, 28)
    assert x.shape == (1, 3, 14, 28) and abs(x[0, 0].mean()) < 1e-5


@pytest.fixture(scope="module")
def tiny_depth_anything(tmp_path_factory):
    """The tiny random Depth Anything of dependencies.md §9, saved with save_pretrained."""
    os.environ.setdefault("HF_HUB_OFFLINE", "1")
    torch = pytest.importorskip("torch")
    tf = pytest.importorskip("transformers")
    torch.manual_seed(0)
    backbone = tf.Dinov2Config(image_size=64, patch_size=16, hidden_size=32, num_hidden_layers=4,
                               num_attention_heads=4, intermediate_size=37,
                               out_features=["stage1", "stage2", "stage3", "stage4"], reshape_hidden_states=False)
    cfg = tf.DepthAnythingConfig(backbone_config=backbone, patch_size=16, reassemble_hidden_size=32,
                                 neck_hidden_sizes=[16, 32, 64, 64], fusion_hidden_size=16, head_hidden_size=8)
    model = tf.DepthAnythingForDepthEstimation(cfg).eval()
    # Random heads end in a ReLU that is almost always 0; a positive bias makes the output informative.
    with torch.no_grad():
        model.head.conv3.bias.fill_(0.5)
    folder = tmp_path_factory.mktemp("tiny_depth_anything")
    model.save_pretrained(folder)
    return folder, model


def test_depth_anything_transformers_backend_loads_saved_model(tiny_depth_anything, procedural_lf):
    import torch

    folder, model = tiny_depth_anything
    _, lf = procedural_lf
    cfg = DepthAnythingConfig(model_path=folder, input_size=64, device="cpu")
    r = depth_anything_disparity(lf, cfg)
    assert r.shape == (lf.H, lf.W) and np.isfinite(r.disparity).all() and r.info["relative"]
    assert r.disparity.std() > 0
    # The reloaded weights give exactly what the in-memory model gives on the same input.
    h, w = network_size(lf.H, lf.W, 64, 16)
    with torch.no_grad():
        direct = model(pixel_values=torch.from_numpy(preprocess(lf.centre_view(), h, w))).predicted_depth[0].numpy()
    import cv2

    assert np.allclose(r.disparity, cv2.resize(direct, (lf.W, lf.H), interpolation=cv2.INTER_LINEAR), atol=1e-6)
    assert np.allclose(dense_prior(lf, "depth-anything", depth_anything=cfg).disparity, r.disparity)


def test_depth_anything_onnx_backend_matches_torch(tiny_depth_anything, procedural_lf, tmp_path):
    pytest.importorskip("onnxruntime")
    pytest.importorskip("onnx")
    folder, _ = tiny_depth_anything
    _, lf = procedural_lf
    h, w = network_size(lf.H, lf.W, 64, 16)
    onnx_file = export_depth_anything_onnx(folder, tmp_path / "model.onnx", h, w)
    r_onnx = depth_anything_disparity(lf, DepthAnythingConfig(model_path=onnx_file))
    r_torch = depth_anything_disparity(lf, DepthAnythingConfig(model_path=folder, input_size=64, device="cpu"))
    assert r_onnx.info["relative"]
    assert np.allclose(r_onnx.disparity, r_torch.disparity, atol=1e-4)


def test_depth_anything_refuses_to_download(tmp_path):
    lf = LightField(np.zeros((3, 3, 16, 16, 3), np.float32), np.eye(3), 0.005)
    with pytest.raises(LiftDataError, match="model path"):
        depth_anything_disparity(lf, DepthAnythingConfig())
    with pytest.raises(LiftDataError, match="offline"):
        depth_anything_disparity(lf, DepthAnythingConfig(model_path="nobody/not-a-cached-model"))
    (tmp_path / "empty").mkdir()
    with pytest.raises(LiftDataError, match="config.json"):
        depth_anything_disparity(lf, DepthAnythingConfig(model_path=tmp_path / "empty"))
    with pytest.raises(LiftDataError, match="ONNX model file is missing"):
        depth_anything_disparity(lf, DepthAnythingConfig(model_path=tmp_path / "missing.onnx"))
    with pytest.raises(LiftDataError, match="unknown dense prior"):
        dense_prior(lf, "lidar")
