"""The label engine: per-image depth and semantics of a scene -> per-frame Occ3D voxel labels.

Steps (ShelfOcc pipeline 3 to 7), all parameters in :class:`~shelfocc.labelgen.config.EngineConfig`:

3. Every valid, labelled pixel is unprojected into the global frame, ``P = ego2global_cam @
   cam2ego @ (D K^-1 [u v 1]^T)``; points are split by class into static and dynamic.
4. Static points of all frames and cameras of the scene are accumulated in one global-frame grid.
   Each pixel ray (camera centre to point) is traversed exactly; a voxel keeps its static points when
   the rays that pass through it are no more than those that end in it, passes inside a tolerance
   band before each end point not counted; voxels with too few surviving points are pruned.
5. Dynamic points come back per frame, from that frame's cameras only, cleaned with single-frame
   evidence: depth-edge (flying pixel) rejection, label-border erosion, the frame's own ray counts,
   and a per-voxel density floor.
6. Each frame's points are voted into its ego Occ3D grid (majority with minority priority).
7. The camera visibility mask is cast from the frame's camera centres through the finished grid.

Decisions: pixels labelled 255 (sky, unknown) give no point and **do not carve** free space: real
depth models put a bogus large depth on the sky, and carving with it would erase true structure.
Pixels beyond ``max_depth`` carve up to ``max_depth`` without a hit.
"""
from __future__ import annotations

import logging
import os
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, replace

import numba
import numpy as np

from shelfocc.core import fusion, ground, subvoxel
from shelfocc.core.classes import IGNORE, class_ids, class_mask
from shelfocc.core.frame_rays import frame_ray_keep
from shelfocc.core.geometry import cam2grid, invert_rigid, scale_intrinsics, transform_points, unproject_depth
from shelfocc.core.grid import VoxelGrid, covering_grid
from shelfocc.core.raycast import camera_visibility, count_ray_traversals, release_scratch
from shelfocc.core.raycast.tsdf import estimate_relative_noise, fuse_tsdf, tsdf_surface
from shelfocc.core.selfcal import field_at, mean_field
from shelfocc.core.voting import vote, weight_vector
from shelfocc.fileio import InputError, load_depth, load_instances, load_semantics
from shelfocc.fileio.infos import CameraView, Frame
from shelfocc.fileio.paths import DEPTH_EXT, INSTANCE_EXT, SEMANTIC_EXT
from shelfocc.labelgen.calibration import PILOT_MU_REL, calibrate_views
from shelfocc.labelgen.config import EngineConfig
from shelfocc.labelgen.loading import load_views
from shelfocc.labelgen.motion import fused_objects, lattice_rays, split_motion
from shelfocc.labelgen.static_rays import StaticRays
from shelfocc.labelgen.tracking import track_objects

logger = logging.getLogger(__name__)

#: Refuse global grids larger than this many voxels (a scene kilometres long); split the scene.
MAX_GLOBAL_VOXELS = 400_000_000
#: static points sampled together by the front test (bounds its temporaries, ~40 B a point)
_FRONT_CHUNK = 4_000_000


