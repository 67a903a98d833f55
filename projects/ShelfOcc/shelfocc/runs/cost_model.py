"""Cost model of a labelling run: per stage images/s, GPU-hours, CPU core-hours and disk.

Every figure is computed from the benchmarks' results records (``results/bench_foundation.json``,
``results/bench_engine.json``, ``results/bench_disk.json``; the record dicts are passed in, nothing is
read here) and the dataset size; :func:`cost_rows` returns the table that
``tools/update_readmes.py`` renders into ``docs/label_generation.md`` and ``tools/cost_model.py``
prints for any dataset size or GPU budget.

Dataset: ``images = scenes x keyframes_per_scene x cameras`` (nuScenes trainval: 850 x 40 x 6).

* CPU rows come from the measured figures. Semantics: the benchmark's seconds per image on
  ``torch_threads`` threads (its whole-vocabulary projection when it ran a few prompts), core-hours
  ``= images x s/image x threads / 3600``. Label engine: the benchmark's default-engine sequence of
  ``F`` frames x ``cameras`` depth maps at the depth-cache size, scaled linearly to a scene's
  keyframes: core-hours ``= scenes x cpu_s x keyframes / F / 3600``.
* GPU rows are **estimates** unless the benchmark ran on a GPU: Grounding DINO at a published
  throughput of ``r`` image-text passes per second, ``P`` passes per image with the per-prompt
  protocol, divided by the ratio ``gd_ratio = (f + t) / (f / P + t)`` of the two paths' Grounding
  DINO time, from the measured (CPU) image part ``f`` and text part ``t`` per prompt (the per-prompt
  protocol runs the image part once per prompt, the shared path once per image; built from the
  parts, which the shared path times in one run, it does not depend on the load drifting between
  the two paths' runs); SAM at a published image-encoder time ``e``, times the measured (CPU) ratio
  of SAM's whole time per image (embedding + kept boxes) to its embedding:
  ``s/image = P / r / gd_ratio + e x sam_total / sam_embedding``; GPU-hours ``= images x s/image / 3600``.
* Disk: the benchmark's bytes per file times the files of the dataset (one per image for the caches,
  one per keyframe for the labels).
"""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class DatasetSize:
    """What is labelled.

    Attributes:
        name: shown in the table.
        scenes: scenes (nuScenes trainval: 700 train + 150 val).
        keyframes_per_scene: labelled keyframes per scene (a nuScenes scene: ~20 s at 2 Hz).
        cameras: cameras per keyframe.
    """

    name: str = 'nuScenes trainval'
    scenes: int = 850
    keyframes_per_scene: int = 40
    cameras: int = 6

    @property
    def images(self) -> int:
        return self.scenes * self.keyframes_per_scene * self.cameras


@dataclass(frozen=True)
class GpuAssumptions:
    """Published throughputs behind the GPU estimates (used only where no GPU was measured).

    Attributes:
        gd_passes_per_s: Grounding DINO image-text passes per second, low and high.
        gd_source: where ``gd_passes_per_s`` comes from.
        sam_embedding_s: seconds of one SAM ViT-H image embedding.
        sam_source: where ``sam_embedding_s`` comes from.
    """

    gd_passes_per_s: tuple = (0.5, 1.0)
    gd_source: str = 'Grounding DINO, reported 0.5-1 image/s on a V100 at full resolution (issue 11)'
    sam_embedding_s: float = 0.15
    sam_source: str = 'SAM ViT-H image encoder, ~0.15 s on an A100 (Kirillov et al., Segment Anything, 2023)'


#: ``bench_foundation`` summary keys the model reads (besides the speeds of both paths).
SUMMARY_KEYS = ('sam_s_reference', 'sam_s_shared', 'sam_embedding_s', 'image_features_s', 'text_part_s_per_prompt')


def gd_ratio(summary: dict, prompts: int) -> float:
    """``(f + t) / (f / P + t)``: per-prompt protocol over shared Grounding DINO time, from the parts."""
    f, t = summary['image_features_s'], summary['text_part_s_per_prompt']
    return (f + t) / (f / prompts + t)


def semantics_seconds(bench: dict, shared: bool) -> float:
    """CPU seconds per image of GroundedSAM over the whole vocabulary, one path."""
    s = bench['summary']
    pr = s.get('projected_full_vocabulary')
    if pr:
        return pr['shared_s' if shared else 'reference_s']
    return 1.0 / s['images_per_s_shared' if shared else 'images_per_s_reference']


def semantics_gpu_seconds(bench: dict, passes_per_s: float, gpu: GpuAssumptions, shared: bool) -> float:
    """Estimated GPU seconds per image (module docstring's formula)."""
    s = bench['summary']
    prompts = (s.get('projected_full_vocabulary') or {}).get('prompts', bench['prompts'])
    ratio = gd_ratio(s, prompts) if shared else 1.0
    sam_total = s['sam_s_shared' if shared else 'sam_s_reference']
    return prompts / passes_per_s / ratio + gpu.sam_embedding_s * sam_total / s['sam_embedding_s']


