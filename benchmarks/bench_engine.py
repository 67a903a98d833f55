#!/usr/bin/env python
"""Label-engine speed and peak memory: a whole label run, process start to exit.

For each (frames, depth-map resolution) case, generates a synthetic 6-camera sequence with the
simulated foundation model (cached under --work-dir), then times
``tools/create_shelfocc_labels.py`` in a fresh process (loading, fusion, filtering, voxelization,
visibility and writing) after one warm-up run that fills numba's compile cache, and reads the
child's peak RSS. Prints one row per case.

    python benchmarks/bench_engine.py                      # 10/20/40 frames at 225x400, 40 at 450x800
    python benchmarks/bench_engine.py --cases 40x225x400
"""
import argparse
import os
import shutil
import subprocess
import sys
import time

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


# runs a tool as __main__ and reports its own peak RSS (KiB) on the last line of stderr
_WRAP = ("import resource, runpy, sys; tool = sys.argv[1]; sys.argv = sys.argv[1:]\n"
         "try:\n    runpy.run_path(tool, run_name='__main__')\nexcept SystemExit as e:\n"
         "    assert not e.code, e.code\n"
         "print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss, file=sys.stderr)")


def run(cmd, env=None):
    """``(seconds, peak RSS in KiB)`` of ``python tool args...`` in a fresh process."""
    t0 = time.perf_counter()
    r = subprocess.run([cmd[0], '-c', _WRAP] + cmd[1:], check=True, env=env, stdout=subprocess.DEVNULL,
                       stderr=subprocess.PIPE, text=True)
    return time.perf_counter() - t0, int(r.stderr.strip().splitlines()[-1])


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('--work-dir', default='work_dirs/bench_engine')
    p.add_argument('--cases', nargs='+', default=['10x225x400', '20x225x400', '40x225x400', '40x450x800'],
                   help='FRAMESxHxW of the depth/semantic maps')
    p.add_argument('--threads', type=int, default=None, help='NUMBA_NUM_THREADS for the label run')
    args = p.parse_args()
    env = dict(os.environ)
    if args.threads:
        env['NUMBA_NUM_THREADS'] = str(args.threads)
    print(f'cpus: {os.cpu_count()}  threads: {env.get("NUMBA_NUM_THREADS", "all")}')
    print(f'{"frames":>6} {"map":>9} {"rays (M)":>9} {"seconds":>8} {"peak RSS (GiB)":>15}')
    for case in args.cases:
        frames, h, w = (int(v) for v in case.split('x'))
        seq = os.path.join(args.work_dir, f'seq_{frames}_{h}x{w}')
        subprocess.run([sys.executable, os.path.join(REPO, 'tools', 'make_synthetic.py'), '--out-dir', seq,
                        '--frames', str(frames), '--map-hw', str(h), str(w), '--image-hw', str(2 * h), str(2 * w),
                        '--quiet'], check=True, stdout=subprocess.DEVNULL)
        out = os.path.join(args.work_dir, f'labels_{frames}_{h}x{w}')
        cmd = [sys.executable, os.path.join(REPO, 'tools', 'create_shelfocc_labels.py'), '--data-root', seq,
               '--info-file', os.path.join(seq, 'infos', 'shelfocc_synthetic_infos.pkl'),
               '--depth-root', os.path.join(seq, 'depth', 'sim'),
               '--semantic-root', os.path.join(seq, 'semantics', 'sim'), '--out-dir', out, '--quiet',
               '--overwrite']
        run(cmd, env)  # warm numba's cache
        shutil.rmtree(out, ignore_errors=True)
        secs, peak = run(cmd, env)
        rays = frames * 6 * h * w / 1e6
        print(f'{frames:>6} {h:>4}x{w:<4} {rays:>9.1f} {secs:>8.2f} {peak / 2**20:>15.2f}', flush=True)


if __name__ == '__main__':
    main()
