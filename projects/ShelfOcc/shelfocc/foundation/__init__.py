"""Foundation-model stages: GroundedSAM semantics and metric depth, written to caches.

Heavy dependencies (torch, transformers, MapAnything) are imported only when a model is built.
"""
from __future__ import annotations

from typing import TYPE_CHECKING, Any

from shelfocc.foundation.base import DepthEstimator, ImageRecord, SegmentationResult, Segmenter
from shelfocc.foundation.caches import CacheConfig, write_depth_cache, write_semantic_cache
from shelfocc.foundation.records import cache_path, image_records, load_info_list, map_hw, map_intrinsics
from shelfocc.foundation.vocabulary import Vocabulary, load_vocabulary

if TYPE_CHECKING:
    from shelfocc.foundation.grounded_sam import GroundedSAM, GroundedSAMConfig

__all__ = ['CacheConfig', 'DepthEstimator', 'ImageRecord', 'SegmentationResult', 'Segmenter', 'Vocabulary',
           'build_depth_estimator', 'build_segmenter', 'cache_path', 'image_records', 'load_info_list',
           'load_vocabulary', 'map_hw', 'map_intrinsics', 'write_depth_cache', 'write_semantic_cache']

DEPTH_MODELS = ('mapanything', 'depth-anything', 'depth-pro')


def build_segmenter(cfg: GroundedSAMConfig) -> GroundedSAM:
    """A :class:`~shelfocc.foundation.grounded_sam.GroundedSAM` from its config."""
    from shelfocc.foundation.grounded_sam import GroundedSAM
    return GroundedSAM(cfg)


def build_depth_estimator(model: str, checkpoint: str | None = None, device: str = 'auto',
                          **kwargs: Any) -> DepthEstimator:
    """Depth estimator by name: ``mapanything``, ``depth-anything`` or ``depth-pro``."""
    if model == 'mapanything':
        from shelfocc.foundation.mapanything import MapAnythingConfig, MapAnythingDepth
        cfg = MapAnythingConfig(device=device, **kwargs)
        if checkpoint:
            cfg.checkpoint = checkpoint
        return MapAnythingDepth(cfg)
    if model in ('depth-anything', 'depth-pro'):
        from shelfocc.foundation.mono_depth import MonoDepth, MonoDepthConfig
        cfg = MonoDepthConfig(device=device, **kwargs)
        if checkpoint:
            cfg.checkpoint = checkpoint
        elif model == 'depth-pro':
            cfg.checkpoint = 'apple/DepthPro-hf'
        return MonoDepth(cfg)
    raise ValueError(f'unknown depth model {model!r}; choose from {", ".join(DEPTH_MODELS)}')