@dataclass
class ViewPoints:
    """Points of one camera image, in the global frame."""
    origin: np.ndarray      #: (3,) float64 camera centre
    points: np.ndarray      #: (N, 3) float32 unprojected pixels that yield points
    labels: np.ndarray      #: (N,) uint8
    dynamic: np.ndarray     #: (N,) bool
    strided: np.ndarray     #: (N,) bool pixel on the ray-evidence subsampling lattice
    carve: np.ndarray       #: (K, 3) float32 ends of rays truncated at max_depth (no hit)
    carve_strided: np.ndarray  #: (K,) bool
    band: np.ndarray        #: (N,) float32 per-ray grazing band (m) of the points
    cam2img: np.ndarray     #: (3, 3) intrinsics at depth-map resolution
    cam2global: np.ndarray  #: (4, 4)
    hw: tuple               #: depth-map (H, W)
    cos: np.ndarray | None = None  #: (N,) float32 |cos| ray to surface normal (tsdf fusion only)
    instance: np.ndarray | None = None  #: (N,) uint16 segmenter instance id (0 = none); None without a map
    tracked: np.ndarray | None = None   #: (N,) bool dynamic points a track's accumulated object replaces
    time_offset: float = 0.0  #: s, the camera's timestamp minus the keyframe's

    def frame_stage(self) -> ViewPoints:
        """The view reduced to what the per-frame stage reads once the static map is built: its dynamic points
        and its ``dynamic.ray_stride`` lattice rays (points and cut rays), in their order, as arrays of their
        own (the full view's, segments of the scene's rays, can then be freed); no ``cos``."""
        keep = np.flatnonzero(self.dynamic | self.strided)  # (indices: ~4x faster than a boolean mask per array)
        kept = {k: getattr(self, k)[keep] for k in ('points', 'labels', 'dynamic', 'strided', 'band', 'instance',
                                                     'tracked') if getattr(self, k) is not None}
        return replace(self, **kept, carve=self.carve[self.carve_strided], cos=None,
                       carve_strided=np.ones(int(self.carve_strided.sum()), bool))


