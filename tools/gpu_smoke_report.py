#!/usr/bin/env python
"""The Python half of tools/gpu_smoke.sh: the GPU probe and the report of a smoke training.

    python tools/gpu_smoke_report.py probe             # exit 0 and the GPU's name, or exit 3: no CUDA GPU
    python tools/gpu_smoke_report.py report WORK_DIR [--test-json FILE] [--test-seconds S] [--expect-iters N]

``report`` reads the training's mmengine logs in WORK_DIR: ``<timestamp>/vis_data/scalars.json``
(one JSON record per logged iteration: ``iter``, ``loss``, ``time`` (s per iteration, data included),
``memory`` (MB, torch.cuda.max_memory_allocated since the previous log line)) or, where no
scalars file exists, the text log ``<timestamp>/<timestamp>.log`` (lines ``Epoch(train) [e][i/n]
... time: T  data_time: D  memory: M  loss: L ...``). It prints iterations/s (over every logged
iteration but the first, which holds the CUDA warm-up; and over all of them), the peak GPU memory
and the loss at the first and the last iteration; ``--expect-iters`` refuses a log that stops
short or logs the loss only every k iterations (the smoke logs every iteration).
"""
import argparse
import glob
import json
import os
import re
import sys

LINE = re.compile(r'Epoch\(train\)\s*\[\s*(\d+)\]\[\s*(\d+)/(\d+)\]')
FIELD = re.compile(r'(?<![\w/])([\w/]+): (-?[\d.]+(?:e[-+]?\d+)?)')


def probe() -> int:
    """Exit status 0 (and the GPU's name on stdout) when torch sees a CUDA GPU, else 3."""
    import torch
    if not torch.cuda.is_available():
        print('no CUDA GPU: torch.cuda.is_available() is False'
              + (f' (torch {torch.__version__}, built without CUDA)' if torch.version.cuda is None else ''))
        return 3
    print(f'{torch.cuda.get_device_name(0)} ({torch.cuda.device_count()} visible, torch {torch.__version__}, '
          f'CUDA {torch.version.cuda})')
    return 0


def read_scalars(path: str) -> dict:
    """``{iter: record}`` of the training records of one mmengine ``scalars.json`` (validation and test
    records, which carry no ``loss``, are left out)."""
    out = {}
    with open(path) as fh:
        for no, line in enumerate(fh, 1):
            if not line.strip():
                continue
            try:
                rec = json.loads(line)
            except ValueError as e:
                raise SystemExit(f'{path}:{no}: not a JSON record ({e})') from None
            if 'loss' in rec and 'iter' in rec:
                out[int(rec['iter'])] = rec
    return out


def read_text_log(path: str) -> dict:
    """``{iter: record}`` parsed from the training lines of an mmengine text log; ``iter`` is the global
    iteration ``(epoch - 1) * iterations per epoch + i``."""
    out = {}
    with open(path, errors='replace') as fh:
        for line in fh:
            m = LINE.search(line)
            if not m:
                continue
            epoch, i, n = (int(g) for g in m.groups())
            rec = {k: float(v) for k, v in FIELD.findall(line[m.end():])}
            if 'loss' in rec:
                out[(epoch - 1) * n + i] = dict(rec, iter=(epoch - 1) * n + i)
    return out


def training_records(work_dir: str) -> tuple:
    """``(records by iteration, the files read)`` of the training logs in ``work_dir`` (every run of
    the work dir, later runs overriding earlier ones at the same iteration)."""
    files = sorted(glob.glob(os.path.join(work_dir, '*', 'vis_data', 'scalars.json')))
    reader = read_scalars
    if not files:
        files = sorted(p for p in glob.glob(os.path.join(work_dir, '*', '*.log'))
                       if os.path.basename(p)[:-4] == os.path.basename(os.path.dirname(p)))
        reader = read_text_log
    if not files:
        raise SystemExit(f'{work_dir}: no mmengine log (<timestamp>/vis_data/scalars.json or '
                         '<timestamp>/<timestamp>.log)')
    recs = {}
    for path in files:
        recs.update(reader(path))
    if not recs:
        raise SystemExit(f'{", ".join(files)}: no training iteration with a loss logged')
    return recs, files


