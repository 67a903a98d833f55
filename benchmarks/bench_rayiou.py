"""Benchmark the CPU RayIoU (shelfocc.core.rayiou) on full Occ3D frames (200 x 200 x 16, 8 origins).

GT is the real Occ3D-nuScenes label of ``../shared/realdata`` when present, else a synthetic street
(ground, kerbs, buildings, cars, trees); the prediction is the GT shifted by one voxel along x
with 5 % of the occupied voxels relabelled. The 8 origins are LiDAR positions of a straight drive
(x from -35 to +35 m, 1.84 m high), as :func:`~shelfocc.core.rayiou.select_ray_origins` picks them.

    python benchmarks/bench_rayiou.py                   # 1 and 2 threads, 5 frames each
    python benchmarks/bench_rayiou.py --threads 1 --repeats 10

Prints, per thread count, seconds per frame (prediction + GT casts and the counting), the ray
rate (2 x 8 x 14,040 = 224,640 rays cast per frame) and the share spent in the ray kernel, and
writes them to results/bench_rayiou.json (``--results``, ``--no-results``; see shelfocc.results).
"""
from __future__ import annotations

import argparse
import os
import time

import numba
import numpy as np

from shelfocc.core.grid import OCC3D_GRID
from shelfocc.core.rayiou import (
    cast_labels,
    ray_counts_from_casts,
    ray_directions,
    rayiou_counts,
    rayiou_scores,
    select_ray_origins,
)
from shelfocc.results import Recorder, add_arguments

REAL = os.path.join(os.path.dirname(os.path.abspath(__file__)), '..', '..', 'shared', 'realdata',
                    'Occupancy-Vis', 'demo_data', '3D_occupancy_data.npz')


def synthetic_frame(seed=0):
    """``(200, 200, 16) uint8`` street scene."""
    rng = np.random.default_rng(seed)
    sem = np.full(OCC3D_GRID.shape, 17, np.uint8)
    sem[:, :, 2] = 14                      # terrain
    sem[:, 85:115, 2] = 11                 # road
    sem[:, 75:85, 2] = sem[:, 115:125, 2] = 13  # sidewalks
    for side in (slice(40, 60), slice(140, 160)):
        for x0 in range(0, 200, 25):       # buildings
            sem[x0:x0 + 20, side, 3:3 + rng.integers(5, 13)] = 15
    for _ in range(12):                    # cars
        x, y = rng.integers(5, 190), rng.integers(87, 108)
        sem[x:x + 11, y:y + 5, 3:7] = 4
    for _ in range(30):                    # trees
        x, y = rng.integers(0, 195), rng.choice([rng.integers(64, 74), rng.integers(126, 136)])
        sem[x:x + 4, y:y + 4, 5:12] = 16
    return sem


def origins():
    """Origins of keyframe 10 of a 21-keyframe straight drive (ego x = -35, -31.5, ..., 35 m)."""
    e2g = np.tile(np.eye(4), (21, 1, 1))
    e2g[:, 0, 3] = np.linspace(-35.0, 35.0, 21)
    l2e = np.eye(4)
    l2e[:3, 3] = [0.94, 0.0, 1.84]
    return select_ray_origins(e2g, l2e, 10)


def main():
    p = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    p.add_argument('--threads', type=int, nargs='+', default=[1, 2])
    p.add_argument('--repeats', type=int, default=5)
    add_arguments(p, 'bench_rayiou')
    args = p.parse_args()
    recorder = Recorder(args)

    if os.path.isfile(REAL):
        with np.load(REAL) as z:
            gt = z['semantics']
        src = 'real Occ3D label (Occupancy-Vis demo)'
    else:
        gt, src = synthetic_frame(), 'synthetic street'
    rng = np.random.default_rng(1)
    pred = np.full_like(gt, 17)
    pred[1:] = gt[:-1]
    noisy = (pred != 17) & (rng.random(pred.shape) < 0.05)
    pred[noisy] = rng.integers(0, 17, noisy.sum())
    org = origins()
    dirs = ray_directions()
    n_rays = 2 * len(org) * len(dirs)
    print(f'frame: {src}, {int((gt != 17).sum())} occupied GT voxels; {len(org)} origins, '
          f'{len(dirs)} directions -> {n_rays} rays cast per frame')
    rayiou_counts(pred, gt, org)  # JIT warm-up
    rows = []
    for t in args.threads:
        numba.set_num_threads(t)
        t_cast = t_total = 0.0
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            pl, pd = cast_labels(pred, org, dirs, OCC3D_GRID)
            gl, gd = cast_labels(gt, org, dirs, OCC3D_GRID)
            t1 = time.perf_counter()
            counts = ray_counts_from_casts(pl, pd, gl, gd)
            t2 = time.perf_counter()
            t_cast += t1 - t0
            t_total += t2 - t0
        sec = t_total / args.repeats
        print(f'threads {t}: {sec:.3f} s/frame, {n_rays / sec / 1e6:.2f} M rays/s end to end, '
              f'casting {100 * t_cast / t_total:.0f} % ({n_rays * args.repeats / t_cast / 1e6:.2f} M rays/s)')
        rows.append(dict(threads=t, s_per_frame=sec, rays_per_s=n_rays / sec, cast_share=t_cast / t_total,
                         cast_rays_per_s=n_rays * args.repeats / t_cast))
    s = rayiou_scores(counts)
    print('(scores of this pair: RayIoU@1/2/4 = ' + ' / '.join(f'{100 * v:.1f}' for v in s['rayiou'].values())
          + f', mRayIoU {100 * s["mrayiou"]:.1f})')
    recorder.save(dict(frame=src, occupied_gt_voxels=int((gt != 17).sum()), origins=len(org),
                       directions=len(dirs), rays_per_frame=n_rays, repeats=args.repeats, rows=rows,
                       numba_threads_available=numba.config.NUMBA_NUM_THREADS,
                       numba=numba.__version__))


if __name__ == '__main__':
    main()
