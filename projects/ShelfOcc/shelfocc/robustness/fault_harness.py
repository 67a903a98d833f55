"""Running the fault catalogue (:mod:`.faults`) and the crash trials against the real tools.

:class:`Workspace` holds a tiny input root (two scenes) and an uninterrupted reference label run.
:func:`run_case` damages one file, runs the tool that reads it (``tools/<tool>.py``, in a subprocess
or through its ``main(argv)`` in this process), judges what the tool did, restores the file and, where
the damage hit one scene, resumes the run and compares its labels with the reference. A case is

* ``handled``: the tool exited with the right code, printed a one-line error naming the damaged file
  (or option) without a traceback, recorded the scene as failed while the others finished, left no
  temporary or half-written file, and (scene inputs and earlier outputs) a resume after the repair
  gave the reference labels; a damage that may leave a file valid (bit flips) may also give a clean
  successful run;
* ``lost``: anything else (the reasons are listed);
* ``not_applicable``: the damage cannot be made here (a mode-000 file this process can read).

:func:`kill_trials` kills a run with SIGKILL at random moments and resumes it; :func:`enospc_sweep`
makes the disk full at each write of a run in turn. Both compare the resumed output with the
reference (:func:`compare_outputs`: label arrays, ``meta.json`` without its time stamp, the infos,
and the caches of a pipeline run).
"""
from __future__ import annotations

import contextlib
import errno
import glob
import importlib.util
import io
import json
import os
import pickle
import shutil
import signal
import subprocess
import sys
import time
import traceback
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from shelfocc.robustness.faults import TARGETS, Case, apply, restore

ENV = {'NUMBA_NUM_THREADS': '1', 'OMP_NUM_THREADS': '1', 'HF_HUB_OFFLINE': '1', 'TRANSFORMERS_OFFLINE': '1'}


@dataclass
class ToolRun:
    rc: int
    stdout: str
    stderr: str
    seconds: float


@dataclass
class Workspace:
    """A tiny input root of two scenes and its reference label run.

    Attributes:
        root: folder of everything below (case outputs go to ``root/cases``).
        tools_dir: the repository's ``tools/``.
        data_root, info_file, depth_root, semantic_root: the inputs (README "Input contract").
        ref_out: an uninterrupted run of ``create_shelfocc_labels.py`` on them.
        gt_root: Occ3D GT folder for ``eval_labels.py`` (the synthetic GT, or a copy of the reference).
        scenes: the two scene names; faults of one scene's inputs hit the last one.
        tiny_models: folders of tiny random models (``make-tiny``), or None (foundation targets skipped).
        image_size: ``(h, w)`` map size for the foundation-model cache runs.
        runner: ``subprocess`` or ``inprocess`` (``main(argv)`` here).
    """
    root: str
    tools_dir: str
    data_root: str
    info_file: str
    depth_root: str
    semantic_root: str
    scenes: list
    gt_root: str = ''
    ref_out: str = ''
    tiny_models: dict | None = None
    checkpoint_cmd: list | None = None
    runner: str = 'subprocess'
    _n: int = field(default=0, repr=False)

    def fresh(self, name: str) -> str:
        self._n += 1
        path = os.path.join(self.root, 'cases', f'{self._n:03d}_{name.replace("/", "_").replace("#", "_")}')
        os.makedirs(os.path.dirname(path), exist_ok=True)
        return path

    def label_args(self, out: str, info: str | None = None) -> list:
        return ['--data-root', self.data_root, '--info-file', info or self.info_file, '--depth-root',
                self.depth_root, '--semantic-root', self.semantic_root, '--out-dir', out, '--quiet']

    def quality_args(self, labels: str, info: str | None = None) -> list:
        return ['--data-root', self.data_root, '--info-file', info or self.info_file, '--depth-root',
                self.depth_root, '--semantic-root', self.semantic_root, '--labels-root', labels]

    def run(self, tool: str, argv: Sequence[str], timeout: float = 600) -> ToolRun:
        if self.runner == 'inprocess' and tool != 'test':
            return run_inprocess(os.path.join(self.tools_dir, tool + '.py'), list(argv))
        return run_subprocess(os.path.join(self.tools_dir, tool + '.py'), list(argv), timeout)


