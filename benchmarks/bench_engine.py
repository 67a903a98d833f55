#!/usr/bin/env python
"""Label-engine speed and peak memory: a whole label run, process start to exit.

For each (frames, depth-map resolution) case, generates a synthetic 6-camera sequence with the
simulated foundation model (cached under --work-dir), then times
``tools/create_shelfocc_labels.py`` in a fresh process (loading, fusion, filtering, voxelization,
visibility and writing) after one warm-up run that fills numba's compile cache, and reads the
child's peak RSS. Prints one row per case and writes the rows to results/bench_engine.json
(``--results``, ``--no-results``; see shelfocc.results).

    python benchmarks/bench_engine.py                      # 10/20/40 frames at 225x400, 40 at 450x800
    python benchmarks/bench_engine.py --cases 40x225x400

On the same input the 0.1.0 computation (``--release-0.1.0``: ``labelgen.ablations.RELEASE_0_1_0``) is
timed too, and the ratio printed (``--no-baseline`` skips it); ``--opt-in`` also times the opt-in dynamic-object
handling (``--motion-split --tracking``), the ratio being the default's time over its. ``--repeat N`` (default 3)
times each configuration N times, the configurations taking turns (default, 0.1.0, default, ...), and gives the medians
(the ratio: the median of the rounds' ratios), for a machine whose speed drifts.

``--baseline-rev REV [REV ...]`` also times the label tool of earlier git revisions on the same input (the code
as it was, e.g. the commit before an issue's work, for a "within 1.5x of its time before" criterion), each from a
git worktree of its own under ``--work-dir``/revs, in turn with the others; ``default_over_this`` is again the
default's time over its.

    python benchmarks/bench_engine.py --cases 40x225x400 --baseline-rev 3facb69 --results results/bench_engine_revs.json
"""
import argparse
import os
import shutil
import subprocess
import sys
import time

import numpy as np

from shelfocc.results import Recorder, add_arguments

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
#: the configurations timed beside the default: key -> (the rows' ``config``, the printed name, the label tool's
#: arguments)
_CONFIGS = {'v010': ('0.1.0 (--release-0.1.0)', '0.1.0', ['--release-0.1.0']),
            'opt_in': ('--motion-split --tracking (opt-in)', 'opt-in', ['--motion-split', '--tracking'])}


# runs a tool as __main__ and reports its own peak RSS (KiB) on the last line of stderr
_WRAP = ("import resource, runpy, sys; tool = sys.argv[1]; sys.argv = sys.argv[1:]\n"
         "try:\n    runpy.run_path(tool, run_name='__main__')\nexcept SystemExit as e:\n"
         "    assert not e.code, e.code\n"
         "r = resource.getrusage(resource.RUSAGE_SELF)\n"
         "print(r.ru_utime + r.ru_stime, r.ru_maxrss, file=sys.stderr)")


