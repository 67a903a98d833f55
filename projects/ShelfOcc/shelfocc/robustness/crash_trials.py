"""Crashes while running, against the real tools: ``kill -9`` at random moments of a run, each
followed by a resume (:func:`kill_trials`), and a full disk (ENOSPC) from each write of a label run
on (:func:`enospc_sweep`). Both compare the resumed output with an uninterrupted run
(:func:`~shelfocc.robustness.fault_outputs.compare_outputs`)."""
from __future__ import annotations

import contextlib
import errno
import glob
import os
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass

import numpy as np

from shelfocc.robustness.fault_harness import ENV, Workspace, error_line, run_inprocess, run_subprocess
from shelfocc.robustness.fault_outputs import broken_outputs, compare_outputs, label_files, labels_byte_identical


def _phase(out: str, label_sub: str = '') -> str:
    """Where a killed run stood: nothing written, status only, some labels, or complete."""
    if not os.path.isdir(out):
        return 'before any output'
    if os.path.isfile(os.path.join(out, label_sub, 'meta.json')):
        return 'after the last write'
    n = len(label_files(os.path.join(out, label_sub)))
    caches = len(glob.glob(os.path.join(out, 'cache', '**', '*.*'), recursive=True))
    if n:
        return 'while writing labels'
    if caches:
        return 'while writing caches'
    return 'before the first cache or label file'


@dataclass
class KillTrial:
    trial: int
    kill_at_s: float
    killed: bool
    phase: str
    resume_rc: int
    identical: bool
    bytes_identical: bool
    diffs: list

    def to_dict(self) -> dict:
        return dict(self.__dict__)


def kill_trials(ws: Workspace, tool: str, argv_for: Callable[[str], list], ref: str, trials: int,
                seed: int = 0, label_sub: str = '', caches: Sequence[str] = (),
                log: Callable[[str], None] = print,
                triggers: Sequence[Callable[[str], bool]] | None = None, window: str = 'work') -> dict:
    """``trials`` runs of ``tool`` killed with SIGKILL at a random moment, each resumed to the end
    and compared with the reference output ``ref`` (:func:`compare_outputs`).

    ``argv_for(out)`` gives the command line of a run writing to ``out``. The moment is uniform over
    a timing run's wall time (measured here): with ``window='work'`` from the moment its first status
    record appeared (the interpreter start and imports excluded), with ``'run'`` from the start; with ``triggers``,
    trial ``i`` is killed instead as soon as ``triggers[i % len(triggers)](out)`` holds (polled every
    5 ms), e.g. when its first label file appears.
    """
    script = os.path.join(ws.tools_dir, tool + '.py')
    timing = os.path.join(ws.root, 'kill', tool, 'timing')
    t0 = time.perf_counter()
    os.makedirs(os.path.dirname(timing), exist_ok=True)
    err = open(timing + '.stderr', 'w+')    # a file, not a pipe: a chatty tool never blocks on it
    p = subprocess.Popen([sys.executable, script, *argv_for(timing)], stdout=subprocess.DEVNULL,
                         stderr=err, text=True, env=dict(os.environ, **ENV))
    first = None                     # when the first status record appeared: the work begins
    while p.poll() is None:
        if first is None and glob.glob(os.path.join(timing, 'status', '*.json')):
            first = time.perf_counter() - t0
        time.sleep(0.005)
    wall = time.perf_counter() - t0
    err.seek(0)
    tail = err.read()[-2000:]
    err.close()
    if p.returncode != 0:
        raise RuntimeError(f'{tool} timing run failed: {tail}')
    lo = 0.02 * wall if window == 'run' or first is None else first
    rng = np.random.default_rng(seed)
    rows = []
    for i in range(trials):
        out = os.path.join(ws.root, 'kill', tool, f'trial{i:02d}')
        at = float(rng.uniform(lo, wall))
        p = subprocess.Popen([sys.executable, script, *argv_for(out)], stdout=subprocess.DEVNULL,
                             stderr=subprocess.DEVNULL, env=dict(os.environ, **ENV), start_new_session=True)
        if triggers:
            t_start, cond = time.perf_counter(), triggers[i % len(triggers)]
            while p.poll() is None and not cond(out):
                time.sleep(0.005)
            at = time.perf_counter() - t_start
        killed = p.poll() is None
        if killed:
            try:
                p.wait(timeout=0 if triggers else at)
                killed = False
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait()
        phase = _phase(out, label_sub) if killed else 'finished before the kill'
        r2 = run_subprocess(script, argv_for(out))
        diffs = [f'resume exit {r2.rc}: {r2.stderr.strip()[-300:]}'] if r2.rc != 0 else []
        diffs += compare_outputs(out, ref, label_sub, caches)
        row = KillTrial(i, round(at, 2), killed, phase, r2.rc, not diffs, labels_byte_identical(out, ref, label_sub),
                        diffs)
        rows.append(row)
        log(f'  {tool} trial {i:2d}: kill at {at:5.2f} s ({phase}) -> resume exit {r2.rc}, '
            f'{"identical" if row.identical else "DIFFERENT: " + "; ".join(diffs[:3])}')
        shutil.rmtree(out, ignore_errors=True)
    phases: dict = {}
    for row in rows:
        phases[row.phase] = phases.get(row.phase, 0) + 1
    return dict(tool=tool, trials=trials, killed=sum(r.killed for r in rows),
                identical=sum(r.identical for r in rows), bytes_identical=sum(r.bytes_identical for r in rows),
                reference_wall_s=round(wall, 2), window_s=[round(lo, 2), round(wall, 2)], phases=phases,
                rows=[r.to_dict() for r in rows])


