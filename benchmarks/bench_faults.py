"""Reliability in figures: the fault catalogue, kill -9 trials and a full disk, against the real tools.

On a tiny synthetic sequence (``configs/synthetic/tiny.py``, 2 scenes x ``--frames`` keyframes x 2
cameras, simulated foundation-model caches):

* the fault catalogue (:mod:`shelfocc.robustness.faults`): every kind of file a tool reads x every
  damage, each run through the tool that reads it (``tools/<tool>.py`` in a subprocess) and judged by
  :func:`shelfocc.robustness.fault_harness.run_case` (one-line error naming the file, no traceback,
  the right exit code, the other scene finished, no half-written output, a resume after the repair
  gives the reference labels);
* ``--trials`` runs of ``tools/create_shelfocc_labels.py`` and of ``tools/run_pipeline.py`` (local
  launcher; semantics and depth from tiny random models, then labels) killed with SIGKILL at a
  random moment, each resumed and compared with an uninterrupted run;
* a full disk (ENOSPC) at each write of a label run in turn.

    python benchmarks/bench_faults.py [--trials 20] [--frames 2] [--targets depth info ...]

Prints how many cases were tried, handled and lost, and writes results/bench_faults.json (see
shelfocc.results).
"""
from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time

from shelfocc.results import Recorder, add_arguments
from shelfocc.robustness import crash_trials as ct
from shelfocc.robustness import fault_harness as fh
from shelfocc.robustness.faults import TARGETS, catalogue

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(HERE)

INFO = os.path.join('infos', 'shelfocc_synthetic_infos.pkl')


def build_workspace(root: str, frames: int, models: bool = True) -> fh.Workspace:
    """The synthetic inputs, tiny models and the reference label run under ``root``."""
    tools = os.path.join(REPO, 'tools')
    data = os.path.join(root, 'synth')
    r = fh.run_subprocess(os.path.join(tools, 'make_synthetic.py'),
                          ['--out-dir', data, '--config', os.path.join(REPO, 'configs', 'synthetic', 'tiny.py'),
                           '--scenes', '2', '--frames', str(frames), '--quiet'])
    if r.rc != 0:
        raise SystemExit(f'make_synthetic failed: {r.stderr[-2000:]}')
    tiny = None
    if models:
        tiny_dir = os.path.join(root, 'tiny_models')
        r = fh.run_subprocess(os.path.join(tools, 'run_foundation_models.py'), ['make-tiny', '--out-dir', tiny_dir])
        tiny = {k: os.path.join(tiny_dir, k) for k in ('grounding_dino', 'sam', 'depth_anything')} \
            if r.rc == 0 else None
    ws = fh.Workspace(root=root, tools_dir=tools, data_root=data, info_file=os.path.join(data, INFO),
                      depth_root=os.path.join(data, 'depth', 'sim'),
                      semantic_root=os.path.join(data, 'semantics', 'sim'),
                      scenes=['synth-0000', 'synth-0001'], gt_root=os.path.join(data, 'gts'), tiny_models=tiny)
    from shelfocc.converters.nuscenes_converter import CAMERAS
    from shelfocc.robustness.fault_fixtures import nuscenes_tables
    from shelfocc.synthetic.nerfstudio_export import export_scene
    ws.nus_tables = os.path.join(root, 'nus_tables')
    nuscenes_tables(ws.nus_tables, CAMERAS)
    ws.transforms = export_scene(ws.info_file, data, scene=ws.scenes[0], out_path=os.path.join(root, 'transforms.json'))
    ws.ref_out = os.path.join(root, 'ref')
    r = ws.run('create_shelfocc_labels', ws.label_args(ws.ref_out))
    if r.rc != 0:
        raise SystemExit(f'reference run failed: {r.stderr[-2000:]}')
    return ws


CHECKPOINT_CFG = """_base_ = [{tiny!r}]
data_root = {root!r}
cameras = ['CAM_FRONT', 'CAM_BACK_LEFT']
pipe = [dict(type='LoadMultiViewImageFromFiles', to_float32=True, num_views=2),
        dict(type='ShelfOccImageAug', final_dim=(32, 64), test_mode=True),
        dict(type='LoadShelfOccLabels', eval_mask='mask_camera'), dict(type='PackShelfOccInputs', keys=['img'])]
test_dataloader = dict(dataset=dict(data_root=data_root, ann_file='infos/shelfocc_synthetic_infos.pkl', cameras=cameras,
                                    pipeline=pipe, sequence_file='infos/shelfocc_synthetic_infos.pkl'))
test_evaluator = [dict(type='OccupancyMetric')]
custom_hooks = []
"""

