#!/usr/bin/env python
"""Test an occupancy model with mmengine; optionally save predictions in the Occ3D layout.

Example::

    python tools/test.py configs/shelfocc/lss-c2h_r18-tiny_1xb1-16e_shelfocc-synth_synth.py \
        work_dirs/tiny/epoch_16.pth --out-dir work_dirs/tiny/pred
    python tools/eval_labels.py --pred-root work_dirs/tiny/pred --gt-root work_dirs/demo/synthetic/gts
"""
import argparse
import os.path as osp
import sys

from mmengine.config import Config
from mmengine.runner import Runner

from shelfocc.mm.engine.cli import add_launcher_args, load_config, parse_with_launcher


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('config', help='test config file path')
    p.add_argument('checkpoint', help='checkpoint file')
    p.add_argument('--work-dir', help='the dir to save logs and metrics')
    p.add_argument('--out-dir', help='save predictions as <out-dir>/<scene>/<token>/labels.npz')
    p.add_argument('--json', help='also write the metrics to this JSON file')
    p.add_argument('--trust-checkpoint', action='store_true',
                   help='unpickle the checkpoint fully (weights_only=False): it may run code; only for files '
                        'you trust. Default: a weights-only load (tensors and the plain types of mmengine '
                        'checkpoints)')
    p.add_argument('--debug', action='store_true', help='show the Python traceback of an error')
    add_launcher_args(p, 'test_dataloader.dataset.data_prefix.occ=gts')
    return parse_with_launcher(p, argv)


def build_cfg(args) -> Config:
    cfg = load_config(args)
    cfg.load_from = args.checkpoint
    if args.out_dir:
        hooks = list(cfg.get('custom_hooks', []))
        hooks.append(dict(type='ShelfOccSavePredictionsHook', out_dir=osp.abspath(args.out_dir)))
        cfg.custom_hooks = hooks
    return cfg


def main(argv=None):
    """Test; prints every score under its convention's name (``format_metric_summary``: mIoU over 17
    classes, over 15 with GT others/other_flat removed, 17-class x 17/15; geometric IoU; RayIoU 17/15)
    and returns the metrics dict, or 2 after a one-line error naming the bad file."""
    args = parse_args(argv)
    import shelfocc.mm  # noqa: F401
    from shelfocc.fileio import InputError, write_json
    from shelfocc.mm.engine import allow_trusted_checkpoints, use_weights_only_checkpoints
    from shelfocc.mm.evaluation import format_metric_summary
    if args.trust_checkpoint:
        allow_trusted_checkpoints()
    else:
        use_weights_only_checkpoints()
    try:
        if not osp.isfile(args.checkpoint):     # before the runner is built: a typo costs no start-up
            from shelfocc.mm.engine.checkpoint import load_from_local_weights_only
            load_from_local_weights_only(args.checkpoint)        # raises the InputError naming it
        runner = Runner.from_cfg(build_cfg(args))
        metrics = runner.test()
        summary = format_metric_summary(metrics)
        if summary:
            print(summary)
        if args.json:
            write_json(args.json, {k: float(v) for k, v in metrics.items()})
    except (InputError, OSError) as e:
        if args.debug:
            raise
        print(f'error: {e}', file=sys.stderr)
        return 2
    return metrics


if __name__ == '__main__':
    rc = main()
    sys.exit(rc if isinstance(rc, int) else 0)
