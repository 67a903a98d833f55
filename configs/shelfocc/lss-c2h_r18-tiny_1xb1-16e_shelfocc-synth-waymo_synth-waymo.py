# The tiny reference network retargeted to another class list by inheritance: the embedded synthetic
# sequence in Occ3D-Waymo ids (tools/make_synthetic.py --class-list occ3d-waymo writes gts_occ3d-waymo/
# and semantics/<source>_occ3d-waymo/; label it with configs/labelgen/shelfocc_occ3d-waymo.py into
# <data_root>/shelfocc_occ3d-waymo). What changes, all dict-level:
# * the datasets' class_list: metainfo classes/free_index, the label checks, and OccupancyMetric,
#   which scores by the dataset's list (mIoU over its 15 classes, free = 15);
# * the head's number of labels and the losses' free index and class weights (16 labels);
# * the label roots (Waymo-id labels and GT);
# * RayIoU is left out (implemented for the Occ3D-nuScenes classes only).
# The grid is the same 200 x 200 x 16 at 0.4 m (Occ3D-Waymo's 0.4 m release).
_base_ = ['./lss-c2h_r18-tiny_1xb1-16e_shelfocc-synth_synth.py']

class_list = 'occ3d-waymo'
num_labels = 16
free_index = 15
model = dict(
    occ_head=dict(num_classes=num_labels),
    losses=dict(ce=dict(class_weight=[1.0] * free_index + [0.25]),
                sem_scal=dict(free_index=free_index), geo_scal=dict(free_index=free_index)))
train_dataloader = dict(dataset=dict(class_list=class_list, data_prefix=dict(occ='shelfocc_occ3d-waymo/gts')))
val_dataloader = dict(dataset=dict(class_list=class_list, data_prefix=dict(occ='gts_occ3d-waymo')))
test_dataloader = val_dataloader
val_evaluator = [dict(type='OccupancyMetric')]
test_evaluator = val_evaluator
