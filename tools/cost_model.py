#!/usr/bin/env python
"""Print the labelling cost model (images/s, GPU-hours, CPU core-hours, disk per stage) for a dataset
size and a GPU budget, computed from the committed benchmark results (results/bench_foundation.json,
results/bench_engine.json, results/bench_disk.json) by ``shelfocc.runs.cost_model``.

    python tools/cost_model.py [--scenes 850] [--keyframes 40] [--cameras 6] [--gpus 8]

The defaults are nuScenes trainval and 8 GPUs, the table that docs/label_generation.md shows
(rendered there by tools/update_readmes.py).
"""
from __future__ import annotations

import argparse
import json
import os
import sys

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SOURCES = ('bench_foundation', 'bench_engine', 'bench_disk')


def load_records(results_dir: str) -> dict:
    """The three results records; ``SystemExit`` naming the missing file and its command."""
    out = {}
    for name in SOURCES:
        path = os.path.join(results_dir, f'{name}.json')
        if not os.path.isfile(path):
            raise SystemExit(f'{path} is missing: run python benchmarks/{name}.py')
        with open(path) as f:
            out[name] = json.load(f)
    return out


def main(argv=None) -> int:
    from shelfocc.runs.cost_model import DatasetSize, cost_markdown
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('--scenes', type=int, default=850)
    p.add_argument('--keyframes', type=int, default=40, help='labelled keyframes per scene')
    p.add_argument('--cameras', type=int, default=6)
    p.add_argument('--gpus', type=int, default=8, help='Ray workers, one GPU each')
    p.add_argument('--name', default=None, help='dataset name shown (default: nuScenes trainval for the defaults)')
    p.add_argument('--results-dir', default=os.path.join(REPO, 'results'))
    args = p.parse_args(argv)
    default = (args.scenes, args.keyframes, args.cameras) == (850, 40, 6)
    ds = DatasetSize(name=args.name or ('nuScenes trainval' if default else 'dataset'), scenes=args.scenes,
                     keyframes_per_scene=args.keyframes, cameras=args.cameras)
    print(cost_markdown(load_records(args.results_dir), ds, gpus=args.gpus))
    return 0


if __name__ == '__main__':
    sys.exit(main())
