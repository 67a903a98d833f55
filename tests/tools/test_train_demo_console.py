"""tools/train_demo.py's runner shows a command's output on the console and keeps it in the log."""
import importlib.util
import os
import sys

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def _tool():
    spec = importlib.util.spec_from_file_location('train_demo', os.path.join(REPO, 'tools', 'train_demo.py'))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_progress_reaches_console_and_log(tmp_path, capsys):
    log = tmp_path / 'train_demo.log'
    lines = ['Epoch(train) [1][1/3] eta: 0:00:02 loss: 7.8', 'Epoch(train) [1][2/3] eta: 0:00:01 loss: 7.1']
    code = f'import sys; print({lines[0]!r}); print({lines[1]!r}, file=sys.stderr)'
    _tool().run([sys.executable, '-c', code], str(log))
    out = capsys.readouterr().out
    for ln in lines:
        assert ln in out and ln in log.read_text()
