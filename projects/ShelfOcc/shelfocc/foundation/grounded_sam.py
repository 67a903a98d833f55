"""GroundedSAM semantics with sky grounding (paper Sec. 3.1), on Hugging Face transformers.

Per image: Grounding DINO is queried once per prompt as ``"QUERY . sky ."``; a box belongs to the
query when the query phrase's highest token probability beats the sky phrase's (boxes of the sky
phrase are discarded) and is kept when that probability is >= ``box_threshold`` (0.2). One SAM
mask per kept box (the SAM image embedding is computed once per image); the box probability is
written to its mask's pixels; per pixel the highest probability wins; no mask -> 255.
``sky_grounding=False`` (the paper's ablation) queries every prompt at once, without ``sky``; a
box then takes the phrase with the highest token probability.

Shared image features (default): the text-independent part of Grounding DINO (Swin backbone,
position embeddings, input projections, flattening) runs once per image
(:func:`gd_image_features`) and every prompt batch reuses it (:func:`gd_detect_shared`); the
rest of the model (BERT, the fusion encoder, the decoder, the heads) depends on the text and runs
per prompt as before, so the boxes and scores are those of the per-prompt protocol. The SAM masks
of all kept boxes are decoded in chunks of ``sam_batch`` with the box-independent work done once,
upsampled only where the label map needs them and composited per pixel on the fly
(:mod:`~shelfocc.foundation.sam_boxes`). That protocol itself (the whole Grounding DINO per
prompt batch, the backbone on ``B`` copies of the image; the whole SAM decoder and the processor's
mask post-processing, then :func:`overlay_masks`) stays available as ``reference_protocol=True``.

"Logit" follows the paper and is the sigmoid of Grounding DINO's token logits, as in
``post_process_grounded_object_detection``.
"""
from __future__ import annotations