def run_subprocess(script: str, argv: list, timeout: float = 600) -> ToolRun:
    t0 = time.perf_counter()
    r = subprocess.run([sys.executable, script, *argv], capture_output=True, text=True, timeout=timeout,
                       env=dict(os.environ, **ENV))
    return ToolRun(r.returncode, r.stdout, r.stderr, time.perf_counter() - t0)


_MODULES: dict = {}


def load_tool(script: str):
    """The module of a tool script (loaded once)."""
    if script not in _MODULES:
        name = 'shelfocc_tool_' + os.path.splitext(os.path.basename(script))[0]
        spec = importlib.util.spec_from_file_location(name, script)
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
        _MODULES[script] = mod
    return _MODULES[script]


def run_inprocess(script: str, argv: list) -> ToolRun:
    """``main(argv)`` of a tool with its output captured; an exception it lets out becomes the
    traceback Python would print (exit status 1)."""
    out, err = io.StringIO(), io.StringIO()
    t0 = time.perf_counter()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            rc = load_tool(script).main(argv)
        except SystemExit as e:
            rc = e.code if isinstance(e.code, int) else (0 if e.code is None else 2)
        except Exception:  # what the interpreter would print for an uncaught exception
            err.write(traceback.format_exc())
            rc = 1
    return ToolRun(int(rc or 0), out.getvalue(), err.getvalue(), time.perf_counter() - t0)


# ----------------------------------------------------------------------------- output checks


def label_files(root: str) -> dict:
    """``{rel path: path}`` of every ``labels.npz`` under ``root``."""
    return {os.path.relpath(p, root): p for p in glob.glob(os.path.join(root, '**', 'labels.npz'), recursive=True)}


def temporaries(root: str) -> list:
    return [os.path.join(d, f) for d, _, fs in os.walk(root) for f in fs if f.endswith('.tmp')]


def broken_outputs(root: str) -> list:
    """Files under ``root`` with a final name that do not read back: ``.tmp`` leftovers, label files
    that do not load, JSON that does not parse, pickles that do not load."""
    from shelfocc.fileio import InputError, load_labels
    bad = [f'{p}: temporary file left behind' for p in temporaries(root)]
    for p in label_files(root).values():
        try:
            load_labels(p)
        except InputError as e:
            bad.append(f'{p}: {e}')
    for p in glob.glob(os.path.join(root, '**', '*.json'), recursive=True):
        if not os.path.isfile(p):     # a damage's own directory or link in a file's place
            continue
        try:
            with open(p) as f:
                json.load(f)
        except (OSError, ValueError) as e:
            bad.append(f'{p}: {e}')
    for p in glob.glob(os.path.join(root, '**', '*.pkl'), recursive=True):
        if not os.path.isfile(p):
            continue
        try:
            with open(p, 'rb') as f:
                pickle.load(f)
        except Exception as e:  # noqa: BLE001 - any failure to load is a broken output
            bad.append(f'{p}: {e}')
    return bad


def _same(a, b) -> bool:
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return np.array_equal(np.asarray(a), np.asarray(b))
    return a == b


def _meta(path: str, root: str) -> dict:
    with open(path) as f:
        text = f.read()
    meta = json.loads(text.replace(os.path.abspath(root), '<root>'))
    meta.pop('written', None)
    return meta


