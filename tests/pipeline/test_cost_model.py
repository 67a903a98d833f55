"""Cost model on hand-made results records, against figures worked out by hand below."""
import pytest

from shelfocc.runs.cost_model import DatasetSize, GpuAssumptions, cost_markdown, cost_rows, engine_row, ray_wall_hours

DS = DatasetSize(name='toy', scenes=10, keyframes_per_scene=4, cameras=3)      # 120 images
GPU = GpuAssumptions(gd_passes_per_s=(0.5, 1.0), gd_source='gd paper', sam_embedding_s=0.15, sam_source='sam paper')


def _foundation():
    return dict(device='cpu', torch_threads=2, prompts=2, grounding_dino='swin-t', sam='vit-b',
                mapanything=dict(skipped='not installed'),
                summary=dict(images_per_s_reference=0.5, images_per_s_shared=0.8, gd_speedup=1.1,
                             image_features_s=8.0, text_part_s_per_prompt=1.0,      # gd_ratio 9 / (8 / P + 1)
                             sam_s_reference=30.0, sam_s_shared=10.0, sam_embedding_s=5.0,
                             projected_full_vocabulary=dict(prompts=36, reference_s=100.0, shared_s=40.0,
                                                            gd_speedup=1.7)))


def _engine():
    return dict(rows=[dict(frames=4, map_hw=[450, 800], wall_s=8.0, cpu_s=12.0, peak_rss_gib=1.0),
                      dict(frames=8, map_hw=[225, 400], wall_s=20.0, cpu_s=30.0, peak_rss_gib=1.0),
                      dict(frames=4, map_hw=[450, 800], wall_s=1.0, cpu_s=1.0, peak_rss_gib=1.0, config='0.1.0')])


def _disk():
    return dict(map_hw=[450, 800], rows=[dict(item='depth cache, 800x450', bytes_per_file=1000, per_image=True),
                                         dict(item='labels (labels.npz)', bytes_per_file=50, per_image=False)])


def _by(rows, stage, how):
    return next(r for r in rows if r['stage'] == stage and r['how'] == how)


def test_rows_by_hand():
    rows = cost_rows(_foundation(), _engine(), _disk(), DS, GPU)
    ref = _by(rows, 'semantics, per-prompt protocol', 'measured')
    sh = _by(rows, 'semantics, image features once per image', 'measured')
    # CPU: 120 images x projected s/image x 2 threads / 3600
    assert ref['cpu_core_hours'] == pytest.approx(120 * 100 * 2 / 3600) and ref['images_per_s'] == pytest.approx(0.01)
    assert sh['cpu_core_hours'] == pytest.approx(120 * 40 * 2 / 3600) and ref['gpu_hours'] is None
    # GPU estimate: 36 passes / rate / GD ratio + 0.15 s x SAM total / SAM embedding; GD ratio from the
    # parts: (8 + 1) / (8 / 36 + 1) = 9 / (11 / 9) = 81 / 11, so 36 / ratio = 36 * 11 / 81 = 44 / 9
    g_ref = _by(rows, 'semantics, per-prompt protocol', 'GPU estimate')
    g_sh = _by(rows, 'semantics, image features once per image', 'GPU estimate')
    assert g_ref['gpu_hours'] == pytest.approx((120 * (36 + 0.9) / 3600, 120 * (72 + 0.9) / 3600))
    fast, slow = 44 / 9 + 0.3, 2 * 44 / 9 + 0.3
    assert g_sh['gpu_hours'] == pytest.approx((120 * fast / 3600, 120 * slow / 3600))
    assert g_sh['images_per_s'] == pytest.approx((1 / slow, 1 / fast)) and g_sh['cpu_core_hours'] is None
    # label engine: the default 450x800 row (4 frames = a scene's keyframes), not the 0.1.0 one
    lab = _by(rows, 'label engine', 'measured')
    assert lab['cpu_core_hours'] == pytest.approx(10 * 12 / 3600) and lab['images_per_s'] == pytest.approx(4 * 3 / 8)
    assert lab['disk_bytes'] == 10 * 4 * 50
    depth = _by(rows, 'depth (MapAnything)', 'not measured')
    assert depth['disk_bytes'] == 120 * 1000 and depth['formula'] == 'not installed' and depth['gpu_hours'] is None
    # Ray: (semantics GPU-hours + label-engine wall hours) / workers
    label_h = 120 / 1.5 / 3600
    assert ray_wall_hours(rows, DS, 2) == pytest.approx(((120 * fast / 3600 + label_h) / 2,
                                                          (120 * slow / 3600 + label_h) / 2))


