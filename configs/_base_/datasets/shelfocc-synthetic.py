# The embedded synthetic sequence (tools/make_synthetic.py) with its ShelfOcc labels, as `make demo`
# writes them (its full configuration; `make train-demo` makes them with tools/create_shelfocc_labels.py
# --out-dir <data_root>/shelfocc when they are missing):
#   <data_root>/samples/CAM_*/*.jpg, <data_root>/infos/shelfocc_synthetic_infos_{train,val}.pkl
#   <data_root>/gts/<scene>/<token>/labels.npz            the synthetic GT
#   <data_root>/shelfocc/gts/<scene>/<token>/labels.npz   ShelfOcc labels from the simulated FMs
# Train on the ShelfOcc labels of the train frames; validate on the GT of the held-out frames.
dataset_type = 'ShelfOccDataset'
data_root = 'work_dirs/demo/synthetic/'  # where make demo (and make train-demo) put it, from the repo root
cameras = ['CAM_FRONT_LEFT', 'CAM_FRONT', 'CAM_FRONT_RIGHT', 'CAM_BACK_LEFT', 'CAM_BACK',
           'CAM_BACK_RIGHT']
final_dim = (128, 224)

train_pipeline = [
    dict(type='LoadMultiViewImageFromFiles', to_float32=True, num_views=len(cameras)),
    dict(type='ShelfOccImageAug', final_dim=final_dim, resize_lim=(0.95, 1.05)),
    dict(type='LoadShelfOccLabels', train_mask='mask_camera'),
    dict(type='PackShelfOccInputs', keys=['img']),
]
test_pipeline = [
    dict(type='LoadMultiViewImageFromFiles', to_float32=True, num_views=len(cameras)),
    dict(type='ShelfOccImageAug', final_dim=final_dim, test_mode=True),
    dict(type='LoadShelfOccLabels', eval_mask='mask_camera'),
    dict(type='PackShelfOccInputs', keys=['img']),
]
train_dataloader = dict(
    batch_size=1, num_workers=0, persistent_workers=False,
    sampler=dict(type='DefaultSampler', shuffle=True),
    dataset=dict(type=dataset_type, data_root=data_root,
                 ann_file='infos/shelfocc_synthetic_infos_train.pkl',
                 data_prefix=dict(img='', occ='shelfocc/gts'), cameras=cameras,
                 pipeline=train_pipeline, sequence_file='infos/shelfocc_synthetic_infos.pkl'))
val_dataloader = dict(
    batch_size=1, num_workers=0, persistent_workers=False, drop_last=False,
    sampler=dict(type='DefaultSampler', shuffle=False),
    dataset=dict(type=dataset_type, data_root=data_root,
                 ann_file='infos/shelfocc_synthetic_infos_val.pkl',
                 data_prefix=dict(img='', occ='gts'), cameras=cameras, pipeline=test_pipeline,
                 test_mode=True,
                 load_scene_poses=True,
                 # the scene order and RayIoU origins span all frames, train and val
                 sequence_file='infos/shelfocc_synthetic_infos.pkl'))
test_dataloader = val_dataloader

val_evaluator = [dict(type='OccupancyMetric'), dict(type='RayIoUMetric')]
test_evaluator = val_evaluator