def compare_outputs(out: str, ref: str, label_sub: str = '', caches: Sequence[str] = ()) -> list:
    """Differences of a run's output ``out`` from the reference ``ref`` (empty: identical).

    Compared: the set of label files and every array in them, and whether the files are byte-identical;
    ``meta.json`` without ``written`` (paths under each root made equal), ``shelfocc_infos.pkl``; every
    status record ``finished``; the files of each cache folder in ``caches`` (arrays of ``.npz``, bytes
    of others).
    """
    diffs = []
    lo, lr = os.path.join(out, label_sub), os.path.join(ref, label_sub)
    a, b = label_files(lo), label_files(lr)
    if a.keys() != b.keys():
        diffs.append(f'label files differ: {sorted(set(a) ^ set(b))[:6]}')
    for k in sorted(set(a) & set(b)):
        with np.load(a[k]) as za, np.load(b[k]) as zb:
            if za.files != zb.files or not all(np.array_equal(za[n], zb[n]) for n in za.files):
                diffs.append(f'{k}: arrays differ')
    for name in ('meta.json',):
        pa, pb = os.path.join(lo, name), os.path.join(lr, name)
        if not os.path.isfile(pa):
            diffs.append(f'{name} missing')
        elif _meta(pa, out) != _meta(pb, ref):
            diffs.append(f'{name} differs')
    pa, pb = os.path.join(lo, 'shelfocc_infos.pkl'), os.path.join(lr, 'shelfocc_infos.pkl')
    if not os.path.isfile(pa):
        diffs.append('shelfocc_infos.pkl missing')
    else:
        with open(pa, 'rb') as fa, open(pb, 'rb') as fb:
            if not _same(pickle.load(fa), pickle.load(fb)):
                diffs.append('shelfocc_infos.pkl differs')
    for p in glob.glob(os.path.join(out, 'status', '*.json')):
        with open(p) as f:
            if json.load(f).get('state') != 'finished':
                diffs.append(f'{os.path.relpath(p, out)} not finished')
    for sub in caches:
        ca, cb = os.path.join(out, sub), os.path.join(ref, sub)
        fa = {os.path.relpath(p, ca) for p in glob.glob(os.path.join(ca, '**', '*.*'), recursive=True)}
        fb = {os.path.relpath(p, cb) for p in glob.glob(os.path.join(cb, '**', '*.*'), recursive=True)}
        if fa != fb:
            diffs.append(f'{sub}: files differ {sorted(fa ^ fb)[:4]}')
        for rel in sorted(fa & fb - {'meta.json'}):
            if rel.endswith('.npz'):
                with np.load(os.path.join(ca, rel)) as za, np.load(os.path.join(cb, rel)) as zb:
                    same = za.files == zb.files and all(np.array_equal(za[n], zb[n]) for n in za.files)
            else:
                with open(os.path.join(ca, rel), 'rb') as x, open(os.path.join(cb, rel), 'rb') as y:
                    same = x.read() == y.read()
            if not same:
                diffs.append(f'{sub}/{rel} differs')
    for t in temporaries(out):
        diffs.append(f'{t}: temporary file left behind')
    return diffs


def labels_byte_identical(out: str, ref: str, label_sub: str = '') -> bool:
    a, b = label_files(os.path.join(out, label_sub)), label_files(os.path.join(ref, label_sub))
    if a.keys() != b.keys():
        return False
    for k in a:
        with open(a[k], 'rb') as x, open(b[k], 'rb') as y:
            if x.read() != y.read():
                return False
    return True


# ----------------------------------------------------------------------------- the cases


@dataclass
class CaseResult:
    case: str
    target: str
    damage: str
    tool: str
    outcome: str                  #: handled | lost | not_applicable
    rc: int | None = None
    message: str = ''             #: the tool's error line (or the reason it is not applicable)
    problems: list = field(default_factory=list)
    seconds: float = 0.0

    def to_dict(self) -> dict:
        return dict(self.__dict__)


def error_line(stderr: str, needle: str) -> str | None:
    """The first stderr line holding ``needle`` that is the tool's own report (``error:`` or
    ``FAILED``)."""
    lines = [ln.strip() for ln in stderr.splitlines() if needle in ln]
    for ok in (lambda ln: ln.startswith(('error:', 'FAILED')), lambda ln: 'error' in ln.lower()):
        for ln in lines:
            if ok(ln):
                return ln
    return None


def _scene_of(ws: Workspace) -> tuple[str, list]:
    """The scene whose inputs are damaged (the last) and its frames (parsed from the infos)."""
    from shelfocc.fileio.infos import group_scenes, load_infos
    frames = group_scenes(load_infos(ws.info_file)[1], ws.data_root)
    scene = ws.scenes[-1]
    return scene, frames[scene]