class _FullDisk:
    """A file object whose ``write`` stores half of the data, then raises ENOSPC."""

    def __init__(self, f):
        self._f = f

    def write(self, data):
        self._f.write(data[:len(data) // 2])
        self._f.flush()
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    def __getattr__(self, name):
        return getattr(self._f, name)


@contextlib.contextmanager
def disk_full_from(nth: int, seen: list) -> Iterator[None]:
    """Within the block, the ``nth`` atomic write of :mod:`shelfocc.fileio` (0-based) and every
    later one fail with ENOSPC after writing half their bytes; ``seen`` collects the paths written."""
    from shelfocc.fileio import files
    real = files.atomic_path

    @contextlib.contextmanager
    def full(path, mode='wb'):
        seen.append(path)
        with real(path, mode) as f:
            yield _FullDisk(f) if len(seen) > nth else f

    files.atomic_path = full
    try:
        yield
    finally:
        files.atomic_path = real


def enospc_sweep(ws: Workspace, ref: str, pick: Callable[[list], list] | None = None,
                 log: Callable[[str], None] = print) -> dict:
    """A full disk at each atomic write of a label run in turn (``create_shelfocc_labels.main`` in this
    process): the run must fail with an error naming the path being written, leave no file under a
    final name that does not read back, and a resume with space again must give the reference.

    ``pick(paths)``: the indices of the writes to try, from the paths an undisturbed run writes in
    order (default: every one)."""
    script = os.path.join(ws.tools_dir, 'create_shelfocc_labels.py')
    seen: list = []
    with disk_full_from(10 ** 9, seen):
        r = run_inprocess(script, ws.label_args(os.path.join(ws.root, 'enospc', 'count')))
    if r.rc != 0:
        raise RuntimeError(f'label run failed: {r.stderr[-2000:]}')
    writes = len(seen)
    rows = []
    for n in (range(writes) if pick is None else pick(list(seen))):
        out = os.path.join(ws.root, 'enospc', f'w{n:03d}')
        paths: list = []
        with disk_full_from(n, paths):
            r = run_inprocess(script, ws.label_args(out))
        problems = []
        target = paths[n] if n < len(paths) else '?'
        if r.rc == 0:
            problems.append('exit 0 on a full disk')
        if 'Traceback (most recent call last)' in r.stderr:
            problems.append('traceback printed')
        if not any(p in r.stderr for p in paths[n:]):
            problems.append('no error names a path being written')
        problems += broken_outputs(out)
        r2 = run_inprocess(script, ws.label_args(out))
        if r2.rc != 0:
            problems.append(f'resume exit {r2.rc}')
        problems += [f'resume: {d}' for d in compare_outputs(out, ref)]
        rows.append(dict(write=n, path=os.path.relpath(target, out) if target != '?' else target, rc=r.rc,
                         message=(error_line(r.stderr, out) or '').replace(out, '<out>'), problems=problems))
        if problems:
            log(f'  ENOSPC at write {n} ({rows[-1]["path"]}): {"; ".join(problems[:3])}')
        shutil.rmtree(out, ignore_errors=True)
    return dict(writes=writes, tried=len(rows), handled=sum(not r['problems'] for r in rows), rows=rows)


def _running_worker(out: str, driver: int) -> int | None:
    """The pid of a worker process (not ``driver``) that a status record under ``out`` shows running a scene."""
    import json
    for p in glob.glob(os.path.join(out, 'status', '*.json')):
        try:
            with open(p) as f:
                st = json.load(f)
        except (OSError, ValueError):
            continue
        if st.get('state') == 'running' and st.get('pid') not in (None, driver):
            return int(st['pid'])
    return None


def ray_worker_kills(ws: Workspace, argv_for: Callable[[str], list], ref: str, trials: int,
                     label_sub: str = 'labels', timeout: float = 600, log: Callable[[str], None] = print) -> dict:
    """``trials`` runs of ``tools/run_pipeline.py --launcher ray`` in which the Ray worker process
    running a scene is killed with SIGKILL as soon as its status record says ``running``; the launcher
    must replace the actor, retry the scene and finish with the output of an uninterrupted run."""
    script = os.path.join(ws.tools_dir, 'run_pipeline.py')
    rows = []
    for i in range(trials):
        out = os.path.join(ws.root, 'ray_kill', f'trial{i:02d}')
        p = subprocess.Popen([sys.executable, script, *argv_for(out)], stdout=subprocess.DEVNULL,
                             stderr=subprocess.PIPE, text=True, env=dict(os.environ, **ENV), start_new_session=True)
        victim, t0 = None, time.perf_counter()
        while p.poll() is None and victim is None and time.perf_counter() - t0 < timeout:
            victim = _running_worker(out, p.pid)
            time.sleep(0.005)
        if victim is not None:
            with contextlib.suppress(ProcessLookupError):
                os.kill(victim, signal.SIGKILL)
        try:
            _, err = p.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGKILL)
            _, err = p.communicate()
        diffs = [f'exit {p.returncode}: {err.strip()[-300:]}'] if p.returncode != 0 else []
        diffs += compare_outputs(out, ref, label_sub)
        from shelfocc.runs import read_status
        attempts = {s: (read_status(out, s) or {}).get('attempt') for s in ws.scenes}
        rows.append(dict(trial=i, killed_pid=victim is not None, rc=p.returncode, identical=not diffs, diffs=diffs,
                         attempts=attempts))
        log(f'  ray trial {i}: worker {"killed" if victim else "NOT killed"} -> exit {p.returncode}, '
            f'{"identical" if not diffs else "DIFFERENT: " + "; ".join(diffs[:3])}')
        shutil.rmtree(out, ignore_errors=True)
    return dict(tool='run_pipeline --launcher ray', trials=trials, killed=sum(r['killed_pid'] for r in rows),
                retried=sum(any((a or 0) >= 2 for a in r['attempts'].values()) for r in rows),
                identical=sum(r['identical'] for r in rows), rows=rows)
