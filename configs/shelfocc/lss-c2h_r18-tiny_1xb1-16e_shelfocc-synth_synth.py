# Tiny reference network on the embedded synthetic sequence: trains on the CPU in minutes.
# ResNet-18 at a quarter of its width, 6 cameras at 128x224, 0.8 m BEV cells upsampled to the
# 0.4 m label grid. Trained on the ShelfOcc labels of the train frames, validated on the GT of the
# held-out frames (tools/train_demo.py runs it end to end).
_base_ = ['../_base_/datasets/shelfocc-synthetic.py', '../_base_/models/lss-c2h_r50-fpn.py',
          '../_base_/schedules/adamw-cosine_24e.py', '../_base_/default_runtime.py']

max_epochs = 16
model = dict(
    img_backbone=dict(depth=18, base_channels=16, out_indices=(2, 3), init_cfg=None),
    img_neck=dict(in_channels=[64, 128], out_channels=64),
    view_transform=dict(in_channels=64, out_channels=32, depth_bins=(1.0, 45.0, 1.0),
                        bev_size=(100, 100)),
    bev_encoder=dict(in_channels=32, out_channels=64, mid_channels=(32, 64), num_blocks=(1, 1)),
    occ_head=dict(in_channels=64, mid_channels=32, upsample_logits=True),
    # free is ~96% of the supervised voxels of the synthetic labels: weight it down, and the rare
    # object classes up (roughly inverse square-root frequency, clipped)
    losses=dict(ce=dict(class_weight=[2.0, 2.0, 3.0, 3.0, 2.0, 1.0, 1.0, 3.0, 2.0, 1.0, 2.0, 1.0,
                                      1.0, 1.0, 1.0, 1.0, 1.0, 0.25])))

optim_wrapper = dict(optimizer=dict(lr=2e-3, weight_decay=1e-2))
param_scheduler = [
    dict(type='LinearLR', start_factor=0.1, by_epoch=False, begin=0, end=20),
    dict(type='CosineAnnealingLR', T_max=max_epochs, eta_min_ratio=1e-2, by_epoch=True,
         begin=0, end=max_epochs, convert_to_iter_based=True)]
train_cfg = dict(max_epochs=max_epochs, val_interval=max_epochs)

default_hooks = dict(logger=dict(interval=10), checkpoint=dict(interval=4, max_keep_ckpts=2))
# label roots from the dataloaders' data_prefix.occ (see _base_/default_runtime.py)
custom_hooks = [dict(type='ShelfOccBEVVisHook', num_samples=2),
                dict(type='ShelfOccLabelQualityHook', split='val')]
env_cfg = dict(dist_cfg=dict(backend='gloo'))
randomness = dict(seed=0)
