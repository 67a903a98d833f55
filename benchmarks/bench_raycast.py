"""Benchmark the ray kernels of shelfocc.core.raycast on a synthetic driving-scene workload.

Workload: a vehicle drives along a straight global-frame road; per frame 6 nuScenes-like cameras
(400 x 225 depth maps, 70 degree field of view, 1.5 m high) see a ground plane (z = 0) below the
horizon and walls/objects at random depths above it; depths are clipped to 2..60 m. Rays go into
a global-frame grid covering the whole drive (0.4 m voxels, 16 layers).

    python benchmarks/bench_raycast.py                 # 10 frames (5.4 M rays), 1 and 2 threads
    python benchmarks/bench_raycast.py --frames 40 --grid-xy 1500 --threads 1 2 4
    python benchmarks/bench_raycast.py --walk-only         # also the walk loop alone, numba and C (gcc)
    python benchmarks/bench_raycast.py --frames 0 --labels '/tmp/demo40/labels/full/gts/*/*/labels.npz' \
        --infos /tmp/demo40/synthetic/infos/shelfocc_synthetic_infos.pkl   # camera_visibility on real labels

Each ray-counting configuration runs ``--repeat`` rounds in which the thread counts take turns; its rows give the
best call, and the rows of more than one thread the median over the rounds of each round's speed-up (its wall time
on one thread over its time on theirs), so that the machine's speed drifting between calls is not read as scaling.
Prints voxel steps/s and rays/s of count_ray_traversals (plain, with a tolerance band, and with the band and the
sub-voxel test on masks of the rays' end points: the engine's static filter's path, with more masks than it keeps,
since it drops those of voxels below its point floor), then camera_visibility on
the Occ3D grid (200 x 200 x 16, 6 cameras) and cast_first_hit on a RayIoU-sized ray set (14,040 x 8).
With ``--labels``/``--infos`` it also times camera_visibility on label frames as the label engine
calls it: occupancy ``semantics != 17``, the info's cameras (``cam2ego``, ``cam2img`` scaled to
the half-resolution maps). ``--frames 0`` skips the ray-counting workload. ``--walk-only`` adds rows that split
the plain path's time: its walk loop alone on one thread, over per-ray states set up beforehand (the rays whose
origin and end are both inside the grid, the kernel's common case), in numba (the kernel's own ``_walk_free``) and
in C (benchmarks/c/dda_walk.c, the same loop, built with ``gcc -O3 -march=native`` where gcc is found), so that
the walk and the per-ray set-up (the rest of the plain row's time) can be told apart on the same machine and rays.
The rows are also written to results/bench_raycast.json (``--results``, ``--no-results``; see shelfocc.results).
"""
from __future__ import annotations

import argparse
import ctypes
import glob
import os
import pickle
import shutil
import subprocess
import tempfile
import time

import numba
import numpy as np
from numba import njit
from threadpoolctl import threadpool_limits

from shelfocc.core.classes import FREE
from shelfocc.core.geometry import scale_intrinsics
from shelfocc.core.grid import OCC3D_GRID, VoxelGrid
from shelfocc.core.raycast import camera_visibility, cast_first_hit, count_ray_traversals
from shelfocc.core.raycast.counting import _walk_free
from shelfocc.core.raycast.walk import _INF, _axis_index, _flat_start, _walk_start
from shelfocc.core.subvoxel import subvoxel_masks
from shelfocc.results import Recorder, add_arguments

H, W = 225, 400
YAWS_DEG = (0.0, -55.0, 55.0, -110.0, 110.0, 180.0)


def intrinsics(h=H, w=W, fov_deg=70.0):
    """``(3, 3)`` pinhole matrix with a horizontal field of view of ``fov_deg``."""
    f = 0.5 * w / np.tan(np.radians(fov_deg) / 2)
    return np.array([[f, 0, w / 2], [0, f, h / 2], [0, 0, 1.0]])


