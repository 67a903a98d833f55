"""Tiny random-weight Grounding DINO, SAM and Depth Anything folders, for tests and smoke runs.

The models are built from configs with a few thousand parameters and random weights, and saved
with ``save_pretrained`` (model + processor), so they load through the same ``NAME_OR_DIR`` path
as real checkpoints, fully offline. Their outputs are meaningless; the plumbing is real.
"""
from __future__ import annotations

import os
import re
import tempfile
from types import ModuleType
from typing import Any

from shelfocc.foundation.hf import require_transformers
from shelfocc.foundation.vocabulary import load_vocabulary


def _seeded_transformers(seed: int) -> ModuleType:
    """``transformers``, with torch's global RNG seeded so the random weights depend on ``seed`` only."""
    tf = require_transformers()
    import torch
    torch.manual_seed(seed)
    return tf


def _save(out_dir: str, model: Any, processor: Any) -> str:
    """``save_pretrained`` of the processor, then of the model, into ``out_dir``; returns it."""
    processor.save_pretrained(out_dir)
    model.save_pretrained(out_dir)
    return out_dir


def _word_vocab(extra=()) -> list:
    v = load_vocabulary()
    words = set(extra)
    for p in v.prompts + v.background:
        words.update(w for w in re.split(r'[\s\-]+', p) if w)
    return ['[PAD]', '[UNK]', '[CLS]', '[SEP]', '[MASK]', '.', '-'] + sorted(words)


def make_tiny_grounding_dino(out_dir: str, seed: int = 0, image_edge: int = 64) -> str:
    """Write a tiny Grounding DINO (Swin + BERT, random weights, WordPiece vocab) to ``out_dir``."""
    tf = _seeded_transformers(seed)
    words = _word_vocab()
    with tempfile.TemporaryDirectory() as tmp:
        vocab_file = os.path.join(tmp, 'vocab.txt')
        with open(vocab_file, 'w') as f:
            f.write('\n'.join(words) + '\n')
        tok = tf.BertTokenizer(vocab_file, do_lower_case=True)
    swin = tf.SwinConfig(embed_dim=8, depths=[1, 1, 1, 1], num_heads=[1, 1, 1, 1], window_size=4,
                         image_size=image_edge, out_indices=[2, 3, 4])
    bert = tf.BertConfig(vocab_size=len(words), hidden_size=16, num_hidden_layers=1, num_attention_heads=2,
                         intermediate_size=32, max_position_embeddings=256)
    cfg = tf.GroundingDinoConfig(backbone_config=swin, text_config=bert, d_model=32, encoder_layers=1,
                                 decoder_layers=2, encoder_ffn_dim=32, decoder_ffn_dim=32,
                                 encoder_attention_heads=2, decoder_attention_heads=2, num_queries=30,
                                 max_text_len=256, num_feature_levels=4, encoder_n_points=2,
                                 decoder_n_points=2, use_timm_backbone=False)
    model = tf.GroundingDinoForObjectDetection(cfg).eval()
    ip = tf.GroundingDinoImageProcessor(size={'shortest_edge': image_edge, 'longest_edge': 2 * image_edge})
    return _save(out_dir, model, tf.GroundingDinoProcessor(image_processor=ip, tokenizer=tok))


def make_tiny_sam(out_dir: str, seed: int = 0, image_edge: int = 64) -> str:
    """Write a tiny SAM (ViT with one layer, random weights) to ``out_dir``."""
    tf = _seeded_transformers(seed)
    vc = tf.SamVisionConfig(hidden_size=16, output_channels=8, num_hidden_layers=1, num_attention_heads=2,
                            image_size=image_edge, patch_size=8, mlp_dim=32, global_attn_indexes=[0],
                            window_size=0, num_pos_feats=4)
    pc = tf.SamPromptEncoderConfig(hidden_size=8, image_size=image_edge, patch_size=8, mask_input_channels=4)
    mc = tf.SamMaskDecoderConfig(hidden_size=8, num_hidden_layers=1, num_attention_heads=2, mlp_dim=16,
                                 iou_head_hidden_dim=8)
    model = tf.SamModel(tf.SamConfig(vision_config=vc, prompt_encoder_config=pc, mask_decoder_config=mc)).eval()
    ip = tf.SamImageProcessor(size={'longest_edge': image_edge},
                              pad_size={'height': image_edge, 'width': image_edge})
    return _save(out_dir, model, tf.SamProcessor(image_processor=ip))


def make_tiny_depth_anything(out_dir: str, seed: int = 0, max_depth: int = 60) -> str:
    """Write a tiny metric Depth Anything (DINOv2 backbone, random weights) to ``out_dir``."""
    tf = _seeded_transformers(seed)
    bb = tf.Dinov2Config(hidden_size=16, num_hidden_layers=2, num_attention_heads=2, intermediate_size=32,
                         image_size=28, patch_size=14, out_features=['stage1', 'stage2'],
                         reshape_hidden_states=False)
    cfg = tf.DepthAnythingConfig(backbone_config=bb, neck_hidden_sizes=[8, 16], reassemble_hidden_size=16,
                                 fusion_hidden_size=8, head_hidden_size=8, reassemble_factors=[2, 1],
                                 depth_estimation_type="metric", max_depth=int(max_depth))
    model = tf.DepthAnythingForDepthEstimation(cfg).eval()
    ip = tf.DPTImageProcessor(size={'height': 28, 'width': 42}, keep_aspect_ratio=True, ensure_multiple_of=14)
    return _save(out_dir, model, ip)


def make_tiny_models(out_dir: str, seed: int = 0) -> dict:
    """All three under ``out_dir``: ``{'grounding_dino', 'sam', 'depth_anything'}`` -> folders."""
    return dict(grounding_dino=make_tiny_grounding_dino(os.path.join(out_dir, 'grounding_dino'), seed),
                sam=make_tiny_sam(os.path.join(out_dir, 'sam'), seed),
                depth_anything=make_tiny_depth_anything(os.path.join(out_dir, 'depth_anything'), seed))
