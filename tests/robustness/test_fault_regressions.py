"""Regression tests, one per bug the fault catalogue found (benchmarks/bench_faults.py), and the
trust boundaries: label and cache paths taken from an info file never leave the output folders."""
import errno
import json
import os
import pickle

import numpy as np
import pytest

from shelfocc.fileio import InputError, atomic_path, load_json, load_pickle, save_labels, write_pickle
from shelfocc.fileio.infos import parse_frame
from shelfocc.fileio.paths import find_label_files, label_path

from ..labelgen import toy_scene as ts


def _info(**over):
    info = dict(token='t0', scene_name='s0', timestamp=1, ego2global=np.eye(4).tolist(),
                images={'CAM_FRONT': dict(img_path='samples/CAM_FRONT/a.jpg', cam2img=ts.K.tolist(),
                                          cam2ego=np.eye(4).tolist(), height=10, width=20)})
    info.update(over)
    return info


# ----------------------------------------------------------------------------- info pickles

@pytest.mark.parametrize('content', [b'\x80\x04\x95\x10\x00\x00\x00\x00\x00\x00\x00\x8c\x03\xff\xfe\xfd',
                                     b'\x80\x04K\x01K\x02\x86\x94R.', bytes(range(200, 256))])
def test_regression_damaged_pickle_is_an_input_error_naming_the_file(tmp_path, content):
    """Random bytes raised UnicodeDecodeError / TypeError / ValueError tracebacks."""
    p = tmp_path / 'infos.pkl'
    p.write_bytes(content)
    with pytest.raises(InputError, match=str(p)):
        load_pickle(str(p))


def test_regression_pickle_path_that_is_a_directory(tmp_path):
    """IsADirectoryError was a traceback (exit 1) in create_shelfocc_labels.py and estimate_label_quality.py."""
    with pytest.raises(InputError, match=f'{tmp_path}: cannot read the file'):
        load_pickle(str(tmp_path))


def test_regression_non_integer_timestamp_named(tmp_path):
    with pytest.raises(InputError, match=r'infos.pkl: .*timestamp must be an integer.*yesterday'):
        parse_frame(_info(timestamp='yesterday'), str(tmp_path), where='infos.pkl')


# ----------------------------------------------------------------------------- trust boundaries

@pytest.mark.parametrize('key,value', [('scene_name', '../../evil'), ('scene_name', '..'), ('token', '/abs/tok'),
                                       ('token', 'a/b'), ('scene_name', '')])
def test_scene_names_and_tokens_that_leave_the_output_folder_are_refused(tmp_path, key, value):
    with pytest.raises(InputError, match=f'infos.pkl: .*{key} .*not a plain name'):
        parse_frame(_info(**{key: value}), str(tmp_path), where='infos.pkl')


@pytest.mark.parametrize('img_path', ['../../outside/a.jpg', 'samples/../../a.jpg', '/elsewhere/a.jpg'])
def test_image_paths_that_leave_the_data_root_are_refused(tmp_path, img_path):
    """Their cache files <cache root>/<path relative to the data root> would be written outside the cache root."""
    info = _info()
    info['images']['CAM_FRONT']['img_path'] = img_path
    with pytest.raises(InputError, match='lies outside the data root'):
        parse_frame(info, str(tmp_path / 'data'), where='infos.pkl')


def test_absolute_image_path_inside_the_data_root_is_accepted(tmp_path):
    info = _info()
    info['images']['CAM_FRONT']['img_path'] = str(tmp_path / 'samples' / 'CAM_FRONT' / 'a.jpg')
    frame = parse_frame(info, str(tmp_path), where='infos.pkl')
    assert frame.cameras[0].rel_stem == os.path.join('samples', 'CAM_FRONT', 'a')


def test_label_run_refuses_a_scene_name_that_escapes_before_writing(tmp_path):
    from shelfocc.labelgen.config import build_config
    from shelfocc.runs import run_labels
    info = ts.make_scene(str(tmp_path / 'in'), n_frames=1, scene='toy')
    data = pickle.load(open(info, 'rb'))
    data['data_list'][0]['scene_name'] = '../../escaped'
    write_pickle(info, data)
    out = tmp_path / 'deep' / 'out'
    with pytest.raises(InputError, match='not a plain name'):
        run_labels(str(tmp_path / 'in'), info, str(tmp_path / 'in' / 'depth'), str(tmp_path / 'in' / 'sem'),
                   str(out), build_config(), progress=False)
    assert not (tmp_path / 'escaped').exists() and not (tmp_path / 'deep' / 'escaped').exists()
    assert not out.exists() or not any(out.rglob('*.npz'))


