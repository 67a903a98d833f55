"""``tracking`` section of the engine configuration (:class:`TrackingConfig`; part of
:class:`~shelfocc.labelgen.config.EngineConfig`, which re-exports it)."""
from __future__ import annotations

from dataclasses import dataclass


@dataclass
class TrackingConfig:
    """Tracked accumulation of moving objects (``labelgen/tracking.py``, ``core/objects.py``): the dynamic-class
    objects still per frame (the moving ones where ``motion`` runs) are associated across frames (centroid,
    class group of ``motion.class_groups``, constant-velocity prediction; ``core/tracking.py``), registered into
    their object frame (centroid and heading, refined by yaw-only ICP), accumulated with a consensus filter of
    their own and put back in every frame of the track at its pose, less what that frame's cameras see through
    (the static filter's bands). Short tracks, failed registrations and ambiguous matches stay per frame.
    Opt-in (``--tracking``): on the robustness suite (``bench_label_quality.py``, variant ``motion_tracking``) it
    lifts the mean IoU of the dynamic classes over the motion split alone on the clean and mild profiles and is
    about level with it on the noisy ones (the README's motion table); like the split it stays opt-in for the
    clean real-geometry case (see ``MotionConfig``). ``enabled=False`` (``--no-tracking``) is
    the per-frame handling."""
    enabled: bool = False
    #: The classes tracked: rigid bodies, whose points a rigid object frame (centroid, heading) registers. A
    #: cyclist or a pedestrian moves its limbs, and its few points (a thin, small object) give the ICP no
    #: shape to lock onto, so their objects stay per frame (the tracked aggregation of the literature, e.g.
    #: GS-Occ3D, is of vehicles). Classes the configured class list lacks are left out; () tracks none.
    classes: tuple = ('car', 'truck', 'bus', 'trailer', 'construction_vehicle')
    #: Gate (m) around a track's predicted centroid: ``gate_abs + gate_rel * dt`` (``dt`` s since it was seen).
    gate_abs: float = 2.0
    gate_rel: float = 1.0
    #: A track unseen for longer than this (s) ends; shorter occlusions are bridged (and filled by the model).
    max_gap_s: float = 1.5
    #: m/s: the gate of a track seen once is ``gate_abs + max_speed * dt``.
    max_speed: float = 20.0
    #: A match with a second candidate (detection or track) less than this much (m) farther is ambiguous.
    ambiguity_m: float = 1.0
    #: Tracks with fewer usable observations stay per frame.
    min_frames: int = 3
    #: Objects of fewer points are not tracked.
    min_points: int = 20
    #: m/s: below this local speed the heading is the whole track's (0 when that is slower too).
    min_speed: float = 1.0
    #: Object-frame voxel (m) of the consensus filter and of the ICP's downsampling.
    voxel: float = 0.2
    #: An object-frame voxel is kept when at least this many observations of the track hit it.
    min_support: int = 2
    #: Keep each frame's own points of a tracked object beside the re-inserted model (False: the model replaces
    #: them in the frames where the object was registered).
    keep_own: bool = True
    #: A re-inserted point is dropped where one of the frame's cameras sees more than this (m) past it. Tight
    #: (one Occ3D voxel, no share of the range): the frame's own points (``keep_own``) cover what it sees of the
    #: object, so the model only has to add what lies behind the frame's surfaces.
    clip_band: float = 0.4
    #: Place each observation at its cameras' time (``timestamp`` of each camera in the info file; nuScenes
    #: cameras fire up to ~50 ms from the keyframe as the LiDAR sweeps past them: 0.5 m at 10 m/s) and put the
    #: object back at the keyframe's time, the frame's own points of it moved there along the track (the
    #: labels describe the keyframe time, as Occ3D's LiDAR-time GT does). False: every observation at its
    #: keyframe's time. Physical, not noise-dependent: no effect where camera and keyframe times agree.
    camera_times: bool = True
    #: Refine the poses by ICP (False: centroid and heading alone).
    icp: bool = True
    #: Observations on each side in the weighted constant-velocity smoothing of the poses' translations (0: none).
    smooth_window: int = 0
    #: ICP: pairs farther than this (m) are outliers; converged needs ``icp_min_inliers`` of the points paired;
    #: a correction moving the centroid more than ``icp_max_shift`` (m) is a failed registration.
    icp_max_dist: float = 0.8
    icp_min_inliers: float = 0.5
    icp_max_shift: float = 2.0

    def validate(self) -> TrackingConfig:
        """Check the ranges; raises ``ValueError`` naming the keys."""
        if isinstance(self.classes, str) or not all(isinstance(c, str) for c in self.classes):
            raise ValueError(f'tracking.classes: need a list of class names, got {self.classes!r}')
        self.classes = tuple(self.classes)
        if not (self.gate_abs > 0 and self.gate_rel >= 0 and self.max_gap_s >= 0 and self.max_speed >= 0
                and self.ambiguity_m >= 0 and int(self.min_frames) >= 2 and int(self.min_points) >= 3
                and self.min_speed >= 0 and self.voxel > 0 and int(self.min_support) >= 1 and self.icp_max_dist > 0
                and 0 <= self.icp_min_inliers <= 1 and self.icp_max_shift >= 0 and int(self.smooth_window) >= 0
                and self.clip_band >= 0):
            raise ValueError('tracking: need gate_abs > 0, gate_rel, max_gap_s, max_speed, ambiguity_m, min_speed, '
                             'icp_max_shift >= 0, min_frames >= 2, min_points >= 3, voxel > 0, min_support >= 1, '
                             'icp_max_dist > 0, 0 <= icp_min_inliers <= 1, smooth_window >= 0, clip_band >= 0')
        return self

