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
per prompt as before, so the boxes and scores are those of the per-prompt protocol. That protocol
itself (the whole model per prompt batch, the backbone on ``B`` copies of the image) stays
available as ``reference_protocol=True``.

"Logit" follows the paper and is the sigmoid of Grounding DINO's token logits, as in
``post_process_grounded_object_detection``.
"""
from __future__ import annotations

import inspect
import logging
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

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
        reference_protocol: run the whole Grounding DINO per prompt batch (the paper's protocol,
            backbone included) instead of sharing the image features of each image.
        verify_shared: on the first image, check the shared-features path against the reference
            protocol on the first prompt batch (one extra pass per run) and raise when they differ.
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


# -- Grounding DINO with shared image features ----------------------------------------------------
#: transformers release whose ``GroundingDinoModel.forward`` and ``GroundingDinoForObjectDetection
#: .forward`` the two functions below split into an image part and a text part (read from its
#: ``models/grounding_dino/modeling_grounding_dino.py``). Another release runs them only when its
#: module layout has every piece used here (:func:`check_gd_layout`); a changed computation behind
#: the same names is caught by ``verify_shared`` (first image checked against the whole model).
GD_FOLLOWS_TRANSFORMERS = '5.27.1'

_GD_MODEL_PARTS = ('backbone', 'input_proj_vision', 'level_embed', 'text_backbone', 'text_projection',
                   'encoder', 'decoder', 'special_tokens', 'get_valid_ratio', 'generate_encoder_output_proposals')
_GD_ENCODER_ARGS = ('vision_features', 'vision_attention_mask', 'vision_position_embedding', 'spatial_shapes',
                    'spatial_shapes_list', 'level_start_index', 'valid_ratios', 'text_features',
                    'text_attention_mask', 'text_position_embedding', 'text_self_attention_masks',
                    'text_position_ids')
_GD_DECODER_ARGS = ('inputs_embeds', 'vision_encoder_hidden_states', 'vision_encoder_attention_mask',
                    'text_encoder_hidden_states', 'text_encoder_attention_mask', 'reference_points',
                    'spatial_shapes', 'spatial_shapes_list', 'level_start_index', 'valid_ratios', 'self_attn_mask')


def check_gd_layout(det: Any) -> None:
    """Raise ``RuntimeError`` unless ``det`` (a ``GroundingDinoForObjectDetection``) has the layout
    :func:`gd_image_features` / :func:`gd_detect_shared` were written against."""
    import sys

    import transformers
    model = getattr(det, 'model', None)
    problems = [f'model.{a}' for a in _GD_MODEL_PARTS if not hasattr(model, a)]
    problems += [a for a in ('class_embed', 'bbox_embed') if not hasattr(det, a)]
    if not problems:
        if not (hasattr(model.backbone, 'conv_encoder') and hasattr(model.backbone, 'position_embedding')):
            problems.append('model.backbone.{conv_encoder,position_embedding}')
        if not hasattr(sys.modules[type(model).__module__], 'generate_masks_with_special_tokens_and_transfer_map'):
            problems.append('generate_masks_with_special_tokens_and_transfer_map')
        for name, part, args in (('encoder', model.encoder, _GD_ENCODER_ARGS),
                                 ('decoder', model.decoder, _GD_DECODER_ARGS)):
            params = inspect.signature(part.forward).parameters
            problems += [f'model.{name}.forward({a}=)' for a in args if a not in params]
        cfg = model.config
        if cfg.two_stage and not cfg.embedding_init_target:
            problems.append('config two_stage without embedding_init_target')
        heads = (('encoder_output_class_embed', 'encoder_output_bbox_embed') if cfg.two_stage
                 else ('reference_points',)) + ('query_position_embeddings',)
        problems += [f'model.{a}' for a in heads if not hasattr(model, a)]
    if problems:
        raise RuntimeError(f'the shared-image-features Grounding DINO path follows transformers '
                           f'{GD_FOLLOWS_TRANSFORMERS}; the installed {transformers.__version__} lacks '
                           f'{", ".join(problems)}; run with reference_protocol=True (--reference-protocol)')


def gd_image_features(det: Any, pixel_values: Any, pixel_mask: Any = None) -> dict:
    """The text-independent part of ``GroundingDinoModel.forward`` for ``pixel_values (1, 3, H, W)``.

    Backbone feature maps and their position embeddings, the input projections to ``d_model``
    (extra levels by strided convolution), level embeddings, flattening, spatial shapes and valid
    ratios: everything the model computes before the text meets the image.
    """
    import torch
    from torch import nn
    model = det.model
    if pixel_mask is None:
        b, _, h, w = pixel_values.shape
        pixel_mask = torch.ones((b, h, w), dtype=torch.long, device=pixel_values.device)
    vision_features, pos_list = model.backbone(pixel_values, pixel_mask)
    feature_maps, masks = [], []
    for level, (source, mask) in enumerate(vision_features):
        feature_maps.append(model.input_proj_vision[level](source))
        masks.append(mask)
    n_backbone = len(feature_maps)
    for level in range(n_backbone, model.config.num_feature_levels):
        source = model.input_proj_vision[level](vision_features[-1][0] if level == n_backbone else feature_maps[-1])
        mask = nn.functional.interpolate(pixel_mask[None].float(), size=source.shape[-2:]).to(torch.bool)[0]
        pos_list.append(model.backbone.position_embedding(source, mask).to(source.dtype))
        feature_maps.append(source)
        masks.append(mask)
    source_flatten, mask_flatten, pos_flatten, shapes = [], [], [], []
    for level, (source, mask, pos) in enumerate(zip(feature_maps, masks, pos_list)):
        shapes.append(tuple(source.shape[-2:]))
        source_flatten.append(source.flatten(2).transpose(1, 2))
        mask_flatten.append(mask.flatten(1))
        pos_flatten.append(pos.flatten(2).transpose(1, 2) + model.level_embed[level].view(1, 1, -1))
    source_flatten = torch.cat(source_flatten, 1)
    spatial_shapes = torch.as_tensor(shapes, dtype=torch.long, device=source_flatten.device)
    return dict(source_flatten=source_flatten, mask_flatten=torch.cat(mask_flatten, 1),
                lvl_pos_embed_flatten=torch.cat(pos_flatten, 1), spatial_shapes=spatial_shapes,
                spatial_shapes_list=shapes,
                level_start_index=torch.cat((spatial_shapes.new_zeros((1,)), spatial_shapes.prod(1).cumsum(0)[:-1])),
                valid_ratios=torch.stack([model.get_valid_ratio(m, dtype=source_flatten.dtype) for m in masks], 1))


def gd_detect_shared(det: Any, image: dict, input_ids: Any, attention_mask: Any, token_type_ids: Any = None,
                     extras: dict | None = None) -> tuple:
    """The text-dependent rest of the forward for ``B`` texts on one image's :func:`gd_image_features`.

    Returns ``(logits (B, Q, T), pred_boxes (B, Q, 4))`` as ``GroundingDinoForObjectDetection``
    gives them (its last decoder level; the earlier levels only feed training losses). ``extras``
    (a dict) receives the encoder's vision output and, with two-stage, ``enc_outputs_class``.
    """
    import sys

    import torch
    model, cfg = det.model, det.model.config
    masks_fn = sys.modules[type(model).__module__].generate_masks_with_special_tokens_and_transfer_map
    b = input_ids.shape[0]
    if input_ids.shape[1] > cfg.max_text_len:
        raise ValueError(f'{input_ids.shape[1]} text tokens exceed max_text_len {cfg.max_text_len}')
    if token_type_ids is None:
        token_type_ids = torch.zeros_like(input_ids)
    text_self_attention_masks, position_ids = masks_fn(input_ids, special_tokens=model.special_tokens)
    text_token_mask = attention_mask.bool()
    text_features = model.text_backbone(input_ids, text_self_attention_masks[:, None], token_type_ids, position_ids,
                                        return_dict=True).last_hidden_state
    text_features = model.text_projection(text_features)

    def rep(t):   # the reference runs the backbone on B copies: same values, contiguous like there
        return t.expand(b, *t.shape[1:]).contiguous()
    source, mask, pos, valid_ratios = (rep(image[k]) for k in ('source_flatten', 'mask_flatten',
                                                                 'lvl_pos_embed_flatten', 'valid_ratios'))
    geometry = dict(spatial_shapes=image['spatial_shapes'], spatial_shapes_list=image['spatial_shapes_list'],
                    level_start_index=image['level_start_index'], valid_ratios=valid_ratios)
    enc = model.encoder(vision_features=source, vision_attention_mask=~mask, vision_position_embedding=pos,
                        text_features=text_features, text_attention_mask=~text_token_mask,
                        text_position_embedding=None, text_self_attention_masks=~text_self_attention_masks,
                        text_position_ids=position_ids, return_dict=True, **geometry)
    query_embeds = model.query_position_embeddings.weight if (cfg.embedding_init_target or cfg.two_stage) else None
    if cfg.two_stage:
        object_query, proposals = model.generate_encoder_output_proposals(enc[0], ~mask, image['spatial_shapes_list'])
        enc_class = model.encoder_output_class_embed(object_query, enc[1], text_token_mask)
        enc_coord_logits = model.encoder_output_bbox_embed(object_query) + proposals
        topk = torch.topk(enc_class.max(-1)[0], cfg.num_queries, dim=1)[1]
        if extras is not None:
            extras['enc_outputs_class'] = enc_class
        reference_points = torch.gather(enc_coord_logits, 1, topk.unsqueeze(-1).repeat(1, 1, 4)).detach().sigmoid()
    else:   # as in 5.27.1, whose own init cannot build a two_stage=False model (no test reaches this branch)
        reference_points = model.reference_points.weight.unsqueeze(0).repeat(b, 1, 1).sigmoid()
    if extras is not None:
        extras['encoder_last_hidden_state_vision'] = enc[0]
    target = query_embeds.unsqueeze(0).repeat(b, 1, 1)
    dec = model.decoder(inputs_embeds=target, vision_encoder_hidden_states=enc[0], vision_encoder_attention_mask=mask,
                        text_encoder_hidden_states=enc[1], text_encoder_attention_mask=~text_token_mask,
                        reference_points=reference_points, self_attn_mask=None, return_dict=True, **geometry)
    hidden = dec.intermediate_hidden_states
    last = hidden.shape[1] - 1
    reference = reference_points if last == 0 else dec.intermediate_reference_points[:, last - 1]
    reference = torch.special.logit(reference, eps=1e-5)
    logits = det.class_embed[last](vision_hidden_state=hidden[:, last], text_hidden_state=enc[1],
                                   text_token_mask=attention_mask.bool())
    delta = det.bbox_embed[last](hidden[:, last])
    if reference.shape[-1] == 4:
        coord_logits = delta + reference
    elif reference.shape[-1] == 2:
        delta[..., :2] += reference
        coord_logits = delta
    else:
        raise ValueError(f'reference.shape[-1] should be 4 or 2, got {reference.shape[-1]}')
    return logits, coord_logits.sigmoid()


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
        self._verified = False
        if not cfg.reference_protocol:
            check_gd_layout(self.gd)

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

    def verify_shared_path(self, features: dict, pix: dict, enc: dict) -> dict:
        """Compare the shared path with the whole model on one prompt batch; RuntimeError if they differ.

        Encoder outputs (vision states, two-stage proposal logits) are compared position by
        position. The decoder's queries are the top-``num_queries`` proposals (``torch.topk``):
        where proposals tie (a uniform image), float rounding decides the selection in either
        path, so the final logits and boxes are compared only when both selected the same ones.
        Returns the differences found.
        """
        torch = self.torch
        extras = {}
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
                features = gd_image_features(self.gd, pix['pixel_values'].to(self.device),
                                             pix['pixel_mask'].to(self.device) if 'pixel_mask' in pix else None)
            for start in range(0, len(self.texts), self.cfg.prompt_batch):
                chunk = self.texts[start:start + self.cfg.prompt_batch]
                enc = self.encode_texts(chunk)
                if features is None:
                    logits, pred_boxes = self.gd_reference(pix, enc)
                else:
                    if self.cfg.verify_shared and not self._verified:
                        self.verify_shared_path(features, pix, enc)
                    logits, pred_boxes = self.gd_shared(features, enc)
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
        labels, score_map, inst = overlay_masks(self.masks(image, boxes, out_hw), scores, classes,
                                                with_instances=True)
        return SegmentationResult(labels, score_map, boxes, scores, classes, instances=inst)

    def describe(self) -> dict:
        return dict(kind='grounded_sam', grounding_dino=self.cfg.grounding_dino, sam=self.cfg.sam,
                    sky_grounding=self.cfg.sky_grounding, box_threshold=self.cfg.box_threshold,
                    vocabulary=self.vocab.source, prompts=list(self.vocab.prompts),
                    # recorded off the default only: caches written before the presets keep their meta
                    **({} if self.vocab.class_list == 'occ3d-nuscenes' else {'class_list': self.vocab.class_list}))