# ----------------------------------------------------------------------------- configs and JSON

@pytest.mark.parametrize('text,needle', [
    (b'voting = dict(min_points=\n', r':1: not a valid Python config'),
    (b'voting = dict(min_points=1 / 0)\n', r': the engine config file failed when run \(ZeroDivisionError'),
    (b'\xff\xfevoting = 1\n', r': not a text config file \(not UTF-8 at byte 0\)'),
])
def test_regression_broken_engine_config_named(tmp_path, text, needle):
    """Syntax errors and exceptions in a config file were tracebacks; non-UTF-8 was 'codec can't decode'
    without the file."""
    from shelfocc.runs.options import engine_config_from
    p = tmp_path / 'cfg.py'
    p.write_bytes(text)
    with pytest.raises(InputError, match=f'{p}{needle}'):
        engine_config_from(str(p))


def test_regression_engine_config_that_is_a_directory(tmp_path):
    from shelfocc.runs.options import engine_config_from
    with pytest.raises(InputError, match=f'{tmp_path}: a directory where the engine config'):
        engine_config_from(str(tmp_path))


@pytest.mark.parametrize('content,needle', [(b'[1, 2]', 'not a label set meta.json'),
                                            (b'{"config_hash": ', 'not valid JSON'),
                                            (b'\xff\xfe{}', 'not UTF-8'), (None, 'dangling symbolic link')])
def test_regression_damaged_output_meta_is_named(tmp_path, content, needle):
    """A damaged meta.json in --out-dir: JSON errors without the file, AttributeError on a list."""
    from shelfocc.runs.config import PipelineConfig
    from shelfocc.runs.plan import check_label_dir
    meta = tmp_path / 'meta.json'
    if content is None:
        os.symlink(str(tmp_path / 'gone'), meta)
    else:
        meta.write_bytes(content)
    cfg = PipelineConfig(data_root=str(tmp_path), info_file='x', work_dir=str(tmp_path), label_dir=str(tmp_path))
    with pytest.raises(InputError, match=f'{meta}: .*{needle}'):
        check_label_dir(cfg, 'abc')


def test_load_json_names_unreadable_kinds(tmp_path):
    with pytest.raises(InputError, match=f'{tmp_path}: cannot read'):
        load_json(str(tmp_path))


def test_regression_damaged_cache_meta_is_named(tmp_path):
    from shelfocc.foundation.caches import CacheConfig, check_meta
    (tmp_path / 'meta.json').write_text('[1, 2, 3]')
    with pytest.raises(InputError, match='meta.json: not a cache meta.json'):
        check_meta(CacheConfig(data_root=str(tmp_path), out_root=str(tmp_path)), {'model': 'x'})


# ----------------------------------------------------------------------------- status records

def test_regression_status_record_not_an_object_is_not_trusted(tmp_path):
    """A status record holding a JSON list raised AttributeError ('list' has no 'get')."""
    from shelfocc.runs import read_status
    os.makedirs(tmp_path / 'status')
    (tmp_path / 'status' / 's.json').write_text('[1, 2, 3]')
    assert read_status(str(tmp_path), 's') is None


def _toy_run(tmp_path, n_frames=2):
    from shelfocc.labelgen.config import build_config
    from shelfocc.runs import run_labels
    info = ts.make_scene(str(tmp_path / 'in'), n_frames=n_frames, scene='toy')
    out = str(tmp_path / 'out')
    args = (str(tmp_path / 'in'), info, str(tmp_path / 'in' / 'depth'), str(tmp_path / 'in' / 'sem'), out,
            build_config())
    return lambda: run_labels(*args, progress=False), out


def test_regression_status_path_that_is_a_directory_fails_the_scene(tmp_path):
    """SceneStatus was created outside run_scene's error handling: IsADirectoryError crashed the run."""
    run, out = _toy_run(tmp_path, 1)
    os.makedirs(os.path.join(out, 'status', 'toy.json'))
    summary = run()
    assert list(summary['failed']) == ['toy']
    assert 'status' in summary['failed']['toy'] and os.path.join(out, 'status', 'toy.json') in summary['failed']['toy']


