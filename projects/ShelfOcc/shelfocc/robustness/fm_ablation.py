"""Effect of each simulated foundation-model corruption on the labels the engine builds from it.

For each variant, FM caches are re-simulated from a synthetic root's perfect caches with only
that corruption on (:func:`shelfocc.synthetic.generator.resimulate_fm`), the label engine runs on them, and the
labels are scored against the root's GT (Occ3D protocol over the GT ``mask_camera``).

Run: ``python -m shelfocc.robustness.fm_ablation --root work_dirs/synthetic --work-dir work_dirs/fm_ablation``
"""
from __future__ import annotations

import argparse
import dataclasses
import logging
import os
import sys
from collections.abc import Iterable, Sequence
from typing import TYPE_CHECKING

from shelfocc.fileio.paths import LABELS_SUBDIR
from shelfocc.synthetic.config import FMConfig
from shelfocc.synthetic.generator import INFO_STEM, resimulate_fm

if TYPE_CHECKING:
    from shelfocc.labelgen.config import EngineConfig

logger = logging.getLogger(__name__)

#: Every corruption off: the simulated caches equal the perfect ones.
FM_OFF = FMConfig(scale_sigma=0.0, rel_noise=0.0, flying_px=0, outlier_frac=0.0, sky_depth_range=None,
                  sky_label_frac=0.0, bleed_px=0, confusion_frac=0.0, small_object_px=0, small_object_drop=0.0)
_D = FMConfig()
#: name -> the FMConfig fields switched on (at their default strength) on top of ``FM_OFF``. The
#: bogus sky depth alone cannot change labels of an engine that drops 255 pixels (as ours does):
#: it acts through the flying pixels at sky borders, so it is measured as ``flying+sky_depth``.
VARIANTS = {
    'off': {},
    'scale': dict(scale_sigma=_D.scale_sigma),
    'rel_noise': dict(rel_noise=_D.rel_noise),
    'flying': dict(flying_px=_D.flying_px),
    'outliers': dict(outlier_frac=_D.outlier_frac),
    'sky_labels': dict(sky_label_frac=_D.sky_label_frac),
    'bleed': dict(bleed_px=_D.bleed_px),
    'flying+sky_depth': dict(flying_px=_D.flying_px, sky_depth_range=_D.sky_depth_range),
    'confusion': dict(confusion_frac=_D.confusion_frac),
    'small_objects': dict(small_object_px=_D.small_object_px, small_object_drop=_D.small_object_drop),
    'all': dataclasses.asdict(_D),
}


def fm_ablation(data_root: str, work_dir: str, variants: Iterable[str] | None = None, seed: int = 0,
                engine_cfg: EngineConfig | None = None) -> dict:
    """Scores of the engine's labels per FM variant.

    Args:
        data_root: a root written by :func:`.generator.generate` (perfect caches and GT).
        work_dir: where the variants' caches and labels go (``<work_dir>/<variant>/...``).
        variants: names of :data:`VARIANTS` (default all).
        seed: FM seed.
        engine_cfg: label-engine config (default: the engine defaults).

    Returns:
        ``{variant: evaluation dict}`` (see :func:`shelfocc.scoring.evaluate_label_dirs`).
    """
    from shelfocc.labelgen.config import build_config
    from shelfocc.runs import run_labels
    from shelfocc.scoring import evaluate_label_dirs
    info = os.path.join(data_root, 'infos', f'{INFO_STEM}.pkl')
    names = list(VARIANTS) if variants is None else list(variants)
    bad = [n for n in names if n not in VARIANTS]
    if bad:
        raise KeyError(f'unknown FM variants {bad}; known: {list(VARIANTS)}')
    out = {}
    for name in names:
        fm = dataclasses.replace(FM_OFF, **VARIANTS[name])
        w = os.path.join(work_dir, name)
        resimulate_fm(data_root, fm, os.path.join(w, 'depth'), os.path.join(w, 'semantics'), seed=seed,
                      overwrite=True)
        cfg = engine_cfg if engine_cfg is not None else build_config(None, {})
        summary = run_labels(data_root, info, os.path.join(w, 'depth'), os.path.join(w, 'semantics'),
                             os.path.join(w, 'labels'), cfg, overwrite=True, progress=False)
        if summary['failed']:
            raise RuntimeError(f'variant {name}: label engine failed: {summary["failed"]}')
        out[name] = evaluate_label_dirs(os.path.join(w, 'labels', LABELS_SUBDIR),
                                        os.path.join(data_root, LABELS_SUBDIR), progress=False)
        logger.info('%s: mIoU15 %.2f', name, 100 * out[name]['occ3d']['miou_15'])
    return out


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('--root', required=True, help='synthetic data root (tools/make_synthetic.py)')
    p.add_argument('--work-dir', required=True, help='output folder for the variants')
    p.add_argument('--variants', nargs='+', default=None, help=f'subset of {list(VARIANTS)}')
    args = p.parse_args(argv)
    res = fm_ablation(args.root, args.work_dir, args.variants)
    base = res.get('off')
    print(f'{"variant":<18}{"mIoU15":>8}{"IoU":>8}{"d mIoU15":>10}{"d IoU":>8}')
    for name, r in res.items():
        o = r['occ3d']
        dm = 100 * (o['miou_15'] - base['occ3d']['miou_15']) if base else float('nan')
        di = 100 * (o['geo_iou'] - base['occ3d']['geo_iou']) if base else float('nan')
        print(f'{name:<18}{100 * o["miou_15"]:8.2f}{100 * o["geo_iou"]:8.2f}{dm:10.2f}{di:8.2f}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
