"""GroundedSAM semantics with sky grounding (paper Sec. 3.1), on Hugging Face transformers.

Per image: Grounding DINO is queried once per prompt as ``"QUERY . sky ."``; a box belongs to the
query when the query phrase's highest token probability beats the sky phrase's (boxes of the sky
phrase are discarded) and is kept when that probability is >= ``box_threshold`` (0.2). One SAM
mask per kept box (the SAM image embedding is computed once per image); the box probability is
written to its mask's pixels; per pixel the highest probability wins; no mask -> 255.
``sky_grounding=False`` (the paper's ablation) queries every prompt at once, without ``sky``; a
box then takes the phrase with the highest token probability.

"Logit" follows the paper and is the sigmoid of Grounding DINO's token logits, as in
``post_process_grounded_object_detection``.
"""
from __future__ import annotations

import logging
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from shelfocc.core.classes import IGNORE
from shelfocc.foundation.base import SegmentationResult
from shelfocc.foundation.hf import from_pretrained, require_transformers, resolve_device
from shelfocc.foundation.vocabulary import Vocabulary, load_vocabulary

logger = logging.getLogger(__name__)


@dataclass
class GroundedSAMConfig:
    """Settings of :class:`GroundedSAM`.

    Attributes:
        grounding_dino: hub id or folder of a Grounding DINO model + processor
            (``IDEA-Research/grounding-dino-base``).
        sam: hub id or folder of a SAM model + processor (``facebook/sam-vit-huge``).
        vocabulary: vocabulary JSON path (None: the paper's).
        sky_grounding: query ``"QUERY . sky ."`` per prompt (True) or all prompts at once (False).
        box_threshold: minimum query probability of a kept box.
        prompt_batch: prompts per Grounding DINO forward pass.
        sam_batch: boxes per SAM mask-decoder pass.
        device: ``cuda``, ``cpu`` or ``auto``.
    """

    grounding_dino: str = 'IDEA-Research/grounding-dino-base'
    sam: str = 'facebook/sam-vit-huge'
    vocabulary: str | None = None
    sky_grounding: bool = True
    box_threshold: float = 0.2
    prompt_batch: int = 8
    sam_batch: int = 64
    device: str = 'auto'


def phrase_spans(input_ids: Sequence[int], dot_id: int, special_ids: Iterable[int]) -> list:
    """Token spans ``[(start, stop), ...]`` of the ``.``-separated phrases of one tokenized text.

    ``input_ids``: ``(T,)`` ints; special tokens (CLS/SEP/PAD) and dots are outside every span.
    """
    spans, start = [], None
    special = set(int(s) for s in special_ids)
    for t, tok in enumerate(int(x) for x in input_ids):
        inside = tok != dot_id and tok not in special
        if inside and start is None:
            start = t
        elif not inside and start is not None:
            spans.append((start, t))
            start = None
    if start is not None:
        spans.append((start, len(input_ids)))
    return spans


def phrase_scores(probs: np.ndarray, spans: Sequence[tuple[int, int]]) -> np.ndarray:
    """``(Q, P)`` max token probability of each phrase for ``probs (Q, T)``."""
    return np.stack([probs[:, a:b].max(axis=1) for a, b in spans], axis=1)


