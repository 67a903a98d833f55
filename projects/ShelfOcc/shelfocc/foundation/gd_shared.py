"""Grounding DINO with shared image features: the text-independent part once per image.

:func:`gd_image_features` runs what ``GroundingDinoModel.forward`` computes before the text meets the
image (Swin backbone, position embeddings, input projections, flattening); :func:`gd_detect_shared`
runs the text-dependent rest (BERT, the fusion encoder, the decoder, the heads) for a batch of texts
on those features. Together they give ``GroundingDinoForObjectDetection``'s logits and boxes.

Where the time goes (module hooks and the torch profiler on CPU, random-weight Swin-T, one
750x1333 input, one ``"QUERY . sky ."`` text): the six fusion-encoder layers (each a text-image
fusion, then a deformable self-attention and an FFN over the ~21k image tokens) take about 5/6 of
the text-dependent part, the decoder about 1/6, BERT a few percent. From the first fusion layer on,
every image token carries the text, so that part cannot be shared across prompts without changing
the outputs; batching texts (``prompt_batch``) only stacks them.
"""
from __future__ import annotations

import inspect
from typing import Any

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