class SceneLabeler:
    """Builds the labels of one scene from its depth and semantic caches.

    Args:
        cfg: validated engine configuration.
        depth_root, semantic_root: cache roots of the input contract.
    """
    #: the rays of the scene group being labelled, from the calibration to the static fusion (:meth:`static_rays`)
    _rays: StaticRays | None = None
    #: diagnostics only: replaces the motion split's decisions (``labelgen.motion.split_motion`` says how)
    stationary_oracle: Callable | None = None

    def __init__(self, cfg: EngineConfig, depth_root: str, semantic_root: str):
        self.cfg = cfg
        self.depth_root = depth_root
        self.semantic_root = semantic_root
        self.grid = VoxelGrid(cfg.pc_range, cfg.voxel_size)
        #: the output class list (``cfg.target``); histograms have ``classes.hist_width`` columns
        self.classes = cs = cfg.target.class_set(cfg.dynamic.classes)
        lut = np.zeros(256, dtype=bool)
        if cfg.dynamic.enabled:
            lut[:cs.num_classes] = class_mask(cfg.dynamic.classes, cs)
        self.dyn_lut = lut
        self.weights = weight_vector(cfg.voting.class_weights, cs)
        self.priority = class_ids(cfg.voting.priority, cs)
        self.pass_ratio = (cfg.conf_filter.pass_ratio
                           * weight_vector(cfg.conf_filter.class_pass_ratio, cs)).astype(np.float32)
        self.point_floor = cfg.conf_filter.point_floor(cs, cfg.ground.classes)  # the static floor per class
        #: band_rel of the scene (group) being labelled: set by ``static_points`` with ``band_from_noise``
        self._band_rel = float(cfg.conf_filter.band_rel)

    # ------------------------------------------------------------------ loading
    def load_view(self, frame: Frame, cam: CameraView) -> ViewPoints:
        """Read and validate one camera's depth and semantics, and unproject its pixels."""
        where = frame.where(cam.name)
        dpath = cam.cache_path(self.depth_root, DEPTH_EXT)
        spath = cam.cache_path(self.semantic_root, SEMANTIC_EXT)
        depth, conf = load_depth(dpath, where)
        sem = load_semantics(spath, where, self.classes.hist_width, self.classes.free)
        if sem.shape != depth.shape:
            raise InputError(f'{where}: semantic map {spath} is {sem.shape[1]}x{sem.shape[0]} but depth '
                             f'map {dpath} is {depth.shape[1]}x{depth.shape[0]}; both must match')
        h, w = depth.shape
        ih, iw = cam.image_hw()
        cam2img = scale_intrinsics(cam.cam2img, w / iw, h / ih)
        icfg, ecfg = self.cfg.inputs, self.cfg.depth_edges
        with np.errstate(invalid='ignore'):
            valid = np.isfinite(depth) & (depth > 0) & (sem != IGNORE)
            if conf is not None and icfg.min_conf > 0:
                valid &= conf >= icfg.min_conf
            near = valid & (depth >= icfg.min_depth)
            beyond = near & (depth > icfg.max_depth)
            point_pix = near & ~beyond
        dyn_pix = self.dyn_lut[sem]
        if ecfg.apply_to != 'none':
            edges = fusion.depth_edge_mask(depth, ecfg.rel_threshold, side=ecfg.side, radius=int(ecfg.radius),
                                            spikes=bool(ecfg.spikes))
            if ecfg.apply_to == 'dynamic':
                edges &= dyn_pix
            point_pix &= ~edges
            beyond &= ~edges
        if self.cfg.dynamic.enabled and self.cfg.dynamic.erode_px > 0:
            point_pix &= ~fusion.label_border_mask(sem, self.dyn_lut, self.cfg.dynamic.erode_px)
        cam2global = cam.cam2global
        pts, pix = unproject_depth(depth, cam2img, cam2global, valid=point_pix)
        s = max(int(self.cfg.dynamic.ray_stride), 1)
        lattice = np.zeros((h, w), dtype=bool)
        lattice[::s, ::s] = True
        if icfg.carve_beyond_max_depth and beyond.any():
            clamped = np.where(beyond, np.float32(icfg.max_depth), 0).astype(np.float32)
            carve, cpix = unproject_depth(clamped, cam2img, cam2global, valid=beyond)
        else:
            carve, cpix = np.zeros((0, 3), np.float32), np.zeros(0, np.int64)
        labels = sem.reshape(-1)[pix]
        instance = None
        if (self.cfg.motion.enabled or self.cfg.tracking.enabled) and self.cfg.motion.instance_maps:
            ipath = cam.cache_path(self.semantic_root, INSTANCE_EXT)
            if os.path.lexists(ipath):
                instance = load_instances(ipath, where, sem.shape).reshape(-1)[pix]
        cf = self.cfg.conf_filter
        tsdf = cf.enabled and cf.static_fusion == 'tsdf'
        want_band = ((cf.enabled and not tsdf) or self.cfg.dynamic.ray_evidence) and cf.grazing_max_rel > 0
        want_cos = tsdf or (cf.enabled and cf.band_from_noise) or self.cfg.calibration.depth_scale
        # the band, and 1 / (band of a unit slab, uncapped) = |cos|, from one pass over the normals
        bands = fusion.grazing_bands(depth, cam2img, [(self.grid.voxel_size, cf.grazing_max_rel)] * want_band
                                     + [(1.0, 1e9)] * want_cos)
        band = bands[0].reshape(-1)[pix] if want_band else np.zeros(len(pix), np.float32)
        cos = None
        if want_cos:  # 1 where the depth map gives no normal
            inv = bands[-1].reshape(-1)[pix]
            cos = np.where(inv > 0, 1.0 / np.maximum(inv, 1.0), 1.0).astype(np.float32)
        del bands
        return ViewPoints(instance=instance, cos=cos, band=band,
                          origin=cam2global[:3, 3].copy(), points=pts, labels=labels,
                          dynamic=self.dyn_lut[labels], strided=lattice.reshape(-1)[pix],
                          carve=carve, carve_strided=lattice.reshape(-1)[cpix], cam2img=cam2img,
                          cam2global=cam2global, hw=(h, w), time_offset=cam.time_offset_us * 1e-6)

    def load_views(self, frames: Sequence[Frame], progress: Callable[[int], object] | None = None
                   ) -> list[list[ViewPoints]]:
        """:meth:`load_view` of every camera of ``frames`` (:func:`~shelfocc.labelgen.loading.load_views`)."""
        return load_views(self.load_view, frames, progress)

    @property
    def band_rel(self) -> float:
        """The static filter's ``band_rel`` in use for the scene group being labelled (``conf_filter.band_rel``,
        or the one measured from the scene's noise with ``band_from_noise``)."""
        return self._band_rel

    # ------------------------------------------------------------------ static map
    def scene_grid(self, frames: Sequence[Frame]) -> VoxelGrid:
        """Global-frame grid covering every frame's output grid (the region that matters)."""
        lo, hi = self.grid.lower, self.grid.upper
        corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
        allc = np.concatenate([corners @ f.ego2global[:3, :3].T + f.ego2global[:3, 3] for f in frames])
        vs = self.grid.voxel_size
        g = covering_grid(allc.min(0) - vs, allc.max(0) + vs, vs)
        if g.num_voxels > MAX_GLOBAL_VOXELS:
            raise InputError(f'scene {frames[0].scene_name}: the frames span a {g.shape} voxel grid '
                             f'(> {MAX_GLOBAL_VOXELS}); split the scene')
        return g

    def static_points(self, frames: Sequence[Frame], views: list[list[ViewPoints]]
                      ) -> tuple[np.ndarray, np.ndarray, dict]:
        """Accumulate and confidence-filter the static points of ``frames``.

        Returns ``(points (N, 3) float32 global, labels (N,) uint8, stats dict)``.
        """
        cf = self.cfg.conf_filter
        self._band_rel = float(cf.band_rel)
        origins = np.stack([v.origin for fv in views for v in fv]) if views else np.zeros((0, 3))
        flat_views = [v for fv in views for v in fv]
        st_lab = [v.labels[~v.dynamic] for v in flat_views]
        labels = np.concatenate(st_lab) if st_lab else np.zeros(0, np.uint8)
        del st_lab
        stats = {'static_points': int(len(labels))}
        if not cf.enabled or len(labels) == 0:
            self._rays = None  # the calibration's rays are not needed: release them
            stats['static_kept'] = int(len(labels))
            return _static_points(flat_views), labels, stats
        ggrid = self.scene_grid(frames)
        if cf.static_fusion == 'tsdf':
            return self._tsdf_points(ggrid, origins, flat_views, _static_points(flat_views), labels, stats)
        ends, ids, hit, bands, cos = self._static_rays(flat_views)
        t0 = time.perf_counter()
        band_rel = cf.band_rel
        if cf.band_from_noise:  # the band from the scene's own measured noise (sigma_rel of the pilot)
            sigma_rel, n_est, t_pilot = self._noise_pilot(ggrid, origins, ids, ends, hit, cos)
            band_rel = float(cf.band_sigmas) * sigma_rel
            stats.update(band_sigma_rel=round(sigma_rel, 5), band_noise_voxels=n_est,
                         band_rel=round(band_rel, 5), band_pilot_s=round(t_pilot, 3))
            if cf.grazing_sigmas is not None:  # narrow the grazing cap to grazing_sigmas * sigma_rel * range
                cap = min(float(cf.grazing_sigmas) * sigma_rel, cf.grazing_max_rel)
                rng = np.linalg.norm(ends - origins[ids].astype(np.float32), axis=1)
                bands = np.minimum(bands, (cap * rng).astype(np.float32))
                stats['band_grazing_max_rel'] = round(cap, 5)
        self._band_rel = band_rel
        for v in flat_views:  # the cosines have served (calibration, noise pilot): let go of them
            v.cos = None
        cos = None
        # the static points' voxels, view by view (int32: < 2**31 voxels); the points stay in the views
        flat = np.empty(len(labels), np.int32)
        sub = np.zeros(ggrid.num_voxels, np.uint64) if cf.subvoxel_div else None
        for a, pts in _static_segments(flat_views):
            fusion.flat_voxel_index(pts, ggrid, out=flat[a:a + len(pts)])
            if sub is not None:
                fusion.subvoxel_masks(pts, ggrid, cf.subvoxel_div, cf.subvoxel_dilate, out=sub)
        if sub is not None:  # the voxels the filter prunes whatever their passes need no sub-voxel test
            subvoxel.drop_sparse_masks(sub, flat, self.point_floor, labels)
        passes, hits = count_ray_traversals(origins, ids, ends, ggrid, end_is_hit=hit, ray_band=bands, sub_mask=sub,
                                            band_abs=cf.band_abs, band_rel=band_rel, sub_div=cf.subvoxel_div or 4)
        del sub, bands, cos
        stats['ray_count_s'] = round(time.perf_counter() - t0, 3)
        stats['rays'] = int(len(ends))
        keep = fusion.confirmed_points(flat, labels, passes, hits, self.pass_ratio, self.point_floor)
        del passes, hits
        if cf.front_test:
            keep = self._in_front(ggrid, origins, ids, ends, hit, flat, labels, stats, flat_views, keep)
        stats['static_kept'] = int(keep.sum())
        return _static_points(flat_views, keep), labels[keep], stats

    def _in_front(self, ggrid: VoxelGrid, origins: np.ndarray, ids: np.ndarray, ends: np.ndarray, hit: np.ndarray,
                  flat: np.ndarray, labels: np.ndarray, stats: dict, flat_views: list[ViewPoints], keep: np.ndarray
                  ) -> np.ndarray:
        """``conf_filter.front_test``: ``keep`` (``(N,) bool``, the points the ray counts kept) less the kept static
        points (not of the ground classes) whose voxel centre (``front_at='voxel'``; at the point itself where the
        field is known with ``'point'``) lies more than ``front_voxels`` voxels in front of the consensus surface:
        the along-ray truncated signed distance fused from every ``front_stride``-th ray of the calibrated depths
        (core/raycast/tsdf.py; a pilot of its own, the calibration's truncation), positive in front. ``flat``,
        ``labels``: the static points of ``flat_views`` in their order, tested a few views at a time."""
        cf = self.cfg.conf_filter
        t0 = time.perf_counter()
        sub = slice(None, None, self.pilot_stride(cf.front_stride, len(ends), len(origins)))
        pilot = mean_field(fuse_tsdf(origins, ids[sub], ends[sub], ggrid, is_hit=hit[sub], mu_abs=ggrid.voxel_size,
                                     mu_rel=PILOT_MU_REL, free=False), ggrid)
        ground = class_mask(self.cfg.ground.classes, self.classes)
        front = np.zeros(len(flat), bool)
        for a, pts in _static_segments(flat_views, min_chunk=_FRONT_CHUNK):
            seg = slice(a, a + len(pts))
            cand = np.flatnonzero(keep[seg] & (flat[seg] >= 0) & ~ground[labels[seg]])  # the points it tests
            dist = pilot[0][flat[seg][cand]]  # the voxel's mean distance (0 without samples)
            if cf.front_at == 'point':  # the field at the point itself where it is known
                at = field_at(pilot, ggrid, pts[cand])
                dist = np.where(np.isfinite(at), at, dist)
            front[a + cand] = dist > cf.front_voxels * ggrid.voxel_size
        del pilot
        stats.update(front_dropped=int(front.sum()), front_s=round(time.perf_counter() - t0, 3))
        return keep & ~front

    def pilot_stride(self, base: int, n_rays: int, n_views: int) -> int:
        """The stride of a pilot over ``n_rays`` rays of ``n_views`` images: ``base`` (at least 1) times
        ``ceil(rays per image / inputs.pilot_reference_rays)`` (1 at or below it, or when that is 0)."""
        base = max(int(base), 1)
        ref = int(self.cfg.inputs.pilot_reference_rays)
        if ref <= 0 or n_views <= 0:
            return base
        return base * max(1, -(-int(n_rays) // (int(n_views) * ref)))

    def static_rays(self, flat_views: list[ViewPoints], keep: bool = False) -> StaticRays:
        """The rays of the static fusion of ``flat_views`` (:class:`~shelfocc.labelgen.static_rays.StaticRays`):
        those the last call with ``keep`` built (the calibration's, rescaled with the views) while they are
        still the rays of these views, else new ones. ``keep`` holds them for the next call, which releases them."""
        carve = self.cfg.conf_filter.dynamic_rays_carve
        rays, self._rays = self._rays, None
        if rays is None or not rays.matches(flat_views, carve):
            rays = StaticRays.build(flat_views, carve)
        if keep:
            self._rays = rays
        return rays

    def _static_rays(self, flat_views: list[ViewPoints]) -> tuple:
        """The rays of the static fusion, ``(ends, view ids, end is a static hit, grazing bands, cosines)``:
        every pixel ray of every view (static ends confirm or sample the surface; dynamic ones only carve
        unless ``dynamic_rays_carve`` is off) and the rays cut at ``max_depth`` (carve only). ``cosines``
        is None where the views carry none. Built once per scene group (:meth:`static_rays`)."""
        return self.static_rays(flat_views).arrays()

    def _tsdf_points(self, ggrid, origins, flat_views, points, labels, stats):
        """The ``tsdf`` static fusion (see ``ConfFilterConfig.static_fusion``)."""
        cf = self.cfg.conf_filter
        ends, ids, hit, _bands, cos = self._static_rays(flat_views)
        vs = ggrid.voxel_size
        t0 = time.perf_counter()
        sigma_rel, n_est, t_pilot = self._noise_pilot(ggrid, origins, ids, ends, hit, cos)
        mu_rel = float(cf.tsdf_sigmas) * sigma_rel
        fused = fuse_tsdf(origins, ids, ends, ggrid, is_hit=hit, cosines=cos, mu_abs=vs, mu_rel=mu_rel)
        t_fuse = time.perf_counter() - t0 - t_pilot
        surf = tsdf_surface(fused['weight'], fused['sdf'])
        samples = np.where(surf, fused['count'], 0).astype(np.int32)
        flat = fusion.flat_voxel_index(points, ggrid)
        keep = fusion.confirmed_points(flat, labels, fused['free'], samples, self.pass_ratio, self.point_floor)
        del fused, samples, surf
        stats.update(ray_count_s=round(time.perf_counter() - t0, 3), rays=int(len(ends)),
                     static_kept=int(keep.sum()), tsdf_sigma_rel=round(sigma_rel, 5), tsdf_noise_voxels=n_est,
                     tsdf_mu_rel=round(mu_rel, 5), tsdf_pilot_s=round(t_pilot, 3), tsdf_fuse_s=round(t_fuse, 3))
        return points[keep], labels[keep], stats

    def _noise_pilot(self, ggrid, origins, ids, ends, hit, cos) -> tuple[float, int, float]:
        """The scene's relative depth noise from the spread of the per-voxel SDF samples of a pilot
        tsdf fusion of every ``tsdf_pilot_stride``-th ray: ``(sigma_rel, voxels used, seconds)``."""
        t0 = time.perf_counter()
        sub = slice(None, None, self.pilot_stride(self.cfg.conf_filter.tsdf_pilot_stride, len(ends), len(origins)))
        pilot = fuse_tsdf(origins, ids[sub], ends[sub], ggrid, is_hit=hit[sub], cosines=cos[sub],
                          mu_abs=ggrid.voxel_size, mu_rel=PILOT_MU_REL, free=False, stats=True)
        sigma_rel, n_est = estimate_relative_noise(pilot)
        del pilot
        return sigma_rel, n_est, time.perf_counter() - t0

    # ------------------------------------------------------------------ self-calibration
    def calibrate_depth(self, frames: Sequence[Frame], views: list[list[ViewPoints]]) -> tuple[dict, np.ndarray]:
        """Estimate a depth factor per image of ``frames`` (``CalibrationConfig``) and apply it to
        ``views`` in place (end points moved along their rays, bands scaled); the rays it built stay for
        the static fusion of the same views (:meth:`static_rays`). See :mod:`shelfocc.labelgen.calibration`.

        Returns ``(stats, factors (V,) float64)``, the factors in the order of the views (frame by frame)."""
        return calibrate_views(self, frames, views)

    # ------------------------------------------------------------------ dynamic points
    def dynamic_points(self, frame: Frame, fviews: list[ViewPoints], global2ego: np.ndarray
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """Cleaned dynamic points of one frame, ``(points (N, 3) float32 global, labels (N,))``."""
        dc = self.cfg.dynamic
        sel = [v.dynamic if v.tracked is None else v.dynamic & ~v.tracked for v in fviews]
        pts = [v.points[s] for v, s in zip(fviews, sel)]
        labs = [v.labels[s] for v, s in zip(fviews, sel)]
        points = np.concatenate(pts) if pts else np.zeros((0, 3), np.float32)
        labels = np.concatenate(labs) if labs else np.zeros(0, np.uint8)
        if not dc.enabled or len(points) == 0:
            return points, labels, None
        grid = self.grid
        ego_pts = fusion_transform(global2ego, points)
        flat = fusion.flat_voxel_index(ego_pts, grid)
        keep = flat >= 0
        flat[~keep] = 0
        observed = None
        if dc.ray_evidence:  # the frame's rays, in its ego grid (core/frame_rays.py)
            origins, ids, ends, hit, bands = lattice_rays(fviews)
            cf, e2g = self.cfg.conf_filter, invert_rigid(global2ego)
            cams = None if self.cfg.mask_lidar == 'observed' else [  # else only the rays near the points walk
                (invert_rigid(v.cam2global) @ e2g, v.cam2img, v.hw) for v in fviews]
            ok, observed = frame_ray_keep(
                ego_pts, np.where(keep, flat, -1), fusion_transform(global2ego, origins.astype(np.float32)),
                ids, fusion_transform(global2ego, ends), grid, end_is_hit=hit, ray_band=bands, band_abs=cf.band_abs,
                band_rel=self._band_rel, pass_ratio=dc.pass_ratio, sub_dilate=cf.subvoxel_dilate,
                sub_div=cf.subvoxel_div if dc.ray_evidence_subvoxel else 0, cams=cams)
            keep &= ok
        floor = self.cfg.inputs.point_floor(dc.min_points, [v.hw for v in fviews])
        if floor > 1:
            keep &= fusion.dense_voxel_mask(flat[keep], grid.num_voxels, floor)[flat]
        return points[keep], labels[keep], observed

    # ------------------------------------------------------------------ per scene
    def label_scene(self, frames: Sequence[Frame], progress: Callable[[int], object] | None = None
                    ) -> Iterator[tuple[Frame, dict, dict]]:
        """Yield ``(frame, labels dict, stats dict)`` for every frame of a scene, in time order.

        ``progress`` is an optional callable ``progress(n)`` advanced once per loaded frame.
        """
        if not frames:
            raise InputError('label_scene: a scene with no frames')
        t0 = time.perf_counter()
        views = self.load_views(frames, progress)
        t_load = time.perf_counter() - t0
        groups = [list(range(len(frames)))] if self.cfg.temporal else [[i] for i in range(len(frames))]
        batch = max(1, numba.get_num_threads())
        hist_buf = np.empty((batch, self.grid.num_voxels, self.classes.hist_width), np.int32)  # kept: no page faults
        for group in groups:
            motion_stats = split_motion(self, [frames[i] for i in group], [views[i] for i in group])
            cal_stats, _ = self.calibrate_depth([frames[i] for i in group], [views[i] for i in group])
            sp, sl, stats = self.static_points([frames[i] for i in group], [views[i] for i in group])
            track_stats, tracked = track_objects(self, [frames[i] for i in group], [views[i] for i in group])
            sp, sl, fused, clips = fused_objects(self, sp, sl, [views[i] for i in group], stats)
            release_scratch()  # the static stage's per-thread sums (core/raycast/threads.py) are not needed after it
            for i in group:  # the rest reads only the dynamic points and lattice rays of each view
                views[i] = [v.frame_stage() for v in views[i]]
            stats.update(cal_stats)
            stats.update(motion_stats)
            stats.update(track_stats)
            if self.cfg.ground.snap:
                sp = ground.snap_to_column_median(sp, class_mask(self.cfg.ground.classes, self.classes)[sl],
                                                  self.grid.voxel_size, self.cfg.ground.max_offset)
            stats['load_s'] = round(t_load, 3)
            tiled = fusion.TiledPoints(sp, sl)
            del sp, sl
            for b in range(0, len(group), batch):
                ids = group[b:b + batch]
                t1 = time.perf_counter()
                g2e = [invert_rigid(frames[i].ego2global) for i in ids]
                hists = fusion.bin_points_batch(tiled, np.stack(g2e), self.grid, self.classes.hist_width, hist_buf)
                t_bin = (time.perf_counter() - t1) / len(ids)
                for i, hist, m in zip(ids, hists, g2e):
                    if tracked is not None:  # the tracked objects, re-inserted at the frame's pose
                        fusion.bin_points(*tracked[group.index(i)], m, self.grid, hist=hist)
                    if fused is not None:  # the stationary objects, less what the frame sees through
                        fusion.bin_points(fused[0], fused[1], m, self.grid, hist=hist, skip=clips[group.index(i)])
                    yield self._label_frame(frames[i], views[i], hist, m, dict(stats, static_bin_s=round(t_bin, 3)))

    def _label_frame(self, frame: Frame, fviews, hist, global2ego, stats):
        """Add the frame's dynamic points to its static histogram, vote, cast visibility."""
        t0 = time.perf_counter()
        grid = self.grid
        dpts, dlab, observed = self.dynamic_points(frame, fviews, global2ego)
        fusion.bin_points(dpts, dlab, global2ego, grid, hist=hist)
        vc = self.cfg.voting
        sem = vote(hist, self.weights, vc.min_points, self.priority, vc.priority_min_share,
                   free=self.classes.free).reshape(grid.shape)
        occupied = sem != self.classes.free
        t1 = time.perf_counter()
        if self.cfg.visibility.enabled:
            c2g = cam2grid(frame.ego2global, np.stack([c.ego2global for c in frame.cameras]),
                           np.stack([c.cam2ego for c in frame.cameras]))
            vis = camera_visibility(occupied, grid, c2g, np.stack([v.cam2img for v in fviews]),
                                    np.array([v.hw for v in fviews], dtype=np.int64))
        else:
            vis = np.ones(grid.shape, dtype=bool)
        mask_lidar = (observed | vis) if self.cfg.mask_lidar == 'observed' and observed is not None else vis
        stats = dict(stats, dynamic_kept=int(len(dpts)), occupied=int(occupied.sum()),
                     visible=int(vis.sum()), visibility_s=round(time.perf_counter() - t1, 3),
                     frame_s=round(time.perf_counter() - t0, 3))
        labels = {'semantics': sem.astype(np.uint8), 'mask_camera': vis.astype(np.uint8),
                  'mask_lidar': mask_lidar.astype(np.uint8)}
        return frame, labels, stats


def fusion_transform(a2b: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """``(N, 3) float32`` points mapped by a 4x4 transform in float64 arithmetic."""
    return transform_points(a2b, pts.astype(np.float64)).astype(np.float32)


def _static_segments(flat_views: list[ViewPoints], min_chunk: int = 0) -> Iterator[tuple[int, np.ndarray]]:
    """``(offset, points (n, 3) float32)``: the static points of ``flat_views`` a view at a time (or several,
    at least ``min_chunk`` points together), with their offset in the views' concatenated static points."""
    at, part = 0, []
    for i, v in enumerate(flat_views):
        part.append(np.compress(~v.dynamic, v.points, axis=0))  # ~3x faster than boolean indexing of rows
        if sum(map(len, part)) >= min_chunk or i == len(flat_views) - 1:
            pts = part[0] if len(part) == 1 else np.concatenate(part)
            yield at, pts
            at += len(pts)
            part = []


def _static_points(flat_views: list[ViewPoints], keep: np.ndarray | None = None) -> np.ndarray:
    """``(N, 3) float32`` the static points of ``flat_views`` (those ``keep`` selects, in their order)."""
    n = sum(int((~v.dynamic).sum()) for v in flat_views) if keep is None else int(keep.sum())
    out, at = np.empty((n, 3), np.float32), 0
    for a, p in _static_segments(flat_views):
        p = p if keep is None else np.compress(keep[a:a + len(p)], p, axis=0)
        out[at:at + len(p)] = p
        at += len(p)
    return out
