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
    from transformers import (BertTokenizerFast, GroundingDinoConfig, GroundingDinoForObjectDetection,
                              GroundingDinoProcessor, Sam2Config, Sam2HieraDetConfig, Sam2MaskDecoderConfig,
                              Sam2Model, Sam2PromptEncoderConfig, Sam2VisionConfig, SwinConfig)
    from transformers.models.grounding_dino.image_processing_pil_grounding_dino import (
        GroundingDinoImageProcessorPil)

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
