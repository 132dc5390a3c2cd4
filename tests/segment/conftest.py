"""Fixtures of the segmentation tests: the procedural light field and tiny random foundation models."""

from __future__ import annotations

import os

import numpy as np
import pytest

os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("TRANSFORMERS_OFFLINE", "1")


@pytest.fixture(scope="session")
def procedural_lf():
    """The default procedural light field (96×72, 9×9, exact masks and depth)."""
    from lift_nb.synthetic.procedural import procedural_lightfield

    return procedural_lightfield()


@pytest.fixture(scope="session")
def exact_disparity(procedural_lf):
    """(H, W) float64 exact centre disparity f·b/Z of the procedural light field."""
    return procedural_lf.depth_to_disparity(procedural_lf.depth)


@pytest.fixture(scope="session")
def small_lf():
    """A 48×36, 3×3 procedural light field (fast for the foundation plumbing tests)."""
    from lift_nb.testing import small_procedural_lightfield

    return small_procedural_lightfield(size=(48, 36), views=(3, 3), supersample=1)


def build_tiny_models(root):
    """Save randomly initialised tiny Grounding DINO (+ processor) and SAM2 under root/grounding-dino
    and root/sam2 (configs from ../shared/reference/dependencies.md §9)."""
    import torch
    from transformers import (
        BertTokenizerFast,
        GroundingDinoConfig,
        GroundingDinoForObjectDetection,
        GroundingDinoProcessor,
        Sam2Config,
        Sam2HieraDetConfig,
        Sam2MaskDecoderConfig,
        Sam2Model,
        Sam2PromptEncoderConfig,
        Sam2VisionConfig,
        SwinConfig,
    )
    from transformers.models.grounding_dino.image_processing_pil_grounding_dino import GroundingDinoImageProcessorPil

    torch.manual_seed(0)
    swin = SwinConfig(window_size=7, embed_dim=8, depths=[1, 1, 1, 1], num_heads=[1, 1, 1, 1], image_size=64,
                      out_features=["stage2", "stage3", "stage4"], out_indices=[2, 3, 4])
    text = {"model_type": "bert", "hidden_size": 8, "num_hidden_layers": 2, "num_attention_heads": 2,
            "intermediate_size": 8, "max_position_embeddings": 16, "vocab_size": 64}
    gcfg = GroundingDinoConfig(backbone_config=swin, text_config=text, d_model=32, encoder_layers=1, decoder_layers=2,
                               encoder_attention_heads=4, decoder_attention_heads=4, encoder_ffn_dim=16,
                               decoder_ffn_dim=16, num_queries=5, num_feature_levels=3, encoder_n_points=2,
                               decoder_n_points=2, use_timm_backbone=False, max_text_len=8)
    det_dir = root / "grounding-dino"
    det_dir.mkdir(parents=True)
    GroundingDinoForObjectDetection(gcfg).save_pretrained(det_dir)
    words = ["[PAD]", "[UNK]", "[CLS]", "[SEP]", "[MASK]", ".", "box", "jug"] + [f"w{i}" for i in range(56)]
    vocab = root / "vocab.txt"
    vocab.write_text("\n".join(words) + "\n")
    proc = GroundingDinoProcessor(image_processor=GroundingDinoImageProcessorPil(
        size={"shortest_edge": 64, "longest_edge": 64}), tokenizer=BertTokenizerFast(vocab_file=str(vocab)))
    proc.save_pretrained(det_dir)
    vision = Sam2VisionConfig(
        backbone_config=Sam2HieraDetConfig(hidden_size=12, image_size=64, patch_stride=4, patch_kernel_size=7,
                                           patch_padding=3, blocks_per_stage=[1, 1, 1, 1],
                                           embed_dim_per_stage=[12, 24, 48, 96],
                                           num_attention_heads_per_stage=[1, 2, 4, 8]),
        backbone_channel_list=[96, 48, 24, 12], backbone_feature_sizes=[[16, 16], [8, 8], [4, 4]], fpn_hidden_size=32)
    scfg = Sam2Config(vision_config=vision,
                      prompt_encoder_config=Sam2PromptEncoderConfig(image_size=64, patch_size=16, mask_input_channels=8,
                                                                    hidden_size=32).to_dict(),
                      mask_decoder_config=Sam2MaskDecoderConfig(hidden_size=32, hidden_act="relu", mlp_dim=64,
                                                                num_attention_heads=4,
                                                                iou_head_hidden_dim=32).to_dict())
    Sam2Model(scfg).save_pretrained(root / "sam2")
    return root


@pytest.fixture(scope="session")
def tiny_model_dir(tmp_path_factory):
    pytest.importorskip("transformers")
    return build_tiny_models(tmp_path_factory.mktemp("tiny_models"))


@pytest.fixture
def square_labels():
    """(40, 60) labels: a 12×10 object square (label 1) in the middle."""
    lab = np.zeros((40, 60), np.int8)
    lab[15:25, 24:36] = 1
    return lab


