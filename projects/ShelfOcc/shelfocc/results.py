"""Results files: the JSON records that every figure of the READMEs is rendered from.

A results file (``results/<name>.json`` at the repository root) is written by one named command
(``tools/demo.py``, ``tools/train_demo.py``, ``benchmarks/bench_*.py``) and holds

* ``command``: the command line that wrote it, repository-relative (no machine-local paths);
* ``machine``: CPU model, logical cores (``os.cpu_count()``), platform, Python, load average at
  the start of the measurement;
* ``date``: UTC, ISO 8601, when the measurement ran;
* ``version``: the package version, and ``commit``, the git commit of the tree (when known);
* ``note``: free text (e.g. the machine's load);
* ``data``: the figures themselves.

``tools/update_readmes.py`` renders the README blocks between ``<!-- results:NAME -->`` and
``<!-- /results -->`` from these files; ``tests/tools/test_readme_results.py`` checks that the
committed READMEs equal that rendering.
"""
from __future__ import annotations

import datetime
import json
import os
import platform
import subprocess
import sys
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

from shelfocc.version import __version__

if TYPE_CHECKING:
    import argparse

#: Top-level keys every results file carries.
REQUIRED_KEYS = ('command', 'machine', 'date', 'version', 'note', 'data')


def repo_root() -> str | None:
    """The source checkout holding this package (``<repo>/projects/ShelfOcc/shelfocc``), or None."""
    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))))
    return root if os.path.isfile(os.path.join(root, 'setup.py')) else None


def results_dir() -> str:
    """``<repo>/results`` (``./results`` outside a source checkout)."""
    return os.path.join(repo_root() or os.getcwd(), 'results')


