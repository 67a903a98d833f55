# ShelfOcc runtime (mmdet3d's default runtime, written out: mmengine 0.10.7 resolves `mmdet3d::`
# bases through pkg_resources, which setuptools >= 81 no longer ships), plus the plugin import,
# visualizer backends and BEV renders.
default_scope = 'mmdet3d'
custom_imports = dict(imports=['shelfocc.mm'], allow_failed_imports=False)

default_hooks = dict(
    timer=dict(type='IterTimerHook'),
    logger=dict(type='LoggerHook', interval=50),
    param_scheduler=dict(type='ParamSchedulerHook'),
    checkpoint=dict(type='CheckpointHook', interval=1, max_keep_ckpts=3, save_last=True),
    sampler_seed=dict(type='DistSamplerSeedHook'))
# BEV renders (prediction | label | GT) of a few validation samples, under work_dir/bev_vis and
# through the visualizer backends below.
# Both hooks take their label roots from the dataloaders' dataset configs (training labels: the
# train dataset's data_root + data_prefix.occ; GT: the validation dataset's), so a config retargeted
# by overriding data_prefix.occ alone moves them too. Trained on the GT itself, the label panel is
# left out and the label-quality hook has nothing to score (it says so).
custom_hooks = [dict(type='ShelfOccBEVVisHook', num_samples=4),
                dict(type='ShelfOccLabelQualityHook', split='val')]

env_cfg = dict(cudnn_benchmark=False, mp_cfg=dict(mp_start_method='fork', opencv_num_threads=0),
               dist_cfg=dict(backend='nccl'))
# Add dict(type='TensorboardVisBackend') or dict(type='WandbVisBackend') as needed.
vis_backends = [dict(type='LocalVisBackend')]
visualizer = dict(type='Det3DLocalVisualizer', vis_backends=vis_backends, name='visualizer')
log_processor = dict(type='LogProcessor', window_size=20, by_epoch=True)
log_level = 'INFO'
load_from = None
resume = False
