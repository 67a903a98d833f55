"""GroundedSAM images/s: image features once per image vs the paper's per-prompt protocol.

The real architectures are built from their configs with random weights (no downloads):
Grounding DINO with a Swin-T (``--gd swin-t``, the ``grounding-dino-tiny`` layout) or Swin-B
(``swin-b``, ``grounding-dino-base``) backbone and BERT-base text encoder; SAM ViT-B (``--sam vit-b``)
or ViT-H (``vit-h``). They are saved with ``save_pretrained`` into a temporary folder and loaded by
:class:`~shelfocc.foundation.grounded_sam.GroundedSAM` like a checkpoint. Inputs are what the pipeline
feeds them: a 1600x900 RGB image (nuScenes camera size; seeded noise), which Grounding DINO's
processor resizes to 750x1333 (shortest edge 800, longest 1333) and SAM's to 1024; semantic maps at
the cache resolution (``--map-size``, default 450x800 = map_scale 0.5); prompts from the default
(paper) vocabulary, each as ``"QUERY . sky ."``, ``--prompt-batch`` per Grounding DINO pass.

Both paths run on the same images, interleaved (reference, then shared, per image), after
``--warmup`` untimed images. Agreement is checked on every timed image: kept boxes and classes
equal, largest score and box differences, semantic-map pixels that differ. The tokenizer is a BERT
WordPiece vocabulary of BERT-base's size with the real special-token ids ([CLS] 101, [SEP] 102,
``.`` 1012) and one token per vocabulary word (real BERT splits a few words, e.g. "roadmarking",
into 2-3 pieces: a text a token or two longer than here).

Random weights give meaningless boxes, but the cost of a forward pass does not depend on the
weights: the number of kept boxes (hence SAM decoder passes) is the only data-dependent part, and
it is the same for both paths.

Precision and compilation (``--precision bf16 fp16``, ``--compile [BACKEND]``): the shared path also runs on
each timed image under each of these settings (``GroundedSAMConfig.precision`` / ``compile_backend``; the
compiled model is a second copy, compiled in place, its compilation in the untimed ``--warmup`` images), and
each is reported with its images/s, its speed-up over the float32 shared path and its agreement with it
(kept boxes and classes, semantic-map pixels differing). A GPU option: on a CPU without native bfloat16 the
low precisions are slower, and with random weights the agreement figure says how far rounding moves boxes
near the thresholds, not how trained models behave.

MapAnything windows: measured only when the ``mapanything`` package imports and a local model
folder is given (``--mapanything DIR``); otherwise recorded as skipped with the reason.

    python benchmarks/bench_foundation.py [--images 2] [--prompts N] [--gd swin-t|swin-b] \\
        [--sam vit-b|vit-h] [--device auto|cpu|cuda] [--warmup 1] [--precision bf16 fp16] [--compile [BACKEND]]

Prints images/s of both paths and their ratio; writes results/bench_foundation.json (``--results``,
``--no-results``; see shelfocc.results).
"""
from __future__ import annotations

import argparse
import os
import re
import tempfile
import time

import numpy as np

from shelfocc.results import Recorder, add_arguments

GD_BACKBONES = {
    # grounding-dino-tiny / -base: Swin-T 224 window 7, Swin-B 384 window 12, out_indices 2-4
    'swin-t': dict(embed_dim=96, depths=[2, 2, 6, 2], num_heads=[3, 6, 12, 24], window_size=7, image_size=224),
    'swin-b': dict(embed_dim=128, depths=[2, 2, 18, 2], num_heads=[4, 8, 16, 32], window_size=12, image_size=384),
}
SAM_ENCODERS = {
    'vit-b': dict(hidden_size=768, num_hidden_layers=12, num_attention_heads=12, global_attn_indexes=[2, 5, 8, 11]),
    'vit-l': dict(hidden_size=1024, num_hidden_layers=24, num_attention_heads=16,
                  global_attn_indexes=[5, 11, 17, 23]),
    'vit-h': dict(hidden_size=1280, num_hidden_layers=32, num_attention_heads=16,
                  global_attn_indexes=[7, 15, 23, 31]),
}


def bert_vocab(words) -> list:
    """30522 WordPiece entries (BERT-base's size) with BERT's special ids and ``words`` after them."""
    vocab = [f'[unused{i}]' for i in range(30522)]
    for i, tok in ((0, '[PAD]'), (100, '[UNK]'), (101, '[CLS]'), (102, '[SEP]'), (103, '[MASK]'), (1012, '.'),
                   (1011, '-')):
        vocab[i] = tok
    for i, w in enumerate(sorted(set(words) - set(vocab))):
        vocab[2000 + i] = w
    return vocab


