"""The files of ``tools/check_data.py``: image checks against a data root, the report and its figures.

``report.json`` (every finding with its numbers, the camera table), ``report.md`` (the same for
people) and three PNGs (matplotlib, Agg backend): ``rig_bev.png`` (each camera's frustum and the
ego box from above), ``rig_side.png`` (camera heights against the grid's layers and the implied
road) and ``trajectory.png`` (the ego path of each scene with its +x heading).
"""
from __future__ import annotations

import io
import os
from collections.abc import Sequence

import numpy as np

from shelfocc.converters.checks import CheckConfig, Finding, FrameRec, scenes_by_time
from shelfocc.fileio import InputError, image_size, write_bytes, write_json
from shelfocc.fileio.files import atomic_path

#: A nuScenes-like car around the ego origin (rear axle): x from the rear to the front bumper, half width.
EGO_BOX = (-1.0, 3.1, 0.93)


def image_findings(frames: Sequence[FrameRec], data_root: str, img_prefix: str = 'samples/{cam}',
                   max_frames: int = 20) -> list[Finding]:
    """Images of up to ``max_frames`` frames (spread over the file) exist under ``data_root`` and have the
    info's ``width`` x ``height``; paths resolve as in the engine (bare names get ``img_prefix``, then
    the root itself is tried)."""
    out, missing, wrong, seen = [], [], [], 0
    pick = np.unique(np.linspace(0, len(frames) - 1, min(max_frames, len(frames))).round().astype(int))
    for i in pick:
        f = frames[i]
        for c in f.cameras.values():
            p = c.img_path
            cands = [p] if os.path.isabs(p) else (
                [os.path.join(data_root, p)] if '/' in p else
                [os.path.join(data_root, img_prefix.format(cam=c.name), p), os.path.join(data_root, p)])
            path = next((q for q in cands if os.path.isfile(q)), None)
            seen += 1
            if path is None:
                missing.append(cands[0])
                continue
            try:
                h, w = image_size(path)
            except (InputError, OSError, ValueError) as e:
                wrong.append(f'{path}: unreadable ({e})')
                continue
            if c.width and c.height and (w, h) != (int(c.width), int(c.height)):
                wrong.append(f'{path}: {w}x{h}, the info says {c.width}x{c.height}')
    if missing:
        out.append(Finding('images', 'warn', data_root, f'{len(missing)} of {seen} images not found (first: '
                           f'{missing[0]})', dict(missing=len(missing), checked=seen)))
    if wrong:
        out.append(Finding('images', 'warn', data_root, f'{len(wrong)} of {seen} images disagree with the info '
                           f'(first: {wrong[0]})', dict(count=len(wrong), checked=seen)))
    if not missing and not wrong:
        out.append(Finding('images', 'info', data_root, f'{seen} images found, sizes as in the info'))
    return out


def _fig_bytes(fig) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format='png', dpi=80, bbox_inches='tight')
    import matplotlib.pyplot as plt
    plt.close(fig)
    return buf.getvalue()


def rig_bev_png(frame: FrameRec, reach: float = 4.0) -> bytes:
    """Each camera's horizontal frustum (``reach`` m), optical axis and centre, and the ego box, from above."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(6, 6))
    x0, x1, hw = EGO_BOX
    ax.add_patch(plt.Rectangle((x0, -hw), x1 - x0, 2 * hw, fill=False, color='k', lw=1.5))
    ax.arrow(0, 0, 1.0, 0, width=0.03, color='k')
    ax.arrow(0, 0, 0, 1.0, width=0.03, color='0.4')
    ax.text(0.3, -0.3, 'ego +x', fontsize=8)
    ax.text(-0.9, 0.6, 'ego +y', color='0.4', fontsize=8)
    colours = plt.cm.tab10(np.arange(len(frame.cameras)) % 10)
    for col, c in zip(colours, frame.cameras.values()):
        k, m = c.cam2img, c.cam2ego
        half_w = (c.width / 2.0) if c.width else k[0, 2]
        corners = []
        for u in (k[0, 2] - half_w, k[0, 2] + half_w):    # image edges at the principal row
            ray = m[:3, :3] @ np.array([(u - k[0, 2]) / k[0, 0], 0.0, 1.0])
            n = np.hypot(ray[0], ray[1])
            corners.append(m[:2, 3] + reach * ray[:2] / max(n, 1e-6))
        poly = np.array([m[:2, 3], corners[0], corners[1]])
        ax.fill(poly[:, 0], poly[:, 1], color=col, alpha=0.25)
        ax.plot(*m[:2, 3], 'o', color=col)
        fwd = m[:2, 2] / max(np.hypot(*m[:2, 2]), 1e-6)
        ax.arrow(*m[:2, 3], *(0.8 * fwd), width=0.02, color=col)
        ax.text(*(m[:2, 3] + (reach * 0.75) * fwd), c.name, color=col, fontsize=7, ha='center')
    ax.set_aspect('equal')
    ax.set_xlim(-reach - 1.5, reach + 3)
    ax.set_ylim(-reach - 1.5, reach + 1.5)
    ax.set_xlabel('ego x (m)')
    ax.set_ylabel('ego y (m)')
    ax.set_title(f'{frame.scene}: camera frustums and ego box, from above')
    ax.grid(alpha=0.3)
    return _fig_bytes(fig)


def rig_side_png(frame: FrameRec, cfg: CheckConfig) -> bytes:
    """Camera heights over ego x against the grid's lowest layers and the implied road."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(6, 4))
    lo, vs = cfg.grid.pc_range[2], cfg.grid.voxel_size
    for k in range(8):
        ax.axhspan(lo + k * vs, lo + (k + 1) * vs, color='0.85' if k % 2 else '0.93', zorder=0)
        ax.text(-4.4, lo + (k + 0.5) * vs, f'layer {k}', fontsize=7, va='center')
    ax.axhspan(*cfg.road_z_range, color='g', alpha=0.12, zorder=0, label='expected road height')
    z = np.array([c.cam2ego[2, 3] for c in frame.cameras.values()])
    road = float(np.median(z)) - cfg.camera_height
    ax.axhline(road, color='brown', lw=2, label=f'implied road (cameras {cfg.camera_height} m above it)')
    ax.axhline(0.0, color='k', lw=0.8, ls='--', label='ego origin z = 0')
    for c in frame.cameras.values():
        ax.plot(c.cam2ego[0, 3], c.cam2ego[2, 3], 'o')
        ax.text(c.cam2ego[0, 3] + 0.05, c.cam2ego[2, 3] + 0.05, c.name, fontsize=6, rotation=30)
    x0, x1, _ = EGO_BOX
    ax.add_patch(plt.Rectangle((x0, road), x1 - x0, 1.5, fill=False, color='k'))
    ax.set_xlim(-4.5, 4.5)
    ax.set_ylim(min(lo, road) - 0.2, max(lo + 8 * vs, float(z.max()) + 0.3))
    ax.set_xlabel('ego x (m)')
    ax.set_ylabel('ego z (m)')
    ax.legend(fontsize=7, loc='upper right')
    ax.set_title(f'{frame.scene}: camera heights and the Occ3D layers')
    return _fig_bytes(fig)


