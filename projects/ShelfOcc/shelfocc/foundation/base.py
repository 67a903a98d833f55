"""Adapter protocols for the foundation models, and the records they work on.

Frames: ``cam2world`` is an OpenCV camera (x right, y down, z forward) to a world frame (any
metric frame shared by the views of one call; ShelfOcc passes nuScenes global poses re-centred on
the first view). Depth is z-depth in metres, 0 = invalid.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np


@dataclass
class SegmentationResult:
    """Output of a :class:`Segmenter` for one image.

    Attributes:
        labels: ``(H, W) uint8`` Occ3D ids 0..16, 255 = no class.
        scores: ``(H, W) float32`` winning box logit per pixel (0 where no class).
        boxes: ``(N, 4) float32`` kept boxes ``x0, y0, x1, y1`` in original image pixels.
        box_scores: ``(N,) float32`` their query logits (sigmoid probabilities).
        box_classes: ``(N,) int64`` their Occ3D ids.
        instances: optional ``(H, W) uint16`` instance ids: ``k + 1`` where box ``k``'s mask won the pixel,
            0 where no mask did (written beside the class map as ``<stem>.inst.png``).
    """

    labels: np.ndarray
    scores: np.ndarray
    boxes: np.ndarray
    box_scores: np.ndarray
    box_classes: np.ndarray
    instances: np.ndarray | None = None


@runtime_checkable
class Segmenter(Protocol):
    """Open-vocabulary semantic segmentation of one image."""

    def segment(self, image: np.ndarray, out_hw: tuple) -> SegmentationResult:
        """``image``: ``(H, W, 3) uint8`` RGB; returns maps at ``out_hw = (h, w)``."""


@runtime_checkable
class DepthEstimator(Protocol):
    """Metric depth for a window of views (one view for monocular models)."""

    #: number of views the estimator wants per call (1 for monocular models)
    window: int

    def predict(self, images: list, cam2img: np.ndarray, cam2world: np.ndarray,
                out_hw: tuple) -> tuple[np.ndarray, np.ndarray | None]:
        """Depth of each view at ``out_hw``.

        Args:
            images: ``V`` RGB ``(H, W, 3) uint8`` images (one size per call).
            cam2img: ``(V, 3, 3)`` intrinsics at the images' resolution.
            cam2world: ``(V, 4, 4)`` OpenCV cam2world poses in metres.
            out_hw: ``(h, w)`` of the returned maps.

        Returns:
            ``(depth (V, h, w) float32 z-depth metres, 0 invalid; conf (V, h, w) float32 or None)``.
        """


@dataclass(frozen=True)
class ImageRecord:
    """One camera image of an info file.

    Attributes:
        rel: image path relative to the data root (``samples/CAM_FRONT/x.jpg``); cache key.
        scene: scene name.
        token: frame token.
        camera: camera name.
        timestamp: camera timestamp (microseconds).
        cam2img: ``(3, 3) float64`` intrinsics at (height, width).
        cam2global: ``(4, 4) float64`` = ego2global (camera time) @ cam2ego.
        height, width: image size in pixels.
    """

    rel: str
    scene: str
    token: str
    camera: str
    timestamp: int
    cam2img: np.ndarray
    cam2global: np.ndarray
    height: int
    width: int
