"""What tools/train.py and tools/test.py share: the mm-style launcher options and the config
loading they imply (mmdetection3d 1.x conventions)."""
from __future__ import annotations

import argparse
import os
import os.path as osp
from collections.abc import Sequence

from mmengine.config import Config, DictAction


def add_launcher_args(p: argparse.ArgumentParser, cfg_example: str) -> None:
    """``--cfg-options``, ``--launcher`` and ``--local_rank``, as mmdet3d's tools have them."""
    p.add_argument('--cfg-options', nargs='+', action=DictAction,
                   help=f'override config keys, e.g. {cfg_example}')
    p.add_argument('--launcher', choices=['none', 'pytorch', 'slurm', 'mpi'], default='none')
    p.add_argument('--local_rank', '--local-rank', type=int, default=0)


def parse_with_launcher(p: argparse.ArgumentParser, argv: Sequence[str] | None = None) -> argparse.Namespace:
    """Parse, and export ``LOCAL_RANK`` for distributed launchers that pass ``--local_rank``."""
    args = p.parse_args(argv)
    os.environ.setdefault('LOCAL_RANK', str(args.local_rank))
    return args


def load_config(args: argparse.Namespace) -> Config:
    """The config of ``args.config`` with launcher, ``--cfg-options`` and work dir applied
    (default work dir: ``./work_dirs/<config name>``)."""
    cfg = Config.fromfile(args.config)
    cfg.launcher = args.launcher
    if args.cfg_options is not None:
        cfg.merge_from_dict(args.cfg_options)
    if args.work_dir is not None:
        cfg.work_dir = args.work_dir
    elif cfg.get('work_dir') is None:
        cfg.work_dir = osp.join('./work_dirs', osp.splitext(osp.basename(args.config))[0])
    return cfg
