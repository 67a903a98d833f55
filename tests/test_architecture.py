"""Architecture rules of the package ``shelfocc``, checked on the source (AST; nothing is imported).

A *unit* is a subpackage (``core``, ``fileio``, ...) or a top-level module (``scoring``,
``results``, ``plugin``, ``version``) of ``projects/ShelfOcc/shelfocc``. Imports are read from
the whole module, function-level (lazy) imports included.

(a) The mm boundary: only ``shelfocc/mm/`` imports the OpenMMLab stack (mmengine, mmcv, mmdet,
    mmdet3d). The one exception is ``shelfocc/plugin.py``, the deprecated alias that re-exports
    ``shelfocc.mm``.
(b) ``shelfocc/core/`` is pure: the standard library, numpy, numba and ``shelfocc.core`` itself.
    OpenCV (a runtime dependency of the package) only inside a function, as the label-edge test
    of ``core/fusion.py`` does today.
(c) Layering. Each unit imports only itself, ``shelfocc.version`` (and the package root, which
    holds nothing else) and the units of its row:

    ==========  =====================================  =============================
    unit        may import                             role
    ==========  =====================================  =============================
    core        (nothing)                              geometry, kernels, metrics
    fileio      core                                   on-disk formats and layout
    scoring     core, fileio                           Occ3D / RayIoU of label dirs
    results     fileio                                 README results records
    converters  core, fileio                           dataset -> infos
    foundation  core, fileio                           model adapters, caches
    labelgen    core, fileio                           the label engine
    synthetic   core, fileio                           synthetic sequence
    robustness  core, fileio, synthetic, labelgen,     experiments: the engine on
                scoring, runs                          synthetic data, scored
    vis         core, fileio, scoring                  figures of label dirs
    runs        core, fileio, foundation, labelgen     pipeline orchestration
    mm          every unit but plugin                  mmdetection3d plugin
    plugin      mm                                     deprecated alias
    version     (nothing)                              the version and mm ranges
    ==========  =====================================  =============================

    Nothing in the package imports ``shelfocc.mm`` but ``plugin.py`` (and ``mm`` itself). A unit
    that is not in the table fails the test: place it. ``tools/``, ``benchmarks/`` and ``tests/``
    may import everything. Known violations are listed in ``KNOWN_LAYER_VIOLATIONS`` with the
    reason; a listed one that has gone must be removed from the list.
(d) No source file over ``MAX_LINES`` lines (``KNOWN_LONG_FILES`` excepted, while they are long).
(e) Public functions (module-level and methods of public classes, no leading underscore) have
    type hints on every parameter (``self``/``cls`` aside) and on the return. Asserted for the
    units in ``HINTED_UNITS`` but the files of ``UNHINTED_FILES_TODO``; ``python
    tests/test_architecture.py [-v]`` counts (and lists) what lacks hints, per unit.
"""
from __future__ import annotations

import ast
import importlib.util
import os
import sys
import sysconfig
from collections import Counter

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PKG = os.path.join(REPO, 'projects', 'ShelfOcc', 'shelfocc')

MM_STACK = {'mmengine', 'mmcv', 'mmdet', 'mmdet3d'}
CORE_THIRD_PARTY = {'numpy', 'numba'}
CORE_LAZY_ONLY = {'cv2'}
EVERYWHERE = {'version', '__init__'}            # shelfocc.version and the package root

LAYERS = {
    'core': set(),
    'fileio': {'core'},
    'scoring': {'core', 'fileio'},
    'results': {'fileio'},
    'converters': {'core', 'fileio'},
    'foundation': {'core', 'fileio'},
    'labelgen': {'core', 'fileio'},
    'synthetic': {'core', 'fileio'},
    'robustness': {'core', 'fileio', 'synthetic', 'labelgen', 'scoring', 'runs'},
    'vis': {'core', 'fileio', 'scoring'},
    'runs': {'core', 'fileio', 'foundation', 'labelgen'},
    'mm': None,                                 # every unit but plugin
    'plugin': {'mm'},
    'version': set(),
    '__init__': set(),
}

