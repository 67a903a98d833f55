"""GroundedSAM plumbing with tiny random models, and its pure helpers against brute force."""
import numpy as np
import pytest

from shelfocc.foundation.grounded_sam import cxcywh_to_xyxy, overlay_masks, phrase_scores, phrase_spans, select_boxes


def test_phrase_spans():
    # [CLS] traffic - cone . sky . [SEP] [PAD]
    ids = [101, 7, 8, 9, 5, 11, 5, 102, 0]
    assert phrase_spans(ids, dot_id=5, special_ids=[101, 102, 0]) == [(1, 4), (5, 6)]
    assert phrase_spans([101, 7, 102], 5, [101, 102]) == [(1, 2)]


def test_phrase_scores_is_span_max():
    probs = np.array([[0.1, 0.7, 0.2, 0.9, 0.3], [0.5, 0.1, 0.4, 0.0, 0.8]])
    np.testing.assert_array_equal(phrase_scores(probs, [(1, 3), (3, 4)]), [[0.7, 0.9], [0.4, 0.0]])


def test_select_boxes_sky_and_threshold():
    scores = np.array([[0.5, 0.4],    # query wins, above threshold -> kept
                       [0.5, 0.6],    # sky wins -> dropped
                       [0.15, 0.1],   # query wins but below 0.2 -> dropped
                       [0.3, 0.3],    # tie -> not a query box
                       [0.2, 0.0]])   # exactly the threshold -> kept
    keep, phrase, score = select_boxes(scores, 0.2, background=1)
    assert keep.tolist() == [True, False, False, False, True]
    assert phrase.tolist() == [0] * 5 and np.allclose(score, scores[:, 0])


def test_select_boxes_without_sky():
    scores = np.array([[0.1, 0.5, 0.3], [0.1, 0.15, 0.05]])
    keep, phrase, score = select_boxes(scores, 0.2, background=None)
    assert keep.tolist() == [True, False] and phrase.tolist() == [1, 1]
    assert np.allclose(score, [0.5, 0.15])


def _overlay_brute(masks, scores, classes):
    n, h, w = masks.shape
    lab = np.full((h, w), 255, np.uint8)
    sc = np.zeros((h, w), np.float32)
    inst = np.zeros((h, w), np.uint16)
    for r in range(h):
        for c in range(w):
            best = None
            for i in range(n):
                if masks[i, r, c] and (best is None or scores[i] > scores[best]):
                    best = i
            if best is not None:
                lab[r, c], sc[r, c], inst[r, c] = classes[best], scores[best], best + 1
    return lab, sc, inst


def test_overlay_highest_wins_matches_brute_force():
    rng = np.random.default_rng(1)
    masks = rng.random((5, 7, 9)) > 0.6
    scores = np.array([0.3, 0.9, 0.3, 0.5, 0.25], np.float32)   # a tie between boxes 0 and 2
    classes = np.array([4, 16, 8, 11, 4])
    lab, sc = overlay_masks(masks, scores, classes)
    ref_lab, ref_sc, ref_inst = _overlay_brute(masks, scores, classes)
    np.testing.assert_array_equal(lab, ref_lab)
    np.testing.assert_array_equal(sc, ref_sc)
    lab1, sc1, inst = overlay_masks(masks, scores, classes, with_instances=True)
    np.testing.assert_array_equal(lab1, ref_lab)
    np.testing.assert_array_equal(inst, ref_inst)  # the winning box's index + 1, 0 where no mask
    assert inst.dtype == np.uint16
    lab0, sc0 = overlay_masks(np.zeros((0, 3, 4), bool), np.zeros(0), np.zeros(0, int))
    assert lab0.shape == (3, 4) and (lab0 == 255).all() and (sc0 == 0).all()
    _, _, inst0 = overlay_masks(np.zeros((0, 3, 4), bool), np.zeros(0), np.zeros(0, int), with_instances=True)
    assert inst0.shape == (3, 4) and (inst0 == 0).all()


