# The learning curve over iterations of `make train-bench`: the same network, data, labels and validation
# as lss-c2h_r18-tiny-depth_1xb1-3e_shelfocc-synthbench_synthbench.py, trained 4x as long (12 epochs =
# 2304 iterations at batch 1, the same per-iteration cosine decay over the longer schedule), validated after
# every epoch. About 45 min wall on 2 quiet cores for both trainings at once (1 thread each):
#
#   python tools/train_bench.py \
#       --config configs/shelfocc/lss-c2h_r18-tiny-depth_1xb1-12e_shelfocc-synthbench_synthbench.py \
#       --out-dir work_dirs/train_bench_12e --results results/train_bench_12e.json
_base_ = ['./lss-c2h_r18-tiny-depth_1xb1-3e_shelfocc-synthbench_synthbench.py']

max_epochs = 12
param_scheduler = [
    dict(type='LinearLR', start_factor=0.1, by_epoch=False, begin=0, end=20),
    dict(type='CosineAnnealingLR', T_max=max_epochs, eta_min_ratio=1e-2, by_epoch=True,
         begin=0, end=max_epochs, convert_to_iter_based=True)]
train_cfg = dict(max_epochs=max_epochs, val_interval=1)
