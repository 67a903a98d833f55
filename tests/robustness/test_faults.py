"""The fault catalogue (shelfocc.robustness.faults) and a fast deterministic subset of it run against
the real tools; kill -9 trials and a full disk on a tiny label run (the full runs: benchmarks/bench_faults.py)."""
import glob
import io
import os
import pickle
import shutil

import numpy as np
import pytest

from shelfocc.fileio import save_depth, save_labels, save_semantics, write_pickle
from shelfocc.robustness import crash_trials as ct
from shelfocc.robustness import fault_harness as fh
from shelfocc.robustness import fault_outputs as fo
from shelfocc.robustness import faults

from ..labelgen import toy_scene as ts

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


# ----------------------------------------------------------------------------- the damages themselves

def _bits_differ(a: bytes, b: bytes) -> int:
    return int(np.unpackbits(np.frombuffer(a, np.uint8) ^ np.frombuffer(b, np.uint8)).sum())


def test_byte_damages_do_what_they_say():
    good = bytes(range(256)) * 4
    dmg = {name: fn(good, 0) for name, (fn, _) in faults.BYTE_DAMAGES.items()}
    assert dmg['truncate_16b'] == good[:16]
    assert dmg['truncate_10pct'] == good[:102] and dmg['truncate_half'] == good[:512]
    assert dmg['truncate_last_byte'] == good[:-1] and dmg['empty'] == b''
    assert len(dmg['random_bytes']) == len(good) and dmg['random_bytes'] != good
    assert _bits_differ(dmg['bit_flips'], good) == 8                     # exactly 8 distinct bits
    # deterministic: the seed is part of the case
    assert faults.bit_flips(good, 3) == faults.bit_flips(good, 3) != faults.bit_flips(good, 4)


def test_content_damages_break_the_stated_property(tmp_path):
    depth = np.linspace(1, 50, 12, dtype=np.float32).reshape(3, 4)
    save_depth(str(tmp_path / 'd.npz'), depth, np.ones_like(depth))
    good = (tmp_path / 'd.npz').read_bytes()
    cd = faults.CONTENT_DAMAGES['depth']
    load = lambda b: dict(np.load(io.BytesIO(b)))   # noqa: E731
    assert load(cd['wrong_dtype'](good))['depth'].dtype == np.int32
    assert load(cd['wrong_shape'](good))['depth'].shape == (3, 4, 2)
    assert 'depth' not in load(cd['wrong_key'](good))
    assert load(cd['conf_shape'](good))['conf'].shape == (3, 3)
    sem = np.array([[0, 1], [16, 255]], np.uint8)
    save_semantics(str(tmp_path / 's.png'), sem)
    import cv2
    dec = lambda b: cv2.imdecode(np.frombuffer(b, np.uint8), cv2.IMREAD_UNCHANGED)   # noqa: E731
    good = (tmp_path / 's.png').read_bytes()
    assert dec(faults.CONTENT_DAMAGES['semantics']['class_range'](good)).tolist() == [[20, 20], [20, 255]]
    assert dec(faults.CONTENT_DAMAGES['semantics']['wrong_dtype'](good)).dtype == np.uint16
    lab = np.zeros((200, 200, 16), np.uint8)
    save_labels(str(tmp_path / 'l.npz'), lab, lab, lab)
    good = (tmp_path / 'l.npz').read_bytes()
    assert load(faults.CONTENT_DAMAGES['labels']['class_range'](good))['semantics'].max() == 30
    assert load(faults.CONTENT_DAMAGES['labels']['wrong_shape'](good))['semantics'].shape == (100, 200, 16)
    infos = pickle.dumps({'metainfo': {}, 'data_list': [{'token': 't', 'images': {}, 'timestamp': 1}]})
    bad = pickle.loads(faults.CONTENT_DAMAGES['info']['missing_key'](infos))
    assert 'images' not in bad['data_list'][0]


