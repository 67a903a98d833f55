"""The label-quality robustness suite (issue 8): noise profiles x layouts of the simulated
foundation model (:mod:`shelfocc.synthetic.profiles`), the real-geometry case
(:mod:`.lidar_case`) and the runner behind ``benchmarks/bench_label_quality.py`` (:mod:`.suite`)."""
