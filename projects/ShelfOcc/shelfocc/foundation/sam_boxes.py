"""SAM masks of many boxes on one image embedding, composited per pixel at the label-map resolution.

What ``SamModel(image_embeddings=E, input_boxes=B, multimask_output=False)``, then
``SamProcessor.post_process_masks`` (bilinear to the padded input size, crop to the resized image,
bilinear to the output size, ``> 0``), then :func:`~shelfocc.foundation.grounded_sam.overlay_masks`
compute, with the work that does not depend on the box done once per image and the work whose
result is cropped away not done at all:

- the image-wide positional embedding: once per image;
- the reference repeats the image embedding once per box (``repeat_interleave``); here the image
  tokens stay one copy until the first two-way block updates them, so that block's image-side key
  and value projections (token-to-image attention) and query projection (image-to-token attention)
  run once per image instead of once per box;
- no IoU head (``multimask_output=False`` keeps the first mask and needs no quality score);
- the mask upscaling (two stride-2 kernel-2 transposed convolutions, a per-pixel layer norm and GELUs:
  each low-resolution mask pixel depends on one embedding pixel) runs only over the embedding
  rows/columns whose mask pixels survive the processor's crop to the resized image (37 of 64 rows
  for a 900x1600 image: 576 of 1024 rows), and the first up-sampling only over that part, with the
  same scale (4x), hence the same sample positions and weights;
- the per-pixel highest score is updated chunk by chunk on the device (no ``(N, H, W)`` stack of
  every box's mask); ties go to the earlier box, as in ``overlay_masks``.

The functions follow ``models/sam/modeling_sam.py`` of transformers
:data:`~shelfocc.foundation.gd_shared.GD_FOLLOWS_TRANSFORMERS` (5.27.1); :func:`check_sam_layout` checks
the pieces exist, and ``GroundedSAM`` compares the first image's first boxes with the whole model.
"""
from __future__ import annotations

import math
import sys
from typing import Any

_SAM_PARTS = ('prompt_encoder', 'mask_decoder', 'get_image_wide_positional_embeddings')
_DECODER_PARTS = ('iou_token', 'mask_tokens', 'transformer', 'upscale_conv1', 'upscale_conv2',
                  'upscale_layer_norm', 'activation', 'output_hypernetworks_mlps')
_BLOCK_PARTS = ('self_attn', 'layer_norm1', 'cross_attn_token_to_image', 'layer_norm2', 'mlp', 'layer_norm3',
                'layer_norm4', 'cross_attn_image_to_token', 'skip_first_layer_pe')
_ATTN_PARTS = ('q_proj', 'k_proj', 'v_proj', 'out_proj', 'num_attention_heads', 'scaling', 'is_causal',
               '_separate_heads', '_recombine_heads', 'config')


def check_sam_layout(sam: Any) -> None:
    """Raise ``RuntimeError`` unless ``sam`` (a ``SamModel``) has the layout :func:`decode_boxes` follows."""
    import transformers
    problems = [a for a in _SAM_PARTS if not hasattr(sam, a)]
    if not problems:
        dec = sam.mask_decoder
        problems += [f'mask_decoder.{a}' for a in _DECODER_PARTS if not hasattr(dec, a)]
        tr = getattr(dec, 'transformer', None)
        layers = list(getattr(tr, 'layers', []))
        if not layers or not hasattr(tr, 'final_attn_token_to_image') or not hasattr(tr, 'layer_norm_final_attn'):
            problems.append('mask_decoder.transformer.{layers,final_attn_token_to_image,layer_norm_final_attn}')
        else:
            problems += [f'layers[0].{a}' for a in _BLOCK_PARTS if not hasattr(layers[0], a)]
            if not getattr(layers[0], 'skip_first_layer_pe', False):
                problems.append('layers[0].skip_first_layer_pe is False')
            problems += [f'cross_attn_token_to_image.{a}' for a in _ATTN_PARTS
                         if not hasattr(getattr(layers[0], 'cross_attn_token_to_image', None), a)]
        mod = sys.modules[type(sam).__module__]
        problems += [a for a in ('ALL_ATTENTION_FUNCTIONS', 'eager_attention_forward') if not hasattr(mod, a)]
    if problems:
        raise RuntimeError(f'the batched SAM box decoding follows transformers 5.27.1; the installed '
                           f'{transformers.__version__} lacks {", ".join(problems)}; run with '
                           f'reference_protocol=True (--reference-protocol)')


