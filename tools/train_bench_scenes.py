"""tools/train_bench.py --train-scenes N: the learning curve over scenes (helpers).

A scene run trains the labels model on the first N training scenes (info order) for the full
bench's number of iterations: the epochs are scaled by (full training frames / the N scenes'
frames), the epoch-based schedulers with them, and the validation comes every ``epochs / max_epochs``
epochs, i.e. at the same iterations as the full bench's validations. Its scores go into the entry
``scene_curve[N]`` of the bench's results file, beside the full bench (N = all training scenes),
whose data, labels and validation scenes must be the same.
"""
import hashlib
import json
import os


def digest(obj) -> str:
    """A short digest of a JSON-able object (tuples and lists alike: a record read back matches)."""
    return hashlib.sha1(json.dumps(obj, sort_keys=True, default=str).encode()).hexdigest()[:12]


def scene_split(train_infos: dict, n: int) -> tuple:
    """``(infos, scene names)`` of the first ``n`` training scenes of ``train_infos`` (info order).

    Args:
        train_infos: ``{'metainfo', 'data_list'}`` of the full training split.
        n: number of scenes, 0 < n < the number of training scenes (all of them is the full bench).
    """
    order = list(dict.fromkeys(d['scene_name'] for d in train_infos['data_list']))
    if not 0 < n < len(order):
        raise SystemExit(f'--train-scenes {n}: the bench has {len(order)} training scenes; N must be 1 to '
                         f'{len(order) - 1} (all {len(order)} is the full bench, `make train-bench`)')
    keep = set(order[:n])
    return (dict(metainfo=dict(train_infos['metainfo'], train_scenes=n),
                 data_list=[d for d in train_infos['data_list'] if d['scene_name'] in keep]), order[:n])


def scene_schedule(cfg, full_iters: int, iters_per_epoch: int, same: str = 'iterations') -> tuple:
    """``(epochs, val_interval, cfg-options)`` of a scene run with ``iters_per_epoch`` iterations per
    epoch that trains for ``full_iters`` iterations (at least), as the full bench does; with
    ``same='epochs'`` the config's own schedule (its epochs, so fewer iterations: no options).

    Every scheduler with ``by_epoch`` (mmengine's default) has its ``begin``/``end``/``T_max`` scaled with
    the epochs; iteration-based ones (the warm-up) are kept.
    """
    max_epochs = int(cfg.train_cfg.max_epochs)
    if same == 'epochs':
        return max_epochs, int(cfg.train_cfg.get('val_interval', 1)), []
    if same != 'iterations':
        raise ValueError(f'same={same!r}: one of iterations, epochs')
    epochs = -(-int(full_iters) // int(iters_per_epoch))
    val_interval = max(1, round(epochs * int(cfg.train_cfg.get('val_interval', 1)) / max_epochs))
    opts = [f'train_cfg.max_epochs={epochs}', f'train_cfg.val_interval={val_interval}']
    scheds = cfg.get('param_scheduler') or []
    for i, s in enumerate([scheds] if isinstance(scheds, dict) else scheds):
        if not s.get('by_epoch', True):
            continue
        for key in ('begin', 'end', 'T_max'):
            if key in s:
                opts.append(f'param_scheduler.{i}.{key}={round(s[key] * epochs / max_epochs)}')
    return epochs, val_interval, opts


def compatible(full: dict, entry: dict) -> list:
    """What differs between the full bench's results ``data`` and a scene run's ``entry`` (data digest,
    label configuration, validation scenes); ``[]`` when the two are comparable."""
    c = full.get('config', {})
    diffs = []
    if c.get('label_config_hash') != entry['label_config_hash']:
        diffs.append(f'labels {c.get("label_config_hash")} vs {entry["label_config_hash"]}')
    if c.get('scenes', {}).get('val') != entry['val_scenes']:
        diffs.append(f'validation scenes {c.get("scenes", {}).get("val")} vs {entry["val_scenes"]}')
    if digest(c.get('data')) != entry['data_digest']:
        diffs.append(f'data {digest(c.get("data"))} vs {entry["data_digest"]}')
    if c.get('train_config') != entry['train_config']:
        diffs.append(f'config {c.get("train_config")} vs {entry["train_config"]}')
    return diffs


def merge_into_results(path: str, key: str, entry: dict) -> str:
    """Put ``entry`` as ``scene_curve[key]`` (``'N'``, or ``'N_epochs'`` for the config's epochs) into the
    results file ``path`` (atomic; the README blocks
    are refreshed when it is the repository's). Refuses a file without a comparable full bench."""
    from shelfocc.results import write_results
    try:
        with open(path) as fh:
            rec = json.load(fh)
        full = rec['data']
    except (OSError, ValueError, KeyError) as e:
        raise SystemExit(f'{path}: no full-bench results to add the scene run to ({e}); run the full bench '
                         '(`make train-bench`) first') from None
    diffs = compatible(full, entry)
    if diffs:
        raise SystemExit(f'{path}: its full bench is not comparable with this scene run: ' + '; '.join(diffs))
    full.setdefault('scene_curve', {})[key] = entry
    return write_results(path, rec)


def carry_scene_curve(old_path: str | None, data: dict) -> dict:
    """``data`` (a new full-bench record) with the comparable ``scene_curve`` entries of the results
    file at ``old_path`` (a rerun of the full bench keeps the scene runs it can be compared with)."""
    if not old_path or not os.path.isfile(old_path):
        return data
    try:
        with open(old_path) as fh:
            old = json.load(fh)['data'].get('scene_curve', {})
    except (OSError, ValueError, KeyError, AttributeError):
        return data
    keep = {k: v for k, v in old.items() if not compatible(data, v)}
    return dict(data, scene_curve=keep) if keep else data
