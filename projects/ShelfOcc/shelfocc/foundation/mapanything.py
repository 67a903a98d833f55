"""MapAnything multi-view metric depth (facebookresearch/map-anything), an optional dependency.

Install (not on PyPI)::

    git clone https://github.com/facebookresearch/map-anything && pip install -e map-anything
    # pulls uniception==0.1.7 from PyPI; check it keeps your torch: pip install --dry-run -e map-anything

Weights: ``facebook/map-anything`` (CC-BY-NC 4.0) or ``facebook/map-anything-apache`` (Apache-2.0);
the licence variant goes into the cache's ``meta.json``.

Call contract (MapAnything README): one dict per view with ``img`` ``(H, W, 3) uint8``,
``intrinsics`` ``(3, 3)``, ``camera_poses`` ``(4, 4)`` OpenCV cam2world and ``is_metric_scale``;
``preprocess_inputs(views)`` resizes/crops (nuScenes 1600x900 -> 518x294) and adjusts the
intrinsics; ``model.infer(views, memory_efficient_inference=True, ...)`` returns per view
``depth_z`` ``(B, H, W, 1)``, ``conf`` ``(B, H, W)``, ``mask`` ``(B, H, W, 1)``. Poses are passed as
4x4 matrices (no quaternion order question); they are re-centred on the window's first view
(MapAnything re-expresses everything relative to view 0 anyway, and float32 keeps precision).
Only ``depth_z`` is used (its ``pts3d`` is in view 0's frame, not ours). The model's resize and crop
are undone with the preprocessed intrinsics (:func:`~shelfocc.foundation.resample.model_to_map`).
"""
from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from shelfocc.foundation.resample import model_to_map

logger = logging.getLogger(__name__)


@dataclass
class MapAnythingConfig:
    """Settings of :class:`MapAnythingDepth`.

    Attributes:
        checkpoint: hub id or local folder for ``MapAnything.from_pretrained``.
        window: views per ``infer`` call (frames x cameras; 36 = 6 keyframes of 6 cameras fit an
            80 GB GPU with memory-efficient inference at 518x294).
        use_amp: mixed precision (``amp_dtype='bf16'``).
        apply_mask, mask_edges: MapAnything's own validity and edge masking.
        device: ``cuda``, ``cpu`` or ``auto``.
    """

    checkpoint: str = 'facebook/map-anything'
    window: int = 36
    use_amp: bool = True
    apply_mask: bool = True
    mask_edges: bool = True
    device: str = 'auto'


def import_mapanything() -> tuple[type, Callable]:
    """``(MapAnything class, preprocess_inputs)``; ImportError with install instructions."""
    try:
        from mapanything.models import MapAnything
        from mapanything.utils.image import preprocess_inputs
    except ImportError as e:
        raise ImportError('MapAnything is not installed: git clone https://github.com/facebookresearch/'
                          'map-anything && pip install -e map-anything '
                          f'(or use --model depth-anything) [{e}]') from None
    return MapAnything, preprocess_inputs


def _np(x):
    if hasattr(x, 'detach'):
        x = x.detach().float().cpu().numpy()
    return np.asarray(x)


class MapAnythingDepth:
    """Windowed multi-view depth (implements :class:`~shelfocc.foundation.base.DepthEstimator`)."""

    def __init__(self, cfg: MapAnythingConfig):
        import torch

        from shelfocc.foundation.hf import resolve_device
        self.torch = torch
        self.cfg = cfg
        self.window = int(cfg.window)
        self.device = resolve_device(cfg.device)
        cls, self.preprocess_inputs = import_mapanything()
        self.model = cls.from_pretrained(cfg.checkpoint).to(self.device)
        self.model.eval()

    def predict(self, images: list, cam2img: np.ndarray, cam2world: np.ndarray,
                out_hw: tuple) -> tuple[np.ndarray, np.ndarray | None]:
        torch = self.torch
        cam2img = np.asarray(cam2img, dtype=np.float64)
        cam2world = np.asarray(cam2world, dtype=np.float64)
        world2ref = np.linalg.inv(cam2world[0])
        views = []
        for img, k, c2w in zip(images, cam2img, cam2world):
            views.append(dict(img=torch.from_numpy(np.ascontiguousarray(img)),
                              intrinsics=torch.from_numpy(k.astype(np.float32)),
                              camera_poses=torch.from_numpy((world2ref @ c2w).astype(np.float32)),
                              is_metric_scale=torch.tensor([True])))
        views = self.preprocess_inputs(views)
        with torch.no_grad():
            preds = self.model.infer(views, memory_efficient_inference=True, use_amp=self.cfg.use_amp,
                                     amp_dtype='bf16', apply_mask=self.cfg.apply_mask,
                                     mask_edges=self.cfg.mask_edges, apply_confidence_mask=False)
        if len(preds) != len(images):
            raise RuntimeError(f'MapAnything returned {len(preds)} views for {len(images)}')
        depths, confs = [], []
        for img, k, view, pred in zip(images, cam2img, views, preds):
            k_model = _np(view['intrinsics']).reshape(-1, 3, 3)[0].astype(np.float64)
            depth = _np(pred['depth_z'])[0, ..., 0]
            if 'mask' in pred:
                depth = np.where(_np(pred['mask'])[0, ..., 0] > 0.5, depth, 0)
            depth = np.where(np.isfinite(depth) & (depth > 0), depth, 0).astype(np.float32)
            depths.append(model_to_map(depth, k, k_model, img.shape[:2], out_hw))
            conf = _np(pred['conf'])[0].astype(np.float32) if 'conf' in pred else None
            confs.append(None if conf is None else model_to_map(conf, k, k_model, img.shape[:2], out_hw))
        conf = None if any(c is None for c in confs) else np.stack(confs)
        return np.stack(depths), conf

    def describe(self) -> dict:
        lic = 'Apache-2.0' if 'apache' in self.cfg.checkpoint.lower() else 'CC-BY-NC-4.0 (check)'
        return dict(kind='mapanything', checkpoint=self.cfg.checkpoint, window=self.window,
                    weights_licence=lic)
