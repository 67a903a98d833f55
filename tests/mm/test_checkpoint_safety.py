"""Checkpoints: tools/test.py loads weights only (no code runs), damaged files are named in one line."""
import os
import os.path as osp

import numpy as np
import pytest

from tests._deps import require

require('mmengine')
torch = pytest.importorskip('torch')

from shelfocc.fileio import InputError  # noqa: E402


class _Payload:
    """Unpickling this runs ``open(path, 'w')``: the stand-in for code a hostile checkpoint runs."""

    def __init__(self, path):
        self.path = path

    def __reduce__(self):
        return (open, (self.path, 'w'))


def _mm_style_checkpoint(path):
    """What mmengine's Runner.save_checkpoint writes: weights, meta, the message hub's HistoryBuffers
    (numpy arrays, bound methods), optimizer and scheduler states."""
    from mmengine.logging import MessageHub
    hub = MessageHub.get_instance('test_checkpoint_safety')
    hub.update_scalar('train/loss', 0.5)
    hub.update_scalar('train/lr', np.float64(0.01))
    hub.update_info('iter', 3)
    p = torch.nn.Parameter(torch.arange(4.0))
    ck = {'meta': {'epoch': 1, 'iter': 3, 'seed': 0, 'cfg': 'model = dict()', 'dataset_meta': {'classes': ('a',)}},
          'state_dict': {'w': torch.arange(4.0)}, 'message_hub': hub.state_dict(),
          'optimizer': torch.optim.SGD([p], lr=0.1, momentum=0.9).state_dict(),
          'param_schedulers': [{'base_lrs': [0.1], 'last_step': 3}]}
    torch.save(ck, path)
    return ck


def test_weights_only_loader_reads_mmengine_checkpoints(tmp_path):
    from shelfocc.mm.engine.checkpoint import load_from_local_weights_only
    path = str(tmp_path / 'epoch_1.pth')
    _mm_style_checkpoint(path)
    with pytest.raises(Exception, match='Weights only load failed'):   # the plain weights-only load refuses it
        torch.load(path, weights_only=True)
    ck = load_from_local_weights_only(path, map_location='cpu')
    assert torch.equal(ck['state_dict']['w'], torch.arange(4.0))
    buf = ck['message_hub']['log_scalars']['train/loss']
    assert ck['meta']['epoch'] == 1 and buf._log_history.tolist() == [0.5]
    assert buf.mean() == 0.5 and buf.statistics('current') == 0.5     # the buffer works (a test run logs it)


def test_getattr_of_a_weights_only_load_reaches_history_buffer_methods_only(tmp_path):
    import pickle

    from mmengine.logging import HistoryBuffer

    from shelfocc.mm.engine.checkpoint import _history_buffer_method, load_from_local_weights_only
    assert _history_buffer_method(HistoryBuffer, 'mean') is HistoryBuffer.mean
    for obj, name in ((HistoryBuffer, '__init__'), (os, 'system'), (HistoryBuffer, '_statistics_methods')):
        with pytest.raises(pickle.UnpicklingError):
            _history_buffer_method(obj, name)
    path = str(tmp_path / 'getattr.pth')
    torch.save({'f': os.path.join}, path)            # pickled as a global: refused
    with pytest.raises(InputError, match='weights-only load refuses'):
        load_from_local_weights_only(path)


def test_weights_only_loader_runs_no_code(tmp_path):
    from shelfocc.mm.engine.checkpoint import load_from_local_trusted, load_from_local_weights_only
    path, sentinel = str(tmp_path / 'evil.pth'), str(tmp_path / 'code_ran')
    torch.save({'state_dict': {'w': torch.zeros(1)}, 'meta': _Payload(sentinel)}, path)
    with pytest.raises(InputError, match=f'{path}: holds objects a weights-only load refuses'):
        load_from_local_weights_only(path)
    assert not osp.exists(sentinel)
    load_from_local_trusted(path)          # the trusted loader (tools/train.py --resume) does run it
    assert osp.exists(sentinel)