def test_catalogue_covers_every_target_with_every_damage():
    cases = faults.catalogue(flip_seeds=2)
    by = {}
    for c in cases:
        by.setdefault(c.target, set()).add(c.damage)
    for name, t in faults.TARGETS.items():
        want = set(faults.BYTE_DAMAGES) | set(faults.FS_DAMAGES) | set(faults.CONTENT_DAMAGES.get(t.kind, {}))
        assert by[name] == want, name
    assert by['cfg_options'] == set(faults.CLI_OPTION_CASES)
    assert len({c.name for c in cases}) == len(cases)            # names are unique (bit flips carry the seed)


def test_unreadable_is_not_applicable_where_permissions_do_not_stop_reads(tmp_path):
    p = tmp_path / 'f.bin'
    p.write_bytes(b'x' * 10)
    why = faults.apply(faults.Case('depth', 'unreadable'), str(p))
    can_read = os.geteuid() == 0 if hasattr(os, 'geteuid') else False
    if can_read:
        assert why and 'mode-000' in why
        assert p.read_bytes() == b'x' * 10                   # left readable and unchanged
    else:
        assert why is None
        with pytest.raises(PermissionError):
            open(p, 'rb')
        os.chmod(p, 0o644)


def test_apply_and_restore_file_system_damages(tmp_path):
    p = str(tmp_path / 'f.bin')
    for damage, check in (('directory', os.path.isdir), ('dangling_symlink', os.path.islink)):
        with open(p, 'wb') as f:
            f.write(b'good')
        faults.apply(faults.Case('depth', damage), p)
        assert check(p) and not os.path.isfile(p)
        faults.restore(p, b'good')
        assert open(p, 'rb').read() == b'good'


# ----------------------------------------------------------------------------- the tools on a tiny input

@pytest.fixture(scope='module')
def ws(tmp_path_factory):
    """Two toy scenes of two frames (closed-form depth, tests/labelgen/toy_scene.py) and the reference run."""
    root = tmp_path_factory.mktemp('faults')
    data = root / 'in'
    a = ts.make_scene(str(data), n_frames=2, scene='sa')
    infos_a = pickle.load(open(a, 'rb'))['data_list']
    ts.make_scene(str(data), n_frames=2, scene='sb', with_car=True)
    infos_b = pickle.load(open(a, 'rb'))['data_list']
    write_pickle(a, {'metainfo': {}, 'data_list': infos_a + infos_b})
    w = fh.Workspace(root=str(root), tools_dir=os.path.join(REPO, 'tools'), data_root=str(data), info_file=a,
                     depth_root=str(data / 'depth'), semantic_root=str(data / 'sem'), scenes=['sa', 'sb'],
                     runner='inprocess')
    w.ref_out = str(root / 'ref')
    r = w.run('create_shelfocc_labels', w.label_args(w.ref_out))
    assert r.rc == 0, r.stderr
    w.gt_root = str(root / 'gt')
    shutil.copytree(os.path.join(w.ref_out, 'gts'), w.gt_root)
    from shelfocc.converters.nuscenes_converter import CAMERAS
    from shelfocc.robustness.fault_fixtures import nuscenes_tables
    w.nus_tables = str(root / 'nus_tables')
    nuscenes_tables(w.nus_tables, CAMERAS)
    return w


