# Naive baseline for comparison: each frame on its own, no filtering, plain majority vote.
_base_ = 'shelfocc_nus.py'
temporal = False
depth_edges = dict(apply_to='none')
conf_filter = dict(enabled=False)
dynamic = dict(enabled=False)
voting = dict(priority=())
