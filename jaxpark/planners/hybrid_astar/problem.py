"""One case as the planner sees it: the car, the goal pose and the obstacles as NumPy arrays,
and the collision checks of poses and paths against them.

Collision checks use the simulator's exact footprint geometry (:mod:`.collision`: separating
axes on oriented boxes) over all poses against all nearby obstacles at once, with the footprint
inflated by ``margin`` on every side. Moving obstacles are static boxes at their t = 0 place
(this is a static planner).
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from .arcs import ArcPath, sample_paths
from .collision import outside_lot, sat_overlap
from .config import HybridAStarConfig

__all__ = ["CURVATURE_SLACK", "Problem"]

#: Relative margin below tan(max_steer) / wheelbase of the curvature the planner uses.
CURVATURE_SLACK = 5e-4


class Problem:
    """A case's car, start, goal (the exact centred pose) and obstacles, with collision checks."""

    def __init__(self, case, cfg: HybridAStarConfig):
        car = case.car
        self.length, self.width = float(car.length), float(car.width)
        self.wheelbase, self.max_steer = float(car.wheelbase), float(car.max_steer)
        self.rear_overhang = float(car.rear_overhang)
        self.center_offset = 0.5 * self.length - self.rear_overhang
        self.curvature_limit = math.tan(self.max_steer) / self.wheelbase
        # Plan a hair inside the limit: a dt sample interval on an arc of curvature k has
        # |dyaw| / chord = k * x / sin(x) (x = k ds / 2), up to 1.0002 k at full speed here.
        if not 0.0 < cfg.curvature_scale <= 1.0:
            raise ValueError(f"curvature_scale must be in (0, 1], got {cfg.curvature_scale}")
        self.kmax = self.curvature_limit * (1.0 - CURVATURE_SLACK) * cfg.curvature_scale
        self.radius = 1.0 / self.kmax
        self.lot = tuple(float(v) for v in np.asarray(case.lot))
        self.start = tuple(float(v) for v in np.asarray(case.start, np.float64))
        spot = np.asarray(case.spot, np.float64)
        self.spot = spot
        gyaw = float(spot[2])
        # The goal: the footprint centred in the spot, facing its yaw (rear axle = spot centre -
        # center_offset * heading).
        self.goal = (float(spot[0]) - self.center_offset * math.cos(gyaw),
                     float(spot[1]) - self.center_offset * math.sin(gyaw), gyaw)
        boxes = [np.asarray(case.obstacles, np.float64)[np.asarray(case.obstacle_mask)]]
        self.n_moving = int(np.asarray(case.moving_mask).sum())
        if self.n_moving:
            boxes.append(np.asarray(case.moving, np.float64)[np.asarray(case.moving_mask), :5])
        self.boxes = np.concatenate(boxes).reshape(-1, 5)
        b = self.boxes
        self.ox, self.oy = b[:, 0], b[:, 1]
        self.oc, self.os = np.cos(b[:, 2]), np.sin(b[:, 2])
        self.ohl, self.ohw = 0.5 * b[:, 3], 0.5 * b[:, 4]
        self.orad = np.hypot(self.ohl, self.ohw)
        m = cfg.margin
        self.hl, self.hw = 0.5 * self.length + m, 0.5 * self.width + m
        self.car_rad = math.hypot(self.hl, self.hw)

    def sweep_covered(self, cfg: HybridAStarConfig) -> bool:
        """Whether ``margin`` covers the footprint's motion between checked poses.

        No point of the footprint moves more than ``step / 2 * (1 + k_max * r)`` (``r``: the
        farthest footprint corner from the rear axle) between a pose and the nearer checked one,
        so with ``margin`` at least that the continuous sweep is collision-free, not just the
        samples."""
        reach = math.hypot(max(self.rear_overhang, self.length - self.rear_overhang), 0.5 * self.width)
        return cfg.margin >= 0.5 * cfg.collision_step * (1.0 + self.kmax * reach)

    def collides(self, x, y, yaw, reach: float | None = None, center=None):
        """Per pose (arrays of one shape): True where the inflated footprint leaves the lot or
        overlaps an obstacle. ``reach``/``center``: only obstacles within ``reach`` of ``center``
        (the caller's bound on how far the footprint centres are from it) are tested."""
        cw, sw = np.cos(yaw), np.sin(yaw)
        cx, cy = x + self.center_offset * cw, y + self.center_offset * sw
        W, H = self.lot
        hit = outside_lot(cx, cy, cw, sw, self.hl, self.hw, W, H)
        if not len(self.ox):
            return hit
        if center is None:
            near = slice(None)
        else:
            near = np.hypot(self.ox - center[0], self.oy - center[1]) < reach + self.car_rad + self.orad
            if not near.any():
                return hit
        ox, oy, oc, os_, ohl, ohw = (a[near] for a in (self.ox, self.oy, self.oc, self.os, self.ohl, self.ohw))
        e = (Ellipsis, None)
        over = sat_overlap(ox - cx[e], oy - cy[e], cw[e], sw[e], self.hl, self.hw, oc, os_, ohl, ohw)
        return hit | over.any(axis=-1)

    def path_collides(self, path: ArcPath, step: float, coarse: float = 0.5) -> bool:
        """Whether the inflated footprint hits anything at poses ``step`` apart along ``path``.
        A coarse pass (poses ``coarse`` apart) rejects most colliding paths cheaply first; only
        obstacles near the path's bounding box are tested in the fine pass."""
        x, y, w = path.sample(coarse if coarse > 0 else 0.5)
        if coarse > 0 and self.collides(x, y, w).any():
            return True
        coarse = coarse if coarse > 0 else 0.5
        sub = self
        if len(self.ox):
            cx, cy = x + self.center_offset * np.cos(w), y + self.center_offset * np.sin(w)
            pad = self.car_rad + self.orad + coarse
            near = ((self.ox + pad > cx.min()) & (self.ox - pad < cx.max()) &
                    (self.oy + pad > cy.min()) & (self.oy - pad < cy.max()))
            sub = self.subset(near)
        x, y, w = path.sample(step)
        return bool(sub.collides(x, y, w).any())

    def first_free(self, paths: Sequence[ArcPath], step: float, coarse: float = 0.5) -> int | None:
        """Index of the first of ``paths`` that is collision-free (see :meth:`path_collides`);
        the coarse pass runs over all of them at once."""
        if not paths:
            return None
        x, y, w, owner = sample_paths(paths, coarse)
        hit = np.zeros(len(paths), bool)
        np.logical_or.at(hit, owner, self.collides(x, y, w))
        for q in np.flatnonzero(~hit).tolist():
            if not self.path_collides(paths[q], step, coarse=0.0):
                return q
        return None

    def subset(self, near) -> "Problem":
        """A shallow copy that only holds the obstacles selected by ``near``."""
        sub = object.__new__(Problem)
        sub.__dict__.update(self.__dict__)
        for name in ("ox", "oy", "oc", "os", "ohl", "ohw", "orad"):
            setattr(sub, name, getattr(self, name)[near])
        return sub