def cpu_model() -> str:
    try:
        with open('/proc/cpuinfo') as f:
            for line in f:
                if line.lower().startswith('model name'):
                    return line.split(':', 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or 'unknown'


def machine_info() -> dict:
    """The machine a measurement runs on (nothing that names users, hosts or paths)."""
    try:
        load = [round(v, 2) for v in os.getloadavg()]
    except (AttributeError, OSError):
        load = None
    return dict(cpu_model=cpu_model(), cores=os.cpu_count(), platform=platform.platform(),
                python=platform.python_version(), loadavg_1_5_15=load)


def git_commit(root: str | None = None) -> str | None:
    root = root or repo_root()
    if root is None:
        return None
    try:
        out = subprocess.run(['git', 'rev-parse', '--short', 'HEAD'], cwd=root, capture_output=True,
                             text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() or None


def _portable(arg: str, root: str | None) -> str:
    """``arg`` with absolute paths made repository-relative, or ``<path>`` outside the repository."""
    if '=' in arg and not arg.startswith('/'):
        key, _, val = arg.partition('=')
        return f'{key}={_portable(val, root)}' if val.startswith('/') else arg
    if not os.path.isabs(arg):
        return arg
    if arg == sys.executable:
        return 'python'
    if root and (arg == root or arg.startswith(root.rstrip('/') + '/')):
        return os.path.relpath(arg, root)
    return '<path>'


def strip_note(argv: Sequence[str]) -> list:
    """``argv`` without ``--note TEXT`` (the note has its own field in the record)."""
    out, skip = [], False
    for a in argv:
        if skip:
            skip = False
        elif a == '--note':
            skip = True
        elif not a.startswith('--note='):
            out.append(a)
    return out


def command_line(argv: Sequence[str] | None = None, script: str | None = None) -> str:
    """``python <script> <args>`` of this process (or of ``argv``), with portable paths and no
    ``--note``."""
    root = repo_root()
    argv = strip_note(sys.argv[1:] if argv is None else argv)
    script = script or sys.argv[0]
    if os.path.isabs(script) and root:
        script = os.path.relpath(script, root)
    parts = ['python', script] + [_portable(a, root) for a in argv]
    return ' '.join(p if p and not any(c in p for c in ' *?\'"') else repr(p) for p in parts)


def now_utc() -> str:
    return datetime.datetime.now(datetime.timezone.utc).strftime('%Y-%m-%dT%H:%M:%SZ')


def make_record(command: str, data: dict, note: str = '', date: str | None = None,
                machine: dict | None = None, commit: str | None = None) -> dict:
    """A results record: ``data`` plus the command, machine, date, version and commit (default:
    the checkout's commit now; :class:`Recorder` passes the one it took when the measurement started)."""
    return dict(command=command, machine=machine or machine_info(), date=date or now_utc(),
                version=__version__, commit=commit or git_commit(), note=note, data=data)


def local_paths(obj: Any, where: str = '') -> list:
    """``[(key path, string)]`` of strings in ``obj`` that look like machine-local absolute paths."""
    found = []
    if isinstance(obj, dict):
        for k, v in obj.items():
            found += local_paths(v, f'{where}.{k}')
    elif isinstance(obj, (list, tuple)):
        for i, v in enumerate(obj):
            found += local_paths(v, f'{where}[{i}]')
    elif isinstance(obj, str):
        for tok in obj.replace('=', ' ').split():
            tok = tok.strip('\'"`(),;')
            if tok.startswith(('/', '~/')):
                found.append((where, obj))
                break
    return found


def write_results(path: str, record: dict, refresh_readmes: bool = True) -> str:
    """Write ``record`` (see :func:`make_record`) to ``path`` as sorted, indented JSON.

    Refuses records with machine-local paths. With ``refresh_readmes`` and a source checkout, runs
    ``tools/update_readmes.py`` so that the README blocks follow the new figures.
    """
    from shelfocc.fileio import write_json
    missing = [k for k in REQUIRED_KEYS if k not in record]
    if missing:
        raise ValueError(f'results record lacks {missing}')
    bad = local_paths(record)
    if bad:
        raise ValueError(f'results record holds machine-local paths: {bad[:3]}')
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    write_json(path, record)
    print(f'results -> {os.path.relpath(path)}', flush=True)
    root = repo_root()
    tool = os.path.join(root, 'tools', 'update_readmes.py') if root else None
    if refresh_readmes and tool and os.path.isfile(tool) and \
            os.path.abspath(os.path.dirname(path)) == os.path.abspath(results_dir()):
        subprocess.run([sys.executable, tool], check=False)
    return path


#: Arguments that never change what a command measures (where it writes, the record's note).
NEUTRAL_ARGS = ('results', 'no_results', 'note', 'out_dir', 'work_dir', 'seq_dir', 'overwrite', 'table')


def add_arguments(parser: argparse.ArgumentParser, name: str) -> None:
    """``--results``, ``--no-results`` and ``--note`` for a command that writes ``results/<name>.json``.

    The default results file is written only by a run of the command's default workload (every
    other argument at its default, except those of :data:`NEUTRAL_ARGS`), so that a trial run with
    other arguments never replaces the committed figures; ``--results FILE`` writes any run.
    """
    parser.add_argument('--results', default=None, metavar='FILE',
                        help=f'write the results file here (default: results/{name}.json, and only '
                             'for a run with the default workload arguments)')
    parser.add_argument('--no-results', action='store_true', help='do not write the results file')
    parser.add_argument('--note', default='', help='free text for the results file (e.g. the machine load)')
    parser.set_defaults(_results_name=name, _results_parser=parser)


def changed_arguments(args: argparse.Namespace, parser: argparse.ArgumentParser) -> list:
    """Names of the workload arguments of ``args`` that differ from ``parser``'s defaults."""
    return sorted(k for k, v in vars(args).items() if not k.startswith('_') and k not in NEUTRAL_ARGS
                  and v != parser.get_default(k))


class Recorder:
    """Takes the machine and the date when a measurement starts; :meth:`save` writes the record."""

    def __init__(self, args, argv: Sequence[str] | None = None):
        self.args, self.argv = args, argv
        # the commit of the tree measured: taken now, since the checkout may move on during a long run
        self.date, self.machine, self.commit = now_utc(), machine_info(), git_commit()

    def path(self) -> str | None:
        """Where :meth:`save` writes, or None (``--no-results``, or a non-default run without
        ``--results``)."""
        a = self.args
        if getattr(a, 'no_results', False):
            return None
        if a.results:
            return a.results
        changed = changed_arguments(a, a._results_parser)
        if changed:
            print(f'results file not written: non-default arguments ({", ".join(changed)}); '
                  f'pass --results FILE to keep this run', flush=True)
            return None
        return os.path.join(results_dir(), f'{a._results_name}.json')

    def save(self, data: dict) -> str | None:
        path = self.path()
        if path is None:
            return None
        record = make_record(command_line(self.argv), data, note=self.args.note, date=self.date,
                             machine=self.machine, commit=self.commit)
        return write_results(path, record)


def load_results(path: str) -> dict:
    with open(path) as f:
        return json.load(f)