#: (file relative to the package, imported module) -> why it is tolerated for now.
KNOWN_LAYER_VIOLATIONS: dict = {}

MAX_LINES = 500
#: file -> reason; each must still be over MAX_LINES (remove it once it is split).
KNOWN_LONG_FILES = {}

#: Units whose public functions are type-hinted (rule (e) is asserted for these) ...
HINTED_UNITS = set(LAYERS)                      # every unit, new ones included
#: ... but these files, still to do (other work was under way in them when the hints were added).
UNHINTED_FILES_TODO: set = set()


# ------------------------------------------------------------------------------------------ AST
def _sources():
    """``(path relative to the package, unit, source)`` of every module of the package."""
    out = []
    for d, dirs, files in os.walk(PKG):
        dirs[:] = sorted(x for x in dirs if x != '__pycache__')
        for f in sorted(files):
            if f.endswith('.py'):
                path = os.path.join(d, f)
                rel = os.path.relpath(path, PKG).replace(os.sep, '/')
                unit = rel.split('/')[0][:-3] if '/' not in rel else rel.split('/')[0]
                with open(path, encoding='utf-8') as fh:
                    out.append((rel, unit, fh.read()))
    return out


SOURCES = _sources()
UNITS = {unit for _, unit, _ in SOURCES}


def _module_name(rel):
    parts = ['shelfocc'] + rel[:-3].split('/')
    return parts[:-1] if parts[-1] == '__init__' else parts, parts[-1] == '__init__'