def _attend(attn: Any, q: Any, k: Any, v: Any, point_batch: int) -> Any:
    """``SamAttention.forward`` after its input projections: heads ``(B, h, T, c)`` -> ``out_proj`` output."""
    mod = sys.modules[type(attn).__module__]
    fn = mod.ALL_ATTENTION_FUNCTIONS.get_interface(attn.config._attn_implementation, mod.eager_attention_forward)
    out, _ = fn(attn, q, k.expand(q.shape[0], *k.shape[1:]), v.expand(q.shape[0], *v.shape[1:]),
                attention_mask=None, dropout=0.0, scaling=attn.scaling, is_causal=attn.is_causal)
    return attn.out_proj(attn._recombine_heads(out, point_batch))


def _heads(attn: Any, proj: Any, x: Any) -> Any:
    return attn._separate_heads(proj(x), attn.num_attention_heads)


def _first_block(layer: Any, queries: Any, image: Any, image_pe: Any, point_embeddings: Any) -> tuple:
    """The first ``SamTwoWayAttentionBlock`` with the image side computed once.

    ``queries``/``point_embeddings``: ``(1, N, T, C)`` tokens; ``image``, ``image_pe``: ``(1, 1, HW, C)``.
    Returns ``(queries (1, N, T, C), keys (N, 1, HW, C))``.
    """
    n = queries.shape[1]
    queries = layer.layer_norm1(layer.self_attn(query=queries, key=queries, value=queries)[0])
    key = image + image_pe
    t2i = layer.cross_attn_token_to_image
    attn_out = _attend(t2i, _heads(t2i, t2i.q_proj, queries + point_embeddings), _heads(t2i, t2i.k_proj, key),
                       _heads(t2i, t2i.v_proj, image), n)
    queries = layer.layer_norm2(queries + attn_out)
    queries = layer.layer_norm3(queries + layer.mlp(queries))
    i2t = layer.cross_attn_image_to_token
    tokens = queries + point_embeddings
    k, v = _heads(i2t, i2t.k_proj, tokens), _heads(i2t, i2t.v_proj, queries)
    q = _heads(i2t, i2t.q_proj, key).expand(k.shape[0], -1, -1, -1)
    attn_out = _attend(i2t, q, k, v, 1)                          # (N, 1, HW, C)
    return queries, layer.layer_norm4(image + attn_out)


def needed_rows(low_res: int, padded: int, resized: int) -> int:
    """Rows ``[0, k)`` of a ``low_res`` mask that bilinear up-sampling (``align_corners=False``) to
    ``padded`` rows reads for its first ``resized`` rows (the rest is cropped away)."""
    scale = low_res / padded
    src = max(0.0, (resized - 0.5) * scale - 0.5)
    return min(int(math.floor(src)) + 1, low_res - 1) + 1


