"""``conf_filter`` section of the engine configuration (:class:`ConfFilterConfig`; part of
:class:`~shelfocc.labelgen.config.EngineConfig`, which re-exports it)."""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from shelfocc.core.classes import ClassSet
from shelfocc.core.voting import weight_vector


@dataclass
class ConfFilterConfig:
    """Step 4: the ray-counting confidence filter on accumulated static points."""
    enabled: bool = True
    #: Tolerance band before each ray's end point (m): ``band = band_abs + band_rel * range``;
    #: voxels the ray leaves within the band get no pass (protects ground under grazing rays).
    band_abs: float = 0.4
    band_rel: float = 0.04
    #: Grazing band: each ray also gets ``voxel_size / cos(angle to the surface normal)`` of band,
    #: capped at this fraction of its range (0 disables); normals from the depth map.
    grazing_max_rel: float = 0.25
    #: Keep points in voxels with ``passes <= pass_ratio * hits`` (1.0 is the paper's literal rule).
    pass_ratio: float = 1.0
    #: Per-class factors on ``pass_ratio`` (others 1): thin or small objects (a cone, a pole) fill
    #: a fraction of their voxel, so rays that graze past them pass their voxel without ending there.
    class_pass_ratio: dict = field(default_factory=lambda: {'traffic_cone': 10.0, 'barrier': 3.0})
    #: Voxels with fewer surviving static points are pruned (the points of the ground classes: ``ground_min_points``).
    #: The paper's floor is 4 (0.1.0's and the literal rule's); 8 is the suite's choice: with the ground on its own
    #: floor, the points a wall or a pole holds grow with the frames that see it, while the noise that survives
    #: the ray counts (a point scattered behind a surface, a speck of bled label) meets in one voxel far less
    #: often. The suite's sweep is in the README (``bench_param_robustness.py``).
    min_points: int = 8
    #: The floor for the points of the ground classes (``ground.classes``); None: ``min_points`` (the paper's
    #: single floor, 0.1.0's). Geometry, not noise: far ground seen at grazing angles holds a point or two per
    #: voxel (a 0.4 m road voxel 25 m from a 225 x 400 camera of 70 degrees 1.5 m high covers about one pixel
    #: per frame), so a single floor (the paper's 4) pruned far ground that the rays confirm; ground points still face
    #: the ray counts, and the ground prior snaps them. Two: two observations agree. The suite's sweep is in
    #: the README (``bench_param_robustness.py``).
    ground_min_points: int | None = 2
    #: Sub-voxel evidence (0 = off, the paper's voxel-level count): each voxel records which of its
    #: ``subvoxel_div^3`` sub-cells hold static points (dilated by ``subvoxel_dilate`` sub-cells), and a
    #: ray passing the voxel counts as a pass only where it crosses one of them. A ray that skims a voxel
    #: its surface only partly fills (a wall off the grid's axes, the top of a barrier, a kerb) is no
    #: evidence against that surface; noise points scattered through free space still are. Geometry of
    #: the grid (a quarter voxel), not a noise level.
    subvoxel_div: int = 4
    subvoxel_dilate: int = 0
    #: Rays of dynamic-class pixels carve free space for the static map (their ends are not hits).
    dynamic_rays_carve: bool = True
    #: raycount: also drop static points (not of ``ground.classes``) whose voxel centre lies more than
    #: ``front_voxels`` voxels in front of the consensus surface of all rays (the along-ray truncated signed
    #: distance of a pilot fusion of every ``front_stride``-th ray, positive in front): noise that scatters
    #: points in front of a surface within the band is passed by the rays that end on the surface, but
    #: the band does not count those passes; the mean distance of the rays does. Half a voxel: the grid's
    #: resolution, not a noise level.
    front_test: bool = True
    front_voxels: float = 0.5
    front_stride: int = 4
    #: Where the front test reads the consensus distance: at the ``'voxel'`` centre, or at each ``'point'``
    #: (trilinear; the voxel centre where the 8 centres around it are not all sampled), so that a true
    #: surface point is kept wherever the surface sits inside its voxel, and the threshold can be half a
    #: voxel (a voxel centre lies up to half a voxel and more in front of a surface crossing it).
    front_at: str = 'point'
    #: How the accumulated static points are fused (``--static-fusion``): ``'raycount'``, the
    #: paper's ray-count filter above; ``'tsdf'``, a truncated signed distance fused along every
    #: pixel ray over the sequence (core/raycast/tsdf.py): points are kept in the voxels the fused
    #: surface passes through (the nearer side of each zero crossing of the mean distance) that
    #: rays see through no more than ``pass_ratio`` (x ``class_pass_ratio``) times as often as they
    #: sample the surface there, with ``min_points``; the bands above are not used.
    static_fusion: str = 'raycount'
    #: tsdf: truncation ``mu = voxel + tsdf_sigmas * sigma_rel * range`` along the surface normal,
    #: ``sigma_rel`` the scene's relative depth noise estimated from the spread of the per-voxel
    #: SDF samples of a pilot fusion (every ``tsdf_pilot_stride``-th ray), recorded in the stats.
    tsdf_sigmas: float = 2.0
    tsdf_pilot_stride: int = 8
    #: raycount: set the band from the scene's own measured noise instead of ``band_rel``:
    #: ``band_rel = band_sigmas * sigma_rel``, ``sigma_rel`` the relative depth noise estimated by the
    #: tsdf noise pilot (every ``tsdf_pilot_stride``-th ray, ``estimate_relative_noise``), recorded in
    #: the stats as ``band_sigma_rel``. ``band_abs`` stays (one voxel by default: the grid's own extent).
    band_from_noise: bool = False
    band_sigmas: float = 2.0
    #: with ``band_from_noise``: also cap the grazing band at ``grazing_sigmas * sigma_rel`` of the
    #: range (never above ``grazing_max_rel``); None keeps the constant cap ``grazing_max_rel``.
    grazing_sigmas: float | None = None

    def point_floor(self, class_set: ClassSet, ground_classes: Sequence[str]) -> np.ndarray:
        """``(K,) int64`` the static point floor of each class of ``class_set`` (``K = hist_width``):
        ``ground_min_points`` for the ``ground_classes`` where it is set, ``min_points`` for the rest."""
        gmp = self.ground_min_points
        return weight_vector({c: gmp for c in ground_classes} if gmp is not None else {}, class_set,
                             self.min_points).astype(np.int64)
