#!/usr/bin/env python
"""The figure of docs/labels.md: ShelfOcc's labels and masks against the synthetic Occ3D-rule GT.

    python tools/make_labels_figure.py --out docs/figures/labels_masks.png [--work-dir W] [--frame 4]

Generates a small synthetic sequence (6 cameras, 8 keyframes, simulated foundation-model caches)
under ``--work-dir`` (default: a temporary folder), runs the label engine with its defaults and
draws one keyframe: (a) ShelfOcc semantics from above, (b) ShelfOcc ``mask_camera``, (c) the GT's
``mask_camera`` (the Occ3D camera rule cast on the true occupancy), (d) the GT's ``mask_lidar``
(one simulated 32-beam sweep), (e) a vertical x-z slice through the ego (y = 0) of the ShelfOcc
semantics with ``mask_camera``, showing the z origin: the road in layer 2 (z in [-0.2, 0.2) m).
"""
import argparse
import logging
import os
import sys
import tempfile

import numpy as np

from shelfocc.core.classes import FREE
from shelfocc.core.grid import OCC3D_GRID
from shelfocc.fileio import load_labels, load_pickle, write_bytes
from shelfocc.runs import run_labels
from shelfocc.runs.options import engine_config_from
from shelfocc.synthetic import INFO_STEM, SyntheticConfig, generate
from shelfocc.vis.bev import render_bev, render_mask_overlay
from shelfocc.vis.palette import OCC3D_PALETTE_RGB

CONFIG = SyntheticConfig(num_frames=8, image_hw=(225, 400), map_hw=(225, 400), lidar_azimuths=1200)


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('--out', default='docs/figures/labels_masks.png', help='PNG to write')
    p.add_argument('--work-dir', default=None, help='synthetic root and labels (default: a temporary folder)')
    p.add_argument('--frame', type=int, default=4, help='keyframe to draw')
    return p.parse_args(argv)


def _slice_image(sem: np.ndarray, mask: np.ndarray, y_index: int) -> np.ndarray:
    """``(Z, X, 3) float`` RGB of the x-z slice at ``y_index`` (z up), masked-out voxels dimmed."""
    s = sem[:, y_index, :].T[::-1]                       # (Z, X), top row = highest layer
    m = mask[:, y_index, :].T[::-1].astype(bool)
    rgb = np.where((s == FREE)[..., None], 255.0, OCC3D_PALETTE_RGB[np.clip(s, 0, 16)].astype(float))
    rgb[~m] = 0.35 * rgb[~m] + 0.65 * 90
    return rgb / 255.0


def draw(labels: dict, gt: dict, token: str) -> bytes:
    import io

    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig = plt.figure(figsize=(13, 6.6))
    gs = fig.add_gridspec(2, 4, height_ratios=[3, 1.25])
    panels = [('(a) ShelfOcc semantics\n(top voxel of each column)',
               render_bev(labels['semantics'], scale=1, draw_ego=True)),
              ('(b) ShelfOcc mask_camera\n(outside: dimmed, outline white)',
               render_mask_overlay(labels['semantics'], labels['mask_camera'], scale=1)),
              ('(c) GT mask_camera\n(Occ3D rule on the true occupancy)',
               render_mask_overlay(gt['semantics'], gt['mask_camera'], scale=1)),
              ('(d) GT mask_lidar\n(one simulated 32-beam sweep)',
               render_mask_overlay(gt['semantics'], gt['mask_lidar'], scale=1))]
    ext = [-40, 40, -40, 40]   # image rows = x (forward up), columns = y (left to the left)
    for k, (title, bgr) in enumerate(panels):
        ax = fig.add_subplot(gs[0, k])
        ax.imshow(bgr[:, :, ::-1], extent=[40, -40, -40, 40], interpolation='nearest')
        ax.set_title(title, fontsize=9)
        ax.set_xlabel('ego y (m, left = +)', fontsize=8)
        if k == 0:
            ax.set_ylabel('ego x (m, forward = +)', fontsize=8)
        ax.tick_params(labelsize=7)
        ax.set_xlim(ext[1], ext[0])
    ax = fig.add_subplot(gs[1, :])
    y0 = int(np.floor((0.0 - OCC3D_GRID.pc_range[1]) / OCC3D_GRID.voxel_size))
    ax.imshow(_slice_image(labels['semantics'], labels['mask_camera'], y0), extent=[-40, 40, -1, 5.4],
              aspect='auto', interpolation='nearest')
    for z in np.arange(-1.0, 5.41, 0.4):
        ax.axhline(z, color='w', lw=0.3)
    ax.axhline(0.0, color='r', lw=0.8, ls='--')
    ax.text(-39.5, 4.4, 'red dashed: ego origin z = 0; the road lies in layer 2, z in [-0.2, 0.2) m', color='r',
            fontsize=8, bbox=dict(facecolor='w', edgecolor='none', alpha=0.8))
    ax.set_xlabel('ego x (m)', fontsize=8)
    ax.set_ylabel('ego z (m)', fontsize=8)
    ax.set_yticks([-1, -0.2, 0.2, 1.0, 2.2, 3.4, 5.4])
    ax.tick_params(labelsize=7)
    ax.set_title('(e) x-z slice at y = 0 through the ego: ShelfOcc semantics, voxels outside mask_camera dimmed, '
                 'free = white', fontsize=9)
    fig.suptitle(f'Synthetic keyframe {token[:8]}: labels in that keyframe\'s ego frame, Occ3D grid 200 x 200 x 16',
                 fontsize=10)
    buf = io.BytesIO()
    fig.savefig(buf, format='png', dpi=72, bbox_inches='tight')
    plt.close(fig)
    return buf.getvalue()


def main(argv=None):
    logging.basicConfig(level=logging.WARNING, format='%(levelname)s %(name)s: %(message)s')
    args = parse_args(argv)
    work = args.work_dir or tempfile.mkdtemp(prefix='shelfocc_fig_')
    root = os.path.join(work, 'synthetic')
    generate(CONFIG, root, progress=False)
    info_file = os.path.join(root, 'infos', f'{INFO_STEM}.pkl')
    out = os.path.join(work, 'labels')
    run_labels(root, info_file, os.path.join(root, 'depth', 'sim'), os.path.join(root, 'semantics', 'sim'), out,
               engine_config_from(None, {}), progress=False)
    info = load_pickle(info_file)['data_list'][args.frame]
    labels = load_labels(os.path.join(out, info['occ_path'], 'labels.npz'))
    gt = load_labels(os.path.join(root, info['occ_path'], 'labels.npz'))
    png = draw(labels, gt, info['token'])
    write_bytes(args.out, png)
    for name, lab in (('shelfocc', labels), ('gt', gt)):
        print(f'{name}: occupied {int((lab["semantics"] != FREE).sum())}, mask_camera {int(lab["mask_camera"].sum())}, '
              f'mask_lidar {int(lab["mask_lidar"].sum())} of {lab["semantics"].size} voxels')
    print(f'{args.out}: {len(png) // 1024} KB')
    return 0


if __name__ == '__main__':
    sys.exit(main())