def engine_row(engine: dict, map_hw: list | None, keyframes: int) -> dict:
    """The default-engine row of ``bench_engine`` closest to a scene: at ``map_hw`` if there is one,
    then the frame count nearest ``keyframes`` (ties: the most frames)."""
    rows = [r for r in engine['rows'] if not r.get('config')]
    if not rows:
        raise ValueError('bench_engine has no default-engine row (all rows carry a config)')
    at = [r for r in rows if map_hw is not None and list(r['map_hw']) == list(map_hw)] or rows
    return max(at, key=lambda r: (-abs(r['frames'] - keyframes), r['frames']))


def _hours(x: float) -> float:
    return x / 3600.0


def cost_rows(foundation: dict, engine: dict, disk: dict, ds: DatasetSize = DatasetSize(),
              gpu: GpuAssumptions = GpuAssumptions()) -> list:
    """The cost table: one dict per row.

    Args:
        foundation, engine, disk: the ``data`` of the three results records.
        ds: dataset size.
        gpu: published figures for the GPU estimates.

    Returns:
        ``[{'stage', 'how', 'images_per_s', 'gpu_hours', 'cpu_core_hours', 'disk_bytes', 'formula'}]``;
        a figure that does not apply is None; ``gpu_hours`` of an estimate is a ``(low, high)`` pair.
    """
    lacking = [k for k in SUMMARY_KEYS if k not in foundation.get('summary', {})]
    if lacking:
        raise ValueError(f'bench_foundation results lack summary {lacking} (written before SAM was timed per '
                         f'path and its embedding apart): rerun python benchmarks/bench_foundation.py')
    n = ds.images
    rows = []
    threads = foundation['torch_threads']
    cpu_dev = foundation['device'] == 'cpu'
    for shared, name in ((False, 'per-prompt protocol'), (True, 'image features once per image')):
        sec = semantics_seconds(foundation, shared)
        how = 'measured' if cpu_dev else f'measured on {foundation["device"]}'
        rows.append(dict(stage=f'semantics, {name}', how=how,
                         images_per_s=1.0 / sec, gpu_hours=None if cpu_dev else _hours(n * sec),
                         cpu_core_hours=_hours(n * sec * threads) if cpu_dev else None, disk_bytes=None,
                         formula=f'{n:,} images x {sec:.1f} s/image' + (f' x {threads} threads' if cpu_dev else '')))
        if cpu_dev:
            slow, fast = (semantics_gpu_seconds(foundation, r, gpu, shared) for r in sorted(gpu.gd_passes_per_s))
            rows.append(dict(stage=f'semantics, {name}', how='GPU estimate', images_per_s=(1.0 / slow, 1.0 / fast),
                             gpu_hours=(_hours(n * fast), _hours(n * slow)), cpu_core_hours=None, disk_bytes=None,
                             formula=_gpu_formula(foundation, gpu, shared)))
    ma = foundation.get('mapanything') or {}
    rows.append(dict(stage='depth (MapAnything)', how='not measured', images_per_s=None, gpu_hours=None,
                     cpu_core_hours=None, disk_bytes=_disk(disk, ds, 'depth cache'),
                     formula=ma.get('skipped', 'no MapAnything rows in bench_foundation')))
    r = engine_row(engine, disk.get('map_hw'), ds.keyframes_per_scene)
    scale = ds.keyframes_per_scene / r['frames']
    rows.append(dict(stage='label engine', how='measured', images_per_s=r['frames'] * ds.cameras / r['wall_s'],
                     gpu_hours=None, cpu_core_hours=_hours(ds.scenes * r['cpu_s'] * scale),
                     disk_bytes=_disk(disk, ds, 'labels'),
                     formula=f'{ds.scenes} scenes x {r["cpu_s"]:.1f} CPU-s per {r["frames"]} frames x '
                             f'{ds.keyframes_per_scene}/{r["frames"]} ({r["map_hw"][1]}x{r["map_hw"][0]} depth maps, '
                             f'peak RSS {r["peak_rss_gib"]:.2f} GiB per scene)'))
    return rows


def _gpu_formula(foundation: dict, gpu: GpuAssumptions, shared: bool) -> str:
    s = foundation['summary']
    pr = s.get('projected_full_vocabulary') or {}
    prompts = pr.get('prompts', foundation['prompts'])
    ratio = gd_ratio(s, prompts) if shared else 1.0
    sam_total = s['sam_s_shared' if shared else 'sam_s_reference']
    lo, hi = sorted(gpu.gd_passes_per_s)
    return (f'{prompts} passes / ({lo:g}-{hi:g} passes/s) / {ratio:.2f} (Grounding DINO ratio from the measured '
            f'parts) + '
            f'{gpu.sam_embedding_s:g} s x {sam_total / s["sam_embedding_s"]:.2f} (measured SAM total / embedding)')