def _victim(ws: Workspace, target: str, out: str) -> str:
    """The path of the file ``target`` damages in a case whose output folder is ``out``."""
    from shelfocc.fileio.paths import label_path
    scene, frames = _scene_of(ws)
    cam = frames[-1].cameras[0]
    token = frames[-1].token
    return {
        'depth': lambda: cam.cache_path(ws.depth_root, '.npz'),
        'semantics': lambda: cam.cache_path(ws.semantic_root, '.png'),
        'info': lambda: os.path.join(out, 'infos.pkl'),
        'info_quality': lambda: os.path.join(out, 'infos.pkl'),
        'engine_config': lambda: os.path.join(out, 'engine_cfg.py'),
        'pred_labels': lambda: label_path(os.path.join(out, 'pred'), scene, token),
        'gt_labels': lambda: label_path(os.path.join(out, 'gt'), scene, token),
        'quality_labels': lambda: label_path(os.path.join(out, 'run', 'gts'), scene, token),
        'out_meta': lambda: os.path.join(out, 'run', 'meta.json'),
        'status': lambda: os.path.join(out, 'run', 'status', f'{scene}.json'),
        'out_labels': lambda: label_path(os.path.join(out, 'run', 'gts'), scene, token),
        'cache_meta': lambda: os.path.join(out, 'cache', 'meta.json'),
        'checkpoint': lambda: os.path.join(out, 'model.pth'),
    }[target]()


ENGINE_CFG = b'# engine config of the fault catalogue\nvoting = dict(min_points=1)\n'


def _prepare(ws: Workspace, case: Case, out: str) -> None:
    """Make the case's own copies of the files it damages (inputs of the workspace are damaged in
    place and restored)."""
    os.makedirs(out, exist_ok=True)
    t = case.target
    if t in ('info', 'info_quality'):
        shutil.copy(ws.info_file, os.path.join(out, 'infos.pkl'))
    if t == 'engine_config':
        with open(os.path.join(out, 'engine_cfg.py'), 'wb') as f:
            f.write(ENGINE_CFG)
    if t in ('pred_labels', 'gt_labels'):
        shutil.copytree(os.path.join(ws.ref_out, 'gts'), os.path.join(out, 'pred'))
        shutil.copytree(ws.gt_root, os.path.join(out, 'gt'))
    if t in ('quality_labels', 'out_meta', 'status', 'out_labels', 'info_quality'):
        shutil.copytree(ws.ref_out, os.path.join(out, 'run'))
    if t == 'cache_meta':
        r = ws.run('run_foundation_models', _depth_cache_args(ws, os.path.join(out, 'cache')))
        if r.rc != 0:
            raise RuntimeError(f'depth cache run failed: {r.stderr[-2000:]}')
    if t == 'checkpoint':
        shutil.copy(ws.checkpoint_cmd[0], os.path.join(out, 'model.pth'))


def _depth_cache_args(ws: Workspace, root: str) -> list:
    return ['depth', '--data-root', ws.data_root, '--info-file', ws.info_file, '--out-root', root,
            '--model', 'depth-anything', '--checkpoint', ws.tiny_models['depth_anything'], '--device', 'cpu',
            '--quiet', '--scenes', ws.scenes[-1]]


def _command(ws: Workspace, case: Case, out: str) -> tuple[str, list]:
    t = case.target
    run = os.path.join(out, 'run')
    if t == 'cfg_options':
        from shelfocc.robustness.faults import CLI_OPTION_CASES
        return 'create_shelfocc_labels', ws.label_args(run) + CLI_OPTION_CASES[case.damage]
    if t in ('depth', 'semantics', 'out_meta', 'status', 'out_labels'):
        return 'create_shelfocc_labels', ws.label_args(run)
    if t == 'info':
        return 'create_shelfocc_labels', ws.label_args(run, os.path.join(out, 'infos.pkl'))
    if t == 'engine_config':
        return 'create_shelfocc_labels', ws.label_args(run) + ['--config', os.path.join(out, 'engine_cfg.py')]
    if t in ('pred_labels', 'gt_labels'):
        return 'eval_labels', ['--pred-root', os.path.join(out, 'pred'), '--gt-root', os.path.join(out, 'gt'),
                               '--json', os.path.join(out, 'scores.json'), '--no-progress']
    if t == 'quality_labels':
        return 'estimate_label_quality', ws.quality_args(run) + ['--json', os.path.join(out, 'quality.json')]
    if t == 'info_quality':
        return 'estimate_label_quality', ws.quality_args(run, os.path.join(out, 'infos.pkl')) + [
            '--json', os.path.join(out, 'quality.json')]
    if t == 'cache_meta':
        return 'run_foundation_models', _depth_cache_args(ws, os.path.join(out, 'cache'))
    if t == 'checkpoint':
        return 'test', ws.checkpoint_cmd[1:] + [os.path.join(out, 'model.pth'), '--work-dir',
                                                os.path.join(out, 'work')]
    raise KeyError(t)


