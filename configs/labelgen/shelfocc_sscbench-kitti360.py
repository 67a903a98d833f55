# ShelfOcc label engine on the SSCBench-KITTI-360 grid and class list ([0, -25.6, -2, 51.2, 25.6, 4.4], 0.2 m,
# 256 x 256 x 32; labels 0 = empty, 1..18 car .. other-object; github.com/ai4ce/SSCBench). The preset sets the
# grid, the class list and the class-role defaults (dynamic, ground, voting priority, thin-class pass ratios;
# labelgen/target.py); every other parameter is the default. SSCBench's grid is in KITTI-360's LiDAR frame
# (origin about 1.73 m above the road): labels are in the infos' ego frame, so they sit in SSCBench's layers
# only when that ego frame is the LiDAR's. Pair it with shelfocc/data/vocabulary_sscbench-kitti360.json
# (run_pipeline.py picks it by itself for this config).
target = dict(preset='sscbench-kitti360')