def cam2ego(yaw_deg, height=1.5, forward=1.0):
    """OpenCV camera (x right, y down, z forward) looking along ego yaw ``yaw_deg``, level."""
    yaw = np.radians(yaw_deg)
    fwd = np.array([np.cos(yaw), np.sin(yaw), 0.0])
    left = np.array([-np.sin(yaw), np.cos(yaw), 0.0])
    m = np.eye(4)
    m[:3, 0] = -left          # camera x: right
    m[:3, 1] = [0, 0, -1.0]   # camera y: down
    m[:3, 2] = fwd            # camera z: forward
    m[:3, 3] = forward * fwd + [0, 0, height]
    return m


def synthetic_depth(rng, k, cam_height=1.5, h=H, w=W):
    """``(H, W)`` z-depth: ground plane below the horizon, random 2..60 m walls above (by column)."""
    v = np.arange(h) + 0.5
    below = v > k[1, 2] + 1e-6
    ground = np.full(h, np.inf)
    ground[below] = cam_height * k[1, 1] / (v[below] - k[1, 2])  # z-depth of the ground plane
    walls = rng.uniform(4.0, 60.0, size=w)  # one wall depth per column
    depth = np.minimum(ground[:, None], walls[None, :])
    return np.clip(depth, 2.0, 60.0)


