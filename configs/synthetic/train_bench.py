# The synthetic data of `make train-bench` (tools/train_bench.py): 10 scenes of 24 keyframes (12 s at
# 2 Hz), each its own seed and layout; tools/train_bench.py trains on the first 8 and validates on the
# last 2 (whole scenes held out, not frames). The simulated foundation model is a robustness profile
# of shelfocc.synthetic.profiles (tools/train_bench.py --fm-profile, default 'default').
# Scale chosen for the CPU budget (about 30 min wall for the whole bench on 2 cores, both trainings
# included): 225x400 depth/semantic maps as in the robustness suite, and the images at the same
# size (the network resizes them to 128x224 anyway; smaller JPEGs decode faster in training).
_base = 'default.py'  # documentation only: unspecified keys take the SyntheticConfig defaults
seed = 100
num_scenes = 10
num_frames = 24
image_hw = (225, 400)
map_hw = (225, 400)
val_every = 1          # no per-frame split: tools/train_bench.py splits by scene
scene_layouts = (
    # train scenes
    dict(seed=100),                                                       # the demo's road: 90 deg left turn
    dict(seed=101, straight_len=40.0, turn_radius=35.0, turn_deg=-75.0, building_spacing=10.0,
         tree_spacing=6.0, parked_car_spacing=9.0, num_moving_cars=12, num_pedestrians=16),
    dict(seed=102, straight_len=150.0, building_spacing=20.0, tree_spacing=12.0, num_moving_cars=4,
         with_works=False),                                               # a long straight, sparse
    dict(seed=103, straight_len=60.0, turn_radius=80.0, turn_deg=30.0, ego_speed=9.0, num_pedestrians=16),
    dict(seed=104, straight_len=50.0, turn_radius=25.0, turn_deg=-90.0, ego_speed=5.0, with_bus=False),
    dict(seed=105, building_spacing=10.0, parked_car_spacing=8.0, with_bicycle=False),
    dict(seed=106, straight_len=40.0, turn_radius=35.0, turn_deg=-75.0, ego_speed=8.0, num_pedestrians=20,
         with_works=False),
    dict(seed=107, straight_len=30.0, turn_radius=40.0, turn_deg=60.0, tree_spacing=6.0, building_spacing=18.0),
    # validation scenes
    dict(seed=108),
    dict(seed=109, straight_len=70.0, turn_radius=45.0, turn_deg=-60.0, num_moving_cars=12, num_pedestrians=14),
)