def build_models(out_dir: str, gd: str, sam: str, seed: int = 0) -> dict:
    """Random-weight Grounding DINO and SAM folders (model + processor) under ``out_dir``."""
    import torch
    import transformers as tf

    from shelfocc.foundation.vocabulary import load_vocabulary
    torch.manual_seed(seed)
    v = load_vocabulary()
    words = [w for p in v.prompts + v.background for w in re.split(r'[\s\-]+', p) if w]
    vocab_file = os.path.join(out_dir, 'vocab.txt')
    with open(vocab_file, 'w') as f:
        f.write('\n'.join(bert_vocab(words)) + '\n')
    tok = tf.BertTokenizer(vocab_file, do_lower_case=True)
    swin = tf.SwinConfig(out_indices=[2, 3, 4], **GD_BACKBONES[gd])
    cfg = tf.GroundingDinoConfig(backbone_config=swin, use_timm_backbone=False)
    model = tf.GroundingDinoForObjectDetection(cfg).eval()
    proc = tf.GroundingDinoProcessor(image_processor=tf.GroundingDinoImageProcessor(), tokenizer=tok)
    gd_dir = os.path.join(out_dir, 'grounding_dino')
    proc.save_pretrained(gd_dir)
    model.save_pretrained(gd_dir)
    del model
    sam_cfg = tf.SamConfig(vision_config=tf.SamVisionConfig(**SAM_ENCODERS[sam]))
    model = tf.SamModel(sam_cfg).eval()
    sam_dir = os.path.join(out_dir, 'sam')
    tf.SamProcessor(image_processor=tf.SamImageProcessor()).save_pretrained(sam_dir)
    model.save_pretrained(sam_dir)
    return dict(grounding_dino=gd_dir, sam=sam_dir)


class Timer:
    """Wall-clock seconds of the blocks of one kind, with CUDA synchronised around each block."""

    def __init__(self, torch, device: str):
        self.torch, self.cuda = torch, str(device).startswith('cuda')
        self.total = {}
        self.paused = False  # the extra precision / compiled runs are timed whole, not by parts

    def wrap(self, obj, name: str, key: str):
        fn = getattr(obj, name)

        def timed(*a, **k):
            self.sync()
            t = time.perf_counter()
            try:
                return fn(*a, **k)
            finally:
                self.sync()
                if not self.paused:
                    self.total[key] = self.total.get(key, 0.0) + time.perf_counter() - t
        setattr(obj, name, timed)

    def sync(self):
        if self.cuda:
            self.torch.cuda.synchronize()


def agreement(ref, got) -> dict:
    same = (len(ref.box_classes) == len(got.box_classes) and np.array_equal(ref.box_classes, got.box_classes))
    return dict(kept_ref=int(len(ref.box_scores)), kept_shared=int(len(got.box_scores)), same_kept_boxes=bool(same),
                max_score_diff=float(np.abs(ref.box_scores - got.box_scores).max()) if same and len(ref.box_scores)
                else 0.0 if same else None,
                max_box_diff_px=float(np.abs(ref.boxes - got.boxes).max()) if same and len(ref.boxes)
                else 0.0 if same else None,
                label_pixels_differing=int((ref.labels != got.labels).sum()))