def make_workload(frames, seed=0, speed=10.0, voxel_size=0.4, grid_xy=None):
    """Rays of ``frames`` frames (2 Hz, ``speed`` m/s), global frame, and a grid covering them."""
    rng = np.random.default_rng(seed)
    k = intrinsics()
    k_inv = np.linalg.inv(k)
    u, v = np.meshgrid(np.arange(W) + 0.5, np.arange(H) + 0.5)
    pix = np.stack([u, v, np.ones_like(u)], -1).reshape(-1, 3) @ k_inv.T
    start = np.array([612.3, 1604.9, 0.0])
    heading = np.radians(23.0)
    origins, ends, ids = [], [], []
    for f in range(frames):
        ego2global = np.eye(4)
        c, s = np.cos(heading), np.sin(heading)
        ego2global[:3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
        ego2global[:3, 3] = start + f * speed * 0.5 * np.array([c, s, 0])
        for yaw in YAWS_DEG:
            cam2global = ego2global @ cam2ego(yaw)
            d = synthetic_depth(rng, k).reshape(-1, 1)
            pts = (pix * d) @ cam2global[:3, :3].T + cam2global[:3, 3]
            ids.append(np.full(len(pts), len(origins), dtype=np.int32))
            origins.append(cam2global[:3, 3])
            ends.append(pts.astype(np.float32))
    origins = np.array(origins)
    ends = np.concatenate(ends)
    ids = np.concatenate(ids)
    lo = np.floor((np.minimum(ends.min(0), origins.min(0)) - 1) / voxel_size) * voxel_size
    hi = np.ceil((np.maximum(ends.max(0), origins.max(0)) + 1) / voxel_size) * voxel_size
    lo[2], hi[2] = -1.0, -1.0 + 16 * voxel_size  # 16 layers: rays above 5.4 m leave the grid
    if grid_xy is not None:  # a grid_xy x grid_xy grid centred on the drive (a long scene's size)
        mid = np.round((lo[:2] + hi[:2]) / 2 / voxel_size) * voxel_size
        lo[:2], hi[:2] = mid - grid_xy // 2 * voxel_size, mid + (grid_xy - grid_xy // 2) * voxel_size
    grid = VoxelGrid(tuple(lo) + tuple(hi), voxel_size)
    return origins, ids, ends, grid


def occ3d_cameras():
    """6 cameras in the Occ3D ego frame: ``(cam2ego (6, 4, 4), cam2img (6, 3, 3), hw (6, 2))``."""
    cams = np.stack([cam2ego(y) for y in YAWS_DEG])
    ks = np.stack([intrinsics(900, 1600)] * 6)
    return cams, ks, np.array([[900, 1600]] * 6)


def occ3d_scene(rng):
    """``(200, 200, 16) bool``: ground at z index 2, random boxes (cars/buildings)."""
    occ = np.zeros(OCC3D_GRID.shape, dtype=bool)
    occ[:, :, 2] = True
    for _ in range(150):
        x, y = rng.integers(0, 196, 2)
        if 95 <= x <= 105 and 95 <= y <= 105:
            continue  # keep the ego vehicle's surroundings free
        sx, sy, sz = rng.integers(2, 8), rng.integers(2, 8), rng.integers(2, 12)
        occ[x:x + sx, y:y + sy, 3:3 + sz] = True
    return occ


def rayiou_rays(n_origins=8):
    """SparseOcc's 14,040 ray directions from ``n_origins`` origins in the ego frame."""
    pitches = [-(np.pi / 2 - np.arctan(k + 1)) for k in range(10)]
    step = pitches[-1] - pitches[-2]
    while pitches[-1] < 0.21:
        pitches.append(pitches[-1] + step)
    pitches = np.array(pitches)
    az = np.radians(np.arange(360))
    pp, aa = np.meshgrid(pitches, az, indexing='ij')
    dirs = np.stack([np.cos(pp) * np.cos(aa), np.cos(pp) * np.sin(aa), np.sin(pp)], -1).reshape(-1, 3)
    xs = np.linspace(-30, 30, n_origins)
    origins = np.stack([xs, 0.3 * xs, np.full_like(xs, 1.84)], -1)
    o = np.repeat(origins, len(dirs), axis=0)
    d = np.tile(dirs, (n_origins, 1))
    return o, d, len(dirs)


def label_frames(labels_glob, infos_path, n, scale=0.5):
    """Up to ``n`` ``(occupied, cam2ego, cam2img, hw)`` frames: labels matched to the info samples
    by token (``.../<token>/labels.npz``), spread over the infos; intrinsics scaled by ``scale``."""
    files = {os.path.basename(os.path.dirname(f)): f for f in glob.glob(labels_glob)}
    with open(infos_path, 'rb') as f:
        samples = [s for s in pickle.load(f)['data_list'] if s['token'] in files]
    if not samples:
        raise SystemExit(f'no labels under {labels_glob} match the samples of {infos_path}')
    frames = []
    for s in samples[::max(1, len(samples) // n)][:n]:
        occ = np.load(files[s['token']])['semantics'] != FREE
        cams = list(s['images'].values())
        frames.append((occ, np.array([c['cam2ego'] for c in cams], dtype=np.float64),
                       np.stack([scale_intrinsics(np.array(c['cam2img']), scale, scale) for c in cams]),
                       np.array([[round(c['height'] * scale), round(c['width'] * scale)] for c in cams])))
    return frames


@njit(cache=True)
def _walk_states(origins, o_vox, o_in, ids, ends, lower, vs, shape, si, sd):
    """Per-ray walk states, as count_ray_traversals' plain path sets them up, of the rays whose origin and end
    are both inside the grid: ``si (m, 5) int64`` (flat start voxel, moves, steps), ``sd (m, 6)`` (tx, ty, tz,
    dtx, dty, dtz). Returns ``m``."""
    nx, ny, nz = shape[0], shape[1], shape[2]
    m = 0
    for r in range(ends.shape[0]):
        oid = ids[r]
        if not o_in[oid]:
            continue
        ox, oy, oz = origins[oid, 0], origins[oid, 1], origins[oid, 2]
        ex, ey, ez = np.float64(ends[r, 0]), np.float64(ends[r, 1]), np.float64(ends[r, 2])
        jx, in_x = _axis_index(ex, lower[0], vs, nx)
        jy, in_y = _axis_index(ey, lower[1], vs, ny)
        jz, in_z = _axis_index(ez, lower[2], vs, nz)
        if not (in_x and in_y and in_z):
            continue
        ix, iy, iz = o_vox[oid, 0], o_vox[oid, 1], o_vox[oid, 2]
        stx, sty, stz, tx, ty, tz, dtx, dty, dtz, rx, ry, rz = _walk_start(
            ox, oy, oz, ex - ox, ey - oy, ez - oz, ix, iy, iz, jx, jy, jz, lower, vs)
        f, mx, my, mz = _flat_start(ix, iy, iz, stx, sty, stz, ny, nz)
        si[m, 0], si[m, 1], si[m, 2], si[m, 3], si[m, 4] = f, mx, my, mz, rx + ry + rz
        sd[m, 0], sd[m, 1], sd[m, 2], sd[m, 3], sd[m, 4], sd[m, 5] = tx, ty, tz, dtx, dty, dtz
        m += 1
    return m


@njit(cache=True)
def _walk_only(si, sd, passes):
    """The kernel's unguarded walk (``_walk_free``) over the states of :func:`_walk_states`; returns the steps."""
    steps = 0
    for r in range(si.shape[0]):
        k, _ = _walk_free(passes, si[r, 0], si[r, 1], si[r, 2], si[r, 3], sd[r, 0], sd[r, 1], sd[r, 2], sd[r, 3],
                          sd[r, 4], sd[r, 5], si[r, 4], _INF)
        steps += k
    return steps


def c_walk():
    """``dda_walk(si, sd, m, passes) -> steps`` from benchmarks/c/dda_walk.c built with gcc, or ``None`` (no gcc)."""
    gcc = shutil.which('gcc')
    if gcc is None:
        return None
    src = os.path.join(os.path.dirname(os.path.abspath(__file__)), 'c', 'dda_walk.c')
    lib = os.path.join(tempfile.mkdtemp(prefix='bench_raycast_'), 'dda_walk.so')
    subprocess.run([gcc, '-O3', '-march=native', '-shared', '-fPIC', '-o', lib, src], check=True)
    fn = ctypes.CDLL(lib).dda_walk
    fn.restype = ctypes.c_int64
    fn.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int64, ctypes.c_void_p]
    return lambda si, sd, passes: fn(si.ctypes.data, sd.ctypes.data, len(si), passes.ctypes.data)


def bench_walk_only(origins, ids, ends, grid, repeat):
    """Rows of the plain walk loop alone (one thread), numba and C, over the same per-ray states."""
    o_vox, o_in = grid.points_to_indices(origins)
    o_vox = np.ascontiguousarray(np.where(o_in[:, None], o_vox, 0))
    si, sd = np.empty((len(ends), 5), np.int64), np.empty((len(ends), 6))
    m = _walk_states(origins, o_vox, o_in, ids, ends, grid.lower, grid.voxel_size,
                     np.array(grid.shape, np.int64), si, sd)
    si, sd = si[:m].copy(), sd[:m].copy()
    walks = [('numba (the kernel\'s _walk_free)', lambda p: _walk_only(si, sd, p))]
    c = c_walk()
    walks.append(('C (benchmarks/c/dda_walk.c, gcc -O3 -march=native)', (lambda p: c(si, sd, p)) if c else None))
    rows, counts = [], []
    for name, fn in walks:
        if fn is None:
            print(f'| walk loop alone, {name} | 1 | n/a (gcc not found) | | | | |')
            continue
        passes = np.zeros(grid.num_voxels, np.int32)
        fn(passes)  # compile / warm
        passes[:] = 0
        sec, cpu, steps = timed(lambda: fn(passes), repeat)
        counts.append(passes.copy())
        print(f'| walk loop alone, {name}: {m / 1e6:.2f} M rays | 1 | {sec:.3f} | {cpu:.3f} | '
              f'| {steps / sec / 1e6:.0f} M | {steps / cpu / 1e6:.0f} M |')
        rows.append(dict(kernel='walk_only', walk=name.split(' ')[0], threads=1, wall_s=sec, cpu_s=cpu, rays=int(m),
                         steps=int(steps)))
    if len(counts) == 2 and not np.array_equal(counts[0], counts[1]):
        raise SystemExit('the C walk counted other passes than the numba walk')
    return rows


def timed(fn, repeat=3):
    """Best wall-clock and best process CPU time (s) of ``repeat`` calls, and the last result.

    On a shared, loaded machine the CPU time is the better measure of one core's throughput."""
    walls, cpus, out = interleaved({0: fn}, repeat)[0]
    return min(walls), min(cpus), out


def interleaved(fns: dict, rounds: int) -> dict:
    """Call every ``fns[key]()`` once per round, the keys taking turns: ``{key: (wall s per round, process CPU s
    per round, last result)}``."""
    out = {k: ([], [], None) for k in fns}
    for _ in range(rounds):
        for k, fn in fns.items():
            t0, c0 = time.perf_counter(), time.process_time()
            res = fn()
            walls, cpus, _ = out[k]
            walls.append(time.perf_counter() - t0)
            cpus.append(time.process_time() - c0)
            out[k] = (walls, cpus, res)
    return out


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--frames', type=int, default=10, help='frames of 6 x 400 x 225 rays')
    parser.add_argument('--grid-xy', type=int, default=None,
                        help='force an N x N x 16 global grid (e.g. 1500) instead of the drive\'s bounding box')
    parser.add_argument('--threads', type=int, nargs='+', default=[1, 2])
    parser.add_argument('--repeat', type=int, default=5, help='calls (rounds) per configuration')
    parser.add_argument('--labels', help='glob of labels.npz files (.../<token>/labels.npz) for camera_visibility')
    parser.add_argument('--infos', help='info .pkl with the cameras of those labels')
    parser.add_argument('--label-frames', type=int, default=8, help='label frames to time')
    parser.add_argument('--walk-only', action='store_true',
                        help='also time the walk loop alone (numba and C) over per-ray states set up beforehand')
    add_arguments(parser, 'bench_raycast')
    args = parser.parse_args()
    recorder = Recorder(args)
    threads = [t for t in args.threads if t <= numba.config.NUMBA_NUM_THREADS]
    info = dict(repeat=args.repeat, numba_threads_available=numba.config.NUMBA_NUM_THREADS,
                numba=numba.__version__)
    if args.frames == 0:
        recorder.save(dict(info, label_frames=bench_label_visibility(args, threads)))
        return

    origins, ids, ends, grid = make_workload(args.frames, grid_xy=args.grid_xy)
    print(f'workload: {args.frames} frames, {len(ends) / 1e6:.2f} M rays, global grid {grid.shape} '
          f'({grid.num_voxels / 1e6:.1f} M voxels), numba threads available {numba.config.NUMBA_NUM_THREADS}')
    count_ray_traversals(origins[:1], ids[:10], ends[:10], grid, num_threads=1)  # compile / load cache
    print('| kernel | threads | wall (s) | CPU (s) | rays/s (wall) | voxel steps/s (wall) | steps/s per CPU-s | '
          'speed-up over 1 thread (median of rounds) |')
    print('|---|---|---|---|---|---|---|---|')
    rows = []
    # the sub-voxel test's path: masks (4^3 sub-cells) of every voxel a ray ends in (the engine drops the sparse ones)
    sub = subvoxel_masks(ends, grid, 4, 0)
    for band, sub_mask in (((0.0, 0.0), None), ((0.2, 0.02), None), ((0.2, 0.02), sub)):
        # the thread counts take turns, round by round, so that a drift of the machine's speed between them does
        # not pass for a change of scaling: each round's wall time on one thread over its time on t threads
        # is that round's speed-up, and the row gives the median over the rounds
        def call(t):
            return count_ray_traversals(origins, ids, ends, grid, num_threads=t, band_abs=band[0],
                                        band_rel=band[1], sub_mask=sub_mask, sub_div=4, return_steps=True)
        per = interleaved({t: (lambda t=t: call(t)) for t in threads}, args.repeat)
        name = ('count_ray_traversals' + (f' band {band[0]} m + {band[1]:.0%}' if band[0] else '')
                + (' sub-voxel test 4^3' if sub_mask is not None else ''))
        for t in threads:
            walls, cpus, (_, _, steps) = per[t]
            sec, cpu = min(walls), min(cpus)
            speedup = (float(np.median([a / b for a, b in zip(per[threads[0]][0], walls)]))
                       if threads[0] == 1 and t != 1 else None)
            print(f'| {name} | {t} | {sec:.3f} | {cpu:.3f} | {len(ends) / sec / 1e6:.2f} M | '
                  f'{steps / sec / 1e6:.0f} M | {steps / cpu / 1e6:.0f} M ({steps / len(ends):.0f} steps/ray) |'
                  + (f' {speedup:.2f}x' if speedup is not None else ''))
            rows.append(dict(kernel='count_ray_traversals', band_abs_m=band[0], band_rel=band[1], threads=t,
                             wall_s=sec, cpu_s=cpu, rays=len(ends), steps=int(steps),
                             **({'sub_div': 4} if sub_mask is not None else {}),
                             **({'speedup_median': speedup, 'rounds': len(walls)} if speedup is not None else {})))
    if args.walk_only:
        rows += bench_walk_only(origins, ids, ends, grid, args.repeat)

    rng = np.random.default_rng(1)
    occ = occ3d_scene(rng)
    cams, ks, hw = occ3d_cameras()
    camera_visibility(occ[:2, :2, :2].copy(), VoxelGrid((0, 0, 0, .8, .8, .8), 0.4), cams[:1], ks[:1], hw[:1])
    for t in threads:
        sec, cpu, vis = timed(lambda: camera_visibility(occ, OCC3D_GRID, cams, ks, hw, num_threads=t),
                              args.repeat)
        print(f'| camera_visibility 200x200x16, 6 cams ({vis.mean() * 100:.1f} % visible) | {t} | {sec:.3f} '
              f'| {cpu:.3f} | | | |')
        rows.append(dict(kernel='camera_visibility', grid=list(OCC3D_GRID.shape), cameras=len(cams),
                         image_hw=[int(v) for v in hw[0]], visible_share=float(vis.mean()), threads=t,
                         wall_s=sec, cpu_s=cpu))

    o, d, per = rayiou_rays()
    cast_first_hit(occ, OCC3D_GRID, o[:2], d[:2])
    for t in threads:
        sec, cpu, (hit, _) = timed(lambda: cast_first_hit(occ, OCC3D_GRID, o, d, num_threads=t), args.repeat)
        print(f'| cast_first_hit {len(o)} rays ({per} x {len(o) // per} origins, {(hit >= 0).mean() * 100:.0f} % '
              f'hit) | {t} | {sec:.4f} | {cpu:.4f} | {len(o) / sec / 1e6:.2f} M | | |')
        rows.append(dict(kernel='cast_first_hit', rays=len(o), origins=len(o) // per,
                         hit_share=float((hit >= 0).mean()), threads=t, wall_s=sec, cpu_s=cpu))
    recorder.save(dict(info, frames=args.frames, rays=len(ends), grid=list(grid.shape), rows=rows))


def bench_label_visibility(args, threads):
    """camera_visibility on label frames (``--labels``, ``--infos``): CPU and wall s per frame."""
    if not (args.labels and args.infos):
        raise SystemExit('--frames 0 needs --labels and --infos')
    frames = label_frames(args.labels, args.infos, args.label_frames)
    camera_visibility(*frames[0][:1], OCC3D_GRID, *frames[0][1:], num_threads=1)  # compile / load cache
    print('| kernel | threads | wall (s / frame) | CPU (s / frame) | visible |')
    print('|---|---|---|---|---|')
    rows = []
    for t in threads:
        sec, cpu, vis = timed(lambda: [camera_visibility(o, OCC3D_GRID, c, k, h, num_threads=t)
                                       for o, c, k, h in frames], args.repeat)
        print(f'| camera_visibility, {len(frames)} label frames, 6 cams {frames[0][3][0][1]}x{frames[0][3][0][0]} '
              f'| {t} | {sec / len(frames):.3f} | {cpu / len(frames):.3f} | {np.mean(vis) * 100:.1f} % |')
        rows.append(dict(kernel='camera_visibility', frames=len(frames), threads=t, wall_s_per_frame=sec / len(frames),
                         cpu_s_per_frame=cpu / len(frames), visible_share=float(np.mean(vis))))
    return rows


if __name__ == '__main__':
    with threadpool_limits(1, user_api='blas'):  # idle BLAS threads spin and would count as this process's CPU
        main()
