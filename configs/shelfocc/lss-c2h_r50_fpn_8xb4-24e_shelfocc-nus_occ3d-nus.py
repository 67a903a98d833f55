# The paper's setting: train on ShelfOcc pseudo-labels, validate on the official Occ3D GT.
# Retargeting an existing config is only this: inherit it and point the training label root at
# ShelfOcc's labels (an Occ3D layout <occ>/<scene>/<token>/labels.npz under data_root).
_base_ = ['./lss-c2h_r50_fpn_8xb4-24e_occ3d-nus.py']

train_dataloader = dict(dataset=dict(data_prefix=dict(occ='shelfocc/v1/gts')))
# The hooks of the base config follow by themselves: the BEV renders show these labels beside the
# prediction and the GT, and ShelfOccLabelQualityHook scores them against the validation GT.
