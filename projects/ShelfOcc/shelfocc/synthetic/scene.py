"""Procedural layout of one synthetic driving scene: static solids, moving agents, ego trajectory.

Everything is placed in road coordinates ``(s, d)`` (see :mod:`.road`) and converted to global
primitive rows (:mod:`.primitives`). Static solids: buildings (manmade boxes), trees (cylinder
trunk + ellipsoid crown), bushes, poles with lamp arms or signs, a fence, trash bins (others),
parked cars, a parked truck with a trailer, a road-works zone (barriers, traffic cones, a
construction vehicle). Agents move along the road at constant speed: cars in the ego lane and
oncoming, a bus, a motorcycle, a cyclist, pedestrians on the sidewalks. The ego drives in its lane
at ``ego_speed``; its pose is a yaw-only rigid transform (flat world), so the ego frame's ground is ``z = 0``.

Thin parts are at least 0.2 m thick (pole radius 0.15 m): the voxel sub-sample lattice
(:mod:`.voxelize`, spacing ~0.2 m) then always catches them, so their pixels land in their voxels.

Times ``t`` are seconds since the scene's first keyframe.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from shelfocc.core.classes import CLASS_TO_ID as C
from shelfocc.synthetic.config import SyntheticConfig
from shelfocc.synthetic.primitives import (
    BOX,
    CYL,
    ELL,
    NCOL,
    TEX_BARK,
    TEX_BUILDING,
    TEX_CAR,
    TEX_FOLIAGE,
    TEX_PLAIN,
    TEX_STRIPES,
    make_prim,
)
from shelfocc.synthetic.road import band_at, make_bands, make_road, road_coords, road_pose

CAR_COLORS = ((0.75, 0.1, 0.1), (0.1, 0.15, 0.5), (0.85, 0.85, 0.85), (0.12, 0.12, 0.12),
              (0.5, 0.5, 0.55), (0.2, 0.4, 0.25), (0.8, 0.6, 0.2), (0.35, 0.35, 0.6))
BUILDING_COLORS = ((0.72, 0.66, 0.55), (0.6, 0.6, 0.62), (0.55, 0.32, 0.25), (0.8, 0.78, 0.7),
                   (0.45, 0.47, 0.5), (0.66, 0.55, 0.45))


@dataclass
class Agent:
    """A solid moving along the road at constant speed (``speed < 0``: against ``s``)."""

    kind: str
    s0: float
    d: float
    speed: float
    size: tuple
    color: tuple


def _car_rows(kind, x, y, z0, yaw, size, color):
    """Primitive rows of a vehicle / person with its footprint centre at ``(x, y)`` on ``z0``."""
    c, s = math.cos(yaw), math.sin(yaw)
    length, width, height = size
    rows = []
    if kind == 'car':
        body_h = 0.55 * height
        rows.append(make_prim(BOX, C['car'], (x, y, z0 + 0.2 + body_h / 2), (length / 2, width / 2, body_h / 2),
                              yaw, color, TEX_PLAIN))
        cab_h = height - 0.2 - body_h
        off = -0.08 * length
        rows.append(make_prim(BOX, C['car'], (x + off * c, y + off * s, z0 + 0.2 + body_h + cab_h / 2),
                              (0.28 * length, width / 2 - 0.08, cab_h / 2), yaw, color, TEX_CAR))
    elif kind in ('bus', 'truck'):
        cls = C[kind]
        if kind == 'bus':
            rows.append(make_prim(BOX, cls, (x, y, z0 + 0.3 + (height - 0.3) / 2),
                                  (length / 2, width / 2, (height - 0.3) / 2), yaw, color, TEX_BUILDING))
        else:
            cab = 2.2
            off = length / 2 - cab / 2
            rows.append(make_prim(BOX, cls, (x + off * c, y + off * s, z0 + 0.4 + 1.3), (cab / 2, width / 2, 1.3),
                                  yaw, color, TEX_CAR))
            cargo = length - cab - 0.3
            off = -length / 2 + cargo / 2
            rows.append(make_prim(BOX, cls, (x + off * c, y + off * s, z0 + 0.4 + (height - 0.4) / 2),
                                  (cargo / 2, width / 2, (height - 0.4) / 2), yaw, (0.8, 0.8, 0.82), TEX_PLAIN))
    elif kind == 'pedestrian':
        r = width / 2
        body = height - 0.25
        rows.append(make_prim(CYL, C['pedestrian'], (x, y, z0 + body / 2), (r, r, body / 2), yaw, color))
        rows.append(make_prim(ELL, C['pedestrian'], (x, y, z0 + body + 0.13), (0.14, 0.14, 0.14), yaw,
                              (0.8, 0.65, 0.55)))
    elif kind == 'trailer':
        rows.append(make_prim(BOX, C['trailer'], (x, y, z0 + 0.5 + (height - 0.5) / 2),
                              (length / 2, width / 2, (height - 0.5) / 2), yaw, color, TEX_PLAIN))
    elif kind == 'construction_vehicle':
        cls = C['construction_vehicle']
        rows.append(make_prim(BOX, cls, (x, y, z0 + 1.0), (length / 2, width / 2, 1.0), yaw, color, TEX_PLAIN))
        rows.append(make_prim(BOX, cls, (x - 0.2 * length * c, y - 0.2 * length * s, z0 + 2.6),
                              (0.25 * length, width / 2 - 0.2, 0.6), yaw, color, TEX_CAR))
        off = 0.5 * length + 0.8
        rows.append(make_prim(BOX, cls, (x + off * c, y + off * s, z0 + 2.2), (1.2, 0.2, 0.2), yaw,
                              (0.3, 0.3, 0.3)))
    elif kind in ('bicycle', 'motorcycle'):
        if kind == 'motorcycle':
            rows.append(make_prim(BOX, C['motorcycle'], (x, y, z0 + 0.55), (length / 2, 0.3, 0.45), yaw,
                                  (0.1, 0.1, 0.12)))
            rows.append(make_prim(CYL, C['motorcycle'], (x - 0.15 * c, y - 0.15 * s, z0 + 1.3),
                                  (0.24, 0.24, 0.35), yaw, color))
            return rows

        rows.append(make_prim(BOX, C['bicycle'], (x, y, z0 + 0.5), (length / 2, 0.2, 0.5), yaw, (0.15, 0.15, 0.2)))
        rows.append(make_prim(CYL, C['bicycle'], (x - 0.1 * c, y - 0.1 * s, z0 + 1.35), (0.22, 0.22, 0.35),
                              yaw, color))
    else:
        raise ValueError(f'unknown agent kind {kind!r}')
    return rows


class SyntheticScene:
    """One procedural scene.

    Args:
        cfg: generator config.
        index: scene index; the layout is drawn from ``(cfg.seed, index)``.

    Attributes:
        road, bands: packed road arrays (see :mod:`.road`).
        static: ``(P, NCOL) float64`` static primitive rows.
        agents: list of :class:`Agent`.
    """

    def __init__(self, cfg: SyntheticConfig, index: int = 0):
        self.cfg = cfg
        self.index = index
        self.rng = np.random.default_rng([cfg.seed, index, 11])
        self.road = make_road(cfg.straight_len, cfg.turn_radius, cfg.turn_deg)
        self.bands = make_bands(cfg.ground_profile)
        self.duration = (cfg.num_frames - 1) * cfg.frame_interval_us * 1e-6
        self.s_lo = cfg.ego_start_s - 70.0
        self.s_hi = cfg.ego_start_s + cfg.ego_speed * self.duration + 90.0
        self._discs = []  # (x, y, r) footprints of placed static solids
        self._rows = []
        self._groups = []  # (first row, rows) of each multi-primitive solid placed with _add
        self._analyse_profile()
        self._place_static()
        self.static = np.array(self._rows, dtype=np.float64).reshape(-1, NCOL)
        #: ``(P,) int32`` object id (1..) of each static row: the rows of one solid (a car's body and cabin) share it
        self.static_objects = np.arange(1, len(self.static) + 1, dtype=np.int32)
        for first, n in self._groups:
            self.static_objects[first:first + n] = first + 1
        self.agents = self._make_agents()

    # ----------------------------------------------------------------------------- layout helpers
    def _analyse_profile(self):
        b = self.bands
        road = C['driveable_surface']
        self.road_hw = float(max([r[2] for r in b if r[3] == road] + [3.5]))
        self.edge, self.sidewalk, self.terrain = {}, {}, {}
        for side in (1.0, -1.0):
            rows = [r for r in b if r[0] in (0.0, side)]
            self.edge[side] = float(max(r[2] for r in rows)) if rows else self.road_hw
            self.sidewalk[side] = [(r[1], r[2], r[4]) for r in rows if r[3] == C['sidewalk']]
            self.terrain[side] = [(r[1], r[2]) for r in rows if r[3] == C['terrain']]

    def _free(self, x, y, r):
        for (px, py, pr) in self._discs:
            if (x - px) ** 2 + (y - py) ** 2 < (r + pr) ** 2:
                return False
        return True

    def _footprint_ok(self, x, y, yaw, hl, hw, side, d_min):
        """All corners and the centre lie on ``side`` at ``|d| >= d_min``."""
        c, s = math.cos(yaw), math.sin(yaw)
        for a, b in ((0, 0), (1, 1), (1, -1), (-1, 1), (-1, -1)):
            px, py = x + a * hl * c - b * hw * s, y + a * hl * s + b * hw * c
            _, d = road_coords(self.road, px, py)
            if d * side <= 0 or abs(d) < d_min:
                return False
        return True

    def _add(self, rows, x, y, r):
        self._groups.append((len(self._rows), len(rows)))
        self._rows.extend(rows)
        self._discs.append((x, y, r))

    def _top(self, d):
        return band_at(self.bands, d)[1]

    # ----------------------------------------------------------------------------- static solids
    def _place_static(self):
        cfg, rng = self.cfg, self.rng
        # large road-side items first, so parked cars and street furniture keep clear of them
        if cfg.with_works:
            self._place_works()
        if cfg.with_bus:
            s = cfg.ego_start_s + 0.55 * cfg.ego_speed * self.duration + 10.0
            d = -(self.road_hw - 1.3)
            x, y, h = road_pose(self.road, s, d)
            if self._free(x, y, 4.5):
                self._add(_car_rows('truck', x, y, 0.0, h, (8.5, 2.5, 3.6), (0.2, 0.3, 0.6)), x, y, 4.5)
                x, y, h = road_pose(self.road, s - 8.5, d)
                if self._free(x, y, 3.6):
                    self._add(_car_rows('trailer', x, y, 0.0, h, (6.5, 2.5, 3.4), (0.75, 0.75, 0.7)), x, y, 3.6)
        for side in (-1.0, 1.0):
            self._place_buildings(side)
            self._place_vegetation(side)
            self._place_poles(side)
            self._place_parked(side)
        # a fence behind the right terrain strip, wherever no building stands
        side = -1.0
        d = -(self.edge[side] + 0.3)
        s = self.s_lo + 10.0
        while s < self.s_hi:
            x, y, h = road_pose(self.road, s, d)
            if self._free(x, y, 1.3):
                self._rows.append(make_prim(BOX, C['manmade'], (x, y, 0.6), (1.25, 0.1, 0.6), h, (0.35, 0.3, 0.25)))
            s += 2.5
        for side in (-1.0, 1.0):
            for _lo, hi, top in self.sidewalk[side]:
                s = self.s_lo + rng.uniform(0, 30)
                while s < self.s_hi:
                    d = side * (hi - 0.4)
                    x, y, h = road_pose(self.road, s, d)
                    if self._free(x, y, 0.5):
                        self._add([make_prim(BOX, C['others'], (x, y, top + 0.5), (0.3, 0.3, 0.5), h,
                                             (0.2, 0.35, 0.2))], x, y, 0.45)
                    s += rng.uniform(25, 60)

    def _place_buildings(self, side):
        cfg, rng = self.cfg, self.rng
        s = self.s_lo + rng.uniform(0, cfg.building_spacing)
        while s < self.s_hi:
            length = rng.uniform(8, 20)
            depth = rng.uniform(8, 15)
            height = rng.uniform(5, 24)
            near = self.edge[side] + rng.uniform(0.5, 2.5)
            d = side * (near + depth / 2)
            sc = s + length / 2
            x, y, h = road_pose(self.road, sc, d)
            br = math.hypot(length, depth) / 2
            if (self._footprint_ok(x, y, h, length / 2, depth / 2, side, self.edge[side])
                    and self._free(x, y, br * 0.9)):
                col = BUILDING_COLORS[rng.integers(len(BUILDING_COLORS))]
                self._add([make_prim(BOX, C['manmade'], (x, y, height / 2), (length / 2, depth / 2, height / 2),
                                     h, col, TEX_BUILDING)], x, y, br * 0.9)
            s += length + rng.uniform(1.0, max(cfg.building_spacing - 10.0, 2.0)) * rng.uniform(0.3, 2.0)

    def _place_vegetation(self, side):
        cfg, rng = self.cfg, self.rng
        for lo, hi in self.terrain[side]:
            s = self.s_lo + rng.uniform(0, cfg.tree_spacing)
            while s < self.s_hi:
                d = side * rng.uniform(lo + 0.4, hi - 0.4) if hi - lo > 0.8 else side * (lo + hi) / 2
                x, y, h = road_pose(self.road, s, d)
                if rng.random() < 0.7:
                    crown_r = rng.uniform(1.2, 2.2)
                    trunk_h = rng.uniform(2.0, 3.5)
                    crown_z = rng.uniform(1.3, 2.3)
                    _, cd = road_coords(self.road, x, y)
                    if abs(cd) - crown_r > self.road_hw + 0.3 and self._free(x, y, 0.6):
                        col = (0.15 + 0.1 * rng.random(), 0.38 + 0.15 * rng.random(), 0.12)
                        self._add([make_prim(CYL, C['vegetation'], (x, y, trunk_h / 2), (0.2, 0.2, trunk_h / 2),
                                             0.0, (0.35, 0.25, 0.15), TEX_BARK),
                                   make_prim(ELL, C['vegetation'], (x, y, trunk_h + 0.6 * crown_z),
                                             (crown_r, crown_r, crown_z), h, col, TEX_FOLIAGE)], x, y, 0.6)
                else:
                    rx, rz = rng.uniform(0.5, 1.2), rng.uniform(0.4, 0.8)
                    if self._free(x, y, rx):
                        self._add([make_prim(ELL, C['vegetation'], (x, y, 0.75 * rz), (rx, rx * 0.8, rz), h,
                                             (0.2, 0.42, 0.15), TEX_FOLIAGE)], x, y, rx)
                s += cfg.tree_spacing * rng.uniform(0.5, 1.5)

    def _place_poles(self, side):
        cfg, rng = self.cfg, self.rng
        for lo, _hi, top in self.sidewalk[side]:
            s = self.s_lo + rng.uniform(0, cfg.pole_spacing)
            while s < self.s_hi:
                d = side * (lo + 0.5)
                x, y, h = road_pose(self.road, s, d)
                if self._free(x, y, 0.3):
                    height = rng.uniform(5.0, 8.0)
                    rows = [make_prim(CYL, C['manmade'], (x, y, top + height / 2), (0.15, 0.15, height / 2),
                                      0.0, (0.45, 0.45, 0.47))]
                    nx, ny = -math.sin(h) * -side, math.cos(h) * -side  # towards the road
                    if rng.random() < 0.6:
                        rows.append(make_prim(BOX, C['manmade'], (x + 0.8 * nx, y + 0.8 * ny, top + height - 0.1),
                                              (0.8, 0.1, 0.1), h + math.pi / 2, (0.45, 0.45, 0.47)))
                    else:
                        rows.append(make_prim(BOX, C['manmade'], (x, y, top + 2.6), (0.1, 0.4, 0.4), h,
                                              (0.1, 0.3, 0.7)))
                    self._add(rows, x, y, 0.3)
                s += cfg.pole_spacing * rng.uniform(0.8, 1.2)

    def _place_parked(self, side):
        cfg, rng = self.cfg, self.rng
        d = side * (self.road_hw - 1.25)
        s = self.s_lo + rng.uniform(0, cfg.parked_car_spacing)
        while s < self.s_hi:
            x, y, h = road_pose(self.road, s, d)
            if rng.random() < 0.75 and self._free(x, y, 2.4):
                size = (rng.uniform(4.1, 4.9), rng.uniform(1.75, 1.95), rng.uniform(1.45, 1.65))
                yaw = h + (math.pi if side > 0 else 0.0) + rng.normal(0, 0.03)
                col = CAR_COLORS[rng.integers(len(CAR_COLORS))]
                self._add(_car_rows('car', x, y, 0.0, yaw, size, col), x, y, 2.4)
            s += cfg.parked_car_spacing * rng.uniform(0.6, 1.4)

    def _place_works(self):
        cfg = self.cfg
        side = 1.0
        s0 = cfg.ego_start_s + 25.0
        d = side * (self.road_hw - 1.0)
        for k in range(6):
            x, y, h = road_pose(self.road, s0 + 2.1 * k, d)
            self._rows.append(make_prim(BOX, C['barrier'], (x, y, 0.45), (1.0, 0.2, 0.45), h, (0.9, 0.9, 0.88),
                                        TEX_STRIPES))
            self._discs.append((x, y, 1.0))
        x, y, h = road_pose(self.road, s0 + 2.1 * 6 + 4.0, side * (self.road_hw - 1.4))
        if self._free(x, y, 2.8):
            self._add(_car_rows('construction_vehicle', x, y, 0.0, h, (4.5, 2.4, 3.2), (0.95, 0.75, 0.1)),
                      x, y, 2.8)
        for k in range(6):
            x, y, _ = road_pose(self.road, s0 - 3.0 - 2.5 * k, d + side * 0.3 * (k % 2))
            self._rows.append(make_prim(CYL, C['traffic_cone'], (x, y, 0.35), (0.16, 0.16, 0.35), 0.0,
                                        (1.0, 0.45, 0.05), TEX_STRIPES))
            self._discs.append((x, y, 0.3))

    # ----------------------------------------------------------------------------- moving agents
    def _make_agents(self):
        cfg, rng = self.cfg, self.rng
        v, T = cfg.ego_speed, self.duration
        agents = []
        lane = cfg.ego_lane_d
        n_same = max(cfg.num_moving_cars // 3, 1) if cfg.num_moving_cars else 0
        gaps = [16.0, -14.0, 42.0, -38.0]
        for k in range(n_same):
            gap = gaps[k % 4] + 60.0 * (k // 4)
            speed = v + (0.3 if gap > 0 else -0.2)
            agents.append(Agent('car', cfg.ego_start_s + gap, lane, speed, (4.5, 1.85, 1.5),
                                CAR_COLORS[rng.integers(len(CAR_COLORS))]))
        for _ in range(cfg.num_moving_cars - n_same):
            speed = -rng.uniform(7.0, 10.0)
            s0 = cfg.ego_start_s + rng.uniform(10.0, v * T + (-speed) * T + 20.0)
            agents.append(Agent('car', s0, -lane, speed, (rng.uniform(4.1, 4.9), 1.85, rng.uniform(1.45, 1.65)),
                                CAR_COLORS[rng.integers(len(CAR_COLORS))]))
        if cfg.with_bus:
            agents.append(Agent('bus', cfg.ego_start_s + 0.5 * (v + 8.0) * T + 15.0, -lane, -8.0,
                                (11.5, 2.55, 3.3), (0.85, 0.7, 0.1)))
        if cfg.with_bicycle:
            agents.append(Agent('bicycle', cfg.ego_start_s + 25.0, lane - 1.6, 4.0, (1.75, 0.6, 1.7),
                                (0.7, 0.2, 0.2)))
            agents.append(Agent('motorcycle', cfg.ego_start_s + 0.5 * (v + 9.0) * T + 5.0, -lane + 0.8, -9.0,
                                (2.1, 0.8, 1.6), (0.2, 0.2, 0.6)))
        walk = [(side, lo, hi) for side in (-1.0, 1.0) for lo, hi, _ in self.sidewalk[side]]
        for k in range(cfg.num_pedestrians if walk else 0):
            side, lo, hi = walk[k % len(walk)]
            d = side * rng.uniform(lo + 0.9, max(hi - 1.0, lo + 0.9))  # clear of poles and bins
            s0 = cfg.ego_start_s + rng.uniform(-10.0, v * T + 30.0)
            speed = rng.uniform(1.0, 1.6) * (1 if rng.random() < 0.5 else -1)
            col = (rng.random() * 0.8, rng.random() * 0.8, rng.random() * 0.8)
            agents.append(Agent('pedestrian', s0, d, speed, (0.5, rng.uniform(0.45, 0.6), rng.uniform(1.6, 1.9)),
                                col))
        return agents

    def agent_rows(self, t: float) -> np.ndarray:
        """``(A, NCOL) float64`` primitive rows of the moving agents at time ``t`` (s)."""
        rows = []
        for a in self.agents:
            s = a.s0 + a.speed * t
            x, y, h = road_pose(self.road, s, a.d)
            yaw = h + (math.pi if a.speed < 0 else 0.0)
            rows.extend(_car_rows(a.kind, x, y, self._top(a.d), yaw, a.size, a.color))
        return np.array(rows, dtype=np.float64).reshape(-1, NCOL)

    def objects_at(self, t: float) -> np.ndarray:
        """``(P,) int32`` object id (1..) of each row of :meth:`primitives_at`: static solids first (see
        ``static_objects``), then one id per agent."""
        ids = [self.static_objects]
        for k, a in enumerate(self.agents):
            n = len(_car_rows(a.kind, 0.0, 0.0, 0.0, 0.0, a.size, a.color))
            ids.append(np.full(n, len(self.static) + 1 + k, np.int32))
        return np.concatenate(ids)

    def primitives_at(self, t: float) -> np.ndarray:
        """``(P, NCOL) float64`` every solid at time ``t``: static rows first, then the agents."""
        return np.concatenate([self.static, self.agent_rows(t)], axis=0)

    def ego_pose(self, t: float) -> np.ndarray:
        """``(4, 4) float64`` ego2global at time ``t`` (s): yaw-only, on the ground (z = 0)."""
        s = self.cfg.ego_start_s + self.cfg.ego_speed * t
        x, y, h = road_pose(self.road, s, self.cfg.ego_lane_d)
        m = np.eye(4)
        c, sn = math.cos(h), math.sin(h)
        m[:2, :2] = [[c, -sn], [sn, c]]
        m[0, 3], m[1, 3] = x, y
        return m
