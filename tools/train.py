#!/usr/bin/env python
"""Train an occupancy model with mmengine (mmdetection3d 1.x style).

Example::

    python tools/train.py configs/shelfocc/lss-c2h_r18-tiny_1xb1-16e_shelfocc-synth_synth.py \
        --work-dir work_dirs/tiny [--resume] [--cfg-options train_cfg.max_epochs=2]
"""
import argparse

from mmengine.config import Config
from mmengine.runner import Runner

from shelfocc.mm.engine.cli import add_launcher_args, load_config, parse_with_launcher


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('config', help='train config file path')
    p.add_argument('--work-dir', help='the dir to save logs and models')
    p.add_argument('--resume', nargs='?', type=str, const='auto',
                   help='resume from a checkpoint; without a path, from the latest one in the work dir')
    p.add_argument('--amp', action='store_true', help='automatic mixed precision')
    p.add_argument('--auto-scale-lr', action='store_true', help='scale the lr by the batch size')
    p.add_argument('--trust-checkpoint', action='store_true',
                   help='unpickle --resume / load_from checkpoints fully (weights_only=False): they may run code; '
                        'only for files you trust. Default: a weights-only load (what mmengine checkpoints hold)')
    add_launcher_args(p, 'train_cfg.max_epochs=2')
    return parse_with_launcher(p, argv)


def build_cfg(args) -> Config:
    cfg = load_config(args)
    if args.amp:
        cfg.optim_wrapper.type = 'AmpOptimWrapper'
        cfg.optim_wrapper.loss_scale = 'dynamic'
    if args.auto_scale_lr:
        cfg.auto_scale_lr = dict(cfg.get('auto_scale_lr', {}), enable=True)
    if args.resume == 'auto':
        cfg.resume, cfg.load_from = True, None
    elif args.resume is not None:
        cfg.resume, cfg.load_from = True, args.resume
    return cfg


def main(argv=None):
    args = parse_args(argv)
    import shelfocc.mm  # noqa: F401  registers the modules even if the config omits custom_imports
    from shelfocc.mm.engine import allow_trusted_checkpoints, use_weights_only_checkpoints
    # torch >= 2.6 refuses mmengine's checkpoints with its default weights_only load; ours accepts the
    # few types they hold (shelfocc.mm.engine.checkpoint), or everything with --trust-checkpoint
    if args.trust_checkpoint:
        allow_trusted_checkpoints()
    else:
        use_weights_only_checkpoints()
    cfg = build_cfg(args)
    runner = Runner.from_cfg(cfg)
    runner.train()


if __name__ == '__main__':
    main()