@pytest.mark.parametrize('damage', ['truncate', 'same_size_other_bytes'])
def test_regression_damaged_label_file_of_a_finished_scene_is_redone(tmp_path, damage):
    """A finished scene's labels were trusted by file existence alone: a truncated or overwritten
    labels.npz stayed and the scene was skipped. The status record now keeps each file's size and CRC-32."""
    from shelfocc.fileio import load_labels
    run, out = _toy_run(tmp_path)
    assert run()['finished'] == ['toy']
    path = label_path(os.path.join(out, 'gts'), 'toy', 'toy-001')
    good = open(path, 'rb').read()
    st = json.load(open(os.path.join(out, 'status', 'toy.json')))
    assert st['stages']['labels']['files']['toy-001']['bytes'] == len(good)
    bad = good[: len(good) // 2] if damage == 'truncate' else good[:-8] + b'\0' * 8
    open(path, 'wb').write(bad)
    summary = run()
    assert summary['finished'] == ['toy'] and not summary['skipped']
    assert open(path, 'rb').read() == good
    load_labels(path)
    # untouched again: skipped, and the skip keeps the digests for the next run
    assert run()['skipped'] == ['toy']
    st = json.load(open(os.path.join(out, 'status', 'toy.json')))
    assert 'toy-001' in st['stages']['labels']['files']


# ----------------------------------------------------------------------------- label folders

@pytest.mark.parametrize('kind', ['directory', 'dangling_symlink'])
def test_regression_non_file_where_a_label_file_should_be_is_named(tmp_path, kind):
    """A directory or dangling link named labels.npz in a GT root was skipped silently (exit 0)."""
    lab = np.zeros((200, 200, 16), np.uint8)
    save_labels(label_path(str(tmp_path), 's', 't0'), lab, lab, lab)
    bad = label_path(str(tmp_path), 's', 't1')
    os.makedirs(os.path.dirname(bad))
    os.makedirs(bad) if kind == 'directory' else os.symlink(bad + '.gone', bad)
    with pytest.raises(InputError, match=f'{bad}: a (directory|dangling symbolic link) where a file should be'):
        find_label_files(str(tmp_path))


def test_regression_quality_label_directory_is_named(tmp_path):
    from shelfocc.labelgen.quality import estimate_label_quality
    run, out = _toy_run(tmp_path, 1)
    run()
    p = label_path(os.path.join(out, 'gts'), 'toy', 'toy-000')
    os.remove(p)
    os.makedirs(p)
    with pytest.raises(InputError, match=f'{p}: a directory'):
        estimate_label_quality(str(tmp_path / 'in'), str(tmp_path / 'in' / 'infos.pkl'), str(tmp_path / 'in' / 'depth'),
                               str(tmp_path / 'in' / 'sem'), out)


# ----------------------------------------------------------------------------- full disk

def test_regression_full_disk_error_names_the_file_and_leaves_nothing(tmp_path, monkeypatch):
    """ENOSPC from a write named no file ('[Errno 28] No space left on device')."""
    target = tmp_path / 'labels.npz'

    class Full:
        def __init__(self, f):
            self.f = f

        def write(self, data):
            self.f.write(data[:3])
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

        def __getattr__(self, k):
            return getattr(self.f, k)

    with pytest.raises(OSError, match=f'No space left on device: .{target}') as ei:
        with atomic_path(str(target)) as f:
            Full(f).write(b'0123456789')
    assert ei.value.errno == errno.ENOSPC and ei.value.filename == str(target)
    assert os.listdir(tmp_path) == []


def test_debug_flag_shows_the_traceback(tmp_path, capsys):
    import importlib.util
    repo = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    spec = importlib.util.spec_from_file_location('cl', os.path.join(repo, 'tools', 'create_shelfocc_labels.py'))
    tool = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tool)
    (tmp_path / 'bad.pkl').write_bytes(b'garbage')
    argv = ['--data-root', str(tmp_path), '--info-file', str(tmp_path / 'bad.pkl'), '--depth-root', str(tmp_path),
            '--semantic-root', str(tmp_path), '--out-dir', str(tmp_path / 'o'), '--quiet']
    assert tool.main(argv) == 2
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and err.startswith(f'error: {tmp_path / "bad.pkl"}: not a readable pickle')
    with pytest.raises(InputError, match='not a readable pickle'):
        tool.main(argv + ['--debug'])
