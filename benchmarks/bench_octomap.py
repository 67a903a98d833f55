"""Rays/s of OctoMap's insertPointCloud (pyoctomap) vs count_ray_traversals on the same scans.

Each scan is one camera image (default 225 x 400 = 90,000 rays) from one origin, a ground plane
below the horizon and random walls 2..60 m away above it, as in bench_raycast.py. OctoMap gets
each scan in a fresh tree (no max range, no discretisation, lazy evaluation off); ours counts the
same rays into a key-aligned grid covering the scan (0.4 m), and the two voxel sets are checked
equal (occupied == hits, free == passes without hits).

    python benchmarks/bench_octomap.py [--scans 3] [--threads 1 2]

Prints one row per implementation and writes them to results/bench_octomap.json (``--results``,
``--no-results``; see shelfocc.results).
"""
from __future__ import annotations

import argparse
import time

import numpy as np

from shelfocc.core.grid import covering_grid
from shelfocc.core.raycast import count_ray_traversals
from shelfocc.results import Recorder, add_arguments

RES = 0.4


def scan(rng, h=225, w=400):
    """``(origin (3,) float64, ends (h * w, 3) float32)`` of one synthetic camera image."""
    origin = rng.uniform([-50, -50, 1.4], [50, 50, 1.6]).astype(np.float32).astype(np.float64)
    f = 0.5 * w / np.tan(np.radians(35))
    u, v = np.meshgrid(np.arange(w) + 0.5, np.arange(h) + 0.5)
    x_cam = np.stack([(u - w / 2) / f, (v - h / 2) / f, np.ones_like(u)], -1)
    yaw = rng.uniform(0, 2 * np.pi)
    fwd, left = np.array([np.cos(yaw), np.sin(yaw), 0]), np.array([-np.sin(yaw), np.cos(yaw), 0])
    rays = x_cam @ np.stack([-left, [0, 0, -1.0], fwd], 1).T
    depth = np.where(rays[..., 2] < 0, (origin[2] - 0.05) / np.maximum(-rays[..., 2], 1e-9), np.inf)
    depth = np.clip(np.minimum(depth, rng.uniform(2.0, 60.0, size=w)[None, :]), 2.0, 60.0)
    return origin, (origin + rays * depth[..., None]).reshape(-1, 3).astype(np.float32)


def octomap_sets(tree, grid):
    """``(occupied, free)`` ``(X, Y, Z) bool`` of the tree's leaves (pruned leaves expanded)."""
    occ = np.zeros(grid.shape, bool)
    free = np.zeros(grid.shape, bool)
    for leaf in tree.begin_leafs():
        size = leaf.getSize()
        i0 = np.round((np.asarray(leaf.getCoordinate()) - size / 2 - grid.lower) / RES).astype(int)
        n = int(round(size / RES))
        target = occ if tree.isNodeOccupied(leaf) else free
        target[i0[0]:i0[0] + n, i0[1]:i0[1] + n, i0[2]:i0[2] + n] = True
    return occ, free


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--scans', type=int, default=3)
    parser.add_argument('--threads', type=int, nargs='+', default=[1, 2])
    add_arguments(parser, 'bench_octomap')
    args = parser.parse_args()
    recorder = Recorder(args)
    import pyoctomap  # optional dependency, only for this benchmark

    rng = np.random.default_rng(0)
    t_octo = np.zeros(2)  # wall, process CPU time
    t_ours = {t: np.zeros(2) for t in args.threads}
    n_rays = 0
    agree = True
    for _ in range(args.scans):
        origin, ends = scan(rng)
        n_rays += len(ends)
        pts = np.concatenate([ends, origin[None]])
        grid = covering_grid(pts.min(0) - 2, pts.max(0) + 2, RES)
        ids = np.zeros(len(ends), np.int32)
        count_ray_traversals(origin[None], ids[:1], ends[:1], grid)  # compile / load the cache
        for t in args.threads:
            t0, c0 = time.perf_counter(), time.process_time()
            passes, hits = count_ray_traversals(origin[None], ids, ends, grid, num_threads=t)
            t_ours[t] += [time.perf_counter() - t0, time.process_time() - c0]
        tree = pyoctomap.OcTree(RES)
        ends64 = ends.astype(np.float64)
        t0, c0 = time.perf_counter(), time.process_time()
        tree.insertPointCloud(ends64, origin, max_range=-1.0, lazy_eval=False, discretize=False)
        t_octo += [time.perf_counter() - t0, time.process_time() - c0]
        occ, free = octomap_sets(tree, grid)
        agree &= bool(np.array_equal(occ, hits > 0) and np.array_equal(free, (passes > 0) & (hits == 0)))
    print(f'{args.scans} scans x {n_rays // args.scans} rays, resolution {RES} m; voxel sets equal: {agree}')
    print('| implementation | threads | rays/s (wall) | rays/s per CPU-s | speed-up (wall) | speed-up (CPU) |')
    print('|---|---|---|---|---|---|')
    print(f'| OctoMap insertPointCloud (pyoctomap) | - | {n_rays / t_octo[0] / 1e6:.3f} M | '
          f'{n_rays / t_octo[1] / 1e6:.3f} M | 1 | 1 |')
    for t, (sec, cpu) in t_ours.items():
        print(f'| count_ray_traversals | {t} | {n_rays / sec / 1e6:.2f} M | {n_rays / cpu / 1e6:.2f} M | '
              f'{t_octo[0] / sec:.0f} x | {t_octo[1] / cpu:.0f} x |')
    rows = [dict(implementation='OctoMap insertPointCloud (pyoctomap)', threads=None, wall_s=t_octo[0],
                 cpu_s=t_octo[1])]
    rows += [dict(implementation='count_ray_traversals', threads=t, wall_s=sec, cpu_s=cpu)
             for t, (sec, cpu) in t_ours.items()]
    for r in rows:
        r.update(rays_per_s=n_rays / r['wall_s'], rays_per_cpu_s=n_rays / r['cpu_s'],
                 speedup_wall=t_octo[0] / r['wall_s'], speedup_cpu=t_octo[1] / r['cpu_s'])
    recorder.save(dict(scans=args.scans, rays_per_scan=n_rays // args.scans, resolution_m=RES,
                       voxel_sets_equal=agree, rows=rows,
                       pyoctomap=getattr(pyoctomap, '__version__', None)))


if __name__ == '__main__':
    main()
