"""One case as the planner sees it: the car, the goal pose and the obstacles as NumPy arrays,
and the collision checks of poses and paths against them.

Collision checks use the simulator's exact footprint geometry (:mod:`.collision`: separating
axes on oriented boxes; polygons, convex or not, as their edges, each tested as a segment against
the footprint, plus a point-in-polygon test of the footprint's centre for a footprint wholly
inside one) over all poses against all nearby obstacles at once, with the footprint inflated by
``margin`` on every side. Only boxes, edges and polygons that the footprint can reach are tested.
Moving obstacles are static boxes at their t = 0 place (this is a static planner).
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from .arcs import ArcPath, sample_paths
from .collision import outside_lot, points_inside, polygon_edge_table, sat_overlap, segment_box_overlap
from .config import HybridAStarConfig

__all__ = ["CURVATURE_SLACK", "Problem"]

#: Relative margin below tan(max_steer) / wheelbase of the curvature the planner uses.
CURVATURE_SLACK = 5e-4


class Problem:
    """A case's car, start, goal (the exact centred pose) and obstacles, with collision checks."""

    def __init__(self, case, cfg: HybridAStarConfig):
        car = case.car
        self.case = case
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
        # Polygons: every real edge as midpoint, direction vector (end - start) and half length;
        # for the point-in-polygon test the edges' ends, their polygon, and a bounding circle
        # (centre, radius) per polygon.
        polygons = np.asarray(getattr(case, "polygons", np.zeros((0, 4, 2))), np.float64)
        polygons = polygons[np.asarray(getattr(case, "polygon_mask", np.zeros(len(polygons), bool)))]
        self.polygons = polygons
        ax, ay, bx, by, owner = polygon_edge_table(polygons)
        self.emx, self.emy = 0.5 * (ax + bx), 0.5 * (ay + by)
        self.eex, self.eey = bx - ax, by - ay
        self.erad = 0.5 * np.hypot(self.eex, self.eey)
        self.eax, self.eay, self.ebx, self.eby, self.eowner = ax, ay, bx, by, owner
        if len(polygons):
            lo, hi = polygons.min(axis=1), polygons.max(axis=1)
            mid = 0.5 * (lo + hi)
            self.pcx, self.pcy = mid[:, 0], mid[:, 1]
            self.prad = np.hypot(*(polygons - mid[:, None]).transpose(2, 0, 1)).max(axis=1)
        else:
            self.pcx = self.pcy = self.prad = np.zeros(0)
        m = cfg.margin
        self.hl, self.hw = 0.5 * self.length + m, 0.5 * self.width + m
        self.car_rad = math.hypot(self.hl, self.hw)
        # The point-in-polygon test only looks at polygons that can hold the whole (inflated)
        # footprint: against a smaller one, a footprint whose centre is inside also has an edge
        # of the polygon in its interior, which the edge test finds.
        x, y = polygons[..., 0], polygons[..., 1]
        area = 0.5 * np.abs(np.sum(x * np.roll(y, -1, axis=-1) - np.roll(x, -1, axis=-1) * y, axis=-1))
        self.pactive = area >= 4.0 * self.hl * self.hw
        # For those, a raster of the lot, cell size below half the footprint's width: whether each
        # cell's centre is inside one of them. A footprint centre read from its cell is right
        # unless the boundary passes between the two points, and then the boundary is within a
        # cell diagonal (< the footprint's half width) of the centre: inside the footprint, where
        # the edge test finds it. So the raster's answer, or'ed with the edge test, is exact.
        self.inside_res = min(0.25, 0.5 * self.width)
        self.inside_raster = None
        if self.pactive.any():
            W, H = self.lot
            nx, ny = int(math.ceil(W / self.inside_res)) + 1, int(math.ceil(H / self.inside_res)) + 1
            gx, gy = np.meshgrid((np.arange(nx) + 0.5) * self.inside_res, (np.arange(ny) + 0.5) * self.inside_res,
                                 indexing="ij")
            self.inside_raster = self.centres_inside(gx.ravel(), gy.ravel(), self.pactive).reshape(nx, ny)

    def sweep_covered(self, cfg: HybridAStarConfig) -> bool:
        """Whether ``margin`` covers the footprint's motion between checked poses.

        No point of the footprint moves more than ``step / 2 * (1 + k_max * r)`` (``r``: the
        farthest footprint corner from the rear axle) between a pose and the nearer checked one,
        so with ``margin`` at least that the continuous sweep is collision-free, not just the
        samples."""
        reach = math.hypot(max(self.rear_overhang, self.length - self.rear_overhang), 0.5 * self.width)
        return cfg.margin >= 0.5 * cfg.collision_step * (1.0 + self.kmax * reach)

    def covering_step(self, margin: float) -> float:
        """The largest ``collision_step`` for which ``margin`` covers the sweep (see
        :meth:`sweep_covered`)."""
        reach = math.hypot(max(self.rear_overhang, self.length - self.rear_overhang), 0.5 * self.width)
        return 2.0 * margin / (1.0 + self.kmax * reach)

    def collides(self, x, y, yaw, reach: float | None = None, center=None):
        """Per pose (arrays of one shape): True where the inflated footprint leaves the lot or
        overlaps an obstacle (box or polygon). ``reach``/``center``: only obstacles within
        ``reach`` of ``center`` (the caller's bound on how far the footprint centres are from
        it) are tested."""
        cw, sw = np.cos(yaw), np.sin(yaw)
        cx, cy = x + self.center_offset * cw, y + self.center_offset * sw
        W, H = self.lot
        hit = outside_lot(cx, cy, cw, sw, self.hl, self.hw, W, H)
        e = (Ellipsis, None)
        if len(self.ox):
            near = slice(None) if center is None else (
                np.hypot(self.ox - center[0], self.oy - center[1]) < reach + self.car_rad + self.orad)
            ox, oy, oc, os_, ohl, ohw = (a[near] for a in (self.ox, self.oy, self.oc, self.os, self.ohl, self.ohw))
            if len(ox):
                hit = hit | sat_overlap(ox - cx[e], oy - cy[e], cw[e], sw[e], self.hl, self.hw,
                                        oc, os_, ohl, ohw).any(axis=-1)
        if len(self.emx):
            near = slice(None) if center is None else (
                np.hypot(self.emx - center[0], self.emy - center[1]) < reach + self.car_rad + self.erad)
            emx, emy, eex, eey = (a[near] for a in (self.emx, self.emy, self.eex, self.eey))
            if len(emx):
                hit = hit | segment_box_overlap(emx - cx[e], emy - cy[e], eex, eey, cw[e], sw[e],
                                                self.hl, self.hw).any(axis=-1)
        if self.inside_raster is not None and self.pactive.any():
            # A footprint that no edge enters overlaps a polygon only from inside it: its centre
            # is then inside (polygons that can hold it: the raster).
            nx, ny = self.inside_raster.shape
            # (centres off the lot wrap or clip to some cell: those poses hit the wall anyway)
            ix = np.minimum(np.abs((cx * (1.0 / self.inside_res)).astype(np.intp)), nx - 1)
            iy = np.minimum(np.abs((cy * (1.0 / self.inside_res)).astype(np.intp)), ny - 1)
            hit = hit | self.inside_raster[ix, iy]
        return hit

    def near(self, center, reach: float) -> "Problem":
        """The problem with only the boxes and polygon edges that a footprint whose centre is
        within ``reach`` of ``center`` can touch (for many checks around one place)."""
        return self.subset(np.hypot(self.ox - center[0], self.oy - center[1]) < reach + self.car_rad + self.orad,
                           np.hypot(self.emx - center[0], self.emy - center[1]) < reach + self.car_rad + self.erad)

    def centres_inside(self, cx, cy, polygons) -> np.ndarray:
        """Where points ``(cx, cy)`` lie inside any of the polygons selected by the bool mask
        ``polygons`` (even-odd rule over their edges)."""
        edges = polygons[self.eowner]
        owner = self.eowner[edges]
        if not len(owner):
            return np.zeros(np.shape(cx), bool)
        starts = np.flatnonzero(np.diff(owner, prepend=-1))
        return points_inside(cx, cy, self.eax[edges], self.eay[edges], self.ebx[edges], self.eby[edges],
                             starts).any(axis=-1)

    def path_collides(self, path: ArcPath, step: float, coarse: float = 0.5) -> bool:
        """Whether the inflated footprint hits anything at poses ``step`` apart along ``path``.
        A coarse pass (poses ``coarse`` apart) rejects most colliding paths cheaply first; only
        obstacles near the path's bounding box are tested in the fine pass."""
        x, y, w = path.sample(coarse if coarse > 0 else 0.5)
        if coarse > 0 and self.collides(x, y, w).any():
            return True
        coarse = coarse if coarse > 0 else 0.5
        sub = self
        if len(self.ox) or len(self.emx):
            cx, cy = x + self.center_offset * np.cos(w), y + self.center_offset * np.sin(w)
            box = (cx.min(), cx.max(), cy.min(), cy.max())

            def near(px, py, pad):  # within pad of the bounding box of the coarse centres
                return (px + pad > box[0]) & (px - pad < box[1]) & (py + pad > box[2]) & (py - pad < box[3])

            sub = self.subset(near(self.ox, self.oy, self.car_rad + self.orad + coarse),
                              near(self.emx, self.emy, self.car_rad + self.erad + coarse),
                              near(self.pcx, self.pcy, self.prad + coarse))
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

    def subset(self, near, edges=None, polygons=None) -> "Problem":
        """A shallow copy that only holds the boxes selected by ``near`` and the polygon edges
        selected by ``edges`` (all when None), whose point-in-polygon test only looks at the
        polygons selected by ``polygons`` (all when None)."""
        sub = object.__new__(Problem)
        sub.__dict__.update(self.__dict__)
        for name in ("ox", "oy", "oc", "os", "ohl", "ohw", "orad"):
            setattr(sub, name, getattr(self, name)[near])
        if edges is not None:
            for name in ("emx", "emy", "eex", "eey", "erad"):
                setattr(sub, name, getattr(self, name)[edges])
        if polygons is not None:
            sub.pactive = self.pactive & polygons
        return sub