def run(cmd, env=None):
    """``(wall seconds, CPU seconds, peak RSS in KiB)`` of ``python tool args...`` in a fresh process."""
    t0 = time.perf_counter()
    r = subprocess.run([cmd[0], '-c', _WRAP] + cmd[1:], check=True, env=env, stdout=subprocess.DEVNULL,
                       stderr=subprocess.PIPE, text=True)
    cpu, rss = r.stderr.strip().splitlines()[-1].split()
    return time.perf_counter() - t0, float(cpu), int(rss)


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('--work-dir', default='work_dirs/bench_engine')
    p.add_argument('--cases', nargs='+', default=['10x225x400', '20x225x400', '40x225x400', '40x450x800'],
                   help='FRAMESxHxW of the depth/semantic maps')
    p.add_argument('--threads', type=int, default=None, help='NUMBA_NUM_THREADS for the label run')
    p.add_argument('--no-octomap', action='store_true', help='skip the OctoMap comparison')
    p.add_argument('--static-fusion', nargs='+', default=['raycount'], choices=['raycount', 'tsdf'],
                   help='static fusions to time (each case runs them one after the other, same input)')
    p.add_argument('--repeat', type=int, default=3,
                   help='timed runs per configuration, taken in turns (the rows give their medians)')
    p.add_argument('--no-baseline', action='store_true',
                   help="do not also time 0.1.0's computation (--release-0.1.0)")
    p.add_argument('--opt-in', action='store_true',
                   help='also time the opt-in dynamic-object handling (--motion-split --tracking)')
    p.add_argument('--baseline-rev', nargs='+', default=[], metavar='REV',
                   help="also time these git revisions' label tool (a worktree each under --work-dir/revs)")
    add_arguments(p, 'bench_engine')
    args = p.parse_args()
    recorder = Recorder(args)
    revs = {f'rev_{sha}': path for sha, path in (worktree(r, args.work_dir) for r in args.baseline_rev)}
    rows = []
    env = dict(os.environ)
    if args.threads:
        env['NUMBA_NUM_THREADS'] = str(args.threads)
    print(f'cpus: {os.cpu_count()}  threads: {env.get("NUMBA_NUM_THREADS", "all")}')
    print(f'{"frames":>6} {"map":>9} {"fusion":>8} {"rays (M)":>9} {"wall (s)":>8} {"CPU (s)":>8} '
          f'{"peak RSS (GiB)":>15} {"OctoMap static (s)":>18}')
    for case in args.cases:
        frames, h, w = (int(v) for v in case.split('x'))
        seq = os.path.join(args.work_dir, f'seq_{frames}_{h}x{w}')
        os.makedirs(args.work_dir, exist_ok=True)
        cfg = os.path.join(args.work_dir, f'synthetic_{frames}_{h}x{w}.py')
        with open(cfg, 'w') as f:
            f.write(f'num_frames = {frames}\nmap_hw = ({h}, {w})\nimage_hw = ({2 * h}, {2 * w})\n')
        subprocess.run([sys.executable, os.path.join(REPO, 'tools', 'make_synthetic.py'), '--out-dir', seq,
                        '--config', cfg, '--quiet'], check=True, stdout=subprocess.DEVNULL)
        # (static fusion, configuration): '' the default, else a key of _CONFIGS
        runs = [(f, '') for f in args.static_fusion]
        at = args.static_fusion.index('raycount') + 1 if 'raycount' in args.static_fusion else 0
        for cfg_key in (['opt_in'] if args.opt_in else []) + ([] if args.no_baseline else ['v010']) + list(revs):
            runs.insert(at, ('raycount', cfg_key))
        cmds = {}
        for fusion, cfg_key in runs:
            tag = ('' if fusion == 'raycount' else f'_{fusion}') + (f'_{cfg_key}' if cfg_key else '')  # rev_<sha>
            out = os.path.join(args.work_dir, f'labels_{frames}_{h}x{w}{tag}')
            cmd = [sys.executable, os.path.join(REPO, 'tools', 'create_shelfocc_labels.py'), '--data-root', seq,
                   '--info-file', os.path.join(seq, 'infos', 'shelfocc_synthetic_infos.pkl'),
                   '--depth-root', os.path.join(seq, 'depth', 'sim'),
                   '--semantic-root', os.path.join(seq, 'semantics', 'sim'), '--out-dir', out, '--quiet',
                   '--overwrite'] + ([] if fusion == 'raycount' else ['--static-fusion', fusion])
            run_env = env
            if cfg_key in revs:  # the revision's own tool and package
                cmd[1] = os.path.join(revs[cfg_key], 'tools', 'create_shelfocc_labels.py')
                pkg = os.path.join(revs[cfg_key], 'projects', 'ShelfOcc')
                run_env = dict(env, PYTHONPATH=os.pathsep.join([pkg] + env.get('PYTHONPATH', '').split(os.pathsep)))
            cmds[fusion, cfg_key] = (out, cmd + (_CONFIGS[cfg_key][2] if cfg_key in _CONFIGS else []), run_env)
            run(cmds[fusion, cfg_key][1], run_env)  # warm numba's cache
        # the configurations take turns, one timed run each per round: a drift of the machine's speed (a shared
        # host's varies by tens of percent within minutes) then reaches every configuration alike
        times = {key: [] for key in runs}
        for _ in range(max(1, args.repeat)):
            for key in runs:
                shutil.rmtree(cmds[key][0], ignore_errors=True)
                times[key].append(run(cmds[key][1], cmds[key][2]))
        default = times.get(('raycount', ''))
        for (fusion, cfg_key), ts in times.items():
            secs, cpu = float(np.median([t[0] for t in ts])), float(np.median([t[1] for t in ts]))
            peak = max(t[2] for t in ts)
            rays = frames * 6 * h * w / 1e6
            octo = (None if args.no_octomap or fusion != 'raycount' or cfg_key
                    else octomap_seconds(seq, cmds[fusion, cfg_key][0]))
            shown = ('' if args.no_octomap or cfg_key or fusion != 'raycount' else 'n/a (no pyoctomap)'
                     if octo is None else f'{octo:.1f}')
            ratio = None
            if cfg_key and default:  # per round, the default over this configuration; their median
                ratio = float(np.median([a[0] / b[0] for a, b in zip(default, ts)]))
            short = (_CONFIGS[cfg_key][1] if cfg_key in _CONFIGS else cfg_key[4:]) if cfg_key else ''
            shown_ratio = f'  (default / {short}: {ratio:.2f}x)' if ratio else ''
            print(f'{frames:>6} {h:>4}x{w:<4} {fusion + (" " + short if short else ""):>8} {rays:>9.1f} {secs:>8.2f} '
                  f'{cpu:>8.2f} {peak / 2**20:>15.2f} {shown:>18}{shown_ratio}', flush=True)
            row = dict(frames=frames, map_hw=[h, w], rays=frames * 6 * h * w, wall_s=secs, cpu_s=cpu,
                       peak_rss_gib=peak / 2**20, octomap_static_s=octo)
            if len(ts) > 1:
                row.update(repeat=len(ts), wall_s_runs=[round(t[0], 3) for t in ts])
            if fusion != 'raycount':  # rows of the default keep their old keys
                row['static_fusion'] = fusion
            if cfg_key:
                row['config'] = (_CONFIGS[cfg_key][0] if cfg_key in _CONFIGS
                                 else f'commit {cfg_key[4:]} (--baseline-rev)')
                if cfg_key in revs:
                    row['revision'] = cfg_key[4:]
                if ratio:
                    row['default_over_this'] = ratio
            rows.append(row)
    import numba
    recorder.save(dict(cameras=6, threads=env.get('NUMBA_NUM_THREADS', 'all'), rows=rows,
                       numba=numba.__version__))


