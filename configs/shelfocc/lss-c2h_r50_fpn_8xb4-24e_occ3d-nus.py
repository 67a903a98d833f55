# Reference camera occupancy network (LSS lift + BEV encoder + FlashOcc channel-to-height head),
# ResNet-50 + FPN, 256x704, 6 cameras, trained and validated on the Occ3D-nuScenes GT.
# ShelfOcc's pseudo-label version retargets this file: lss-c2h_r50_fpn_8xb4-24e_shelfocc-nus_occ3d-nus.py
_base_ = ['../_base_/datasets/occ3d-nus.py', '../_base_/models/lss-c2h_r50-fpn.py',
          '../_base_/schedules/adamw-cosine_24e.py', '../_base_/default_runtime.py']

# Trained on the Occ3D GT itself (data_prefix.occ='gts', the GT the infos' occ_path names), with the GT's
# mask_camera: a GT-supervised reference, said explicitly. Without this ShelfOccDataset refuses to train on
# the GT (its mask_camera is for evaluation only); a config that points data_prefix.occ at a label set
# (as the ShelfOcc retarget does) reads that set's own mask_camera and is not affected.
train_dataloader = dict(dataset=dict(train_on_gt=True))
