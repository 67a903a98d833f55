"""Foundation-model caches for the label engine: GroundedSAM semantics and metric depth.

    python tools/run_foundation_models.py semantics --data-root D --info-file F --out-root SR \\
        --grounding-dino IDEA-Research/grounding-dino-base --sam facebook/sam-vit-huge \\
        [--no-sky-grounding] [--reference-protocol] [--precision fp32|bf16|fp16] [--compile [BACKEND]] \\
        [--device cuda|cpu] [--map-scale 0.5 | --map-size H W]
    python tools/run_foundation_models.py depth --data-root D --info-file F --out-root DR \\
        --model mapanything|depth-anything|depth-pro --checkpoint NAME_OR_DIR
    python tools/run_foundation_models.py make-tiny --out-dir T    # random tiny models (smoke tests)

NAME_OR_DIR is a Hugging Face id or a folder written by ``save_pretrained`` (model + processor);
a folder loads fully offline. Finished images are skipped (resumable; a cache file that is not whole,
e.g. cut short by an interrupted copy, is done again); ``--overwrite`` redoes them. An image that
cannot be read (missing, cut short, wrong size) is named (``FAILED ...``) and left out, the others are
done, and the exit code is 1; bad infos, models or options exit 2.
"""
import argparse
import json
import logging
import sys

from shelfocc.fileio import InputError


def _common(p):
    p.add_argument('--data-root', required=True, help='root of the image paths in the infos')
    p.add_argument('--info-file', required=True, help='v2 info pickle')
    p.add_argument('--out-root', required=True, help='cache root')
    p.add_argument('--scenes', nargs='+', default=None, help='only these scenes')
    p.add_argument('--map-scale', type=float, default=0.5, help='cache map size / image size')
    p.add_argument('--map-size', type=int, nargs=2, default=None, metavar=('H', 'W'),
                   help='cache map size (overrides --map-scale); same for depth and semantics')
    p.add_argument('--device', default='auto', help='cuda, cpu or auto')
    p.add_argument('--overwrite', action='store_true', help='recompute existing files')
    p.add_argument('--quiet', action='store_true', help='no progress bars')
    p.add_argument('--debug', action='store_true', help='show the Python traceback of an error')


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest='cmd', required=True)
    s = sub.add_parser('semantics', help='GroundedSAM semantic cache (PNG per image)')
    _common(s)
    s.add_argument('--grounding-dino', default='IDEA-Research/grounding-dino-base', metavar='NAME_OR_DIR')
    s.add_argument('--sam', default='facebook/sam-vit-huge', metavar='NAME_OR_DIR')
    s.add_argument('--vocabulary', default=None, help='prompt vocabulary JSON (default: the paper\'s)')
    s.add_argument('--no-sky-grounding', action='store_true', help='ablation: all prompts at once, no sky')
    s.add_argument('--box-threshold', type=float, default=0.2)
    s.add_argument('--prompt-batch', type=int, default=8, help='prompts per Grounding DINO pass')
    s.add_argument('--reference-protocol', action='store_true',
                   help='the whole Grounding DINO per prompt batch, backbone included (the paper\'s protocol; '
                        'default: image features once per image, same boxes)')
    s.add_argument('--precision', default='fp32', choices=['fp32', 'bf16', 'fp16'],
                   help='autocast dtype of the model passes (a GPU option; the boxes then differ from float32 by '
                        'the rounding: benchmarks/bench_foundation.py --precision measures it)')
    s.add_argument('--compile', nargs='?', const='inductor', default=None, metavar='BACKEND',
                   help='torch.compile the two image encoders (backend: inductor)')
    d = sub.add_parser('depth', help='metric depth cache (npz per image)')
    _common(d)
    d.add_argument('--model', default='mapanything', choices=['mapanything', 'depth-anything', 'depth-pro'])
    d.add_argument('--checkpoint', default=None, metavar='NAME_OR_DIR', help='default: the model\'s own')
    d.add_argument('--window', type=int, default=None, help='MapAnything views per call')
    t = sub.add_parser('make-tiny', help='write tiny random-weight models (plumbing checks only)')
    t.add_argument('--out-dir', required=True)
    t.add_argument('--seed', type=int, default=0)
    return p.parse_args(argv)


def main(argv=None):
    args = parse_args(argv)
    logging.basicConfig(level=logging.WARNING if getattr(args, 'quiet', False) else logging.INFO,
                        format='%(asctime)s %(levelname)s %(name)s: %(message)s')
    if args.cmd == 'make-tiny':
        from shelfocc.foundation.tiny import make_tiny_models
        print(json.dumps(make_tiny_models(args.out_dir, args.seed), indent=1))
        return 0
    from shelfocc.foundation import (
        CacheConfig,
        build_depth_estimator,
        image_records,
        load_info_list,
        write_depth_cache,
        write_semantic_cache,
    )
    try:
        records = image_records(load_info_list(args.info_file), args.data_root, scenes=args.scenes,
                                where=args.info_file)
        cache = CacheConfig(data_root=args.data_root, out_root=args.out_root,
                            map_size=tuple(args.map_size) if args.map_size else None,
                            map_scale=args.map_scale, overwrite=args.overwrite, progress=not args.quiet)
        if args.cmd == 'semantics':
            from shelfocc.foundation.grounded_sam import GroundedSAM, GroundedSAMConfig
            seg = GroundedSAM(GroundedSAMConfig(
                grounding_dino=args.grounding_dino, sam=args.sam, vocabulary=args.vocabulary,
                sky_grounding=not args.no_sky_grounding, box_threshold=args.box_threshold,
                prompt_batch=args.prompt_batch, device=args.device,
                reference_protocol=args.reference_protocol, precision=args.precision,
                compile_backend=args.compile))
            counts = write_semantic_cache(records, seg, cache)
        else:
            kw = {'window': args.window} if args.window and args.model == 'mapanything' else {}
            est = build_depth_estimator(args.model, args.checkpoint, device=args.device, **kw)
            counts = write_depth_cache(records, est, cache)
    except (InputError, ImportError, OSError, ValueError) as e:  # OSError: model folder or hub id not found
        if args.debug:
            raise
        print(f'error: {e}', file=sys.stderr)
        return 2
    failed = counts.get('failed', {})
    print(f'{args.cmd}: {counts["done"]} images written, {counts["skipped"]} already done'
          f'{f", {len(failed)} failed" if failed else ""} -> {args.out_root}')
    for err in failed.values():
        print(f'  FAILED {err}', file=sys.stderr)
    return 1 if failed else 0


if __name__ == '__main__':
    sys.exit(main())