def trajectory_png(frames: Sequence[FrameRec]) -> bytes:
    """Every scene's ego positions in the world, in timestamp order, with the ego +x heading."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    scenes = scenes_by_time(frames)
    n = min(len(scenes), 4)
    fig, axes = plt.subplots(1, n, figsize=(5 * n, 5), squeeze=False)
    for ax, (scene, fs) in zip(axes[0], list(scenes.items())[:n]):
        p = np.array([f.ego2global[:2, 3] for f in fs])
        d = np.array([f.ego2global[:2, 0] for f in fs])
        ax.plot(p[:, 0], p[:, 1], '-', color='0.5')
        step = max(1.0, float(np.hypot(*(p.max(0) - p.min(0)))) / 15)
        k = slice(None, None, max(1, len(fs) // 15))     # about 15 arrows, each along the ego's +x
        ax.quiver(p[k, 0], p[k, 1], d[k, 0] * step, d[k, 1] * step, angles='xy', scale_units='xy', scale=1,
                  color='tab:blue', width=0.006)
        ax.plot(*p[0], 'go', label='first (by timestamp)')
        ax.set_aspect('equal')
        ax.set_title(f'{scene}: ego path, arrows = ego +x', fontsize=9)
        ax.legend(fontsize=7)
    return _fig_bytes(fig)


def markdown(report: dict, info_file: str) -> str:
    """The human-readable report."""
    lines = [f'# check_data: {info_file}', '', f'{report["frames"]} frames, {len(report["cameras"])} scene(s), '
             f'**{report["warnings"]} warning(s)**.', '']
    for level, title in (('warn', 'Warnings'), ('info', 'Notes')):
        rows = [f for f in report['findings'] if f['level'] == level]
        if rows:
            lines += [f'## {title}', ''] + [f'- [{f["check"]}] {f["where"]}: {f["message"]}' for f in rows] + ['']
    for scene, table in report['cameras'].items():
        lines += [f'## Cameras of {scene} (ego frame, first frame)', '',
                  '| camera | x | y | z | heading | pitch | hfov | down vs ego -z | vs outward | name implies |',
                  '|---|---|---|---|---|---|---|---|---|---|']
        for r in table:
            def f(v, fmt='.2f'):
                return '-' if v is None else format(v, fmt)
            lines.append(f'| {r["camera"]} | {f(r["x"])} | {f(r["y"])} | {f(r["z"])} | {f(r["heading"], ".1f")} | '
                         f'{f(r["pitch"], ".1f")} | {f(r["hfov"], ".1f")} | {f(r["down_from_ego_down"], ".1f")} | '
                         f'{f(r["from_outward"], ".1f")} | {f(r["name_heading"], ".0f")} |')
        lines.append('')
    lines += ['Angles in degrees (heading 0 = ego +x, 90 = ego +y), positions in metres. Figures: rig_bev.png, '
              'rig_side.png, trajectory.png.', '']
    return '\n'.join(lines)


def write_report(report: dict, frames: Sequence[FrameRec], out_dir: str, info_file: str,
                 cfg: CheckConfig | None = None) -> list[str]:
    """Write ``report.json``, ``report.md`` and the PNGs into ``out_dir`` (atomically); returns the paths."""
    cfg = cfg or CheckConfig()
    first = frames[0]
    paths = {name: os.path.join(out_dir, name) for name in
             ('report.json', 'report.md', 'rig_bev.png', 'rig_side.png', 'trajectory.png')}
    write_json(paths['report.json'], dict(report, info_file=info_file))
    with atomic_path(paths['report.md'], 'w') as fh:
        fh.write(markdown(report, info_file))
    write_bytes(paths['rig_bev.png'], rig_bev_png(first))
    write_bytes(paths['rig_side.png'], rig_side_png(first, cfg))
    write_bytes(paths['trajectory.png'], trajectory_png(frames))
    return list(paths.values())


def summary_lines(report: dict) -> list[str]:
    """The console summary: one line per warning, then the count."""
    out = [f'WARNING [{f["check"]}] {f["where"]}: {f["message"]}' for f in report['findings'] if f['level'] == 'warn']
    return out + [f'{report["warnings"]} warning(s) over {report["frames"]} frames'
                  + ('' if report['warnings'] else ': nothing found off')]