@pytest.mark.parametrize('damage', ['truncate', 'empty', 'random', 'directory', 'missing'])
def test_damaged_checkpoint_named(tmp_path, damage):
    from shelfocc.mm.engine.checkpoint import load_from_local_weights_only
    from shelfocc.robustness.faults import random_bytes
    path = str(tmp_path / 'ck.pth')
    _mm_style_checkpoint(path)
    good = open(path, 'rb').read()
    if damage == 'directory':
        os.remove(path)
        os.makedirs(path)
    elif damage == 'missing':
        os.remove(path)
    else:
        bad = {'truncate': good[:len(good) // 2], 'empty': b'', 'random': random_bytes(good, 0)}[damage]
        open(path, 'wb').write(bad)
    with pytest.raises(InputError, match=f'{path}: (not a readable checkpoint|checkpoint (a directory|not found))'):
        load_from_local_weights_only(path)


@pytest.mark.parametrize('seed', range(6))
def test_bit_flips_that_torch_loads_silently_are_named(tmp_path, seed):
    """torch.load reads its zip container without checking the CRC-32s: flipped bits in the weights load
    as other weights. Both loaders check them first and name the file and the damaged member."""
    from shelfocc.mm.engine.checkpoint import load_from_local_trusted, load_from_local_weights_only
    from shelfocc.robustness.faults import bit_flips
    path = str(tmp_path / 'ck.pth')
    ck = _mm_style_checkpoint(path)
    good = open(path, 'rb').read()
    bad = bytearray(good)
    # flips inside the bytes of the weights' storage: where (the member's data offset) is found by
    # searching for the tensor's own bytes, independent of the zip code under test
    raw = ck['state_dict']['w'].numpy().tobytes()
    at = good.index(raw)
    flipped = bit_flips(raw, seed, flips=1 + seed)
    bad[at:at + len(raw)] = flipped
    open(path, 'wb').write(bytes(bad))
    silently = torch.load(path, weights_only=False)['state_dict']['w']       # what torch alone does
    assert not torch.equal(silently, ck['state_dict']['w'])
    for load in (load_from_local_weights_only, load_from_local_trusted):
        with pytest.raises(InputError, match=f'^{path}: damaged checkpoint: .*/data/.* fails its CRC-32 check'):
            load(path)


def test_a_checkpoint_without_crcs_loads_with_a_warning(tmp_path, caplog):
    from shelfocc.mm.engine.checkpoint import load_from_local_weights_only
    path = str(tmp_path / 'ck.pth')
    torch.serialization.set_crc32_options(False)
    try:
        torch.save({'state_dict': {'w': torch.arange(4.0)}}, path)
    finally:
        torch.serialization.set_crc32_options(True)
    assert torch.equal(load_from_local_weights_only(path)['state_dict']['w'], torch.arange(4.0))
    assert 'without CRC-32s' in caplog.text


def test_tools_test_refuses_a_damaged_or_hostile_checkpoint_in_one_line(tiny_root, tmp_path, plugin, capsys):
    from tests.mm.test_tools import CFG, TINY, _one_scene, _tool
    ann = _one_scene(tiny_root, tmp_path)
    cfg = tmp_path / 'cfg.py'
    cfg.write_text(CFG.format(tiny=TINY, root=str(tiny_root), ann=str(ann), val_interval=10))
    test = _tool('test')
    sentinel = tmp_path / 'code_ran'
    evil = tmp_path / 'evil.pth'
    torch.save({'state_dict': {}, 'meta': _Payload(str(sentinel))}, evil)
    half = tmp_path / 'half.pth'
    _mm_style_checkpoint(str(half))
    half.write_bytes(half.read_bytes()[:100])
    for ck, needle in ((evil, 'holds objects a weights-only load refuses'), (half, 'not a readable checkpoint'),
                       (tmp_path / 'nope.pth', 'checkpoint not found')):
        rc = test.main([str(cfg), str(ck), '--work-dir', str(tmp_path / 'w')])
        err = capsys.readouterr().err.strip().splitlines()
        assert rc == 2
        assert err[-1].startswith(f'error: {ck}: {needle}') and 'Traceback' not in '\n'.join(err)
    assert not sentinel.exists()