#: One case per kind of file and per kind of damage, each of them a bug the catalogue found or a
#: contract the tools already kept (the whole catalogue: benchmarks/bench_faults.py).
SUBSET = [
    faults.Case('depth', 'truncate_half'), faults.Case('depth', 'dangling_symlink'),
    faults.Case('semantics', 'class_range'), faults.Case('semantics', 'directory'),
    faults.Case('info', 'random_bytes'), faults.Case('info', 'directory'), faults.Case('info', 'wrong_value'),
    faults.Case('engine_config', 'syntax_error'), faults.Case('engine_config', 'runtime_error'),
    faults.Case('engine_config', 'not_utf8'),
    faults.Case('cfg_options', 'cfg_not_key_value'),
    faults.Case('pred_labels', 'empty'), faults.Case('gt_labels', 'directory'),
    faults.Case('quality_labels', 'dangling_symlink'),
    faults.Case('out_meta', 'wrong_type'), faults.Case('out_meta', 'truncate_half'),
    faults.Case('status', 'wrong_type'), faults.Case('status', 'directory'),
    faults.Case('out_labels', 'truncate_half'), faults.Case('out_labels', 'bit_flips', 1),
    faults.Case('depth', 'unreadable'),
    # the tools added to the catalogue later, each case a bug it found
    faults.Case('nus_table', 'missing_key'), faults.Case('nus_table', 'dangling_ref'),
    faults.Case('check_info', 'wrong_shape'), faults.Case('vis_labels', 'truncate_half'),
    faults.Case('vis_labels', 'directory'), faults.Case('synthetic_config', 'wrong_type'),
    faults.Case('synthetic_config', 'empty'), faults.Case('demo_config', 'syntax_error'),
]


@pytest.mark.parametrize('case', SUBSET, ids=[c.name for c in SUBSET])
def test_fault_subset_is_handled(ws, case):
    res = fh.run_case(ws, case)
    if res.outcome == 'not_applicable':
        assert case.damage == 'unreadable' and os.geteuid() == 0
        pytest.skip(res.message)
    assert res.outcome == 'handled', f'{res.message}\n' + '\n'.join(res.problems)
    if case.must_detect and faults.TARGETS.get(case.target, faults.TARGETS['info']).role != 'redo':
        assert res.rc in (1, 2)


def test_one_case_through_a_real_subprocess(ws):
    """The in-process runs above stand for the CLI: the same case in a fresh interpreter."""
    sub = fh.Workspace(**{**ws.__dict__, 'runner': 'subprocess', '_n': 900})
    res = fh.run_case(sub, faults.Case('info', 'truncate_half'))
    assert res.outcome == 'handled', res.problems
    assert res.rc == 2 and res.message.startswith('error: ') and 'infos.pkl' in res.message


def test_kill_trials_resume_to_identical_labels(ws):
    """Killed as soon as the first status record, then the first label file, appears; and once at a
    random moment."""
    first_status = lambda out: bool(glob.glob(os.path.join(out, 'status', '*.json')))       # noqa: E731
    first_label = lambda out: bool(fo.label_files(out))                                      # noqa: E731
    k = ct.kill_trials(ws, 'create_shelfocc_labels', ws.label_args, ws.ref_out, trials=2, seed=5,
                       log=lambda m: None, triggers=[first_status, first_label])
    assert k['identical'] == 2 and k['killed'] == 2, k['rows']
    assert k['phases'].get('while writing labels', 0) >= 1, k['rows']
    k = ct.kill_trials(ws, 'create_shelfocc_labels', ws.label_args, ws.ref_out, trials=1, seed=5, log=lambda m: None)
    assert k['identical'] == 1, k['rows']


def _first_of_each_kind(paths):
    """The first write of a status record, of a label file, of the infos and of the meta."""
    kinds = ('status', 'labels.npz', 'shelfocc_infos.pkl', 'meta.json')
    return [next(i for i, p in enumerate(paths) if k in p) for k in kinds]


def test_full_disk_while_writing_is_named_and_resumed(ws):
    e = ct.enospc_sweep(ws, ws.ref_out, pick=_first_of_each_kind, log=lambda m: None)
    assert e['writes'] >= 10 and e['tried'] == 4    # statuses, 4 label files, infos, meta
    bad = [r for r in e['rows'] if r['problems']]
    assert not bad, bad
    assert all('No space left on device' in r['message'] for r in e['rows'])
    assert [r['path'].split(os.sep)[0] for r in e['rows']][:2] == ['status', 'gts']
