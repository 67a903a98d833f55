"""``inputs`` section of the engine configuration (:class:`InputConfig`; part of
:class:`~shelfocc.labelgen.config.EngineConfig`, which re-exports it)."""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass


@dataclass
class InputConfig:
    """Where the engine reads from (relative to the data root unless absolute)."""
    #: Per-camera image folder prefix used when ``img_path`` is a bare file name.
    img_prefix: str = 'samples/{cam}'
    #: Minimum and maximum z-depth (m) of a pixel that yields a point. Pixels beyond ``max_depth``
    #: still carve free space up to ``max_depth`` when ``carve_beyond_max_depth`` is set.
    min_depth: float = 0.5
    max_depth: float = 60.0
    carve_beyond_max_depth: bool = True
    #: Pixels whose confidence (``conf`` in the depth file) is below this give no point (0 = off).
    min_conf: float = 0.0
    #: The pilots' ray strides (``calibration.pilot_stride`` and its every-other-hit offsets,
    #: ``conf_filter.front_stride``, ``conf_filter.tsdf_pilot_stride``) are those of maps of up to this
    #: many rays per image (225 x 400); on larger maps they are multiplied by ``ceil(rays per image /
    #: this)``, so that a pilot's rays per image, and its cost, stay those of this resolution: a pilot
    #: estimates a surface per voxel (and one depth factor per image), which needs samples per voxel, not
    #: every pixel. 0: the strides as given at every resolution (the labels of maps up to this size are
    #: the same either way).
    pilot_reference_rays: int = 90000
    #: The per-frame dynamic point floor (``dynamic.min_points``) is a count for maps of this many pixels per image
    #: (225 x 400); on larger maps it is multiplied by ``sqrt(pixels per image / this)``, rounded
    #: (:meth:`point_floor`); smaller maps keep the count (the suite measured no size below it). An object's
    #: points per voxel grow with the pixels per image, but the floor is there to drop voxels of a few stray
    #: points (a flying pixel, a speck of bled label), and the chance that k of them share a voxel falls
    #: steeply with k: the floor that rejects them grows far slower than the density. The suite at 450 x 800
    #: compares it with the count as given and with twice it (README, "The suite at the pipeline's cache
    #: resolution"). The static floor (``conf_filter.min_points``) stays a count: the ray evidence, passes
    #: against hits, already scales with the density, and scaling it as well cost recall there.
    #: 0: the count as given at every map size.
    point_floor_reference_px: int = 90000

    def point_floor(self, count: int, hws: Sequence[tuple[int, int]]) -> int:
        """The point floor of ``count`` points for maps of sizes ``hws`` ((H, W) per image; their mean pixel count
        is used): ``round(count * sqrt(pixels / point_floor_reference_px))``, never below ``count``; ``count``
        itself when it is 1 or less, when ``point_floor_reference_px`` is 0, or without maps."""
        ref = int(self.point_floor_reference_px)
        if count <= 1 or ref <= 0 or not len(hws):
            return int(count)
        px = sum(int(h) * int(w) for h, w in hws) / len(hws)
        return max(int(count), int(round(count * (px / ref) ** 0.5)))
