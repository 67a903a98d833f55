# ShelfOcc label engine, full configuration (the paper's steps on the Occ3D-nuScenes grid).
# Every key is documented in shelfocc/labelgen/config.py; this file spells out the defaults
# (tests/labelgen/test_options.py checks that it does).
pc_range = (-40.0, -40.0, -1.0, 40.0, 40.0, 5.4)
voxel_size = 0.4
# the output class list (target.preset picks a published grid and class list: labelgen/target.py)
target = dict(preset='occ3d-nuscenes',
              class_names=('others', 'barrier', 'bicycle', 'bus', 'car', 'construction_vehicle', 'motorcycle',
                           'pedestrian', 'traffic_cone', 'trailer', 'truck', 'driveable_surface', 'other_flat',
                           'sidewalk', 'terrain', 'manmade', 'vegetation', 'free'),
              free=17)
temporal = True
inputs = dict(img_prefix='samples/{cam}', min_depth=0.5, max_depth=60.0, carve_beyond_max_depth=True,
              min_conf=0.0)
depth_edges = dict(rel_threshold=0.1, apply_to='dynamic', side='far', radius=1, spikes=False)
conf_filter = dict(enabled=True, band_abs=0.4, band_rel=0.04, grazing_max_rel=0.25, pass_ratio=1.0,
                   class_pass_ratio=dict(traffic_cone=10.0, barrier=3.0), min_points=8, ground_min_points=2,
                   subvoxel_div=4, subvoxel_dilate=0, dynamic_rays_carve=True, front_test=True, front_voxels=0.5,
                   front_stride=4, front_at='point', static_fusion='raycount', tsdf_sigmas=2.0, tsdf_pilot_stride=8,
                   band_from_noise=False, band_sigmas=2.0, grazing_sigmas=None)
dynamic = dict(enabled=True, classes=('bicycle', 'bus', 'car', 'construction_vehicle', 'motorcycle',
               'pedestrian', 'trailer', 'truck'), erode_px=0, ray_evidence=True, ray_evidence_subvoxel=True,
               pass_ratio=1.0, ray_stride=2, min_points=2)
motion = dict(enabled=False, min_score=0.2, min_evidence=0.5, min_frames=2, min_gap_s=1.0,
              class_groups=(('car', 'truck', 'bus', 'trailer', 'construction_vehicle'), ('bicycle', 'motorcycle'),
                            ('pedestrian',)),
              instance_maps=True)
tracking = dict(enabled=False, gate_abs=2.0, gate_rel=1.0, max_gap_s=1.5, max_speed=20.0, ambiguity_m=1.0,
                min_frames=3, min_points=20, min_speed=1.0, voxel=0.2, min_support=2, keep_own=True, clip_band=0.4,
                icp=True, smooth_window=0, icp_max_dist=0.8, icp_min_inliers=0.5, icp_max_shift=2.0)
voting = dict(priority=('pedestrian', 'bicycle', 'motorcycle', 'traffic_cone', 'barrier'),
              priority_min_share=0.2, class_weights=dict(), min_points=1)
ground = dict(snap=True, classes=('driveable_surface', 'other_flat', 'sidewalk', 'terrain'), max_offset=0.8)
calibration = dict(depth_scale=True, iterations=4, pilot_stride=8, min_rays=200, max_dev=0.25, min_cos=0.25)
visibility = dict(enabled=True)
mask_lidar = 'camera'