def bench_mapanything(args) -> dict:
    try:
        import mapanything  # noqa: F401
    except ImportError as e:
        return dict(skipped=f'mapanything is not installed ({e}); it is not on PyPI and this machine has no '
                            'network to install it from its repository')
    if not args.mapanything:
        return dict(skipped='no local MapAnything model folder (--mapanything DIR); MapAnything builds no '
                            'random-weight model without its config files')
    from shelfocc.foundation.mapanything import MapAnythingConfig, MapAnythingDepth
    rows = []
    rng = np.random.default_rng(1)
    k = np.array([[1266.4, 0, 816.3], [0, 1266.4, 491.5], [0, 0, 1]])
    for window in args.windows:
        est = MapAnythingDepth(MapAnythingConfig(checkpoint=args.mapanything, window=window, device=args.device))
        imgs = [rng.integers(0, 256, (900, 1600, 3), dtype=np.uint8) for _ in range(window)]
        poses = np.stack([np.eye(4)] * window)
        poses[:, 0, 3] = np.arange(window) * 0.5
        est.predict(imgs, np.stack([k] * window), poses, tuple(args.map_size))
        t = time.perf_counter()
        est.predict(imgs, np.stack([k] * window), poses, tuple(args.map_size))
        dt = time.perf_counter() - t
        rows.append(dict(window=window, seconds=dt, images_per_s=window / dt))
        print(f'MapAnything window {window}: {window / dt:.3f} images/s')
    return dict(rows=rows)


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('--images', type=int, default=2, help='timed images per path')
    p.add_argument('--warmup', type=int, default=1, help='untimed images first (both paths)')
    p.add_argument('--prompts', type=int, default=0, help='first N prompts of the default vocabulary (0: all)')
    p.add_argument('--prompt-batch', type=int, default=8, help='prompts per Grounding DINO pass (pipeline default)')
    p.add_argument('--gd', choices=sorted(GD_BACKBONES), default='swin-t')
    p.add_argument('--sam', choices=sorted(SAM_ENCODERS), default='vit-b')
    p.add_argument('--map-size', type=int, nargs=2, default=[450, 800], metavar=('H', 'W'))
    p.add_argument('--device', default='auto')
    p.add_argument('--threads', type=int, default=0, help='torch CPU threads (0: torch default)')
    p.add_argument('--mapanything', default=None, metavar='DIR', help='local MapAnything model folder')
    p.add_argument('--windows', type=int, nargs='+', default=[6, 12, 36], help='MapAnything window sizes')
    p.add_argument('--precision', nargs='+', default=[], choices=['fp32', 'bf16', 'fp16'],
                   help='also run the shared path under these autocast precisions (fp32: only with --compile)')
    p.add_argument('--compile', nargs='?', const='inductor', default=None, metavar='BACKEND',
                   help='also run the shared path with the image encoders compiled (torch.compile backend)')
    add_arguments(p, 'bench_foundation')
    args = p.parse_args()
    recorder = Recorder(args)
    import torch

    from shelfocc.foundation.grounded_sam import GroundedSAM, GroundedSAMConfig
    from shelfocc.foundation.hf import resolve_device
    from shelfocc.foundation.vocabulary import Vocabulary, load_vocabulary
    if args.threads:
        torch.set_num_threads(args.threads)
    device = resolve_device(args.device)
    full = load_vocabulary()
    n_prompts = args.prompts or len(full.prompts)
    vocab = Vocabulary(prompts=tuple(full.prompts[:n_prompts]), class_ids=full.class_ids[:n_prompts],
                       background=full.background, source=f'{full.source} (first {n_prompts} prompts)')
    rng = np.random.default_rng(0)
    images = [rng.integers(0, 256, (900, 1600, 3), dtype=np.uint8) for _ in range(args.warmup + args.images)]
    hw = tuple(args.map_size)
    with tempfile.TemporaryDirectory() as tmp:
        t = time.perf_counter()
        folders = build_models(tmp, args.gd, args.sam)
        seg = GroundedSAM(GroundedSAMConfig(grounding_dino=folders['grounding_dino'], sam=folders['sam'],
                                            prompt_batch=args.prompt_batch, device=device, verify_shared=False),
                          vocabulary=vocab)
        # (precision, compile backend) of the extra shared-path runs; a compiled copy of the models for those
        variants = [(q, None) for q in dict.fromkeys(args.precision) if q != 'fp32']
        variants += [(q, args.compile) for q in dict.fromkeys(args.precision or ['fp32'])] if args.compile else []
        compiled = GroundedSAM(GroundedSAMConfig(grounding_dino=folders['grounding_dino'], sam=folders['sam'],
                                                 prompt_batch=args.prompt_batch, device=device, verify_shared=False,
                                                 compile_backend=args.compile),
                               vocabulary=vocab) if args.compile else None
        print(f'built {args.gd} Grounding DINO + SAM {args.sam} with random weights in '
              f'{time.perf_counter() - t:.0f} s; device {device}; {len(vocab.prompts)} prompts, '
              f'batches of {args.prompt_batch}', flush=True)
    timer = Timer(torch, device)
    timer.wrap(seg, 'masks', 'sam')          # reference: whole decoder + processor post-processing
    timer.wrap(seg, 'composite', 'sam')      # shared: batched decoding, compositing at the map size
    timer.wrap(seg.sam, 'get_image_embeddings', 'sam_embedding')
    timer.wrap(seg, 'detect', 'gd')
    from shelfocc.foundation import grounded_sam as gs_mod
    orig_features = gs_mod.gd_image_features

    def timed_features(*a, **k):
        timer.sync()
        t0 = time.perf_counter()
        out = orig_features(*a, **k)
        timer.sync()
        if not timer.paused:
            timer.total['gd_image_features'] = timer.total.get('gd_image_features', 0.0) + time.perf_counter() - t0
        return out
    gs_mod.gd_image_features = timed_features

    def run(img, reference: bool, variant=('fp32', None)):
        model = seg if variant[1] is None else compiled
        model.cfg.reference_protocol, model.cfg.precision = reference, variant[0]
        timer.paused = variant != ('fp32', None)
        timer.sync()
        t0 = time.perf_counter()
        try:
            res = model.segment(img, hw)
        finally:
            timer.sync()
            timer.paused = False
        return res, time.perf_counter() - t0

    for img in images[:args.warmup]:
        run(img, True)
        run(img, False)
        for v in variants:
            run(img, False, v)
    timer.total.clear()
    times = dict(reference=[], shared=[])
    rows = []
    gd_times = dict(reference=[], shared=[])
    for i, img in enumerate(images[args.warmup:]):
        sam_before, gd_before = timer.total.get('sam', 0.0), timer.total.get('gd', 0.0)
        ref, t_ref = run(img, True)
        sam_ref, gd_mid = timer.total.get('sam', 0.0) - sam_before, timer.total.get('gd', 0.0)
        sam_mid = timer.total.get('sam', 0.0)
        got, t_sh = run(img, False)
        times['reference'].append(t_ref)
        times['shared'].append(t_sh)
        gd_times['reference'].append(gd_mid - gd_before)
        gd_times['shared'].append(timer.total['gd'] - gd_mid)
        rows.append(dict(image=i, reference_s=t_ref, shared_s=t_sh, sam_s_reference=sam_ref,
                         sam_s_shared=timer.total.get('sam', 0.0) - sam_mid,
                         gd_s_reference=gd_times['reference'][-1], gd_s_shared=gd_times['shared'][-1],
                         **agreement(ref, got)))
        print(f'image {i}: reference {t_ref:.2f} s, shared {t_sh:.2f} s ({t_ref / t_sh:.2f}x); '
              f'kept boxes {rows[-1]["kept_ref"]} / {rows[-1]["kept_shared"]}, same {rows[-1]["same_kept_boxes"]}, '
              f'max score diff {rows[-1]["max_score_diff"]}, label pixels differing '
              f'{rows[-1]["label_pixels_differing"]}', flush=True)
        for v in variants:  # the shared path under another precision / compiled, against float32 shared
            res, t_v = run(img, False, v)
            a = agreement(got, res)
            rows[-1].setdefault('variants', []).append(dict(
                precision=v[0], compile_backend=v[1], shared_s=t_v, kept=a['kept_shared'],
                same_kept_boxes=a['same_kept_boxes'], max_score_diff=a['max_score_diff'],
                label_pixels_differing=a['label_pixels_differing']))
            print(f'image {i}: shared, {v[0]}{f" compiled ({v[1]})" if v[1] else ""}: {t_v:.2f} s '
                  f'({t_sh / t_v:.2f}x float32 shared); kept boxes {a["kept_shared"]} (float32 {a["kept_ref"]}), '
                  f'same {a["same_kept_boxes"]}, label pixels differing {a["label_pixels_differing"]}', flush=True)
    ips = {k: len(v) / sum(v) for k, v in times.items()}
    n = args.images
    feat_s = timer.total.get('gd_image_features', 0.0) / n
    sam_ref = sum(r['sam_s_reference'] for r in rows) / n
    sam_sh = sum(r['sam_s_shared'] for r in rows) / n
    sam_emb = timer.total.get('sam_embedding', 0.0) / (2 * n)   # the same embedding in both paths
    kept = sum(r['kept_ref'] for r in rows) / n
    # Grounding DINO per image (GroundedSAM.detect, timed on its own): reference = P * r,
    # shared = f + P * e; SAM (the same boxes in both paths, decoded either way) is timed apart
    p_count = len(vocab.prompts)
    gd_ref, gd_sh = sum(gd_times['reference']) / n, sum(gd_times['shared']) / n
    per_prompt_text = (gd_sh - feat_s) / p_count
    summary = dict(images_per_s_reference=ips['reference'], images_per_s_shared=ips['shared'],
                   speedup=ips['shared'] / ips['reference'], image_features_s=feat_s,
                   sam_s_reference=sam_ref, sam_s_shared=sam_sh, sam_speedup=sam_ref / sam_sh,
                   sam_embedding_s=sam_emb, kept_boxes=kept,
                   sam_box_s_reference=(sam_ref - sam_emb) / max(kept, 1),
                   sam_box_s_shared=(sam_sh - sam_emb) / max(kept, 1),
                   gd_s_reference=gd_ref, gd_s_shared=gd_sh, gd_speedup=gd_ref / gd_sh,
                   text_part_s_per_prompt=per_prompt_text,
                   all_same_kept_boxes=all(r['same_kept_boxes'] for r in rows),
                   max_score_diff=max((r['max_score_diff'] or 0.0) for r in rows),
                   label_pixels_differing=sum(r['label_pixels_differing'] for r in rows))
    if variants:
        summary['variants'] = []
        for j, (q, backend) in enumerate(variants):
            vr = [r['variants'][j] for r in rows]
            t_v = sum(r['shared_s'] for r in vr)
            summary['variants'].append(dict(
                precision=q, compile_backend=backend, images_per_s=len(vr) / t_v,
                speedup_over_fp32_shared=sum(times['shared']) / t_v,
                all_same_kept_boxes=all(r['same_kept_boxes'] for r in vr),
                label_pixel_share_differing=sum(r['label_pixels_differing'] for r in vr) / (len(vr) * hw[0] * hw[1])))
    if args.prompts:
        # what the whole vocabulary would take, from the parts measured here (a projection, not a run)
        pf = len(full.prompts)
        ref_gd, sh_gd = pf * gd_ref / p_count, feat_s + pf * per_prompt_text
        # SAM as measured: the kept boxes of the first prompts stand for the whole vocabulary's
        summary['projected_full_vocabulary'] = dict(prompts=pf, reference_s=sam_ref + ref_gd, shared_s=sam_sh + sh_gd,
                                                    speedup=(sam_ref + ref_gd) / (sam_sh + sh_gd),
                                                    gd_speedup=ref_gd / sh_gd)
    print(f'\n| path | images/s | s/image |\n|---|---|---|\n'
          f'| per-prompt protocol (reference) | {ips["reference"]:.4f} | {1 / ips["reference"]:.2f} |\n'
          f'| image features once per image | {ips["shared"]:.4f} | {1 / ips["shared"]:.2f} |\n'
          f'ratio {summary["speedup"]:.2f}x ({args.gd} + SAM {args.sam}, {p_count} prompts, device {device}); '
          f'Grounding DINO alone {gd_ref:.2f} -> {gd_sh:.2f} s per image ({gd_ref / gd_sh:.2f}x); '
          f'parts per image: image features {feat_s:.2f} s, text part {per_prompt_text:.2f} s per prompt, '
          f'SAM {sam_ref:.2f} -> {sam_sh:.2f} s ({sam_ref / sam_sh:.2f}x; embedding {sam_emb:.2f} s, '
          f'{kept:.0f} kept boxes); same kept boxes on every image: {summary["all_same_kept_boxes"]}, '
          f'max score diff {summary["max_score_diff"]:.2g}, label pixels differing '
          f'{summary["label_pixels_differing"]}')
    if 'projected_full_vocabulary' in summary:
        pr = summary['projected_full_vocabulary']
        print(f'projected for all {pr["prompts"]} prompts (from the measured parts): reference '
              f'{pr["reference_s"]:.1f} s, shared {pr["shared_s"]:.1f} s per image, {pr["speedup"]:.2f}x '
              f'(Grounding DINO alone {pr["gd_speedup"]:.2f}x)')
    for v in summary.get('variants', []):
        compiled_by = f' compiled ({v["compile_backend"]})' if v['compile_backend'] else ''
        print(f'shared path, {v["precision"]}{compiled_by}: {v["images_per_s"]:.4f} images/s '
              f'({v["speedup_over_fp32_shared"]:.2f}x float32 shared); same kept boxes on every image: '
              f'{v["all_same_kept_boxes"]}; label pixels differing {100 * v["label_pixel_share_differing"]:.2f} %')
    mapanything = bench_mapanything(args)
    if 'skipped' in mapanything:
        print(f'MapAnything windows: skipped: {mapanything["skipped"]}')
    recorder.save(dict(device=device, device_name=torch.cuda.get_device_name() if device.startswith('cuda') else
                       'cpu', torch_threads=torch.get_num_threads(), grounding_dino=args.gd, sam=args.sam,
                       prompts=p_count, prompt_batch=args.prompt_batch, image_hw=[900, 1600], map_hw=list(hw),
                       gd_input_hw=list(seg.gd_processor.image_processor(images=images[0], return_tensors='pt')
                                        ['pixel_values'].shape[-2:]),
                       warmup=args.warmup, images=n, summary=summary, rows=rows, mapanything=mapanything))


if __name__ == '__main__':
    main()
