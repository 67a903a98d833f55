"""A hand-made driving scene with closed-form depth, for engine tests.

Ground plane z = 0 (driveable_surface), a wall (manmade) at x = WALL_X facing the ego, and optionally
a box car (class car) that moves along y between frames. Two forward cameras 1.6 m above the ground;
the ego drives along +x. Depth is exact z-depth computed by ray-plane / ray-box intersection,
independent of the engine's code.
"""
import os

import numpy as np

from shelfocc.core.classes import CLASS_TO_ID
from shelfocc.fileio import save_depth, save_semantics, write_pickle

ROAD, WALL, CAR = CLASS_TO_ID['driveable_surface'], CLASS_TO_ID['manmade'], CLASS_TO_ID['car']
WALL_X = 36.1            # wall plane in global x, spanning y in [-15, 15], z in [0, 4]
H, W = 160, 320
K = np.array([[200.0, 0, W / 2], [0, 200.0, H / 2], [0, 0, 1]])
CAMS = {'CAM_FRONT': 0.0, 'CAM_FRONT_LEFT': np.deg2rad(50)}


def cam2ego(yaw):
    base = np.array([[0, 0, 1], [-1, 0, 0], [0, -1, 0]], float)  # OpenCV cam -> ego (x fwd, y left)
    c, s = np.cos(yaw), np.sin(yaw)
    rz = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    m = np.eye(4)
    m[:3, :3] = rz @ base
    m[:3, 3] = [1.5, 0.0, 1.6]
    return m


def ego2global(x):
    m = np.eye(4)
    m[:3, 3] = [x, 0.0, 0.0]
    return m


def _box_hit(o, d, lo, hi):
    with np.errstate(divide='ignore', invalid='ignore'):
        t1 = (lo - o) / d
        t2 = (hi - o) / d
    tmin = np.nanmax(np.minimum(t1, t2), axis=-1)
    tmax = np.nanmin(np.maximum(t1, t2), axis=-1)
    return np.where((tmax >= tmin) & (tmin > 0), tmin, np.inf)


def render(c2g, car_lo=None, car_hi=None, boxes=()):
    """``(depth, sem)`` of one camera: ``(H, W)`` z-depth and class ids (255 = sky); ``boxes``: more
    ``(lo, hi)`` car boxes (a parked car)."""
    u, v = np.meshgrid(np.arange(W) + 0.5, np.arange(H) + 0.5)
    rays_cam = np.stack([u, v, np.ones_like(u)], -1) @ np.linalg.inv(K).T  # z_cam = 1
    d = rays_cam @ c2g[:3, :3].T
    o = c2g[:3, 3]
    with np.errstate(divide='ignore', invalid='ignore'):
        t_ground = np.where(d[..., 2] < 0, -o[2] / d[..., 2], np.inf)
        t_wall = np.where(d[..., 0] > 0, (WALL_X - o[0]) / d[..., 0], np.inf)
    pw = o + t_wall[..., None] * d
    t_wall = np.where((np.abs(pw[..., 1]) <= 15) & (pw[..., 2] >= 0) & (pw[..., 2] <= 4), t_wall, np.inf)
    t_car = _box_hit(o, d, car_lo, car_hi) if car_lo is not None else np.full(t_ground.shape, np.inf)
    for lo, hi in boxes:
        t_car = np.minimum(t_car, _box_hit(o, d, np.asarray(lo, float), np.asarray(hi, float)))
    ts = np.stack([t_ground, t_wall, t_car])
    best = np.argmin(ts, 0)
    t = np.min(ts, 0)
    sem = np.array([ROAD, WALL, CAR], np.uint8)[best]
    sem[~np.isfinite(t)] = 255
    depth = np.where(np.isfinite(t), t, 0).astype(np.float32)  # t along a z_cam=1 ray is z-depth
    return depth, sem


def car_box(frame):
    lo = np.array([12.0, -6.0 + 2.0 * frame, 0.0])
    return lo, lo + [4.4, 1.8, 1.6]


FRAME_US = 500_000       # keyframe period (us); the ego and the car move 2 m a frame


def make_scene(root, n_frames=3, with_car=False, step=2.0, corrupt=None, scene='toy', parked=(), cam_offsets_us=None):
    """Write images-free inputs of the contract (infos, depth, semantics) under ``root``.

    ``parked``: ``(lo, hi)`` global boxes of parked cars (class car, the same in every frame).
    ``cam_offsets_us``: ``{camera: its timestamp minus the keyframe's}``; such a camera sees the ego and the car
    where they are at its time (written with its own ``timestamp`` and ``ego2global``).

    ``corrupt(frame, cam, depth, sem) -> (depth, sem)`` may alter the caches.
    Returns the info file path.
    """
    infos = []
    for f in range(n_frames):
        e2g = ego2global(step * f)
        images = {}
        for cam, yaw in CAMS.items():
            c2e = cam2ego(yaw)
            off = (cam_offsets_us or {}).get(cam, 0)
            tf = f + off / FRAME_US                          # the camera's time, in frames
            e2g_cam = ego2global(step * tf)
            lo, hi = car_box(tf) if with_car else (None, None)
            depth, sem = render(e2g_cam @ c2e, lo, hi, boxes=parked)
            if corrupt is not None:
                depth, sem = corrupt(f, cam, depth, sem)
            rel = f'samples/{cam}/{scene}_{cam}_{f}'
            save_depth(os.path.join(root, 'depth', rel + '.npz'), depth)
            save_semantics(os.path.join(root, 'sem', rel + '.png'), sem)
            images[cam] = dict(img_path=f'{scene}_{cam}_{f}.jpg', cam2img=K.tolist(), cam2ego=c2e.tolist(),
                               height=H, width=W)
            if off:
                images[cam].update(timestamp=1_000_000 + FRAME_US * f + off, ego2global=e2g_cam.tolist())
        infos.append(dict(token=f'{scene}-{f:03d}', scene_name=scene, timestamp=1_000_000 + FRAME_US * f,
                          ego2global=e2g.tolist(), images=images))
    path = os.path.join(root, 'infos.pkl')
    write_pickle(path, {'metainfo': {'dataset': 'toy'}, 'data_list': infos})
    return path