def test_cxcywh_to_xyxy():
    b = cxcywh_to_xyxy(np.array([[0.5, 0.5, 0.2, 0.4], [0.95, 0.1, 0.2, 0.4]]), height=100, width=200)
    np.testing.assert_allclose(b, [[80, 30, 120, 70], [170, 0, 200, 30]])


@pytest.fixture
def image():
    return (np.random.default_rng(0).random((90, 160, 3)) * 255).astype(np.uint8)


def _build(tiny_models, small_vocab, **kw):
    from shelfocc.foundation.grounded_sam import GroundedSAM, GroundedSAMConfig
    return GroundedSAM(GroundedSAMConfig(grounding_dino=tiny_models['grounding_dino'], sam=tiny_models['sam'],
                                         vocabulary=small_vocab, device='cpu', **kw))


def _capture(seg):
    calls = []

    def hook(module, args, kwargs, output):
        calls.append((kwargs['input_ids'].clone(), output.logits.sigmoid().numpy().copy(),
                      output.pred_boxes.numpy().copy()))
    seg.gd.register_forward_hook(hook, with_kwargs=True)
    return calls


def test_sky_grounding_plumbing(tiny_models, small_vocab, image, monkeypatch):
    monkeypatch.setenv('HF_HUB_OFFLINE', '1')
    # the protocol, checked on the model's own forward; the shared path is held to it below
    seg = _build(tiny_models, small_vocab, prompt_batch=2, reference_protocol=True)
    calls = _capture(seg)
    n_emb = []
    orig_emb = seg.sam.get_image_embeddings
    seg.sam.get_image_embeddings = lambda *a, **k: n_emb.append(1) or orig_emb(*a, **k)
    got_masks = []
    orig_masks = seg.masks
    seg.masks = lambda *a: got_masks.append(orig_masks(*a)) or got_masks[-1]
    res = seg.segment(image, (45, 80))
    tok = seg.gd_processor.tokenizer
    sent = [ids[ids != tok.pad_token_id].tolist() for ids, _, _ in calls for ids in ids]
    assert sent == [tok(t)['input_ids'] for t in ('car . sky .', 'traffic-cone . sky .', 'tree . sky .')]
    assert len(calls) == 2                                   # prompt_batch=2: batches of 2 and 1
    # independent reference: per text, query = tokens before the first '.', sky = the 'sky' token
    ref, n_sky = [], 0
    cls_of = {'car': 4, 'traffic-cone': 8, 'tree': 16}
    for ids, probs, _ in calls:
        for j in range(len(ids)):
            toks = tok.convert_ids_to_tokens(ids[j].tolist())
            dot = toks.index('.')
            q = probs[j][:, 1:dot].max(axis=1)
            s = probs[j][:, toks.index('sky')]
            prompt = tok.convert_tokens_to_string(toks[1:dot]).replace(' - ', '-')
            n_sky += int(((s >= q) & (s >= 0.2)).sum())
            for k in np.flatnonzero((q > s) & (q >= 0.2)):
                ref.append((cls_of[prompt], float(q[k])))
    got = sorted(zip(res.box_classes.tolist(), res.box_scores.astype(float).tolist()))
    ref = sorted(ref)
    assert [c for c, _ in got] == [c for c, _ in ref]
    np.testing.assert_allclose([v for _, v in got], [v for _, v in ref], rtol=1e-6)
    assert len(ref) > 0 and n_sky > 0          # both kept and sky-discarded boxes occur
    assert len(n_emb) == 1                     # one SAM image embedding per image
    # output format and overlay
    assert res.labels.shape == (45, 80) and res.labels.dtype == np.uint8
    assert set(np.unique(res.labels).tolist()) <= {4, 8, 16, 255}
    assert res.scores.dtype == np.float32 and (res.scores[res.labels == 255] == 0).all()
    ref_lab, ref_sc, ref_inst = _overlay_brute(got_masks[0], res.box_scores, res.box_classes)
    np.testing.assert_array_equal(res.labels, ref_lab)
    np.testing.assert_array_equal(res.instances, ref_inst)   # one instance id per kept mask
    assert np.all((res.boxes[:, 2] >= res.boxes[:, 0]) & (res.boxes[:, 2] <= 160) & (res.boxes[:, 3] <= 90))