def _snapshot(root: str) -> dict:
    """``{rel path: (size, mtime_ns)}`` of the files under ``root``."""
    out = {}
    for d, _, fs in os.walk(root):
        for f in fs:
            p = os.path.join(d, f)
            with contextlib.suppress(OSError):
                st = os.lstat(p)
                out[os.path.relpath(p, root)] = (st.st_size, st.st_mtime_ns)
    return out


def _judge(ws: Workspace, case: Case, out: str, victim: str, r: ToolRun, before: dict) -> list:
    """The problems of a case's run (empty: handled)."""
    t = TARGETS.get(case.target)
    role = 'refuse' if t is None else t.role
    needle = case.damage if t is None else victim
    if t is None:   # --cfg-options: the message names the option as typed
        from shelfocc.robustness.faults import CLI_OPTION_CASES
        needle = CLI_OPTION_CASES[case.damage][1].split('=')[0]
    problems = []
    if 'Traceback (most recent call last)' in r.stderr:
        problems.append('traceback printed')
    line = error_line(r.stderr, needle)
    run = os.path.join(out, 'run')
    may_pass = not case.must_detect
    passed_clean = r.rc == 0 and not problems
    if role == 'scene':
        if may_pass and passed_clean:
            pass
        elif r.rc != 1:
            problems.append(f'exit {r.rc}, expected 1 (one scene failed)')
        if r.rc != 0:
            if line is None:
                problems.append('no error line naming the file')
            from shelfocc.runs import read_status
            sa, sb = read_status(run, ws.scenes[0]), read_status(run, ws.scenes[-1])
            if not sa or sa.get('state') != 'finished':
                problems.append(f'scene {ws.scenes[0]} (undamaged) did not finish')
            if not sb or sb.get('state') != 'failed' or victim not in str(sb.get('error')):
                problems.append(f'scene {ws.scenes[-1]} not recorded failed with the file named')
            infos = os.path.join(run, 'shelfocc_infos.pkl')
            if os.path.isfile(infos):
                with open(infos, 'rb') as f:
                    names = {i['scene_name'] for i in pickle.load(f)['data_list']}
                if ws.scenes[-1] in names:
                    problems.append('failed scene offered in shelfocc_infos.pkl')
    elif role == 'refuse':
        if may_pass and passed_clean:
            pass
        elif r.rc != 2 and not (may_pass and r.rc == 1 and not problems):
            problems.append(f'exit {r.rc}, expected 2 (refused)')
        if r.rc == 2 and line is None:
            problems.append('no error line naming the file' if t else 'no error line naming the option')
        if r.rc != 0:
            after = _snapshot(out)
            skip = os.path.relpath(victim, out) if victim else None
            new = sorted(k for k in after if k not in before and k != skip and not k.startswith('work'))
            if new and r.rc == 2:
                problems.append(f'refused run wrote files: {new[:4]}')
    else:  # redo: an earlier output that must not be trusted
        if r.rc == 0:
            pass                      # the resume below must give the reference
        elif line is None:
            problems.append(f'exit {r.rc} without an error line naming the file')
        elif 'Traceback' in r.stderr:
            problems.append('traceback printed')
    problems += broken_outputs(out) if case.target not in ('out_labels', 'gt_labels', 'pred_labels',
                                                           'quality_labels', 'cache_meta', 'checkpoint') \
        else broken_outputs(run) if case.target == 'out_labels' and r.rc == 0 else []
    return problems


