# `make train-bench` (tools/train_bench.py): the tiny reference network with depth supervision, trained
# on the ShelfOcc labels of 8 synthetic scenes and validated on 2 held-out scenes (configs/synthetic/
# train_bench.py). tools/train_bench.py also trains this config on the synthetic GT (the upper
# reference: data_prefix.occ='gts' with train_on_gt=True on the command line, nothing else changed).
#
# Budget and choice (2 CPU cores, about 30 min wall for the whole bench on a quiet machine, data,
# labels, both trainings and the evaluation together; the issue allows about 45 min for one training):
# - model: the tiny config's (ResNet-18 at a quarter width, 0.8 m BEV cells, 128x224 input, 6 cameras),
#   about 0.5 s per iteration on 2 cores, so a training of ~8 min is ~1000 iterations;
# - data: 8 x 24 = 192 training keyframes, 5 epochs = 960 iterations at batch 1 (each frame seen 5
#   times; 10 more scenes would cost labels and data time but no training time);
# - schedule: the tiny config's AdamW 2e-3 with 20 warm-up iterations and a per-iteration cosine decay
#   to 1 %; validation (Occ3D mIoU/IoU only, no RayIoU) after every epoch for the learning curve.
_base_ = ['./lss-c2h_r18-tiny-depth_1xb1-16e_shelfocc-synth_synth.py']

data_root = 'work_dirs/train_bench/data/'
max_epochs = 5
train_dataloader = dict(dataset=dict(data_root=data_root, ann_file='infos/train_bench_train.pkl',
                                     sequence_file='infos/shelfocc_synthetic_infos.pkl'))
val_dataloader = dict(dataset=dict(data_root=data_root, ann_file='infos/train_bench_val.pkl',
                                   sequence_file='infos/shelfocc_synthetic_infos.pkl'))
test_dataloader = val_dataloader
# the bench scores the saved predictions itself (RayIoU included); the loops only log Occ3D scores
val_evaluator = [dict(type='OccupancyMetric', log_table=False)]
test_evaluator = val_evaluator

param_scheduler = [
    dict(type='LinearLR', start_factor=0.1, by_epoch=False, begin=0, end=20),
    dict(type='CosineAnnealingLR', T_max=max_epochs, eta_min_ratio=1e-2, by_epoch=True,
         begin=0, end=max_epochs, convert_to_iter_based=True)]
train_cfg = dict(max_epochs=max_epochs, val_interval=1)
default_hooks = dict(logger=dict(interval=20), checkpoint=dict(interval=1, max_keep_ckpts=1))
