# The tiny network with auxiliary depth supervision of its lift (BEVDepth-style) from the same
# simulated foundation-model depth caches the label engine fused (<data_root>/depth/sim).
_base_ = ['./lss-c2h_r18-tiny_1xb1-16e_shelfocc-synth_synth.py']

final_dim = (128, 224)
train_pipeline = [
    dict(type='LoadMultiViewImageFromFiles', to_float32=True, num_views=6),
    dict(type='ShelfOccImageAug', final_dim=final_dim, resize_lim=(0.95, 1.05)),
    dict(type='LoadShelfOccLabels', train_mask='mask_camera'),
    dict(type='LoadShelfOccDepth', depth_root='depth/sim', downsample=16, max_depth=60.0),
    dict(type='PackShelfOccInputs', keys=['img']),
]
train_dataloader = dict(dataset=dict(pipeline=train_pipeline))
model = dict(depth_loss_weight=0.5)