def _disk(disk: dict, ds: DatasetSize, item: str) -> int | None:
    """Bytes of the dataset's files of the ``bench_disk`` row whose item starts with ``item``."""
    for r in disk['rows']:
        if r['item'].startswith(item):
            files = ds.images if r['per_image'] else ds.scenes * ds.keyframes_per_scene
            return r['bytes_per_file'] * files
    return None


def ray_wall_hours(rows: list, ds: DatasetSize, gpus: int, shared: bool = True) -> tuple:
    """``(low, high)`` wall hours of ``run_pipeline --launcher ray --num-workers gpus`` (one GPU each).

    Each worker runs its scenes' stages in turn, so a scene costs its semantics GPU time plus its
    label-engine wall time (the measured CPU seconds per scene, on the bench machine's threads); the
    scenes split evenly over the workers. Depth is not included (not measured).
    """
    name = 'image features once per image' if shared else 'per-prompt protocol'
    sem = next(r for r in rows if r['stage'] == f'semantics, {name}' and r['gpu_hours'] is not None)
    lab = next(r for r in rows if r['stage'] == 'label engine')
    gpu_h = sem['gpu_hours'] if isinstance(sem['gpu_hours'], tuple) else (sem['gpu_hours'],) * 2
    label_wall_h = _hours(ds.images / lab['images_per_s'])
    return tuple((g + label_wall_h) / gpus for g in gpu_h)


# -- rendering --------------------------------------------------------------------------------------
def _range(v, fmt: str) -> str:
    if v is None:
        return ''
    return f'{fmt.format(v[0])}-{fmt.format(v[1])}' if isinstance(v, tuple) else fmt.format(v)


def _size(n: int | None) -> str:
    if n is None:
        return ''
    for unit, scale in (('TiB', 2**40), ('GiB', 2**30), ('MiB', 2**20)):
        if n >= scale:
            return f'{n / scale:.2f} {unit}'
    return f'{n} B'


def cost_markdown(records: dict, ds: DatasetSize = DatasetSize(), gpu: GpuAssumptions = GpuAssumptions(),
                  gpus: int = 8, up: str = '') -> str:
    """The cost table, its inputs and the Ray recipe's wall time, as Markdown.

    ``records``: ``{'bench_foundation': record, 'bench_engine': record, 'bench_disk': record}`` (whole
    results records: their ``command`` and ``date`` are cited).
    """
    data = {k: records[k]['data'] for k in ('bench_foundation', 'bench_engine', 'bench_disk')}
    rows = cost_rows(data['bench_foundation'], data['bench_engine'], data['bench_disk'], ds, gpu)
    src = '; '.join(f'[`results/{k}.json`]({up}results/{k}.json) (`{r["command"]}`, {r["date"][:10]})'
                    for k, r in records.items())
    table = ['| stage | how | images / s | GPU-hours | CPU core-hours | disk | formula and inputs |',
             '|---|---|---|---|---|---|---|']
    table += [f'| {r["stage"]} | {r["how"]} | {_range(r["images_per_s"], "{:.3g}")} | '
              f'{_range(r["gpu_hours"], "{:,.0f}")} | {_range(r["cpu_core_hours"], "{:,.0f}")} | '
              f'{_size(r["disk_bytes"])} | {r["formula"]} |' for r in rows]
    f = data['bench_foundation']
    lines = [f'{ds.name}: {ds.scenes} scenes x {ds.keyframes_per_scene} keyframes x {ds.cameras} cameras = '
             f'{ds.images:,} images. Computed by `shelfocc.runs.cost_model` from {src}.',
             '\n'.join(table),
             f'CPU rows: measured on the benchmarks\' machines (semantics: Grounding DINO {f["grounding_dino"]} + '
             f'SAM {f["sam"]} with random weights, {f["torch_threads"]} torch threads'
             + (f', {f["prompts"]} of {f["summary"]["projected_full_vocabulary"]["prompts"]} prompts measured and '
                'the whole vocabulary projected from the parts' if f['summary'].get('projected_full_vocabulary')
                else '') + '; the SAM part is that of the kept boxes of the run; core-hours are wall seconds x '
             'threads, an upper bound on a loaded machine: see the load average in each results file). GPU rows: '
             '**estimates**, no GPU '
             f'measured; inputs: {gpu.gd_source}; {gpu.sam_source}; the ratios in the formula are measured on '
             'CPU and assumed to carry over to a GPU. Depth: not measured.']
    for shared, name in ((True, 'image features once per image'), (False, 'per-prompt protocol')):
        lo, hi = ray_wall_hours(rows, ds, gpus, shared)
        lines.append(f'Ray with {gpus} GPUs ({name}): semantics GPU estimate plus the measured label-engine '
                     f'time, split over {gpus} workers: {lo:,.0f}-{hi:,.0f} h ({lo / 24:.1f}-{hi / 24:.1f} days) '
                     'wall, depth not included.')
    return '\n\n'.join(lines)
