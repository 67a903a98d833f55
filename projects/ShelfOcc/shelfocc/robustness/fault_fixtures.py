"""Small, valid inputs of the tools whose files the fault catalogue damages beyond the label run's.

:func:`nuscenes_tables` writes the six raw nuScenes tables ``tools/create_data.py nuscenes`` reads
(``scene``, ``sample``, ``sample_data``, ``calibrated_sensor``, ``ego_pose``, ``sensor``) for one
scene of a few keyframes, six cameras and the LiDAR, with made-up but consistent values (every
reference resolves, timestamps increase, rotations are unit quaternions). The nerfstudio
``transforms.json`` comes from :func:`shelfocc.synthetic.nerfstudio_export.export_scene`.
"""
from __future__ import annotations

import json
import os
from collections.abc import Sequence


def _rows(rows: list) -> bytes:
    return (json.dumps(rows, indent=1) + '\n').encode()


def nuscenes_tables(table_dir: str, cameras: Sequence[str], lidar: str = 'LIDAR_TOP', keyframes: int = 2,
                    scene: str = 'scene-fault') -> dict:
    """Write ``<table_dir>/<table>.json`` for one scene of ``keyframes`` samples seen by ``cameras``
    (the converter's: ``shelfocc.converters.nuscenes_converter.CAMERAS``) and ``lidar``; returns
    ``{table: path}``. Image files are not written (the converter checks them only with
    ``--check-files``)."""
    channels = list(cameras) + [lidar]
    sensors = [dict(token=f'sensor-{c}', channel=c, modality='lidar' if c == lidar else 'camera') for c in channels]
    calib = []
    for i, c in enumerate(channels):
        rec = dict(token=f'calib-{c}', sensor_token=f'sensor-{c}', translation=[1.0, 0.1 * i, 1.5],
                   rotation=[0.5, -0.5, 0.5, -0.5] if c != lidar else [1.0, 0.0, 0.0, 0.0])
        rec['camera_intrinsic'] = [] if c == lidar else [[800.0, 0.0, 800.0], [0.0, 800.0, 450.0], [0.0, 0.0, 1.0]]
        calib.append(rec)
    samples, sample_data, poses = [], [], []
    tokens = [f'sample-{k}' for k in range(keyframes)]
    for k, tok in enumerate(tokens):
        ts = 1_000_000 + 500_000 * k
        samples.append(dict(token=tok, timestamp=ts, scene_token='scene-0', prev=tokens[k - 1] if k else '',
                            next=tokens[k + 1] if k + 1 < keyframes else ''))
        for c in channels:
            sd = f'sd-{c}-{k}'
            poses.append(dict(token=f'pose-{c}-{k}', translation=[2.0 * k, 0.0, 0.0], rotation=[1.0, 0.0, 0.0, 0.0],
                              timestamp=ts))
            ext = 'pcd.bin' if c == lidar else 'jpg'
            sample_data.append(dict(
                token=sd, sample_token=tok, ego_pose_token=f'pose-{c}-{k}', calibrated_sensor_token=f'calib-{c}',
                timestamp=ts, fileformat=ext.split('.')[-1], is_key_frame=True, height=0 if c == lidar else 900,
                width=0 if c == lidar else 1600, filename=f'samples/{c}/{scene}__{c}__{ts}.{ext}',
                prev=f'sd-{c}-{k - 1}' if k else '', next=f'sd-{c}-{k + 1}' if k + 1 < keyframes else ''))
    tables = dict(scene=[dict(token='scene-0', name=scene, description='fault catalogue', log_token='log-0',
                              nbr_samples=keyframes, first_sample_token=tokens[0], last_sample_token=tokens[-1])],
                  sample=samples, sample_data=sample_data, calibrated_sensor=calib, ego_pose=poses, sensor=sensors)
    os.makedirs(table_dir, exist_ok=True)
    out = {}
    for name, rows in tables.items():
        out[name] = os.path.join(table_dir, f'{name}.json')
        with open(out[name], 'wb') as f:
            f.write(_rows(rows))
    return out
