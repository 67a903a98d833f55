"""Monocular metric depth through transformers (Depth Anything V2 metric, DepthPro).

A geometry source for users without MapAnything: one view at a time, no multi-view consistency.
Checkpoints: ``depth-anything/Depth-Anything-V2-Metric-Outdoor-Large-hf`` (metric, trained on
outdoor driving; ``depth_estimation_type='metric'``), ``apple/DepthPro-hf``. Relative-depth
models are refused: the engine needs metres. Output is z-depth (Depth Anything predicts depth
maps, not ranges), resized to the cache resolution with nearest sampling.
"""
from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from shelfocc.foundation.hf import from_pretrained, require_transformers, resolve_device
from shelfocc.foundation.resample import resize_nearest

logger = logging.getLogger(__name__)


@dataclass
class MonoDepthConfig:
    """Settings of :class:`MonoDepth`.

    Attributes:
        checkpoint: hub id or ``save_pretrained`` folder (model + image processor).
        batch: images per forward pass.
        max_depth: depths above this are invalid (0); None keeps all.
        device: ``cuda``, ``cpu`` or ``auto``.
    """

    checkpoint: str = 'depth-anything/Depth-Anything-V2-Metric-Outdoor-Large-hf'
    batch: int = 6
    max_depth: float | None = 80.0
    device: str = 'auto'


class MonoDepth:
    """Per-image metric depth (implements :class:`~shelfocc.foundation.base.DepthEstimator`)."""

    window = 1

    def __init__(self, cfg: MonoDepthConfig):
        tf = require_transformers()
        import torch
        self.torch = torch
        self.cfg = cfg
        self.device = resolve_device(cfg.device)
        self.processor = from_pretrained(tf.AutoImageProcessor, cfg.checkpoint)
        self.model = from_pretrained(tf.AutoModelForDepthEstimation, cfg.checkpoint).to(self.device).eval()
        kind = getattr(self.model.config, 'depth_estimation_type', 'metric')
        if kind != 'metric' and self.model.config.model_type == 'depth_anything':
            raise ValueError(f'{cfg.checkpoint}: depth_estimation_type={kind!r}; ShelfOcc needs a metric '
                             f'model (e.g. depth-anything/Depth-Anything-V2-Metric-Outdoor-Large-hf)')

    def predict(self, images: list, cam2img: np.ndarray, cam2world: np.ndarray,
                out_hw: tuple) -> tuple[np.ndarray, np.ndarray | None]:
        torch = self.torch
        depths = []
        for a in range(0, len(images), self.cfg.batch):
            chunk = list(images[a:a + self.cfg.batch])
            inp = self.processor(images=chunk, return_tensors='pt')
            with torch.no_grad():
                out = self.model(**{k: v.to(self.device) for k, v in inp.items()})
            if self.model.config.model_type == 'depth_pro':
                # DepthPro predicts canonical inverse depth; transformers scales it with its own
                # field-of-view estimate (depth = f / (W * inv)). The focal length is known here:
                # use the image's fx / W instead (resolution independent).
                inv = out.predicted_depth.float().cpu().numpy()
                ratio = np.array([k[0, 0] / im.shape[1] for k, im in zip(cam2img[a:a + len(chunk)], chunk)])
                with np.errstate(divide='ignore'):
                    pred = list(ratio[:, None, None] / np.clip(inv, 1e-4, 1e4))
            else:
                pred = list(out.predicted_depth.float().cpu().numpy())
            for d in pred:
                d = resize_nearest(d, out_hw).astype(np.float32)
                bad = ~np.isfinite(d) | (d <= 0)
                if self.cfg.max_depth is not None:
                    bad |= d > self.cfg.max_depth
                d[bad] = 0
                depths.append(d)
        return np.stack(depths), None

    def describe(self) -> dict:
        return dict(kind='mono_depth', checkpoint=self.cfg.checkpoint,
                    model_type=self.model.config.model_type, max_depth=self.cfg.max_depth)