def test_engine_scaled_to_a_scene():
    ds = DatasetSize(scenes=10, keyframes_per_scene=8, cameras=3)
    lab = _by(cost_rows(_foundation(), _engine(), _disk(), ds, GPU), 'label engine', 'measured')
    assert lab['cpu_core_hours'] == pytest.approx(10 * 12 * 8 / 4 / 3600)       # 450x800 row, x 8 / 4
    assert engine_row(_engine(), None, 8)['frames'] == 8                        # no map size: nearest frames
    with pytest.raises(ValueError, match='no default-engine row'):
        engine_row(dict(rows=[dict(frames=4, map_hw=[1, 1], config='x')]), None, 4)


def test_without_projection_and_old_records():
    f = _foundation()
    del f['summary']['projected_full_vocabulary']
    f['prompts'] = 8                  # all measured: the ratio's P is the run's 8 prompts: 9 / 2
    rows = cost_rows(f, _engine(), _disk(), DS, GPU)
    ref = _by(rows, 'semantics, per-prompt protocol', 'measured')
    assert ref['cpu_core_hours'] == pytest.approx(120 * 2 * 2 / 3600)                # 1 / (0.5 image/s)
    assert _by(rows, 'semantics, image features once per image', 'GPU estimate')['gpu_hours'] == pytest.approx(
        (120 * (8 / 4.5 + 0.3) / 3600, 120 * (16 / 4.5 + 0.3) / 3600))
    del f['summary']['sam_s_shared']
    with pytest.raises(ValueError, match=r"lack summary \['sam_s_shared'\].*bench_foundation.py"):
        cost_rows(f, _engine(), _disk(), DS, GPU)


def test_markdown_cites_sources_and_ray_wall_time():
    recs = {k: dict(command=f'python benchmarks/{k}.py', date='2026-12-23T10:00:00Z', data=d)
            for k, d in (('bench_foundation', _foundation()), ('bench_engine', _engine()), ('bench_disk', _disk()))}
    big = DatasetSize(name='toy', scenes=1000, keyframes_per_scene=4, cameras=3)      # 12,000 images
    md = cost_markdown(recs, big, GPU, gpus=4)
    lo, hi = ray_wall_hours(cost_rows(_foundation(), _engine(), _disk(), big, GPU), big, 4)
    assert f'{lo:,.0f}-{hi:,.0f} h' in md and '12,000 images' in md and 'gd paper' in md
    assert md.count('\n| semantics') == 4 and '(`python benchmarks/bench_engine.py`, 2026-12-23)' in md


def test_tool_prints_the_table_for_a_budget(tmp_path, capsys):
    import importlib.util
    import json
    import os
    repo = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    spec = importlib.util.spec_from_file_location('cost_model_tool', os.path.join(repo, 'tools', 'cost_model.py'))
    tool = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tool)
    args = ['--results-dir', str(tmp_path), '--scenes', '1000', '--keyframes', '4', '--cameras', '3', '--gpus', '4']
    with pytest.raises(SystemExit, match=r'bench_foundation.json is missing: run python benchmarks/bench_foundation'):
        tool.main(args)
    for k, d in (('bench_foundation', _foundation()), ('bench_engine', _engine()), ('bench_disk', _disk())):
        (tmp_path / f'{k}.json').write_text(json.dumps(dict(command=f'python benchmarks/{k}.py',
                                                            date='2026-12-23T10:00:00Z', data=d)))
    assert tool.main(args) == 0
    big = DatasetSize(name='dataset', scenes=1000, keyframes_per_scene=4, cameras=3)
    lo, hi = ray_wall_hours(cost_rows(_foundation(), _engine(), _disk(), big), big, 4)
    out = capsys.readouterr().out
    assert out.startswith('dataset: 1000 scenes x 4 keyframes x 3 cameras = 12,000 images')
    assert 'Ray with 4 GPUs (image features once per image)' in out and f'{lo:,.0f}-{hi:,.0f} h' in out