MAKE_CHECKPOINT = """
import sys, torch
from mmengine.config import Config
from mmengine.logging import MessageHub
from mmdet3d.registry import MODELS
from mmdet3d.utils import register_all_modules
import shelfocc.mm
register_all_modules(init_default_scope=True)
cfg = Config.fromfile(sys.argv[1])
model = MODELS.build(cfg.model)
hub = MessageHub.get_instance('bench_faults')
hub.update_scalar('train/loss', 0.5)
hub.update_info('iter', 1)
torch.save({'meta': {'epoch': 1, 'iter': 1, 'cfg': cfg.pretty_text}, 'state_dict': model.state_dict(),
            'message_hub': hub.state_dict()}, sys.argv[2])
"""


def checkpoint_env(ws: fh.Workspace) -> str | None:
    """A test config on the synthetic root and an mmengine-style checkpoint of its model for the
    ``checkpoint`` target (``ws.checkpoint_cmd``); returns why not, or None."""
    cfg = os.path.join(ws.root, 'test_cfg.py')
    tiny = os.path.join(REPO, 'configs', 'shelfocc', 'lss-c2h_r18-tiny_1xb1-16e_shelfocc-synth_synth.py')
    with open(cfg, 'w') as f:
        f.write(CHECKPOINT_CFG.format(tiny=tiny, root=ws.data_root + os.sep))
    ck = os.path.join(ws.root, 'model.pth')
    r = subprocess.run([sys.executable, '-c', MAKE_CHECKPOINT, cfg, ck], capture_output=True, text=True)
    if r.returncode != 0:
        return f'no mm stack to build a model ({(r.stderr.strip().splitlines() or ["?"])[-1]})'
    good = ws.run('test', [cfg, ck, '--work-dir', os.path.join(ws.root, 'test_work')])
    if good.rc != 0:
        return f'tools/test.py fails on the good checkpoint: {good.stderr.strip()[-300:]}'
    ws.checkpoint_cmd = [ck, cfg]
    return None


def ray_argv(ws: fh.Workspace, launcher: str):
    """run_pipeline on the simulated caches (labels only), two workers, one retry."""
    def argv(work):
        return ['--data-root', ws.data_root, '--info-file', ws.info_file, '--work-dir', work, '--semantic-root',
                ws.semantic_root, '--depth-root', ws.depth_root, '--quiet', '--max-retries', '1', '--launcher',
                launcher, '--workers', '1', '--num-workers', '2']
    return argv