import logging
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from shelfocc.core.classes import IGNORE
from shelfocc.foundation import sam_boxes
from shelfocc.foundation.base import SegmentationResult
from shelfocc.foundation.gd_shared import GD_FOLLOWS_TRANSFORMERS, check_gd_layout, gd_detect_shared, gd_image_features
from shelfocc.foundation.hf import autocast, from_pretrained, require_transformers, resolve_device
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
        reference_protocol: run the whole Grounding DINO per prompt batch (the paper's protocol,
            backbone included) instead of sharing the image features of each image.
        verify_shared: on the first image, check the shared-features path against the reference
            protocol on the first prompt batch (one extra pass per run), and the batched SAM decoding
            against the whole mask decoder on the first image with boxes (its first 8 boxes); raise
            when they differ. Checked in float32 whatever ``precision`` (it checks the code paths, not the
            rounding).
        precision: ``fp32`` (default), ``bf16`` or ``fp16``: every Grounding DINO and SAM pass runs under
            ``torch.autocast`` to that dtype (:func:`~shelfocc.foundation.hf.autocast`; a GPU option: on a CPU
            without native bfloat16 it is slower). Boxes and scores then differ from float32 by the rounding;
            ``benchmarks/bench_foundation.py --precision`` measures by how much (kept boxes, label pixels).
        compile_backend: ``torch.compile`` backend (``inductor``; ``eager`` only traces) for the two image
            encoders (the Swin backbone of Grounding DINO and SAM's ViT), whose inputs keep one shape; None: no
            compilation. The text-dependent rest sees texts of varying length and stays eager.
    """

    grounding_dino: str = 'IDEA-Research/grounding-dino-base'
    sam: str = 'facebook/sam-vit-huge'
    vocabulary: str | None = None
    sky_grounding: bool = True
    box_threshold: float = 0.2
    prompt_batch: int = 8
    sam_batch: int = 64
    device: str = 'auto'
    reference_protocol: bool = False
    verify_shared: bool = True
    precision: str = 'fp32'
    compile_backend: str | None = None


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


def overlay_masks(masks: np.ndarray, scores: np.ndarray, classes: np.ndarray,
                  with_instances: bool = False) -> tuple:
    """Per-pixel highest-score overlay of box masks.

    Args:
        masks: ``(N, H, W) bool``.
        scores: ``(N,)`` box scores.
        classes: ``(N,)`` class id per box.
        with_instances: also return the instance map.

    Returns:
        ``(labels (H, W) uint8, 255 where no mask; score (H, W) float32, 0 where no mask)``, and with
        ``with_instances`` ``instances (H, W) uint16``: ``k + 1`` where box ``k`` won, 0 where no mask;
        ties go to the earlier box.
    """
    masks = np.asarray(masks, dtype=bool)
    n, h, w = masks.shape if masks.ndim == 3 else (0,) + tuple(masks.shape[-2:])
    if n > 65535:
        raise ValueError(f'{n} masks: instance ids are uint16')
    if n == 0:
        out = (np.full((h, w), IGNORE, np.uint8), np.zeros((h, w), np.float32))
        return out + (np.zeros((h, w), np.uint16),) if with_instances else out
    s = np.where(masks, np.asarray(scores, np.float32)[:, None, None], -np.inf)
    win = s.argmax(axis=0)
    best = np.take_along_axis(s, win[None], axis=0)[0]
    hit = np.isfinite(best)
    labels = np.where(hit, np.asarray(classes)[win], IGNORE).astype(np.uint8)
    out = (labels, np.where(hit, best, 0).astype(np.float32))
    return out + (np.where(hit, win + 1, 0).astype(np.uint16),) if with_instances else out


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
        autocast(self.device, cfg.precision)  # an unknown precision fails here, before the models load
        self.gd_processor = from_pretrained(tf.AutoProcessor, cfg.grounding_dino)
        self.gd = from_pretrained(tf.GroundingDinoForObjectDetection, cfg.grounding_dino).to(self.device).eval()
        self.sam_processor = from_pretrained(tf.SamProcessor, cfg.sam)
        self.sam = from_pretrained(tf.SamModel, cfg.sam).to(self.device).eval()
        tok = self.gd_processor.tokenizer
        self.dot_id = tok.convert_tokens_to_ids('.')
        self.special_ids = set(tok.all_special_ids)
        self.max_text_len = int(getattr(self.gd.config, 'max_text_len', 256))
        self.texts = self.build_texts()
        self._verified = self._sam_verified = False
        if not cfg.reference_protocol:
            check_gd_layout(self.gd)
            sam_boxes.check_sam_layout(self.sam)
        if cfg.compile_backend:  # in place: the modules keep their class and attributes (the layout checks)
            for module in (self.gd.model.backbone, self.sam.vision_encoder):
                module.compile(backend=cfg.compile_backend)

    def amp(self) -> Any:
        """The context of every model pass: autocast to ``precision`` (a no-op for ``fp32``)."""
        return autocast(self.device, self.cfg.precision)

    # -- prompts -------------------------------------------------------------------------------
    def build_texts(self) -> list:
        """``[(text, [class id per phrase or None for background], background index)]``."""
        v = self.vocab
        sky = v.background[0]
        if self.cfg.sky_grounding:
            return [(f'{p} . {sky} .', [int(c), None], 1) for p, c in zip(v.prompts, v.class_ids)]
        return [(' . '.join(v.prompts) + ' .', [int(c) for c in v.class_ids], None)]

    # -- detection -----------------------------------------------------------------------------
    def encode_texts(self, chunk: Sequence) -> dict:
        """Tokenized texts of one prompt batch (``input_ids``, ``attention_mask``, ...), on CPU."""
        enc = self.gd_processor.tokenizer([t for t, _, _ in chunk], padding='longest', return_tensors='pt')
        if enc['input_ids'].shape[1] > self.max_text_len:
            raise ValueError(f'prompt text of {enc["input_ids"].shape[1]} tokens exceeds Grounding '
                             f'DINO max_text_len {self.max_text_len}; shorten the vocabulary')
        return dict(enc)

    def image_features(self, pix: dict) -> dict:
        """:func:`gd_image_features` of one processed image (``pixel_values``, ``pixel_mask``)."""
        return gd_image_features(self.gd, pix['pixel_values'].to(self.device),
                                 pix['pixel_mask'].to(self.device) if 'pixel_mask' in pix else None)

    def gd_reference(self, pix: dict, enc: dict, full: bool = False) -> Any:
        """The per-prompt protocol: the whole model on ``B`` copies of the image, one per text.

        Returns ``(logits, pred_boxes)``, or with ``full`` the model's whole output.
        """
        b = enc['input_ids'].shape[0]
        inputs = {k: v.to(self.device) for k, v in enc.items()}
        inputs['pixel_values'] = pix['pixel_values'].expand(b, -1, -1, -1).to(self.device)
        if 'pixel_mask' in pix:
            inputs['pixel_mask'] = pix['pixel_mask'].expand(b, -1, -1).to(self.device)
        out = self.gd(**inputs)
        return out if full else (out.logits, out.pred_boxes)

    def gd_shared(self, image_features: dict, enc: dict, extras: dict | None = None) -> tuple:
        """The same outputs from one image's shared features (:func:`gd_detect_shared`)."""
        enc = {k: v.to(self.device) for k, v in enc.items()}
        return gd_detect_shared(self.gd, image_features, enc['input_ids'], enc['attention_mask'],
                                enc.get('token_type_ids'), extras=extras)

    #: ``verify_shared`` tolerance, relative to the reference's largest magnitude (float32 on CPU
    #: agrees to ~1e-6; GPU kernels chosen per batch size, TF32 convolutions included, stay below)
    VERIFY_RTOL = 1e-3

    def verify_shared_path(self, features: dict | None, pix: dict, enc: dict) -> dict:
        """Compare the shared path with the whole model on one prompt batch; RuntimeError if they differ.

        ``features``: the image's shared features (:meth:`image_features` of ``pix``), or None to compute them
        here (in the caller's precision: float32 outside :meth:`amp`).

        Encoder outputs (vision states, two-stage proposal logits) are compared position by
        position. The decoder's queries are the top-``num_queries`` proposals (``torch.topk``):
        where proposals tie (a uniform image), float rounding decides the selection in either
        path, so the final logits and boxes are compared only when both selected the same ones.
        Returns the differences found.
        """
        torch = self.torch
        extras = {}
        if features is None:
            features = self.image_features(pix)
        logits, boxes = self.gd_shared(features, enc, extras)
        ref = self.gd_reference(pix, enc, full=True)
        pairs = [('encoder vision states', extras['encoder_last_hidden_state_vision'],
                  ref.encoder_last_hidden_state_vision)]
        same_queries = True
        if 'enc_outputs_class' in extras:
            got_c, ref_c = extras['enc_outputs_class'], ref.enc_outputs_class
            if not torch.equal(torch.isfinite(got_c), torch.isfinite(ref_c)):
                raise RuntimeError(self._drift_msg('masked proposal logits differ'))
            fin = torch.isfinite(ref_c)
            pairs.append(('proposal logits', got_c[fin], ref_c[fin]))
            k = self.gd.config.num_queries
            same_queries = torch.equal(torch.topk(got_c.max(-1)[0], k, dim=1)[1],
                                       torch.topk(ref_c.max(-1)[0], k, dim=1)[1])
        if same_queries:
            pairs += [('probabilities', logits.sigmoid(), ref.logits.sigmoid()), ('boxes', boxes, ref.pred_boxes)]
        diffs = {}
        for name, got, want in pairs:
            got, want = got.float(), want.float()
            diffs[name] = float((got - want).abs().max()) / max(1.0, float(want.abs().max()))
            if not diffs[name] <= self.VERIFY_RTOL:
                raise RuntimeError(self._drift_msg(f'{name} differ by {diffs[name]:.3g} (> {self.VERIFY_RTOL})'))
        logger.info('shared image features vs reference protocol (first image, first prompt batch): %s%s',
                    ', '.join(f'{k} {v:.2g}' for k, v in diffs.items()),
                    '' if same_queries else '; tied proposals selected differently, final outputs not compared')
        self._verified = True
        return diffs

    def _drift_msg(self, what: str) -> str:
        import transformers
        return (f'shared-image-features Grounding DINO differs from the whole model: {what}; transformers '
                f'{transformers.__version__} computes differently from {GD_FOLLOWS_TRANSFORMERS}, which the '
                f'shared path follows: use reference_protocol=True (--reference-protocol)')

    def detect(self, image: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Kept boxes of ``image`` over all prompts: ``(boxes (N,4) px, scores (N,), classes (N,))``."""
        torch = self.torch
        h, w = image.shape[:2]
        pix = self.gd_processor.image_processor(images=image, return_tensors='pt')
        boxes, scores, classes = [], [], []
        with torch.no_grad():
            features = None
            if not self.cfg.reference_protocol:
                with self.amp():
                    features = self.image_features(pix)
            for start in range(0, len(self.texts), self.cfg.prompt_batch):
                chunk = self.texts[start:start + self.cfg.prompt_batch]
                enc = self.encode_texts(chunk)
                if features is not None and self.cfg.verify_shared and not self._verified:  # in float32
                    self.verify_shared_path(features if self.cfg.precision == 'fp32' else None, pix, enc)
                with self.amp():
                    logits, pred_boxes = (self.gd_reference(pix, enc) if features is None
                                          else self.gd_shared(features, enc))
                probs = logits.sigmoid().float().cpu().numpy()          # (B, Q, T)
                pred = pred_boxes.float().cpu().numpy()                 # (B, Q, 4) cxcywh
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
        with torch.no_grad(), self.amp():
            emb = self.sam.get_image_embeddings(enc['pixel_values'].to(self.device))
            out = []
            for a in range(0, len(boxes), self.cfg.sam_batch):  # boxes stay float32 (autocast casts where it may)
                box_t = enc['input_boxes'][:, a:a + self.cfg.sam_batch].to(self.device, torch.float32)
                pred = self.sam(image_embeddings=emb, input_boxes=box_t, multimask_output=False).pred_masks
                m = self.sam_processor.image_processor.post_process_masks(
                    pred.float().cpu(), [list(out_hw)], enc['reshaped_input_sizes'].tolist(), mask_threshold=0.0)
                out.append(m[0][:, 0].numpy().astype(bool))
        return np.concatenate(out)

    def composite(self, image: np.ndarray, boxes: np.ndarray, scores: np.ndarray, classes: np.ndarray,
                  out_hw: tuple) -> tuple:
        """The shared path's ``overlay_masks(self.masks(image, boxes, out_hw), scores, classes, True)``.

        Boxes in chunks of ``sam_batch`` through :func:`~shelfocc.foundation.sam_boxes.decode_boxes`,
        upsampled to ``out_hw`` (only the part kept after the processor's crop) and folded into the
        per-pixel highest score on the device. Returns ``(labels (H, W) uint8, scores (H, W) float32,
        instances (H, W) uint16)`` as :func:`overlay_masks`.
        """
        torch = self.torch
        h, w = (int(v) for v in out_hw)
        if len(boxes) > 65535:
            raise ValueError(f'{len(boxes)} masks: instance ids are uint16')
        if len(boxes) == 0:
            return overlay_masks(np.zeros((0, h, w), bool), scores, classes, with_instances=True)
        enc = self.sam_processor(images=image, input_boxes=[boxes.tolist()], return_tensors='pt')
        pad = self.sam_processor.image_processor.pad_size
        rh, rw = (int(v) for v in enc['reshaped_input_sizes'][0])
        dec = self.sam.mask_decoder
        up = dec.upscale_conv1.stride[0] * dec.upscale_conv2.stride[0]
        with torch.no_grad():
            with self.amp():
                emb = self.sam.get_image_embeddings(enc['pixel_values'].to(self.device))
                pe = self.sam.get_image_wide_positional_embeddings()
            low_hw = (up * emb.shape[-2], up * emb.shape[-1])
            crop = [-(-sam_boxes.needed_rows(n, p, r) // up)
                    for n, p, r in zip(low_hw, (pad['height'], pad['width']), (rh, rw))]
            box_t = enc['input_boxes'].to(self.device, torch.float32)  # float32 (autocast casts where it may)
            if self.cfg.verify_shared and not self._sam_verified:  # in float32, on the embedding as computed
                self.verify_sam_path(emb.float(), pe.float(), box_t[:, :8])
            best = torch.full((h, w), -np.inf, dtype=torch.float32, device=self.device)
            winner = torch.full((h, w), -1, dtype=torch.long, device=self.device)
            score_t = torch.as_tensor(np.asarray(scores, np.float32), device=self.device)
            for a in range(0, len(boxes), self.cfg.sam_batch):
                with self.amp():
                    low = sam_boxes.decode_boxes(self.sam, emb, pe, box_t[:, a:a + self.cfg.sam_batch], *crop)
                masks = sam_boxes.upsample_masks(low.float(), low_hw, (pad['height'], pad['width']), (rh, rw), (h, w))
                sam_boxes.composite(best, winner, masks, score_t[a:a + self.cfg.sam_batch], a)
        hit, win = (winner >= 0).cpu().numpy(), winner.clamp(min=0).cpu().numpy()
        labels = np.where(hit, np.asarray(classes)[win], IGNORE).astype(np.uint8)
        return (labels, np.where(hit, best.cpu().numpy(), 0).astype(np.float32),
                np.where(hit, win + 1, 0).astype(np.uint16))

    def verify_sam_path(self, emb: Any, pe: Any, box_t: Any) -> float:
        """Batched SAM decoding vs the whole mask decoder on the first boxes; RuntimeError if they differ.

        ``emb``: ``(1, C, h, w)`` image embedding, ``pe`` its positional embedding, ``box_t``
        ``(1, n, 4)`` boxes in model input pixels. Returns the relative largest difference.
        """
        ref = self.sam(image_embeddings=emb, input_boxes=box_t, multimask_output=False).pred_masks[0]
        got = sam_boxes.decode_boxes(self.sam, emb, pe, box_t, emb.shape[-2], emb.shape[-1])
        diff = float((got.float() - ref.float()).abs().max()) / max(1.0, float(ref.float().abs().max()))
        if not diff <= self.VERIFY_RTOL:
            import transformers
            raise RuntimeError(f'batched SAM box decoding differs from the whole mask decoder by {diff:.3g} '
                               f'(> {self.VERIFY_RTOL}); transformers {transformers.__version__} computes '
                               f'differently from {GD_FOLLOWS_TRANSFORMERS}, which it follows: use '
                               f'reference_protocol=True (--reference-protocol)')
        logger.info('batched SAM decoding vs the whole mask decoder (first image, %d boxes): %.2g',
                    box_t.shape[1], diff)
        self._sam_verified = True
        return diff

    def segment(self, image: np.ndarray, out_hw: tuple) -> SegmentationResult:
        """Semantic map of one ``(H, W, 3) uint8`` RGB image at ``out_hw``."""
        if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
            raise ValueError(f'image must be (H, W, 3) uint8, got {image.shape} {image.dtype}')
        boxes, scores, classes = self.detect(image)
        if self.cfg.reference_protocol:
            labels, score_map, inst = overlay_masks(self.masks(image, boxes, out_hw), scores, classes,
                                                    with_instances=True)
        else:
            labels, score_map, inst = self.composite(image, boxes, scores, classes, out_hw)
        return SegmentationResult(labels, score_map, boxes, scores, classes, instances=inst)

    def describe(self) -> dict:
        return dict(kind='grounded_sam', grounding_dino=self.cfg.grounding_dino, sam=self.cfg.sam,
                    sky_grounding=self.cfg.sky_grounding, box_threshold=self.cfg.box_threshold,
                    vocabulary=self.vocab.source, prompts=list(self.vocab.prompts),
                    # off the default only, as the class list below; not compile_backend, nor the device: they
                    # change the outputs by float rounding, like the host's threads, and a cache may resume with them
                    **({} if self.cfg.precision == 'fp32' else {'precision': self.cfg.precision}),
                    # recorded off the default only: caches written before the presets keep their meta
                    **({} if self.vocab.class_list == 'occ3d-nuscenes' else {'class_list': self.vocab.class_list}))