def worktree(rev, work_dir):
    """``(12-digit sha, path)`` of a git worktree of revision ``rev`` of this repository under ``work_dir``/revs
    (made once, then reused)."""
    try:
        sha = subprocess.run(['git', '-C', REPO, 'rev-parse', '--short=12', f'{rev}^{{commit}}'], check=True,
                             capture_output=True, text=True).stdout.strip()
    except subprocess.CalledProcessError as e:
        raise SystemExit(f'--baseline-rev {rev}: not a commit of this repository ({e.stderr.strip()})') from e
    path = os.path.abspath(os.path.join(work_dir, 'revs', sha))
    if not os.path.isfile(os.path.join(path, 'tools', 'create_shelfocc_labels.py')):
        os.makedirs(os.path.dirname(path), exist_ok=True)
        subprocess.run(['git', '-C', REPO, 'worktree', 'add', '--force', '--detach', path, sha], check=True,
                       stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return sha, path


def octomap_seconds(seq, out):
    """Seconds OctoMap's insertPointCloud would need for the run's static rays (pyoctomap).

    Inserts the static rays of the first frame's cameras, one scan per camera, into an OcTree of the
    same resolution and extrapolates its rate to all static rays of the sequence.
    """
    try:
        import pyoctomap
    except ImportError:
        return None
    import json

    from shelfocc.fileio.infos import group_scenes, load_infos
    from shelfocc.labelgen.config import build_config
    from shelfocc.labelgen.labeler import SceneLabeler
    _, infos = load_infos(os.path.join(seq, 'infos', 'shelfocc_synthetic_infos.pkl'))
    scenes = group_scenes(infos, seq)
    engine = SceneLabeler(build_config(), os.path.join(seq, 'depth', 'sim'), os.path.join(seq, 'semantics', 'sim'))
    frame = next(iter(scenes.values()))[0]
    n = 0
    secs = 0.0
    tree = pyoctomap.OcTree(0.4)
    for cam in frame.cameras:
        v = engine.load_view(frame, cam)
        pts = v.points[~v.dynamic].astype(np.float64)
        t0 = time.perf_counter()
        tree.insertPointCloud(pts, v.origin, max_range=-1.0, lazy_eval=False, discretize=False)
        secs += time.perf_counter() - t0
        n += len(pts)
    total = 0
    for name in scenes:
        with open(os.path.join(out, 'status', f'{name}.json')) as f:
            total += next(iter(json.load(f)['frame_stats'].values()))['static_points']
    return total / (n / secs)



if __name__ == '__main__':
    main()
