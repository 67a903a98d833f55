# Synthetic nuScenes-like sequence: the defaults of shelfocc.synthetic.SyntheticConfig, spelled out.
# One scene, 40 keyframes at 2 Hz, 6 cameras, 450x800 images, 225x400 depth/semantic maps.
seed = 0
num_scenes = 1
num_frames = 40
frame_interval_us = 500_000
cameras = ('CAM_FRONT', 'CAM_FRONT_RIGHT', 'CAM_FRONT_LEFT', 'CAM_BACK', 'CAM_BACK_LEFT', 'CAM_BACK_RIGHT')
image_hw = (450, 800)
map_hw = (225, 400)
ego_speed = 7.0
ego_start_s = 40.0
ego_lane_d = -1.75
straight_len = 80.0
turn_radius = 50.0
turn_deg = 90.0
ground_profile = (
    ('both', 0.0, 6.0, 'driveable_surface', 0.0),
    ('right', 6.0, 9.0, 'sidewalk', 0.15),
    ('right', 9.0, 12.0, 'terrain', 0.0),
    ('left', 6.0, 7.5, 'terrain', 0.0),
    ('left', 7.5, 10.5, 'sidewalk', 0.15),
    ('left', 10.5, 14.0, 'terrain', 0.0),
    ('left', 14.0, 16.0, 'other_flat', 0.0),
)
building_spacing = 14.0
tree_spacing = 9.0
pole_spacing = 25.0
parked_car_spacing = 12.0
num_moving_cars = 8
num_pedestrians = 10
with_bus = True
with_bicycle = True
with_works = True
lidar_beams = 32
lidar_azimuths = 1800
lidar_range = 70.0
max_depth = 300.0
ground_slab = 0.2
samples_per_axis = 3
val_every = 4
jpeg_quality = 92
simulate_fm = True
fm = dict(
    scale_sigma=0.03, rel_noise=0.03, noise_corr_px=6.0, flying_px=2, edge_ratio=1.25,
    outlier_frac=0.005, outlier_range=(1.0, 80.0), sky_depth_range=(200.0, 1000.0),
    sky_label_frac=0.05, sky_label_reach=12, bleed_px=2, confusion_frac=0.08, small_object_px=150,
    small_object_drop=0.7)