def test_threshold_applies(tiny_models, small_vocab, image):
    lo = _build(tiny_models, small_vocab, box_threshold=0.0).detect(image)
    hi = _build(tiny_models, small_vocab, box_threshold=float(np.median(lo[1]))).detect(image)
    assert 0 < len(hi[1]) < len(lo[1]) and hi[1].min() >= np.median(lo[1])


def test_no_sky_grounding_queries_all_at_once(tiny_models, small_vocab, image):
    seg = _build(tiny_models, small_vocab, sky_grounding=False, reference_protocol=True)
    calls = _capture(seg)
    res = seg.segment(image, (45, 80))
    tok = seg.gd_processor.tokenizer
    assert len(calls) == 1 and len(calls[0][0]) == 1
    assert calls[0][0][0].tolist() == tok('car . traffic-cone . tree .')['input_ids']
    assert tok.convert_tokens_to_ids('sky') not in calls[0][0][0].tolist()
    assert set(res.box_classes.tolist()) <= {4, 8, 16}


def test_bad_image(tiny_models, small_vocab):
    seg = _build(tiny_models, small_vocab)
    with pytest.raises(ValueError, match='uint8'):
        seg.segment(np.zeros((10, 10, 3), np.float32), (5, 5))


# -- shared image features vs the per-prompt protocol -------------------------------------------
# Tolerance: the shared path runs the Swin backbone once on the image, the reference on B copies;
# float32 GEMMs of another batch size may sum in another order, so values agree to a few float32
# ulps, not bit for bit (seen: <= 1e-6 on probabilities in [0, 1], 0 on boxes). 1e-5 is ten times
# that and far below any threshold margin; kept boxes, classes and semantic maps must be equal.
ATOL = 1e-5


@pytest.fixture(scope='module')
def lively_models(tiny_models, tmp_path_factory):
    """``tiny_models`` with seeded noise on every Grounding DINO weight.

    The default init zeroes the deformable attention's offset and weight projections (Deformable
    DETR init), which leaves the vision position and level embeddings without any effect on the
    outputs; a shared path that dropped them would pass on the plain tiny model.
    """
    import torch
    import transformers
    src = tiny_models['grounding_dino']
    gd = transformers.GroundingDinoForObjectDetection.from_pretrained(src, local_files_only=True)
    gen = torch.Generator().manual_seed(0)
    with torch.no_grad():
        for p in gd.parameters():
            p.add_(torch.randn(p.shape, generator=gen) * 0.1)
    out = str(tmp_path_factory.mktemp('lively') / 'grounding_dino')
    transformers.AutoProcessor.from_pretrained(src, local_files_only=True).save_pretrained(out)
    gd.save_pretrained(out)
    return dict(tiny_models, grounding_dino=out)


def _count_backbone(seg):
    calls = []
    seg.gd.model.backbone.register_forward_hook(lambda m, a, o: calls.append(a[0].shape[0]))
    return calls


def _count_decoder(seg):
    calls = []
    seg.sam.mask_decoder.register_forward_hook(lambda m, a, o: calls.append(1))
    return calls


