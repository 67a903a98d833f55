"""Checks of what a run left behind, for the fault catalogue and the crash trials: no temporary or
half-written file under a final name (:func:`broken_outputs`), and a resumed run equal to an
uninterrupted one (:func:`compare_outputs`: label arrays, ``meta.json`` without its time stamp, the
infos, every status record finished, and the caches of a pipeline run)."""
from __future__ import annotations

import glob
import json
import os
import pickle
from collections.abc import Sequence

import numpy as np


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
