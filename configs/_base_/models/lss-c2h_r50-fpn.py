# Reference camera occupancy network: LSS depth lift + BEV encoder + FlashOcc channel-to-height
# head on ResNet-50 + FPN (stride-16 features), for the Occ3D grid.
pc_range = [-40.0, -40.0, -1.0, 40.0, 40.0, 5.4]
grid_shape = (200, 200, 16)
# class weights for the 18 labels (free down-weighted; free is ~90% of visible voxels)
class_weight = [1.0] * 17 + [0.5]

model = dict(
    type='ShelfOccNet',
    data_preprocessor=dict(type='Det3DDataPreprocessor', mean=[123.675, 116.28, 103.53],
                           std=[58.395, 57.12, 57.375], bgr_to_rgb=True, pad_size_divisor=32),
    img_backbone=dict(type='mmdet.ResNet', depth=50, num_stages=4, out_indices=(2, 3),
                      frozen_stages=-1, norm_cfg=dict(type='BN', requires_grad=True),
                      norm_eval=False, style='pytorch', with_cp=False,
                      init_cfg=dict(type='Pretrained', checkpoint='torchvision://resnet50')),
    img_neck=dict(type='mmdet.FPN', in_channels=[1024, 2048], out_channels=256, num_outs=2),
    view_transform=dict(type='ShelfOccLSSViewTransform', in_channels=256, out_channels=64,
                        depth_bins=(1.0, 45.0, 0.5), downsample=16, pc_range=pc_range,
                        bev_size=(200, 200)),
    bev_encoder=dict(type='ShelfOccBEVEncoder', in_channels=64, out_channels=256,
                     mid_channels=(128, 256), num_blocks=(2, 2)),
    occ_head=dict(type='ShelfOccChannelToHeightHead', in_channels=256, grid_shape=grid_shape,
                  num_classes=18, mid_channels=256),
    losses=dict(
        ce=dict(type='ShelfOccCrossEntropyLoss', class_weight=class_weight, loss_weight=1.0),
        sem_scal=dict(type='ShelfOccSceneClassAffinityLoss', mode='sem', loss_weight=0.2),
        geo_scal=dict(type='ShelfOccSceneClassAffinityLoss', mode='geo', loss_weight=0.2)),
    use_mask=True)
