"""Running the fault catalogue (:mod:`.faults`) against the real tools.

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

The checks of what a run left behind are in :mod:`.fault_outputs`; kill -9 trials and the full
disk in :mod:`.crash_trials`.
"""
from __future__ import annotations

import contextlib
import importlib.util
import io
import os
import pickle
import shutil
import subprocess
import sys
import time
import traceback
import types
from collections.abc import Sequence
from dataclasses import dataclass, field

from shelfocc.robustness.fault_outputs import broken_outputs, compare_outputs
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
    nus_tables: str = ''          #: folder of raw nuScenes tables (:func:`.fault_fixtures.nuscenes_tables`)
    transforms: str = ''          #: a nerfstudio transforms.json of the first scene, paths relative to data_root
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


def load_tool(script: str) -> types.ModuleType:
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
        'nus_table': lambda: os.path.join(out, 'nus', 'v1.0-mini', 'sample_data.json'),
        'transforms': lambda: os.path.join(out, 'transforms.json'),
        'check_info': lambda: os.path.join(out, 'infos.pkl'),
        'vis_labels': lambda: label_path(os.path.join(out, 'run', 'gts'), scene, token),
        'synthetic_config': lambda: os.path.join(out, 'synthetic_cfg.py'),
        'demo_config': lambda: os.path.join(out, 'synthetic_cfg.py'),
        'image': lambda: cam.img_path,
    }[target]()


ENGINE_CFG = b'# engine config of the fault catalogue\nvoting = dict(min_points=1)\n'
#: A generator config of one tiny scene (every line complete: most truncations break it).
SYNTHETIC_CFG = (b"num_scenes = 1\nnum_frames = 2\ncameras = ('CAM_FRONT',)\nimage_hw = (48, 80)\n"
                 b"map_hw = (24, 40)\nlidar_azimuths = 360\n")


def _prepare(ws: Workspace, case: Case, out: str) -> None:
    """Make the case's own copies of the files it damages (inputs of the workspace are damaged in
    place and restored)."""
    os.makedirs(out, exist_ok=True)
    t = case.target
    if t in ('info', 'info_quality', 'check_info'):
        shutil.copy(ws.info_file, os.path.join(out, 'infos.pkl'))
    if t in ('synthetic_config', 'demo_config'):
        with open(os.path.join(out, 'synthetic_cfg.py'), 'wb') as f:
            f.write(SYNTHETIC_CFG)
    if t == 'nus_table':
        shutil.copytree(ws.nus_tables, os.path.join(out, 'nus', 'v1.0-mini'))
    if t == 'transforms':
        shutil.copy(ws.transforms, os.path.join(out, 'transforms.json'))
    if t == 'engine_config':
        with open(os.path.join(out, 'engine_cfg.py'), 'wb') as f:
            f.write(ENGINE_CFG)
    if t in ('pred_labels', 'gt_labels'):
        shutil.copytree(os.path.join(ws.ref_out, 'gts'), os.path.join(out, 'pred'))
        shutil.copytree(ws.gt_root, os.path.join(out, 'gt'))
    if t in ('quality_labels', 'out_meta', 'status', 'out_labels', 'info_quality', 'vis_labels'):
        shutil.copytree(ws.ref_out, os.path.join(out, 'run'))
    if t == 'cache_meta':
        r = ws.run('run_foundation_models', _depth_cache_args(ws, os.path.join(out, 'cache')))
        if r.rc != 0:
            raise RuntimeError(f'depth cache run failed: {r.stderr[-2000:]}')
    if t == 'checkpoint':
        shutil.copy(ws.checkpoint_cmd[0], os.path.join(out, 'model.pth'))


def _depth_cache_args(ws: Workspace, root: str, scenes: Sequence[str] | None = None) -> list:
    return ['depth', '--data-root', ws.data_root, '--info-file', ws.info_file, '--out-root', root,
            '--model', 'depth-anything', '--checkpoint', ws.tiny_models['depth_anything'], '--device', 'cpu',
            '--quiet', '--scenes', *(scenes or ws.scenes[-1:])]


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
    if t == 'nus_table':
        return 'create_data', ['nuscenes', '--root-path', os.path.join(out, 'nus'), '--version', 'v1.0-mini',
                               '--out-dir', os.path.join(out, 'infos'), '--reader', 'builtin']
    if t == 'transforms':
        return 'create_data', ['nerfstudio', '--root', ws.data_root, '--transforms',
                               os.path.join(out, 'transforms.json'), '--out-dir', os.path.join(out, 'infos')]
    if t == 'check_info':
        return 'check_data', ['--info-file', os.path.join(out, 'infos.pkl'), '--out-dir', os.path.join(out, 'report')]
    if t == 'vis_labels':
        return 'visualize_labels', ['--labels', os.path.join(run, 'gts'), '--out-dir', os.path.join(out, 'vis'),
                                    '--no-3d', '--no-progress']
    if t == 'synthetic_config':
        return 'make_synthetic', ['--out-dir', os.path.join(out, 'synth'), '--config',
                                  os.path.join(out, 'synthetic_cfg.py'), '--quiet']
    if t == 'demo_config':
        return 'demo', ['--out-dir', os.path.join(out, 'demo'), '--synthetic-config',
                        os.path.join(out, 'synthetic_cfg.py'), '--variants', 'naive', '--vis-frames', '1',
                        '--no-results']
    if t == 'image':
        return 'run_foundation_models', _depth_cache_args(ws, os.path.join(out, 'cache'), scenes=ws.scenes)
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
    elif role == 'item':
        if may_pass and passed_clean:
            pass
        elif r.rc != 1:
            problems.append(f'exit {r.rc}, expected 1 (one item failed, the others done)')
        if r.rc != 0:
            if line is None:
                problems.append('no error line naming the file')
            skip = os.path.relpath(victim, out)
            if not [k for k in _snapshot(out) if k not in before and k != skip]:
                problems.append('the undamaged items were not done')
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
    own = {'vis_labels': 'vis', 'image': 'cache'}     # the folder a tool writes when its input is a copy there
    if case.target in own:
        problems += broken_outputs(os.path.join(out, own[case.target]))
    elif case.target not in ('out_labels', 'gt_labels', 'pred_labels', 'quality_labels', 'cache_meta', 'checkpoint'):
        problems += broken_outputs(out)
    elif case.target == 'out_labels' and r.rc == 0:
        problems += broken_outputs(run)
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
        if role == 'item' and not res.problems and r.rc != 0:
            r2 = ws.run(tool, argv)       # the repaired input: the rerun does the failed item
            if r2.rc != 0:
                res.problems.append(f'rerun after repair: exit {r2.rc}: {r2.stderr.strip()[-300:]}')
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
