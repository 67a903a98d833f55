# Naive baseline for comparison: each frame on its own, no filtering, plain majority vote.
_base_ = 'shelfocc_nus.py'
temporal = False
depth_edges = dict(apply_to='none')
conf_filter = dict(enabled=False)
dynamic = dict(enabled=False)
voting = dict(class_weights=dict(barrier=1.0, bicycle=1.0, motorcycle=1.0, pedestrian=1.0, traffic_cone=1.0,
                                 car=1.0, bus=1.0, construction_vehicle=1.0, trailer=1.0, truck=1.0))
