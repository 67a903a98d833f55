# `make train-bench` (tools/train_bench.py): the tiny reference network with depth supervision, trained
# on the ShelfOcc labels of 8 synthetic scenes and validated on 2 held-out scenes (configs/synthetic/
# train_bench.py). tools/train_bench.py also trains this config on the synthetic GT (the upper
# reference: data_prefix.occ='gts' with train_on_gt=True on the command line, nothing else changed).
#
# Budget and choice (2 CPU cores shared with other engineers' jobs; the whole bench, data, labels, both
# trainings and the scoring, meant to take about 30 min wall on a quiet machine, within the issue's
# allowance of about 45 min for one training):
# - model: the tiny config's (ResNet-18 at a quarter width, 0.8 m BEV cells, 128x224 input, 6 cameras),
#   about 0.6 s per iteration on 2 quiet cores (several seconds when the cores are shared);
# - data: 8 x 24 = 192 training keyframes (more scenes cost data and label time, not training time);
# - schedule: 3 epochs = 576 iterations at batch 1 per training (about 6 min quiet each; 5 epochs fit
#   the quiet budget too, but not the loaded machine the committed run had to finish on); the tiny
#   config's AdamW 2e-3, 20 warm-up iterations, per-iteration cosine decay to 1 %; validation (Occ3D
#   mIoU/IoU only, no RayIoU) after every epoch for the learning curve.
_base_ = ['./lss-c2h_r18-tiny-depth_1xb1-16e_shelfocc-synth_synth.py']

data_root = 'work_dirs/train_bench/data/'
max_epochs = 3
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
# and a checkpoint every 50 iterations (the latest kept): an interrupted training resumes close to where it
# stopped, and tools/train_bench.py --score-latest can score a run cut short before its first epoch ends
custom_hooks = [dict(type='ShelfOccBEVVisHook', num_samples=2), dict(type='ShelfOccLabelQualityHook', split='val'),
                dict(type='CheckpointHook', by_epoch=False, interval=50, max_keep_ckpts=1, save_last=False)]
