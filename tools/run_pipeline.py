"""ShelfOcc end to end for a set of scenes: semantics -> depth -> label engine.

    python tools/run_pipeline.py --data-root data/nuscenes \\
        --info-file data/nuscenes/shelfocc_nuscenes_infos_val.pkl --work-dir work_dirs/shelfocc_val \\
        --grounding-dino IDEA-Research/grounding-dino-base --sam facebook/sam-vit-huge \\
        --depth-model mapanything --depth-checkpoint facebook/map-anything \\
        [--scenes scene-0916 ...] [--launcher ray --num-workers 8 [--ray-address auto]]

Each stage is cached and skipped when complete; one status record per scene in
<work-dir>/status/<scene>.json; labels in <work-dir>/labels/gts/<scene>/<token>/labels.npz, with
labels/shelfocc_infos.pkl and labels/meta.json written once at the end. Pass
--semantic-root/--depth-root to use existing caches (a complete cache is not recomputed).
"""
import argparse
import json
import logging
import os
import sys

from shelfocc.fileio import InputError


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('--data-root', required=True)
    p.add_argument('--info-file', required=True)
    p.add_argument('--work-dir', required=True, help='run folder (status/, cache/, labels/)')
    p.add_argument('--semantic-root', default=None, help='default <work-dir>/cache/semantics')
    p.add_argument('--depth-root', default=None, help='default <work-dir>/cache/depth')
    p.add_argument('--label-dir', default=None, help='default <work-dir>/labels')
    p.add_argument('--stages', nargs='+', default=['semantics', 'depth', 'labels'],
                   choices=['semantics', 'depth', 'labels'])
    p.add_argument('--scenes', nargs='+', default=None)
    p.add_argument('--grounding-dino', default='IDEA-Research/grounding-dino-base', metavar='NAME_OR_DIR')
    p.add_argument('--sam', default='facebook/sam-vit-huge', metavar='NAME_OR_DIR')
    p.add_argument('--vocabulary', default=None)
    p.add_argument('--no-sky-grounding', action='store_true')
    p.add_argument('--depth-model', default='mapanything', choices=['mapanything', 'depth-anything', 'depth-pro'])
    p.add_argument('--depth-checkpoint', default=None, metavar='NAME_OR_DIR')
    p.add_argument('--depth-window', type=int, default=None)
    p.add_argument('--map-scale', type=float, default=0.5)
    p.add_argument('--map-size', type=int, nargs=2, default=None, metavar=('H', 'W'))
    p.add_argument('--engine-config', default=None, help='label engine config file')
    p.add_argument('--cfg-options', nargs='+', default=[], metavar='KEY=VALUE', help='engine overrides')
    p.add_argument('--device', default='auto')
    p.add_argument('--overwrite', action='store_true')
    p.add_argument('--max-retries', type=int, default=1)
    p.add_argument('--estimate-quality', action='store_true',
                   help='record the GT-free label-quality estimate in the label set\'s meta.json')
    p.add_argument('--launcher', choices=['local', 'ray'], default='local')
    p.add_argument('--workers', type=int, default=1, help='local launcher: scenes in parallel processes')
    p.add_argument('--ray-address', default=None, help='existing cluster (auto) or none for a local Ray')
    p.add_argument('--num-workers', type=int, default=2, help='Ray actors')
    p.add_argument('--gpus-per-worker', type=float, default=None, help='default: 1 when the cluster has GPUs')
    p.add_argument('--quiet', action='store_true')
    p.add_argument('--debug', action='store_true',
                   help='show the Python traceback of an error (and of each failed scene)')
    return p.parse_args(argv)


def build_cfg(args):
    from shelfocc.foundation.grounded_sam import GroundedSAMConfig
    from shelfocc.labelgen.config import parse_cfg_options
    from shelfocc.runs import PipelineConfig
    return PipelineConfig(
        data_root=args.data_root, info_file=args.info_file, work_dir=args.work_dir,
        semantic_root=args.semantic_root, depth_root=args.depth_root, label_dir=args.label_dir,
        stages=tuple(args.stages),
        semantics=GroundedSAMConfig(grounding_dino=args.grounding_dino, sam=args.sam, vocabulary=args.vocabulary,
                                    sky_grounding=not args.no_sky_grounding, device=args.device),
        depth_model=args.depth_model, depth_checkpoint=args.depth_checkpoint, depth_window=args.depth_window,
        map_size=tuple(args.map_size) if args.map_size else None, map_scale=args.map_scale,
        engine_config=args.engine_config, engine_overrides=parse_cfg_options(args.cfg_options),
        device=args.device, overwrite=args.overwrite, max_retries=args.max_retries, progress=not args.quiet,
        estimate_quality=args.estimate_quality)


def main(argv=None):
    args = parse_args(argv)
    logging.basicConfig(level=logging.WARNING if args.quiet else logging.INFO,
                        format='%(asctime)s %(levelname)s %(name)s: %(message)s')
    from shelfocc.runs import run_pipeline
    if args.workers < 1 or args.num_workers < 1:
        print(f'error: --workers and --num-workers must be at least 1, got {args.workers} and '
              f'{args.num_workers}', file=sys.stderr)
        return 2
    if not os.path.isdir(args.data_root):
        print(f'error: --data-root {args.data_root}: no such folder', file=sys.stderr)
        return 2
    try:
        cfg = build_cfg(args)
        logging.getLogger('shelfocc').info('pipeline config:\n%s', json.dumps(cfg.to_dict(), indent=1, default=str))
        kw = dict(workers=args.workers) if args.launcher == 'local' else dict(
            address=args.ray_address, num_workers=args.num_workers, gpus_per_worker=args.gpus_per_worker)
        summary = run_pipeline(cfg, args.scenes, launcher=args.launcher, **kw)
    except (InputError, ImportError, ValueError, OSError) as e:   # OSError: a failed write, named
        if args.debug:
            raise
        print(f'error: {e}', file=sys.stderr)
        return 2
    print(f"scenes finished: {len(summary['finished'])}, failed: {len(summary['failed'])}")
    for scene, err in summary['failed'].items():
        print(f'  FAILED {scene}: {err}', file=sys.stderr)
        if args.debug:
            from shelfocc.runs import read_status
            print((read_status(args.work_dir, scene) or {}).get('traceback', ''), file=sys.stderr)
    return 1 if summary['failed'] else 0


if __name__ == '__main__':
    sys.exit(main())
