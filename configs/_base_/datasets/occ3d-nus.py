# Occ3D-nuScenes (camera only) with ShelfOcc's registry modules.
#
# data_root holds the nuScenes images (samples/CAM_*/...), the info files and the label roots:
#   data/nuscenes/gts/<scene>/<token>/labels.npz            official Occ3D-nuScenes GT
#   data/nuscenes/shelfocc/v1/gts/<scene>/<token>/...       ShelfOcc pseudo-labels
# Infos: mmdet3d v2 infos plus scene_name/occ_path (tools/create_data.py writes
# shelfocc_nuscenes_infos_{train,val}.pkl).
# The label root of each split is data_prefix['occ']; retarget a config by overriding it.
dataset_type = 'ShelfOccDataset'
data_root = 'data/nuscenes/'
cameras = ['CAM_FRONT_LEFT', 'CAM_FRONT', 'CAM_FRONT_RIGHT', 'CAM_BACK_LEFT', 'CAM_BACK',
           'CAM_BACK_RIGHT']
final_dim = (256, 704)
backend_args = None

train_pipeline = [
    dict(type='LoadMultiViewImageFromFiles', to_float32=True, num_views=len(cameras),
         backend_args=backend_args),
    dict(type='ShelfOccImageAug', final_dim=final_dim, resize_lim=(0.94, 1.11),
         bot_pct_lim=(0.0, 0.0)),
    dict(type='LoadShelfOccLabels', train_mask='mask_camera', eval_mask='mask_camera',
         backend_args=backend_args),
    dict(type='PackShelfOccInputs', keys=['img']),
]
test_pipeline = [
    dict(type='LoadMultiViewImageFromFiles', to_float32=True, num_views=len(cameras),
         backend_args=backend_args),
    dict(type='ShelfOccImageAug', final_dim=final_dim, test_mode=True),
    dict(type='LoadShelfOccLabels', train_mask='mask_camera', eval_mask='mask_camera',
         backend_args=backend_args),
    dict(type='PackShelfOccInputs', keys=['img']),
]

train_dataloader = dict(
    batch_size=4, num_workers=4, persistent_workers=True,
    sampler=dict(type='DefaultSampler', shuffle=True),
    dataset=dict(type=dataset_type, data_root=data_root,
                 ann_file='shelfocc_nuscenes_infos_train.pkl', data_prefix=dict(img='', occ='gts'),
                 cameras=cameras, pipeline=train_pipeline, test_mode=False,
                 backend_args=backend_args))
val_dataloader = dict(
    batch_size=1, num_workers=4, persistent_workers=True, drop_last=False,
    sampler=dict(type='DefaultSampler', shuffle=False),
    dataset=dict(type=dataset_type, data_root=data_root,
                 ann_file='shelfocc_nuscenes_infos_val.pkl', data_prefix=dict(img='', occ='gts'),
                 cameras=cameras, pipeline=test_pipeline, test_mode=True,
                 load_scene_poses=True, backend_args=backend_args))
test_dataloader = val_dataloader

val_evaluator = [dict(type='OccupancyMetric'), dict(type='RayIoUMetric')]
test_evaluator = val_evaluator