def pipeline_argv(ws: fh.Workspace, vocab: str):
    def argv(work):
        m = ws.tiny_models
        return ['--data-root', ws.data_root, '--info-file', ws.info_file, '--work-dir', work,
                '--grounding-dino', m['grounding_dino'], '--sam', m['sam'], '--vocabulary', vocab,
                '--depth-model', 'depth-anything', '--depth-checkpoint', m['depth_anything'], '--device', 'cpu',
                '--quiet', '--max-retries', '0']
    return argv


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('--trials', type=int, default=20, help='kill -9 trials per tool')
    p.add_argument('--frames', type=int, default=2, help='keyframes per scene of the synthetic sequence')
    p.add_argument('--ray-trials', type=int, default=3,
                   help='runs of run_pipeline --launcher ray whose scene worker is killed (when Ray is installed)')
    p.add_argument('--flip-seeds', type=int, default=3, help='bit-flip cases per target')
    p.add_argument('--targets', nargs='+', default=None, choices=sorted(TARGETS) + ['cfg_options'],
                   help='only these catalogue targets')
    p.add_argument('--no-models', action='store_true', help='skip the targets and trials that need tiny models')
    p.add_argument('--work-dir', default=None, help='keep the work files here (default: a temporary folder)')
    add_arguments(p, 'bench_faults')
    args = p.parse_args(argv)
    recorder = Recorder(args)
    t_start = time.perf_counter()
    root = args.work_dir or tempfile.mkdtemp(prefix='bench_faults_')
    try:
        ws = build_workspace(root, args.frames, models=not args.no_models)
        cases = catalogue(args.targets, flip_seeds=args.flip_seeds)
        skipped = {}
        if ws.tiny_models is None:
            skipped['cache_meta'] = skipped['image'] = 'no tiny models (transformers missing or --no-models)'
        if args.targets is None or 'checkpoint' in args.targets:
            why = checkpoint_env(ws)
            if why:
                skipped['checkpoint'] = why
        cases = [c for c in cases if c.target not in skipped]
        print(f'fault catalogue: {len(cases)} cases', flush=True)
        results = []
        for c in cases:
            res = fh.run_case(ws, c)
            results.append(res)
            mark = {'handled': 'ok  ', 'lost': 'LOST', 'not_applicable': 'n/a '}[res.outcome]
            print(f'  {mark} {c.name:<36} exit {res.rc}  {res.message[:110]}', flush=True)
            for pr in res.problems:
                print(f'         - {pr[:200]}', flush=True)
        summary = fh.summarize(results)
        print(f'cases tried {summary["tried"]}, handled {summary["handled"]}, lost {summary["lost"]}, '
              f'not applicable {summary["not_applicable"]}', flush=True)

        kills = {}
        if args.trials:
            print(f'kill -9 trials: create_shelfocc_labels x {args.trials}', flush=True)
            kills['create_shelfocc_labels'] = ct.kill_trials(
                ws, 'create_shelfocc_labels', lambda out: ws.label_args(out), ws.ref_out, args.trials, seed=1)
            if ws.tiny_models is not None:
                vocab = os.path.join(root, 'vocab.json')
                with open(vocab, 'w') as f:
                    f.write('{"background": ["sky"], "classes": {"car": ["car"], '
                            '"driveable_surface": ["street"], "vegetation": ["tree"]}}')
                pref = os.path.join(root, 'pipeline_ref')
                r = fh.run_subprocess(os.path.join(ws.tools_dir, 'run_pipeline.py'), pipeline_argv(ws, vocab)(pref))
                if r.rc != 0:
                    raise SystemExit(f'pipeline reference failed: {r.stderr[-2000:]}')
                print(f'kill -9 trials: run_pipeline (semantics, depth, labels; tiny models) x {args.trials}',
                      flush=True)
                kills['run_pipeline'] = ct.kill_trials(
                    ws, 'run_pipeline', pipeline_argv(ws, vocab), pref, args.trials, seed=2, label_sub='labels',
                    caches=('cache/semantics', 'cache/depth'))
        ray_note = None
        if args.ray_trials:
            try:
                import ray  # noqa: F401
            except ImportError:
                ray_note = 'not run: Ray is not installed'
            else:
                print(f'Ray: a scene worker killed with SIGKILL mid-scene x {args.ray_trials}', flush=True)
                rref = os.path.join(root, 'ray_ref')
                r = fh.run_subprocess(os.path.join(ws.tools_dir, 'run_pipeline.py'), ray_argv(ws, 'local')(rref))
                if r.rc != 0:
                    raise SystemExit(f'ray reference failed: {r.stderr[-2000:]}')
                kills['ray'] = ct.ray_worker_kills(ws, ray_argv(ws, 'ray'), rref, args.ray_trials)
        if kills:
            for k in kills.values():
                print(f'{k["tool"]}: {k["identical"]}/{k["trials"]} resumed runs identical '
                      f'({k["killed"]} killed mid-run; {k.get("phases", "")})', flush=True)
        print('full disk (ENOSPC) at each write of a label run', flush=True)
        enospc = ct.enospc_sweep(ws, ws.ref_out)
        print(f'ENOSPC: {enospc["handled"]}/{enospc["tried"]} writes handled', flush=True)
    finally:
        if not args.work_dir:
            shutil.rmtree(root, ignore_errors=True)
    wall = time.perf_counter() - t_start
    note = args.note or f'{wall / 60:.1f} min wall'
    args.note = note
    recorder.save(dict(
        frames=args.frames, scenes=2, cameras=2, catalogue=summary,
        cases=[_portable(r.to_dict(), root) for r in results], skipped_targets=skipped,
        kill_trials={k: _portable(v, root) for k, v in kills.items()},
        **({'ray': ray_note} if ray_note else {}),
        enospc=_portable(enospc, root), wall_s=round(wall, 1)))
    return 1 if summary['lost'] or enospc['handled'] < enospc['tried'] or any(
        k['identical'] < k['trials'] for k in kills.values()) else 0


def _portable(obj, root):
    """``obj`` with the work folder's paths replaced by ``<work>`` (results files hold no local paths)."""
    if isinstance(obj, dict):
        return {k: _portable(v, root) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_portable(v, root) for v in obj]
    if isinstance(obj, str):
        return obj.replace(os.path.realpath(root), '<work>').replace(root, '<work>').replace(REPO, '<repo>')
    return obj


if __name__ == '__main__':
    sys.exit(main())
