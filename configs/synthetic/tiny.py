# A tiny synthetic root for tests and CI smoke runs: 3 keyframes, 2 cameras, 120x200 images,
# 60x100 maps (generates in seconds once the numba kernels are compiled and cached).
_base = 'default.py'  # documentation only: unspecified keys take the SyntheticConfig defaults
num_frames = 3
cameras = ('CAM_FRONT', 'CAM_BACK_LEFT')
image_hw = (120, 200)
map_hw = (60, 100)
lidar_azimuths = 900