def select_boxes(scores: np.ndarray, threshold: float,
                 background: int | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Assign boxes to phrases.

    Args:
        scores: ``(Q, P)`` phrase probabilities of each box (:func:`phrase_scores`).
        threshold: minimum probability of the winning (query) phrase.
        background: index of the sky phrase (its boxes are dropped), or None.

    Returns:
        ``(keep (Q,) bool, phrase (Q,) int64, score (Q,) float32)``. With ``background`` set,
        the query is phrase 0 and a box is kept when ``score_0 > score_bg`` and
        ``score_0 >= threshold``; otherwise the arg-max phrase must reach ``threshold``.
    """
    if background is not None:
        query = [p for p in range(scores.shape[1]) if p != background]
        if len(query) != 1:
            raise ValueError(f'sky grounding needs exactly one query phrase, got {len(query)}')
        q = scores[:, query[0]]
        keep = (q > scores[:, background]) & (q >= threshold)
        return keep, np.full(len(q), query[0], dtype=np.int64), q.astype(np.float32)
    phrase = scores.argmax(axis=1)
    best = scores[np.arange(len(scores)), phrase]
    return best >= threshold, phrase.astype(np.int64), best.astype(np.float32)


def overlay_masks(masks: np.ndarray, scores: np.ndarray, classes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-pixel highest-score overlay of box masks.

    Args:
        masks: ``(N, H, W) bool``.
        scores: ``(N,)`` box scores.
        classes: ``(N,)`` class id per box.

    Returns:
        ``(labels (H, W) uint8, 255 where no mask; score (H, W) float32, 0 where no mask)``;
        ties go to the earlier box.
    """
    masks = np.asarray(masks, dtype=bool)
    n, h, w = masks.shape if masks.ndim == 3 else (0,) + tuple(masks.shape[-2:])
    if n == 0:
        return np.full((h, w), IGNORE, np.uint8), np.zeros((h, w), np.float32)
    s = np.where(masks, np.asarray(scores, np.float32)[:, None, None], -np.inf)
    win = s.argmax(axis=0)
    best = np.take_along_axis(s, win[None], axis=0)[0]
    hit = np.isfinite(best)
    labels = np.where(hit, np.asarray(classes)[win], IGNORE).astype(np.uint8)
    return labels, np.where(hit, best, 0).astype(np.float32)


def cxcywh_to_xyxy(boxes: np.ndarray, height: int, width: int) -> np.ndarray:
    """Normalized ``(N, 4)`` cx, cy, w, h -> ``(N, 4)`` x0, y0, x1, y1 pixels, clipped to the image."""
    b = np.asarray(boxes, dtype=np.float64)
    xyxy = np.stack([b[:, 0] - b[:, 2] / 2, b[:, 1] - b[:, 3] / 2,
                     b[:, 0] + b[:, 2] / 2, b[:, 1] + b[:, 3] / 2], axis=1)
    xyxy *= np.array([width, height, width, height], dtype=np.float64)
    xyxy[:, 0::2] = xyxy[:, 0::2].clip(0, width)
    xyxy[:, 1::2] = xyxy[:, 1::2].clip(0, height)
    return xyxy.astype(np.float32)


class GroundedSAM:
    """Grounding DINO + SAM segmenter (implements :class:`~shelfocc.foundation.base.Segmenter`)."""

    def __init__(self, cfg: GroundedSAMConfig, vocabulary: Vocabulary | None = None):
        tf = require_transformers()
        import torch
        self.torch = torch
        self.cfg = cfg
        self.vocab = vocabulary or load_vocabulary(cfg.vocabulary)
        self.device = resolve_device(cfg.device)
        self.gd_processor = from_pretrained(tf.AutoProcessor, cfg.grounding_dino)
        self.gd = from_pretrained(tf.GroundingDinoForObjectDetection, cfg.grounding_dino).to(self.device).eval()
        self.sam_processor = from_pretrained(tf.SamProcessor, cfg.sam)
        self.sam = from_pretrained(tf.SamModel, cfg.sam).to(self.device).eval()
        tok = self.gd_processor.tokenizer
        self.dot_id = tok.convert_tokens_to_ids('.')
        self.special_ids = set(tok.all_special_ids)
        self.max_text_len = int(getattr(self.gd.config, 'max_text_len', 256))
        self.texts = self.build_texts()

    # -- prompts -------------------------------------------------------------------------------
    def build_texts(self) -> list:
        """``[(text, [class id per phrase or None for background], background index)]``."""
        v = self.vocab
        sky = v.background[0]
        if self.cfg.sky_grounding:
            return [(f'{p} . {sky} .', [int(c), None], 1) for p, c in zip(v.prompts, v.class_ids)]
        return [(' . '.join(v.prompts) + ' .', [int(c) for c in v.class_ids], None)]

    # -- detection -----------------------------------------------------------------------------
    def detect(self, image: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Kept boxes of ``image`` over all prompts: ``(boxes (N,4) px, scores (N,), classes (N,))``."""
        torch = self.torch
        h, w = image.shape[:2]
        pix = self.gd_processor.image_processor(images=image, return_tensors='pt')
        boxes, scores, classes = [], [], []
        for start in range(0, len(self.texts), self.cfg.prompt_batch):
            chunk = self.texts[start:start + self.cfg.prompt_batch]
            enc = self.gd_processor.tokenizer([t for t, _, _ in chunk], padding='longest', return_tensors='pt')
            if enc['input_ids'].shape[1] > self.max_text_len:
                raise ValueError(f'prompt text of {enc["input_ids"].shape[1]} tokens exceeds Grounding '
                                 f'DINO max_text_len {self.max_text_len}; shorten the vocabulary')
            b = len(chunk)
            inputs = {k: v.to(self.device) for k, v in enc.items()}
            inputs['pixel_values'] = pix['pixel_values'].expand(b, -1, -1, -1).to(self.device)
            if 'pixel_mask' in pix:
                inputs['pixel_mask'] = pix['pixel_mask'].expand(b, -1, -1).to(self.device)
            with torch.no_grad():
                out = self.gd(**inputs)
            probs = out.logits.sigmoid().float().cpu().numpy()          # (B, Q, T)
            pred = out.pred_boxes.float().cpu().numpy()                 # (B, Q, 4) cxcywh
            for j, (_, phrase_classes, bg) in enumerate(chunk):
                spans = phrase_spans(enc['input_ids'][j].tolist(), self.dot_id, self.special_ids)
                if len(spans) != len(phrase_classes):
                    raise ValueError(f'text {chunk[j][0]!r}: found {len(spans)} phrases, '
                                     f'expected {len(phrase_classes)}')
                keep, phrase, score = select_boxes(phrase_scores(probs[j], spans),
                                                   self.cfg.box_threshold, bg)
                if keep.any():
                    boxes.append(cxcywh_to_xyxy(pred[j][keep], h, w))
                    scores.append(score[keep])
                    classes.append(np.array([phrase_classes[p] for p in phrase[keep]], dtype=np.int64))
        if not boxes:
            return np.zeros((0, 4), np.float32), np.zeros(0, np.float32), np.zeros(0, np.int64)
        return np.concatenate(boxes), np.concatenate(scores), np.concatenate(classes)

    # -- masks ---------------------------------------------------------------------------------
    def masks(self, image: np.ndarray, boxes: np.ndarray, out_hw: tuple) -> np.ndarray:
        """``(N, h, w) bool`` SAM masks of ``boxes`` (original pixels), one embedding per image."""
        torch = self.torch
        if len(boxes) == 0:
            return np.zeros((0,) + tuple(out_hw), dtype=bool)
        enc = self.sam_processor(images=image, input_boxes=[boxes.tolist()], return_tensors='pt')
        with torch.no_grad():
            emb = self.sam.get_image_embeddings(enc['pixel_values'].to(self.device))
            out = []
            for a in range(0, len(boxes), self.cfg.sam_batch):
                box_t = enc['input_boxes'][:, a:a + self.cfg.sam_batch].to(self.device, emb.dtype)
                pred = self.sam(image_embeddings=emb, input_boxes=box_t, multimask_output=False).pred_masks
                m = self.sam_processor.image_processor.post_process_masks(
                    pred.cpu(), [list(out_hw)], enc['reshaped_input_sizes'].tolist(), mask_threshold=0.0)
                out.append(m[0][:, 0].numpy().astype(bool))
        return np.concatenate(out)

    def segment(self, image: np.ndarray, out_hw: tuple) -> SegmentationResult:
        """Semantic map of one ``(H, W, 3) uint8`` RGB image at ``out_hw``."""
        if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
            raise ValueError(f'image must be (H, W, 3) uint8, got {image.shape} {image.dtype}')
        boxes, scores, classes = self.detect(image)
        labels, score_map = overlay_masks(self.masks(image, boxes, out_hw), scores, classes)
        return SegmentationResult(labels, score_map, boxes, scores, classes)

    def describe(self) -> dict:
        return dict(kind='grounded_sam', grounding_dino=self.cfg.grounding_dino, sam=self.cfg.sam,
                    sky_grounding=self.cfg.sky_grounding, box_threshold=self.cfg.box_threshold,
                    vocabulary=self.vocab.source, prompts=list(self.vocab.prompts))