def decode_boxes(sam: Any, image_embeddings: Any, image_pe: Any, input_boxes: Any, crop_rows: int,
                 crop_cols: int) -> Any:
    """Low-resolution SAM masks of ``N`` boxes, over the top-left ``crop`` of the embedding only.

    Args:
        sam: a ``SamModel``.
        image_embeddings: ``(1, C, h, w)`` (``get_image_embeddings``).
        image_pe: ``(1, C, h, w)`` (``get_image_wide_positional_embeddings``).
        input_boxes: ``(1, N, 4)`` boxes in the model's input pixels (the processor's ``input_boxes``).
        crop_rows, crop_cols: embedding rows/columns to upscale (``<= h``, ``<= w``).

    Returns:
        ``(N, 1, s * crop_rows, s * crop_cols)`` mask logits, ``s`` the upscaling factor (4): the
        top-left part of ``SamModel(...).pred_masks[0]``.
    """
    import torch
    dec = sam.mask_decoder
    _, c, h, w = image_embeddings.shape
    sparse, dense = sam.prompt_encoder(input_points=None, input_labels=None, input_boxes=input_boxes,
                                       input_masks=None)
    n = sparse.shape[1]
    tokens = decoder_tokens(dec, sparse)
    image = (image_embeddings + dense).flatten(2).transpose(1, 2).unsqueeze(1)      # (1, 1, HW, C)
    pe = image_pe.flatten(2).transpose(1, 2).unsqueeze(1)
    tr = dec.transformer
    queries, keys = _first_block(tr.layers[0], tokens, image, pe, tokens)
    for layer in tr.layers[1:]:
        queries, keys, _ = layer(queries=queries, keys=keys, query_point_embedding=tokens, key_point_embedding=pe,
                                 attention_similarity=None)
    attn_out, _ = tr.final_attn_token_to_image(query=queries + tokens, key=keys + pe, value=keys)
    queries = tr.layer_norm_final_attn(queries + attn_out)
    emb = keys.transpose(2, 3).reshape(n, c, h, w)[:, :, :crop_rows, :crop_cols]
    up = dec.activation(dec.upscale_layer_norm(dec.upscale_conv1(emb)))
    up = dec.activation(dec.upscale_conv2(up))
    # every mask token's hypernetwork, as the reference: the product below then has the reference's
    # shape (a one-row product takes another kernel and differs in the last bits); mask 0 is kept
    hyper = torch.stack([mlp(queries[:, :, 1 + i, :]) for i, mlp in enumerate(dec.output_hypernetworks_mlps)], 2)
    _, cu, hu, wu = up.shape
    masks = hyper @ up.reshape(1, n, cu, hu * wu)
    return masks[0, :, :1].reshape(n, 1, hu, wu)


def decoder_tokens(dec: Any, sparse: Any) -> Any:
    """Decoder tokens ``(1, N, 1 + M + S, C)``: IoU token, mask tokens, then the box's sparse embeddings."""
    import torch
    out = torch.cat([dec.iou_token.weight, dec.mask_tokens.weight], dim=0).repeat(1, sparse.shape[1], 1, 1)
    return torch.cat((out, sparse), dim=2).to(dec.iou_token.weight.dtype)


def upsample_masks(low: Any, low_res: tuple, padded: tuple, resized: tuple, out_hw: tuple) -> Any:
    """``post_process_masks`` on the top-left part ``low (N, 1, r, c)`` of ``low_res``-sized masks.

    Bilinear to ``padded`` at the same scale (the part only), crop to ``resized``, bilinear to
    ``out_hw``; returns ``(N, H, W) bool`` (logit > 0). Exact where ``padded`` is a whole multiple of
    ``low_res`` and the part covers :func:`needed_rows`; otherwise the part is padded back to the full
    low-resolution size first (the processor's own sizes).
    """
    import torch
    from torch.nn import functional as F
    (lh, lw), (ph, pw) = low_res, padded
    if ph % lh or pw % lw:
        low = torch.nn.functional.pad(low, (0, lw - low.shape[-1], 0, lh - low.shape[-2]))
    up = F.interpolate(low, (low.shape[-2] * ph // lh, low.shape[-1] * pw // lw), mode='bilinear',
                       align_corners=False)
    up = up[..., :resized[0], :resized[1]]
    return F.interpolate(up, tuple(out_hw), mode='bilinear', align_corners=False)[:, 0] > 0.0


def composite(best: Any, winner: Any, masks: Any, scores: Any, offset: int) -> None:
    """Fold one chunk into the per-pixel highest score, in place.

    Args:
        best: ``(H, W) float32``, -inf where no mask yet.
        winner: ``(H, W) int64`` global box index of ``best``, -1 where none.
        masks: ``(n, H, W) bool`` masks of boxes ``offset .. offset + n - 1``.
        scores: ``(n,) float32``.
        offset: global index of the chunk's first box.

    Ties go to the earlier box (the first maximum within the chunk, an earlier chunk across chunks).
    """
    import torch
    s = torch.where(masks, scores[:, None, None], torch.tensor(-math.inf, dtype=scores.dtype, device=scores.device))
    cbest, carg = s.max(dim=0)
    better = cbest > best
    best[better] = cbest[better]
    winner[better] = carg[better] + offset
