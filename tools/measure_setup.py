#!/usr/bin/env python
"""Time and size the Quick start as a new user meets it: a fresh copy of the tree, a fresh venv.

1. exports the committed tree (``git archive HEAD``: what a fresh clone has, no caches, no
   work_dirs, no uncommitted edits) to ``<work-dir>/clone`` and links ``<work-dir>/shared`` to this
   checkout's ``../shared`` when it exists (prebuilt wheels, real-data fixtures), as the project's
   machines lay them out;
2. makes a venv ``<work-dir>/clone/.venv`` with ``--python`` (default: this interpreter);
3. runs ``make demo`` there (light install, cold numba cache, the demo), then ``make test``
   (full install, lint, the whole test suite), then what a second ``make test`` does before its
   tests, ``make setup-full lint``, with nothing changed (the set-up steps are skipped by their
   stamps), each timed by wall clock;
4. measures the disk of the demo outputs (``work_dirs/demo``) and of the venv, counts pip ``ERROR``
   lines in every output, and records the pytest summary line;
5. writes ``results/setup.json`` (only for a run with the default arguments, ``--work-dir`` aside;
   see shelfocc.results) and re-renders the README blocks.

Nothing of this checkout is changed except ``results/setup.json`` and the READMEs. It needs the
package index (or local wheels) that pip is configured with, and an hour or more on a small machine.

    python tools/measure_setup.py --work-dir /tmp/shelfocc_setup
"""
import argparse
import os
import re
import shutil
import subprocess
import sys
import time

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('--work-dir', required=True, help='scratch folder (the clone and its venv go here)')
    p.add_argument('--python', default=sys.executable, help='interpreter the venv is made with')
    from shelfocc.results import add_arguments
    add_arguments(p, 'setup')
    return p.parse_args(argv)


def du(path):
    """Bytes under ``path`` (files only, links not followed)."""
    total = 0
    for root, _, files in os.walk(path):
        for f in files:
            fp = os.path.join(root, f)
            if not os.path.islink(fp):
                total += os.lstat(fp).st_size
    return total


def timed(cmd, cwd, log):
    """Run ``cmd`` (a shell line) in ``cwd``, output to ``log`` and the console; ``(seconds, rc, text)``."""
    print(f'$ {cmd}', flush=True)
    t = time.perf_counter()
    with open(log, 'w') as fh, subprocess.Popen(cmd, shell=True, cwd=cwd, stdout=subprocess.PIPE,
                                               stderr=subprocess.STDOUT, text=True, bufsize=1) as proc:
        lines = []
        for line in proc.stdout:
            fh.write(line)
            lines.append(line)
            if 'ERROR' in line or line.startswith(('[', '$', 'done')) or 'passed' in line:
                sys.stdout.write('  ' + line)
        rc = proc.wait()
    return time.perf_counter() - t, rc, ''.join(lines)


def pip_errors(text):
    return [ln for ln in text.splitlines() if re.match(r'\s*ERROR[: ]', ln)]


def main(argv=None):
    args = parse_args(argv)
    from shelfocc.results import Recorder
    recorder = Recorder(args, argv)
    work = os.path.abspath(args.work_dir)
    clone = os.path.join(work, 'clone')
    if os.path.exists(clone):
        shutil.rmtree(clone)
    os.makedirs(clone)
    import io
    import tarfile
    tar = subprocess.run(['git', 'archive', '--format=tar', 'HEAD'], cwd=REPO, capture_output=True, check=True)
    with tarfile.open(fileobj=io.BytesIO(tar.stdout)) as tf:
        tf.extractall(clone, filter='data')
    shared = os.path.join(os.path.dirname(REPO), 'shared')
    link = os.path.join(work, 'shared')
    if os.path.isdir(shared) and not os.path.exists(link):
        os.symlink(shared, link)
    subprocess.run([args.python, '-m', 'venv', os.path.join(clone, '.venv')], check=True)
    py = os.path.join(clone, '.venv', 'bin', 'python')
    version = subprocess.run([py, '-c', 'import platform; print(platform.python_version())'],
                             capture_output=True, text=True, check=True).stdout.strip()
    steps = {}
    for name, target in (('demo', 'demo'), ('test', 'test'), ('setup_again', 'setup-full lint')):
        secs, rc, text = timed(f'make {target} PYTHON=.venv/bin/python', clone, os.path.join(work, f'{name}.log'))
        summary = [ln for ln in text.splitlines() if re.search(r'\d+ (passed|failed)', ln)]
        installs = len(re.findall(r'-m pip install', text))
        failed = re.findall(r'^FAILED (\S+)', text, re.M)
        steps[name] = dict(seconds=secs, returncode=rc, pip_error_lines=len(pip_errors(text)),
                           pip_installs=installs, pytest_summary=summary[-1].strip('= ') if summary else None,
                           failed_tests=failed)
        print(f'  {name}: {secs:.0f} s, rc {rc}, {installs} pip installs, {len(pip_errors(text))} pip ERROR lines',
              flush=True)
        if name == 'demo':
            steps[name]['outputs_bytes'] = du(os.path.join(clone, 'work_dirs', 'demo'))
    data = dict(python=version, steps=steps, venv_bytes=du(os.path.join(clone, '.venv')),
                clone_bytes_after=du(clone) - du(os.path.join(clone, '.venv')))
    recorder.save(data)
    subprocess.run([sys.executable, os.path.join(REPO, 'tools', 'update_readmes.py')], check=False)
    bad = [n for n, s in steps.items() if s['returncode']]
    return 1 if bad else 0


if __name__ == '__main__':
    sys.exit(main())
