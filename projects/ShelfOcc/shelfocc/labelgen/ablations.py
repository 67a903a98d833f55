"""The label-engine variants compared by the demo and the paper's ablations.

Each variant is a set of config overrides on top of the full configuration.
"""
from __future__ import annotations

import numpy as np

from shelfocc.core.classes import DYNAMIC_CLASSES, FREE, class_ids

#: The overrides of today's defaults that give shelfocc 0.1.0's computation (config hash
#: ``901fb170ef86``): no self-calibration, ground prior, front test, sub-voxel evidence, ground point floor or motion
#: split, the paper's static point floor of 4, both sides of depth jumps dropped, dynamic pixels eroded by one pixel
#: and not tested against the frame's rays, the dynamic point floor the same count at every map size.
RELEASE_0_1_0 = {
    'calibration': {'depth_scale': False}, 'ground': {'snap': False},
    'conf_filter': {'front_test': False, 'subvoxel_div': 0, 'min_points': 4, 'ground_min_points': None},
    'depth_edges': {'side': 'both'},
    'dynamic': {'erode_px': 1, 'ray_evidence': False, 'ray_evidence_subvoxel': False, 'pass_ratio': 3.0},
    'motion': {'enabled': False},
    'inputs': {'point_floor_reference_px': 0},
}

#: name -> (description, overrides of the full configuration)
VARIANTS = {
    'full': ('ShelfOcc, full configuration', {}),
    'no_temporal': ('--no-temporal: each frame on its own', {'temporal': False}),
    'no_dynamic': ('--no-dynamic: all points static', {'dynamic': {'enabled': False}}),
    'no_conf_filter': ('--no-conf-filter: no ray counting, no pruning', {'conf_filter': {'enabled': False}}),
    'no_calibration': ('--no-calibration: no depth self-calibration', {'calibration': {'depth_scale': False}}),
    'no_ground_snap': ('--no-ground-snap: no height-field prior on the ground', {'ground': {'snap': False}}),
    'no_front_test': ('--no-front-test: no consensus test in front of surfaces',
                      {'conf_filter': {'front_test': False}}),
    'no_subvoxel': ('--no-subvoxel: the ray-count filter counts every ray through a voxel, as in the paper',
                    {'conf_filter': {'subvoxel_div': 0}}),
    'no_dynamic_rays': ("--no-dynamic-rays: dynamic points untested against the frame's own rays",
                        {'dynamic': {'ray_evidence': False}}),
    'motion_split': ('--motion-split: stationary dynamic-class objects join the static map (opt-in)',
                     {'motion': {'enabled': True}}),
    'motion_tracking': ('--motion-split --tracking: and the moving ones tracked and accumulated (opt-in)',
                        {'motion': {'enabled': True}, 'tracking': {'enabled': True}}),
    'literal_rule': ("the paper's literal rule: voxel-level filter without tolerance band, dynamic points per frame "
                     "untested against the rays, no self-calibration, no ground prior",
                     {'conf_filter': {'band_abs': 0.0, 'band_rel': 0.0, 'grazing_max_rel': 0.0, 'front_test': False,
                                      'subvoxel_div': 0, 'min_points': 4, 'ground_min_points': None},
                      'dynamic': {'ray_evidence': False}, 'calibration': {'depth_scale': False},
                      'ground': {'snap': False}, 'motion': {'enabled': False}}),
    'naive': ('naive: per frame, no filter, plain majority', {
        'temporal': False, 'depth_edges': {'apply_to': 'none'}, 'conf_filter': {'enabled': False},
        'dynamic': {'enabled': False}, 'calibration': {'depth_scale': False}, 'ground': {'snap': False},
        'voting': {'priority': ()}}),
}


#: variants that add an opt-in option to the full configuration rather than take a step away (the demo's
#: verdict compares full with the others; these are reported beside it)
OPT_IN_VARIANTS = ('motion_split', 'motion_tracking')


def dynamic_in_free_share(pred_sem: np.ndarray, gt_sem: np.ndarray) -> tuple:
    """``(n_dynamic_pred_in_gt_free, n_dynamic_pred)``: predicted dynamic-class voxels whose GT is free."""
    dyn = np.isin(pred_sem, class_ids(DYNAMIC_CLASSES))
    return int((dyn & (gt_sem == FREE)).sum()), int(dyn.sum())
