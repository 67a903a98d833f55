# ShelfOcc label engine on the Occ3D-Waymo grid and class list (0.4 m release: [-40, -40, -1, 40, 40, 5.4],
# 200 x 200 x 16; classes general_object .. walkable, 15 = free). The preset sets the grid, the class list and
# the class-role defaults (dynamic, ground, voting priority, thin-class pass ratios; labelgen/target.py);
# every other parameter is the default. Pair it with a vocabulary whose prompts map to these classes
# (shelfocc/data/vocabulary_occ3d-waymo.json: run_foundation_models.py semantics --vocabulary ...;
# run_pipeline.py picks it by itself for this config).
target = dict(preset='occ3d-waymo')