@pytest.mark.parametrize('vocab', ['small', 'paper'])
def test_shared_features_match_reference_protocol(lively_models, small_vocab, vocab):
    voc = small_vocab if vocab == 'small' else None        # paper: 36 prompts, 5 batches of <= 8
    rng = np.random.default_rng(3)
    images = [(rng.random((90, 160, 3)) * 255).astype(np.uint8),
              (rng.random((120, 100, 3)) * 255).astype(np.uint8)]    # portrait: other padding/shape
    ref = _build(lively_models, voc, reference_protocol=True, prompt_batch=8)
    # SAM chunks of 3 boxes: ties and overlaps across chunks are composited like overlay_masks
    shared = _build(lively_models, voc, prompt_batch=8, sam_batch=3, verify_shared=False)
    n_ref, n_shared = _count_backbone(ref), _count_backbone(shared)
    dec_ref, dec_shared = _count_decoder(ref), _count_decoder(shared)
    kept = 0
    for img in images:
        a, b = ref.segment(img, (45, 80)), shared.segment(img, (45, 80))
        np.testing.assert_array_equal(a.box_classes, b.box_classes)
        np.testing.assert_allclose(b.box_scores, a.box_scores, rtol=0, atol=ATOL)
        np.testing.assert_allclose(b.boxes, a.boxes, rtol=0, atol=ATOL * 160)   # pixels
        np.testing.assert_array_equal(b.labels, a.labels)
        np.testing.assert_array_equal(b.instances, a.instances)
        np.testing.assert_allclose(b.scores, a.scores, rtol=0, atol=ATOL)
        kept += len(a.box_scores)
    assert kept > 3 and (vocab == 'small' or len(set(np.unique(a.labels).tolist()) - {255}) > 1)
    n_batches = -(-len(ref.texts) // 8)
    assert n_ref == [len(c) for c in [ref.texts[i:i + 8] for i in range(0, len(ref.texts), 8)]] * 2
    assert n_shared == [1, 1] and len(n_ref) == 2 * n_batches      # backbone once per image
    assert len(dec_ref) > 0 and dec_shared == []    # the shared path decodes boxes without the whole decoder


def test_shared_raw_outputs_match_model_forward(lively_models):
    """Every query and token (padding included), not only the kept boxes, on a batch of mixed lengths."""
    import torch

    from shelfocc.foundation.grounded_sam import gd_detect_shared, gd_image_features
    seg = _build(lively_models, None, verify_shared=False)
    img = (np.random.default_rng(5).random((70, 130, 3)) * 255).astype(np.uint8)
    pix = seg.gd_processor.image_processor(images=img, return_tensors='pt')
    chunk = [t for t in seg.texts if t[0].startswith(('traffic-cone', 'car', 'roadmarking'))]
    enc = seg.encode_texts(chunk)
    assert len(set(enc['attention_mask'].sum(1).tolist())) > 1           # padded texts in the batch
    with torch.no_grad():
        ref_logits, ref_boxes = seg.gd_reference(pix, enc)
        feats = gd_image_features(seg.gd, pix['pixel_values'], pix['pixel_mask'])
        logits, boxes = gd_detect_shared(seg.gd, feats, enc['input_ids'], enc['attention_mask'],
                                         enc['token_type_ids'])
    assert logits.shape == ref_logits.shape and boxes.shape == ref_boxes.shape
    valid = torch.zeros(logits.shape[0], logits.shape[2], dtype=torch.bool)   # logits padded to max_text_len
    valid[:, :enc['attention_mask'].shape[1]] = enc['attention_mask'].bool()
    valid = valid[:, None, :].expand_as(logits)
    assert torch.isfinite(ref_logits[valid]).all() and torch.isinf(ref_logits[~valid]).all()
    np.testing.assert_allclose(logits.sigmoid()[valid], ref_logits.sigmoid()[valid], rtol=0, atol=ATOL)
    assert torch.isinf(logits[~valid]).all()                              # masked tokens stay -inf
    np.testing.assert_allclose(boxes, ref_boxes, rtol=0, atol=ATOL)


def test_verify_shared_checks_first_image_only(tiny_models, small_vocab, image):
    import torch
    seg = _build(tiny_models, small_vocab, prompt_batch=2)
    calls = _capture(seg)                                # whole-model forwards (reference protocol)
    seg.segment(image, (45, 80))
    seg.segment(image, (45, 80))
    assert len(calls) == 1 and len(calls[0][0]) == 2     # first image's first batch, then never again
    # a uniform image: tied proposals may be selected differently; the encoder is still compared
    flat = np.full((40, 50, 3), 10, np.uint8)
    pix = seg.gd_processor.image_processor(images=flat, return_tensors='pt')
    from shelfocc.foundation.grounded_sam import gd_image_features
    with torch.no_grad():
        diffs = seg.verify_shared_path(gd_image_features(seg.gd, pix['pixel_values'], pix['pixel_mask']), pix,
                                       seg.encode_texts(seg.texts[:2]))
    # float32 agreement (reduction order varies with the host's threads: 1.5e-5 seen), 10x inside VERIFY_RTOL
    assert {'encoder vision states', 'proposal logits'} <= set(diffs) and max(diffs.values()) <= 1e-4


def test_shared_path_fails_loudly(tiny_models, small_vocab, image, monkeypatch):
    from types import SimpleNamespace

    from shelfocc.foundation import grounded_sam
    seg = _build(tiny_models, small_vocab)
    broken = SimpleNamespace(model=SimpleNamespace(**{k: getattr(seg.gd.model, k) for k in
                                                      ('backbone', 'level_embed', 'encoder', 'decoder')}))
    with pytest.raises(RuntimeError, match=r'follows transformers .*input_proj_vision.*--reference-protocol'):
        grounded_sam.check_gd_layout(broken)
    orig = grounded_sam.gd_detect_shared

    def drifted(*a, **k):                               # a computation that changed behind the same names
        logits, boxes = orig(*a, **k)
        return logits, (boxes + 0.01).clamp(0, 1)
    monkeypatch.setattr(grounded_sam, 'gd_detect_shared', drifted)
    with pytest.raises(RuntimeError, match='differs from the whole model'):
        seg.segment(image, (45, 80))


# -- batched SAM decoding against the whole decoder and the processor ------------------------------
def _interp_rows_read(low: int, padded: int, resized: int) -> int:
    """Brute force: 1 + the last low-resolution row the first ``resized`` up-sampled rows read (a NaN
    there reaches them, even through a zero weight)."""
    import torch
    from torch.nn import functional as F
    last = -1
    for r in range(low):
        x = torch.zeros(1, 1, low, 1)
        x[0, 0, r] = float('nan')
        if F.interpolate(x, (padded, 1), mode='bilinear', align_corners=False)[0, 0, :resized].isnan().any():
            last = r
    return last + 1


@pytest.mark.parametrize('low,padded,resized', [(256, 1024, 576), (256, 1024, 1024), (256, 1024, 1),
                                                (256, 1024, 574), (32, 64, 36), (32, 64, 40), (50, 120, 77)])
def test_needed_rows_brute_force(low, padded, resized):
    from shelfocc.foundation.sam_boxes import needed_rows
    assert needed_rows(low, padded, resized) == _interp_rows_read(low, padded, resized)


@pytest.mark.parametrize('resized,out_hw', [((576, 1024), (45, 80)), ((1024, 577), (90, 51)),
                                            ((1024, 1024), (30, 30))])
def test_upsample_masks_equals_post_process_masks(resized, out_hw):
    """The cropped up-sampling gives the processor's masks bit for bit (same sample positions)."""
    import torch
    import transformers

    from shelfocc.foundation.sam_boxes import needed_rows, upsample_masks
    proc = transformers.SamProcessor(image_processor=transformers.SamImageProcessor()).image_processor
    low = torch.randn(3, 1, 256, 256, generator=torch.Generator().manual_seed(0))
    want = proc.post_process_masks([low], [list(out_hw)], [list(resized)], mask_threshold=0.0)[0][:, 0]
    r, c = (4 * -(-needed_rows(256, 1024, n) // 4) for n in resized)     # whole embedding pixels
    got = upsample_masks(low[..., :r, :c].contiguous(), (256, 256), (1024, 1024), resized, out_hw)
    assert got.dtype == torch.bool and 0 < want.float().mean() < 1
    assert torch.equal(got, want)
    # a padded size that is no multiple of the low resolution: padded back, still the processor's
    want = proc.post_process_masks([low], [list(out_hw)], [list(resized)], pad_size={'height': 1000, 'width': 1000},
                                   mask_threshold=0.0)[0][:, 0]
    got = upsample_masks(low[..., :r, :c].contiguous(), (256, 256), (1000, 1000), resized, out_hw)
    assert torch.equal(got, want)


def test_composite_matches_brute_force_across_chunks():
    import torch

    from shelfocc.foundation.sam_boxes import composite
    rng = np.random.default_rng(2)
    masks = rng.random((7, 6, 8)) > 0.5
    scores = np.array([0.4, 0.7, 0.4, 0.7, 0.2, 0.9, 0.4], np.float32)   # ties inside and across chunks
    classes = np.arange(7) + 1
    best = torch.full((6, 8), -np.inf)
    winner = torch.full((6, 8), -1, dtype=torch.long)
    for a in (0, 3, 6):                                                  # chunks of 3, 3, 1
        composite(best, winner, torch.from_numpy(masks[a:a + 3]), torch.from_numpy(scores[a:a + 3]), a)
    lab, sc, inst = _overlay_brute(masks, scores, classes)
    np.testing.assert_array_equal(np.where(winner.numpy() >= 0, winner.numpy() + 1, 0), inst)
    np.testing.assert_array_equal(np.where(winner.numpy() >= 0, best.numpy(), 0), sc)


def test_decode_boxes_equals_mask_decoder(lively_models):
    """Low-resolution masks of the batched decoder equal ``SamModel``'s (cropped part), box by box."""
    import torch
    import transformers

    from shelfocc.foundation.sam_boxes import check_sam_layout, decode_boxes
    sam = transformers.SamModel.from_pretrained(lively_models['sam'], local_files_only=True).eval()
    check_sam_layout(sam)
    gen = torch.Generator().manual_seed(1)
    with torch.no_grad():       # a real embedding: a random one gives logits of one sign everywhere
        emb = sam.get_image_embeddings(torch.randn(1, 3, 64, 64, generator=gen))
    xy = torch.rand(1, 5, 2, generator=gen) * 40
    boxes = torch.cat([xy, xy + torch.rand(1, 5, 2, generator=gen) * 24], -1)
    with torch.no_grad():
        want = sam(image_embeddings=emb, input_boxes=boxes, multimask_output=False).pred_masks[0]
        single = torch.cat([sam(image_embeddings=emb, input_boxes=boxes[:, i:i + 1],
                                multimask_output=False).pred_masks[0] for i in range(5)])
        got = decode_boxes(sam, emb, sam.get_image_wide_positional_embeddings(), boxes, 5, 8)
    assert got.shape == (5, 1, 20, 32) and want.shape == (5, 1, 32, 32)
    part, scale = want[..., :20, :], float(want.abs().max())
    np.testing.assert_allclose(got / scale, part / scale, rtol=0, atol=1e-5)    # float32 ulps
    np.testing.assert_allclose(got / scale, single[..., :20, :] / scale, rtol=0, atol=1e-5)   # boxes independent
    assert (part > 0).any() and (part < 0).any() and float(part.std()) > 0.05 * scale


def test_sam_path_fails_loudly(tiny_models, small_vocab, image, monkeypatch):
    from shelfocc.foundation import sam_boxes
    seg = _build(tiny_models, small_vocab, box_threshold=0.0)
    orig = sam_boxes.decode_boxes
    monkeypatch.setattr(sam_boxes, 'decode_boxes', lambda *a, **k: orig(*a, **k) + 0.5)
    with pytest.raises(RuntimeError, match='batched SAM box decoding differs'):
        seg.segment(image, (45, 80))
    with pytest.raises(RuntimeError, match='batched SAM .*lacks .*mask_decoder.upscale_conv1'):
        from types import SimpleNamespace
        sam_boxes.check_sam_layout(SimpleNamespace(prompt_encoder=None, get_image_wide_positional_embeddings=None,
                                                   mask_decoder=SimpleNamespace()))


# -- precision (autocast) and compilation -----------------------------------------------------------
def _linear_dtypes(*modules):
    """The output dtypes of every ``nn.Linear`` call under ``modules``, one set per module."""
    import torch
    seen = [set() for _ in modules]
    for s, module in zip(seen, modules):
        for m in module.modules():
            if isinstance(m, torch.nn.Linear):
                m.register_forward_hook(lambda mod, a, o, s=s: s.add(o.dtype))
    return seen


@pytest.mark.parametrize('precision', ['bf16', 'fp16'])
def test_precision_runs_every_model_pass_under_autocast(lively_models, small_vocab, image, precision):
    import torch
    want = {'bf16': torch.bfloat16, 'fp16': torch.float16}[precision]
    for reference in (False, True):
        seg = _build(lively_models, small_vocab, precision=precision, reference_protocol=reference,
                     verify_shared=False, sam_batch=2)
        seen = _linear_dtypes(seg.gd.model.backbone, seg.gd.model.encoder, seg.gd.model.decoder,
                              seg.sam.vision_encoder, seg.sam.mask_decoder)
        res = seg.segment(image, (45, 80))
        assert seen == [{want}] * 5, (reference, seen)      # every pass of both models, both paths
        assert res.labels.shape == (45, 80) and res.labels.dtype == np.uint8
        assert set(np.unique(res.labels).tolist()) <= {4, 8, 16, 255} and len(res.box_scores) > 0
        assert res.scores.dtype == np.float32 and res.box_scores.dtype == np.float32
        assert seg.describe()['precision'] == precision
    assert 'precision' not in _build(lively_models, small_vocab).describe()   # fp32: the meta of before


def test_precision_keeps_float32_checks(lively_models, small_vocab, image):
    """Under bf16 the ``verify_shared`` checks (the code paths, not the rounding) still run in float32."""
    import torch
    seg = _build(lively_models, small_vocab, precision='bf16', prompt_batch=2)
    phase, seen = ['run'], {'run': set(), 'verify': set()}
    for model in (seg.gd, seg.sam):
        for m in model.modules():
            if isinstance(m, torch.nn.Linear):
                m.register_forward_hook(lambda mod, a, o: seen[phase[0]].add(o.dtype))
    def in_verify(fn):
        def checked(*a, **k):
            phase[0] = 'verify'
            try:
                return fn(*a, **k)
            finally:
                phase[0] = 'run'
        return checked
    for name in ('verify_shared_path', 'verify_sam_path'):
        setattr(seg, name, in_verify(getattr(seg, name)))
    res = seg.segment(image, (45, 80))
    assert seg._verified and seg._sam_verified and len(res.box_scores) > 0
    assert seen == {'run': {torch.bfloat16}, 'verify': {torch.float32}}


def test_compile_backend_compiles_the_image_encoders(tiny_models, small_vocab, image):
    plain = _build(tiny_models, small_vocab).segment(image, (45, 80))
    seg = _build(tiny_models, small_vocab, compile_backend='eager')     # eager: traced, the same operations
    got = seg.segment(image, (45, 80))
    assert seg.gd.model.backbone._compiled_call_impl is not None and seg.sam.vision_encoder._compiled_call_impl
    np.testing.assert_array_equal(got.labels, plain.labels)
    np.testing.assert_array_equal(got.box_classes, plain.box_classes)
    np.testing.assert_allclose(got.box_scores, plain.box_scores, rtol=0, atol=ATOL)
    assert seg.describe() == _build(tiny_models, small_vocab).describe()  # a cache resumes with or without it


def test_unknown_precision_is_named(tiny_models, small_vocab):
    with pytest.raises(ValueError, match="precision must be one of fp32, bf16, fp16, got 'fp8'"):
        _build(tiny_models, small_vocab, precision='fp8')
