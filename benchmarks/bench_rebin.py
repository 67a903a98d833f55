#!/usr/bin/env python
"""Static re-binning against sequence length: the accumulated static map put into every frame's grid.

The label engine bins the sequence's static points into each frame's Occ3D grid (``fusion.TiledPoints``
+ ``fusion.bin_points_batch``, as ``SceneLabeler.label_scene`` calls them). Sorted into 3.2 m tiles, a frame
visits only the tiles its grid box overlaps, so its cost follows the points near it, not the points of the
sequence: once the drive is longer than the grid (80 m), the total grows linearly in frames. Workload: a
straight road of static points (``--density`` per metre of road, 80 m wide, 5 m high, a class per point),
frames every ``--step`` m along it, the grid of each frame's pose; for each frame count it times the tiling
and the binning of every frame (batches of the thread count, as the engine), and the untiled binning of
all points into a frame's grid (``fusion.bin_points``, what every frame cost before the tiles) on three
frames, scaled to all. Prints one row per frame count and writes results/bench_rebin.json
(``--results``, ``--no-results``; see shelfocc.results).

    python benchmarks/bench_rebin.py                       # 10 / 20 / 40 / 80 / 160 frames
    python benchmarks/bench_rebin.py --frames 40 320 --density 40000
"""
import argparse
import time

import numba
import numpy as np

from shelfocc.core import fusion
from shelfocc.core.geometry import invert_rigid
from shelfocc.core.grid import OCC3D_GRID
from shelfocc.results import Recorder, add_arguments

WIDTH = 18  #: histogram columns (17 classes and free)


def road(length: float, density: float, rng) -> tuple[np.ndarray, np.ndarray]:
    """``(N, 3) float32`` static points of a road ``length`` m long (x from -40 m) and their classes."""
    n = int(density * (length + 80.0))
    pts = np.stack([rng.uniform(-40.0, length + 40.0, n), rng.uniform(-40.0, 40.0, n),
                    rng.uniform(-1.0, 4.0, n)], axis=1).astype(np.float32)
    return pts, rng.integers(0, 17, n).astype(np.uint8)


def ego2global(x: float, yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0, x], [s, c, 0, 0.0], [0, 0, 1, 0], [0, 0, 0, 1]])


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('--frames', type=int, nargs='+', default=[10, 20, 40, 80, 160])
    p.add_argument('--step', type=float, default=3.5, help='metres between frames (7 m/s at 2 Hz)')
    p.add_argument('--density', type=float, default=20000.0,
                   help='static points per metre of road (the 40-frame 225x400 synthetic case keeps ~38,000)')
    p.add_argument('--seed', type=int, default=0)
    add_arguments(p, 'bench_rebin')
    args = p.parse_args()
    recorder = Recorder(args)
    rng = np.random.default_rng(args.seed)
    batch = max(1, numba.get_num_threads())
    grid = OCC3D_GRID
    # compile outside the timings
    warm, wl = road(10.0, 100.0, rng)
    fusion.bin_points_batch(fusion.TiledPoints(warm, wl), np.eye(4)[None], grid, WIDTH)
    fusion.bin_points(warm, wl, np.eye(4), grid, width=WIDTH)
    print(f'threads: {numba.get_num_threads()}  density: {args.density:.0f} points/m  step: {args.step} m')
    print(f'{"frames":>6} {"points (M)":>10} {"binned (M)":>10} {"tile (s)":>8} {"bin (s)":>8} {"per frame (ms)":>14} '
          f'{"untiled, scaled (s)":>19} {"bin(2F)/bin(F)":>14}')
    rows, prev = [], None
    for frames in args.frames:
        length = args.step * (frames - 1)
        pts, lab = road(length, args.density, rng)
        poses = [invert_rigid(ego2global(args.step * i, 0.02 * np.sin(i / 7.0))) for i in range(frames)]
        t0 = time.perf_counter()
        tiled = fusion.TiledPoints(pts, lab)
        t_tile = time.perf_counter() - t0
        binned, t_bin = 0, 0.0
        for b in range(0, frames, batch):
            t0 = time.perf_counter()
            hist = fusion.bin_points_batch(tiled, np.stack(poses[b:b + batch]), grid, WIDTH)
            t_bin += time.perf_counter() - t0
            binned += int(hist.sum())  # every point inside a frame's grid, once per frame (not timed)
            del hist
        picks = sorted({0, frames // 2, frames - 1})
        t0 = time.perf_counter()
        for i in picks:
            fusion.bin_points(pts, lab, poses[i], grid, width=WIDTH)
        t_untiled = (time.perf_counter() - t0) / len(picks) * frames
        growth = '' if prev is None else f'{t_bin / prev[1]:.2f} (x{frames / prev[0]:.0f} frames)'
        print(f'{frames:>6} {len(pts) / 1e6:>10.2f} {binned / 1e6:>10.1f} {t_tile:>8.2f} {t_bin:>8.2f} '
              f'{1e3 * t_bin / frames:>14.1f} {t_untiled:>19.2f} {growth:>14}', flush=True)
        rows.append(dict(frames=frames, points=len(pts), binned_points=binned, tile_s=t_tile, bin_s=t_bin,
                         per_frame_ms=1e3 * t_bin / frames, untiled_scaled_s=t_untiled))
        prev = (frames, t_bin)
    recorder.save(dict(threads=numba.get_num_threads(), step_m=args.step, density_per_m=args.density,
                       grid=list(grid.shape), width=WIDTH, rows=rows))


if __name__ == '__main__':
    main()