def render_tabletop(box_x: float = 0.0, size=(96, 72), views=(9, 9), baseline: float = 0.005, supersample: int = 2,
                    yaw: float = 0.35):
    """A box resting on a table in front of a wall, ray cast exactly in every view (tests only).

    The case the plain nearest-layer prompt gets wrong: the camera looks along the table, so the
    table in front of the box is nearer than the box and touches it. Camera frame: x right, y down,
    z forward; the table is the plane y = 0.06 m up to the wall at z = 0.9 m; the box (9 × 5 × 6 cm,
    turned by `yaw` about the vertical) stands on it at z ≈ 0.48 m, `box_x` metres right of the axis.

    Returns:
        LightField with images, exact masks and exact centre-view depth.
    """
    from lift_nb.lightfield import LightField, ideal_rig_poses

    W, H = size
    S, T = views
    f = 0.5 * W / np.tan(np.radians(30.0) / 2)
    K = np.array([[f, 0, (W - 1) / 2], [0, f, (H - 1) / 2], [0, 0, 1.0]])
    poses = ideal_rig_poses(S, T, baseline)
    table_y, wall_z = 0.06, 0.9
    half = np.array([0.045, 0.025, 0.03])
    centre = np.array([box_x, table_y - half[1], 0.48])
    c, s_ = np.cos(yaw), np.sin(yaw)
    R = np.array([[c, 0, s_], [0, 1, 0], [-s_, 0, c]])  # box -> camera
    offs = (np.arange(supersample) + 0.5) / supersample - 0.5
    ys, xs = np.mgrid[0:H, 0:W].astype(np.float64)

    def cast(o, px, py):
        dirs = np.stack([(px - K[0, 2]) / f, (py - K[1, 2]) / f, np.ones_like(px)], -1)
        z = np.full(px.shape, wall_z - o[2])
        kind = np.zeros(px.shape, np.int8)  # 0 wall, 1 table, 2 box
        with np.errstate(divide="ignore", invalid="ignore"):
            zt = (table_y - o[1]) / dirs[..., 1]
        table = (dirs[..., 1] > 0) & (zt > 0) & (zt < z)
        z = np.where(table, zt, z)
        kind[table] = 1
        ob = (o - centre) @ R
        db = dirs @ R
        with np.errstate(divide="ignore", invalid="ignore"):
            t1 = (-half - ob) / db
            t2 = (half - ob) / db
        tn = np.nanmax(np.minimum(t1, t2), -1)
        tf = np.nanmin(np.maximum(t1, t2), -1)
        box = (tn <= tf) & (tn > 0) & (tn < z)
        z = np.where(box, tn, z)
        kind[box] = 2
        P = o + dirs * z[..., None]
        col = np.empty(px.shape + (3,))
        pw = P[kind == 0]
        v = 0.55 + 0.08 * np.sin(70 * pw[:, 0]) * np.sin(60 * pw[:, 1]) + 0.05 * np.sin(190 * pw[:, 0] + 40 * pw[:, 1])
        col[kind == 0] = v[:, None] * np.array([1.0, 0.97, 0.9])
        pt = P[kind == 1]
        grain = 0.5 + 0.5 * np.sin(260 * pt[:, 2] + 6 * np.sin(40 * pt[:, 0]))
        col[kind == 1] = np.array([0.55, 0.36, 0.2]) * (0.8 + 0.35 * grain[:, None])
        pb = (P[kind == 2] - centre) @ R
        tex = 0.5 + 0.5 * np.sin(150 * pb[:, 0] + 90 * pb[:, 2]) * np.cos(120 * pb[:, 1])
        col[kind == 2] = np.array([0.85, 0.3, 0.55]) * (0.75 + 0.3 * tex[:, None])
        return col, kind == 2, z

    images = np.zeros((S, T, H, W, 3), np.float32)
    masks = np.zeros((S, T, H, W), bool)
    sx = (xs[..., None, None] + offs[None, None, None, :]) * np.ones((1, 1, supersample, 1))
    sy = (ys[..., None, None] + offs[None, None, :, None]) * np.ones((1, 1, 1, supersample))
    for s in range(S):
        for t in range(T):
            o = poses[s, t, :3, 3]
            col, box, _ = cast(o, sx, sy)
            images[s, t] = np.clip(col.mean(axis=(2, 3)), 0, 1)
            masks[s, t] = box.mean(axis=(2, 3)) >= 0.5
    _, _, z = cast(poses[S // 2, T // 2, :3, 3], xs, ys)
    return LightField(images=images, K=K, baseline=baseline, poses=poses, masks=masks, depth=z.astype(np.float32),
                      meta={"format": "tabletop"})


@pytest.fixture(scope="session")
def tabletop_lf():
    """A box on a table (96×72, 9×9, exact masks and depth; see render_tabletop)."""
    return render_tabletop()


@pytest.fixture(scope="session")
def tabletop_renderer():
    """`render_tabletop` itself, for other box positions."""
    return render_tabletop