def summarize(recs: dict, expect_iters: int | None = None) -> dict:
    """Iterations/s, peak memory (MB, None without CUDA) and the first and last losses of ``recs``."""
    iters = sorted(recs)
    if expect_iters is not None:
        if iters[-1] < expect_iters:
            raise SystemExit(f'the training logged up to iteration {iters[-1]}, not {expect_iters}')
        if iters[:2] != [1, 2] and expect_iters > 1:
            raise SystemExit(f'the loss is logged at iterations {iters[:3]}...: the smoke needs every '
                             'iteration (default_hooks.logger.interval=1, log_processor.window_size=1)')
    times = [float(recs[i]['time']) for i in iters if 'time' in recs[i]]
    mem = [float(recs[i]['memory']) for i in iters if 'memory' in recs[i]]
    steady = times[1:] or times
    return dict(first_iter=iters[0], last_iter=iters[-1], loss_first=float(recs[iters[0]]['loss']),
                loss_last=float(recs[iters[-1]]['loss']), logged=len(iters),
                iters_per_s=len(steady) / sum(steady) if steady and sum(steady) > 0 else None,
                iters_per_s_all=len(times) / sum(times) if times and sum(times) > 0 else None,
                peak_memory_mb=max(mem) if mem else None)


def report(args) -> int:
    recs, files = training_records(args.work_dir)
    s = summarize(recs, args.expect_iters)
    ips = 'n/a' if s['iters_per_s'] is None else f'{s["iters_per_s"]:.3f}'
    ips_all = 'n/a' if s['iters_per_s_all'] is None else f'{s["iters_per_s_all"]:.3f}'
    mem = 'n/a (no CUDA memory in the log)' if s['peak_memory_mb'] is None else \
        f'{s["peak_memory_mb"]:.0f} MB ({s["peak_memory_mb"] / 1024:.2f} GiB, torch max_memory_allocated)'
    print(f'training log: {", ".join(os.path.relpath(f) for f in files)}')
    print(f'iterations/s: {ips} (iterations 2-{s["last_iter"]}); {ips_all} with the first')
    print(f'peak GPU memory: {mem}')
    print(f'loss at iteration {s["first_iter"]}: {s["loss_first"]:.4f}')
    print(f'loss at iteration {s["last_iter"]}: {s["loss_last"]:.4f}')
    if args.test_json:
        try:
            with open(args.test_json) as fh:
                metrics = json.load(fh)
        except (OSError, ValueError) as e:
            raise SystemExit(f'{args.test_json}: no test metrics ({e})') from None
        keys = [k for k in ('occ/mIoU_15', 'occ/mIoU_17', 'occ/IoU', 'ray/RayIoU', 'occ/num_frames')
                if k in metrics] or sorted(metrics)
        print('test: ' + ', '.join(f'{k} {metrics[k]:.2f}' for k in keys)
              + (f'; {args.test_seconds:.0f} s wall' if args.test_seconds is not None else ''))
    if args.json:
        from shelfocc.fileio import write_json
        write_json(args.json, s)
    return 0


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest='cmd', required=True)
    sub.add_parser('probe', help='exit 0 when a CUDA GPU is visible to torch, 3 when not')
    r = sub.add_parser('report', help='iterations/s, peak memory and losses of a training work dir')
    r.add_argument('work_dir')
    r.add_argument('--expect-iters', type=int, default=None, help='refuse a log that does not reach this iteration')
    r.add_argument('--test-json', default=None, help="tools/test.py --json output to print")
    r.add_argument('--test-seconds', type=float, default=None, help='wall time of the test pass')
    r.add_argument('--json', default=None, help='also write the summary here')
    args = p.parse_args(argv)
    return probe() if args.cmd == 'probe' else report(args)


if __name__ == '__main__':
    sys.exit(main())
