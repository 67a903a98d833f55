"""Disk space of the depth cache and the labels, from files written by the package's own writers.

* depth cache: one ``<stem>.npz`` written by :func:`shelfocc.fileio.save_depth` (float32 ``depth``
  and ``conf``, uncompressed, so its size depends on the map size only) at ``--map-size``;
* labels: one ``labels.npz`` written by :func:`shelfocc.fileio.save_labels` (compressed) from the
  real Occ3D-nuScenes label of ``../shared/realdata`` when present, else from the synthetic street
  of bench_rayiou.py, with ``mask_lidar`` = ``mask_camera`` (the engine's default).

Per scene and for the whole of nuScenes trainval the sizes are multiplied by ``--cameras`` x
``--keyframes`` images and ``--keyframes`` label files per scene, ``--scenes`` scenes.

    python benchmarks/bench_disk.py [--map-size 450 800] [--keyframes 40] [--scenes 850]

Prints one row per item and writes them to results/bench_disk.json (``--results``,
``--no-results``; see shelfocc.results).
"""
from __future__ import annotations

import argparse
import os
import tempfile

import numpy as np

from shelfocc.fileio import save_depth, save_labels
from shelfocc.results import Recorder, add_arguments

HERE = os.path.dirname(os.path.abspath(__file__))
REAL = os.path.join(HERE, '..', '..', 'shared', 'realdata', 'Occupancy-Vis', 'demo_data', '3D_occupancy_data.npz')


def label_source():
    """``(semantics, mask_camera, description)`` of the label frame to write."""
    if os.path.isfile(REAL):
        with np.load(REAL) as z:
            return z['semantics'], z['mask_camera'], 'real Occ3D-nuScenes label (Occupancy-Vis demo)'
    import importlib.util
    spec = importlib.util.spec_from_file_location('bench_rayiou', os.path.join(HERE, 'bench_rayiou.py'))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    sem = mod.synthetic_frame()
    return sem, (sem != 17).astype(np.uint8), 'synthetic street of bench_rayiou.py'


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('--map-size', type=int, nargs=2, default=[450, 800], metavar=('H', 'W'))
    p.add_argument('--cameras', type=int, default=6)
    p.add_argument('--keyframes', type=int, default=40, help='keyframes per scene')
    p.add_argument('--scenes', type=int, default=850, help='scenes (nuScenes trainval: 850)')
    add_arguments(p, 'bench_disk')
    args = p.parse_args()
    recorder = Recorder(args)
    h, w = args.map_size
    images = args.cameras * args.keyframes
    rng = np.random.default_rng(0)
    with tempfile.TemporaryDirectory() as tmp:
        depth_file = os.path.join(tmp, 'depth.npz')
        save_depth(depth_file, rng.uniform(1, 80, (h, w)).astype(np.float32),
                   rng.uniform(0, 1, (h, w)).astype(np.float32))
        depth = os.path.getsize(depth_file)
        sem, cam, src = label_source()
        label_file = os.path.join(tmp, 'labels.npz')
        save_labels(label_file, sem, cam, cam)
        labels = os.path.getsize(label_file)
    rows = [dict(item=f'depth cache, {w}x{h} float32 depth + conf (npz, uncompressed)', per_image=True,
                 bytes_per_file=depth, bytes_per_scene=depth * images, bytes_total=depth * images * args.scenes),
            dict(item=f'labels (labels.npz, {args.keyframes} keyframes; {src})', per_image=False,
                 bytes_per_file=labels, bytes_per_scene=labels * args.keyframes,
                 bytes_total=labels * args.keyframes * args.scenes)]
    print(f'| item | per file | per scene | {args.scenes} scenes |\n|---|---|---|---|')
    for r in rows:
        print(f'| {r["item"]} | {r["bytes_per_file"] / 2**20:.3f} MiB | {r["bytes_per_scene"] / 2**30:.3f} GiB | '
              f'{r["bytes_total"] / 2**30:.1f} GiB |')
    recorder.save(dict(map_hw=[h, w], cameras=args.cameras, keyframes_per_scene=args.keyframes,
                       images_per_scene=images, scenes=args.scenes, label_source=src, rows=rows))


if __name__ == '__main__':
    main()