def run_case(ws: Workspace, case: Case) -> CaseResult:
    """Damage, run, judge, restore and (scene inputs, earlier outputs) resume one case."""
    t0 = time.perf_counter()
    out = ws.fresh(case.name)
    t = TARGETS.get(case.target)
    tool = t.tool if t else 'create_shelfocc_labels'
    res = CaseResult(case.name, case.target, case.damage, tool, 'handled')
    try:
        _prepare(ws, case, out)
        victim = _victim(ws, case.target, out) if t else ''
        good = None
        if victim:
            with open(victim, 'rb') as f:
                good = f.read()
            why = apply(case, victim)
            if why:
                res.outcome, res.message = 'not_applicable', why
                return res
        before = _snapshot(out)
        tool, argv = _command(ws, case, out)
        role = t.role if t else 'refuse'
        try:
            r = ws.run(tool, argv)
        finally:
            if victim and role != 'redo':      # a redo target is the case's own output: left as the run left it
                restore(victim, good)
        if victim:
            before.pop(os.path.relpath(victim, out), None)
        res.rc = r.rc
        res.message = error_line(r.stderr, victim or CLI_NEEDLE(case)) or (r.stderr.strip().splitlines() or [''])[-1]
        res.problems = _judge(ws, case, out, victim, r, before)
        if role in ('scene', 'redo') and not res.problems:
            if role == 'scene':
                r2 = ws.run(tool, argv)   # the repaired input: the resume must give the reference
                if r2.rc != 0:
                    res.problems.append(f'resume after repair: exit {r2.rc}: {r2.stderr.strip()[-300:]}')
            elif r.rc != 0:           # refused with the file named: repair it, and the resume must mend all
                restore(victim, good)
                r2 = ws.run(tool, argv)
                if r2.rc != 0:
                    res.problems.append(f'resume after repair: exit {r2.rc}: {r2.stderr.strip()[-300:]}')
            diffs = compare_outputs(os.path.join(out, 'run'), ws.ref_out)
            res.problems += [f'resume: {d}' for d in diffs]
    except Exception as e:  # noqa: BLE001 - a harness failure is a lost case, with its reason
        res.problems.append(f'harness: {type(e).__name__}: {e}')
    finally:
        res.seconds = round(time.perf_counter() - t0, 2)
    if res.problems:
        res.outcome = 'lost'
    return res


def CLI_NEEDLE(case: Case) -> str:  # noqa: N802 - a tiny accessor
    from shelfocc.robustness.faults import CLI_OPTION_CASES
    return CLI_OPTION_CASES.get(case.damage, ['', ''])[1].split('=')[0]


def summarize(results: Sequence[CaseResult]) -> dict:
    counts = {k: sum(r.outcome == k for r in results) for k in ('handled', 'lost', 'not_applicable')}
    per_target: dict = {}
    for r in results:
        d = per_target.setdefault(r.target, dict(tried=0, handled=0, lost=0, not_applicable=0, tool=r.tool))
        d['tried'] += 1
        d[r.outcome] += 1
    return dict(tried=len(results), **counts, per_target=per_target)


# ----------------------------------------------------------------------------- crashes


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
    return 'before the first label'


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
                triggers: Sequence[Callable[[str], bool]] | None = None) -> dict:
    """``trials`` runs of ``tool`` killed with SIGKILL at a random moment, each resumed to the end
    and compared with the reference output ``ref`` (:func:`compare_outputs`).

    ``argv_for(out)`` gives the command line of a run writing to ``out``. The moment is uniform over
    the reference run's wall time (measured here, subprocess start included); with ``triggers``,
    trial ``i`` is killed instead as soon as ``triggers[i % len(triggers)](out)`` holds (polled every
    5 ms), e.g. when its first label file appears.
    """
    script = os.path.join(ws.tools_dir, tool + '.py')
    t0 = time.perf_counter()
    r = run_subprocess(script, argv_for(os.path.join(ws.root, 'kill', tool, 'timing')))
    wall = time.perf_counter() - t0
    if r.rc != 0:
        raise RuntimeError(f'{tool} timing run failed: {r.stderr[-2000:]}')
    rng = np.random.default_rng(seed)
    rows = []
    for i in range(trials):
        out = os.path.join(ws.root, 'kill', tool, f'trial{i:02d}')
        at = float(rng.uniform(0.02, 1.0) * wall)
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
                reference_wall_s=round(wall, 2), phases=phases, rows=[r.to_dict() for r in rows])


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
def disk_full_from(nth: int, seen: list):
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