def imports(rel, source):
    """``[(module, lineno, lazy)]``: every import of a module, relative ones resolved.

    ``from shelfocc import fileio`` counts as ``shelfocc.fileio``; ``lazy`` is True for an
    import inside a function or class body (not at module level)."""
    tree = ast.parse(source)
    top = {id(n) for n in tree.body}
    for n in tree.body:                          # module-level try / if blocks are not lazy
        if isinstance(n, (ast.If, ast.Try)):
            top |= {id(m) for m in ast.walk(n)}
    parts, is_pkg = _module_name(rel)
    out = []
    for node in ast.walk(tree):
        lazy = id(node) not in top
        if isinstance(node, ast.Import):
            out += [(a.name, node.lineno, lazy) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = parts if is_pkg else parts[:-1]
                base = base[:len(base) - node.level + 1]
                mod = '.'.join(base + ([node.module] if node.module else []))
            else:
                mod = node.module
            if mod == 'shelfocc':                # from shelfocc import fileio, __version__
                out += [(f'shelfocc.{a.name}' if a.name in UNITS else 'shelfocc', node.lineno, lazy)
                        for a in node.names]
            else:
                out.append((mod, node.lineno, lazy))
    return out


def _target_unit(module):
    parts = module.split('.')
    return '__init__' if len(parts) == 1 else parts[1]


def _is_stdlib(name):
    names = getattr(sys, 'stdlib_module_names', None)    # Python >= 3.10
    if names is not None:
        return name in names
    spec = importlib.util.find_spec(name)
    if spec is None:
        return False
    if spec.origin in (None, 'built-in', 'frozen'):
        return True
    std = os.path.realpath(sysconfig.get_paths()['stdlib'])
    return os.path.realpath(spec.origin).startswith(std) and 'site-packages' not in spec.origin


# ------------------------------------------------------------------------------------------ rules
def test_mm_stack_only_under_mm():
    bad = [f'{rel}:{ln} imports {mod}' for rel, unit, src in SOURCES if unit not in ('mm', 'plugin')
           for mod, ln, _ in imports(rel, src) if mod.split('.')[0] in MM_STACK]
    assert not bad, 'the OpenMMLab stack is imported outside shelfocc/mm/:\n' + '\n'.join(bad)


def test_only_the_plugin_alias_imports_shelfocc_mm():
    bad = [f'{rel}:{ln} imports {mod}' for rel, unit, src in SOURCES if unit not in ('mm', 'plugin')
           for mod, ln, _ in imports(rel, src) if mod.startswith('shelfocc') and _target_unit(mod) == 'mm']
    assert not bad, 'shelfocc.mm is imported outside the plugin:\n' + '\n'.join(bad)
    plugin = [mod for rel, _, src in SOURCES if rel == 'plugin.py' for mod, _, _ in imports(rel, src)]
    assert plugin and all(m == 'shelfocc.mm' or _is_stdlib(m.split('.')[0]) for m in plugin), plugin


def test_core_is_pure():
    bad = []
    for rel, unit, src in SOURCES:
        if unit != 'core':
            continue
        for mod, ln, lazy in imports(rel, src):
            top = mod.split('.')[0]
            if mod.startswith('shelfocc'):
                ok = _target_unit(mod) in ('core', 'version')
            else:
                ok = top in CORE_THIRD_PARTY or _is_stdlib(top) or (lazy and top in CORE_LAZY_ONLY)
            if not ok:
                bad.append(f'{rel}:{ln} imports {mod}' + (' at module level' if top in CORE_LAZY_ONLY else ''))
    assert not bad, 'shelfocc/core/ imports beyond stdlib, numpy, numba (cv2 lazily):\n' + '\n'.join(bad)


def layer_violations():
    """``{(rel, module): 'unit -> target'}`` of the imports the table does not allow."""
    out = {}
    for rel, unit, src in SOURCES:
        allowed = LAYERS.get(unit)
        for mod, _, _ in imports(rel, src):
            if mod.split('.')[0] != 'shelfocc':
                continue
            tgt = _target_unit(mod)
            if tgt == unit or tgt in EVERYWHERE:
                continue
            ok = tgt != 'plugin' if unit == 'mm' else tgt in (allowed or set())
            if not ok:
                out[(rel, mod)] = f'{unit} -> {tgt}'
    return out


def test_every_unit_is_in_the_layer_table():
    missing = sorted(UNITS - set(LAYERS))
    assert not missing, f'units missing from LAYERS in tests/test_architecture.py: {missing}; place them'


def test_layering():
    found = layer_violations()
    new = {k: v for k, v in found.items() if k not in KNOWN_LAYER_VIOLATIONS}
    assert not new, 'imports against the layer table (see the docstring):\n' + '\n'.join(
        f'{rel} imports {mod} ({v})' for (rel, mod), v in sorted(new.items()))
    gone = sorted(set(KNOWN_LAYER_VIOLATIONS) - set(found))
    assert not gone, f'fixed; remove from KNOWN_LAYER_VIOLATIONS: {gone}'


def find_cycle(graph):
    """A cycle ``[u, ..., u]`` of ``{node: successors}``, or None."""
    state = {}

    def visit(u, path):
        if state.get(u) == 'open':
            return path[path.index(u):] + [u]
        if state.get(u) == 'done':
            return None
        state[u] = 'open'
        for v in sorted(graph.get(u, ())):
            cycle = visit(v, path + [u])
            if cycle:
                return cycle
        state[u] = 'done'
        return None
    for u in sorted(graph):
        cycle = visit(u, [])
        if cycle:
            return cycle
    return None


def test_layer_table_is_acyclic():
    graph = {u: (set(LAYERS) - {u, 'plugin'} if a is None else a) for u, a in LAYERS.items()}
    assert find_cycle(graph) is None, find_cycle(graph)
    assert not any('mm' in a for u, a in graph.items() if u != 'plugin')


def test_file_length():
    lengths = {rel: src.count('\n') + (not src.endswith('\n') and bool(src)) for rel, _, src in SOURCES}
    long_ = {rel: n for rel, n in lengths.items() if n > MAX_LINES and rel not in KNOWN_LONG_FILES}
    assert not long_, f'files over {MAX_LINES} lines: {long_}'
    short = [rel for rel in KNOWN_LONG_FILES if lengths.get(rel, 0) <= MAX_LINES]
    assert not short, f'no longer over {MAX_LINES} lines; remove from KNOWN_LONG_FILES: {short}'


# ------------------------------------------------------------------------------------------ hints
def _public_functions(tree):
    for node in tree.body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and not node.name.startswith('_'):
            yield node, False
        elif isinstance(node, ast.ClassDef) and not node.name.startswith('_'):
            for sub in node.body:
                if isinstance(sub, (ast.FunctionDef, ast.AsyncFunctionDef)) and not sub.name.startswith('_'):
                    yield sub, True


def _unhinted(fn, method):
    a = fn.args
    params = a.posonlyargs + a.args
    static = any(isinstance(d, ast.Name) and d.id == 'staticmethod' for d in fn.decorator_list)
    if method and not static:
        params = params[1:]                      # self / cls
    params = params + a.kwonlyargs + [p for p in (a.vararg, a.kwarg) if p]
    return [p.arg for p in params if p.annotation is None] + (['return'] if fn.returns is None else [])


def unhinted_functions():
    """``[(unit, 'rel:line name', missing)]`` of public functions without full type hints."""
    out = []
    for rel, unit, src in SOURCES:
        for fn, method in _public_functions(ast.parse(src)):
            missing = _unhinted(fn, method)
            if missing:
                out.append((unit, f'{rel}:{fn.lineno} {fn.name}', missing))
    return out


def test_public_functions_are_type_hinted():
    bad = [f'{where} lacks hints for {missing}' for unit, where, missing in unhinted_functions()
           if unit in HINTED_UNITS and where.split(':')[0] not in UNHINTED_FILES_TODO]
    assert not bad, '\n'.join(bad)


def test_the_checks_are_not_vacuous():
    """The walk finds the package, the parser resolves and classifies imports, cycles are found."""
    assert {'core', 'fileio', 'mm', 'plugin'} <= UNITS and len(SOURCES) > 50
    mods = {m for rel, _, src in SOURCES if rel.startswith('mm/') for m, _, _ in imports(rel, src)}
    assert MM_STACK <= {m.split('.')[0] for m in mods}
    src = ('import numpy as np\n'
           'from shelfocc import fileio, __version__\n'
           'from . import grid\n'
           'from ..labelgen.config import build_config\n'
           'try:\n    import numba\nexcept ImportError:\n    numba = None\n'
           'def f():\n    import cv2\n    from .geometry import check_rigid\n')
    assert sorted(imports('core/x.py', src)) == [
        ('cv2', 10, True), ('numba', 6, False), ('numpy', 1, False), ('shelfocc', 2, False),
        ('shelfocc.core', 3, False), ('shelfocc.core.geometry', 11, True), ('shelfocc.fileio', 2, False),
        ('shelfocc.labelgen.config', 4, False)]
    assert find_cycle({'a': {'b'}, 'b': {'c'}, 'c': {'a'}, 'd': set()}) == ['a', 'b', 'c', 'a']
    assert find_cycle({'a': {'b', 'c'}, 'b': {'c'}, 'c': set()}) is None
    fn = ast.parse('class A:\n    def m(self, x: int, *a, k=1) -> None: ...\n'
                   '    @staticmethod\n    def s(x: int) -> int: ...\n'
                   'def g(p: int): ...\ndef _h(q): ...\n')
    assert [(f.name, _unhinted(f, m)) for f, m in _public_functions(fn)] == [
        ('m', ['k', 'a']), ('s', []), ('g', ['return'])]


if __name__ == '__main__':                     # the counts of rule (e), per unit
    funcs = Counter(unit for rel, unit, src in SOURCES for _ in _public_functions(ast.parse(src)))
    lacking = Counter(unit for unit, _, _ in unhinted_functions())
    for unit in sorted(funcs):
        print(f'{unit:12s} {lacking[unit]:4d} of {funcs[unit]:4d} public functions lack type hints')
    print(f'{"total":12s} {sum(lacking.values()):4d} of {sum(funcs.values()):4d}')
    if '-v' in sys.argv:
        for _, where, missing in unhinted_functions():
            print(f'  {where}: {", ".join(missing)}')
