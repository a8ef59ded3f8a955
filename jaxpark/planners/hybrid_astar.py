"""Hybrid A* with Reeds-Shepp expansion (Dolgov et al. 2008): the classical parking baseline.

The search runs over a grid of cells ``(x, y, yaw)`` that each hold one *continuous* pose (the
first, cheapest one to reach the cell). A node is expanded with forward and reverse motion
primitives: arcs of constant curvature over ``steer_samples`` steering angles, each about one grid
diagonal long. The cost of a primitive is its length, times ``reverse_cost`` in reverse, plus
penalties for a gear switch, for steering and for changing the steering. The heuristic is the
maximum of

- the obstacle-free Reeds-Shepp length to the target (a per-radius lookup table in the target's
  frame, built once per process and cached; its build time is reported as ``setup_s``), and
- a 2-D grid Dijkstra distance from the target through the obstacles, for the footprint centre,
  with the obstacles inflated by half the car's width (less half a cell diagonal, so that the
  grid never blocks a centre path that is really free).

Every few expansions, and at every expansion once the heuristic says the target is near, the
planner tries *analytic shots*: the shortest Reeds-Shepp paths from the node to the target pose,
checked for collisions; the first free one ends the search. The goal is the exact centred pose:
the footprint centred in the spot, facing the spot's yaw (rear axle = spot centre -
``center_offset`` * heading).

Collision checks use the simulator's exact footprint geometry
(:func:`jaxpark.geometry.boxes_overlap` / :func:`jaxpark.geometry.box_outside_lot`: separating
axes on oriented boxes), re-implemented in NumPy over all samples of all primitives of a node
against all nearby obstacles at once, with the footprint inflated by ``margin`` on every side.
Poses are checked at most ``collision_step`` apart along every primitive and shot. No point of
the footprint moves more than ``step / 2 * (1 + k_max * r)`` (``r``: farthest footprint corner
from the rear axle) between a pose and the nearer checked one, so when ``margin`` is at least
that (defaults: 0.05 m >= 0.045 m; ``info["sweep_covered"]``) the continuous sweep is
collision-free, not just the samples. A primitive that collides part-way is cut back to its last
free sample (at least ``min_step_length``), so the search can creep in tight spots; a tree whose
open list runs dry restarts on a twice finer grid (``refine_levels``).

The search runs two trees by default (``direction="both"``): forward from the start and
backward from the goal (the car leaving the spot, which is easy to search), interleaved one
expansion each, each shooting Reeds-Shepp paths at the other tree's most promising nodes (its
root, the target, included). A direct shot from the start is tried before any tree is built.

Moving obstacles are treated as static boxes at their t = 0 place (this is a static planner);
the trajectory's ``info`` says so.

The geometric path (a chain of constant-curvature pieces) is then timed with a speed profile:
each gear run starts and ends at rest, accelerates and brakes within ``max_accel`` and drives at
most ``max_speed``; wherever the curvature changes sign within a run (left to right lock), the
run is re-timed so that a dt sample falls exactly on that point, because a sample interval that
straddles such a change is not a single arc and would slip sideways. Every sample lies exactly on
the geometric path, so :func:`jaxpark.check_trajectory` accepts the result.

Public API: :func:`plan` ``(case, config=None) -> Trajectory``, :class:`HybridAStarConfig`,
:func:`load_hybrid_astar_config` ``(path=None, overrides=())``, ``DEFAULT_CONFIG_PATH`` (the
shipped ``configs/hybrid_astar.yaml``), and the NumPy box tests :func:`boxes_overlap_np`,
:func:`box_outside_lot_np`.
"""

from __future__ import annotations

import dataclasses
import heapq
import math
import os
import time
from typing import Iterable, Sequence

import numpy as np

from jaxpark import geometry
from jaxpark import reeds_shepp as rs
from jaxpark.trajectory import Trajectory

__all__ = ["HybridAStarConfig", "plan", "load_hybrid_astar_config", "boxes_overlap_np",
           "box_outside_lot_np", "DEFAULT_CONFIG_PATH"]

TWO_PI = 2.0 * math.pi
#: Relative margin below tan(max_steer) / wheelbase of the curvature the planner uses.
CURVATURE_SLACK = 5e-4
#: The shipped config (``configs/hybrid_astar.yaml`` of the repository).
DEFAULT_CONFIG_PATH = os.path.join(os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))),
                                   "configs", "hybrid_astar.yaml")


@dataclasses.dataclass(frozen=True)
class HybridAStarConfig:
    """Hybrid A* parameters (the commented YAML is ``configs/hybrid_astar.yaml``)."""

    # Search grid.
    xy_resolution: float = 0.5          # m, cell size in x and y
    yaw_bins: int = 72                  # heading cells over 360 degrees
    # Motion primitives.
    steer_samples: int = 5              # steering angles per direction, from -max to +max lock
    curvature_scale: float = 1.0        # plan with at most this share of the car's curvature limit
                                        # (< 1 leaves a tracking controller steering headroom)
    step_length: float = 0.0            # m, arc length of a primitive; 0: one cell diagonal
    min_step_length: float = 0.2        # m, a primitive blocked further on is kept up to its
                                        # last free sample when at least this long (0: never cut)
    # Costs (metres of driving equivalent).
    reverse_cost: float = 1.5           # multiplies the length driven in reverse
    gear_switch_cost: float = 2.0       # per change between forward and reverse
    steer_cost: float = 0.1             # per metre at full lock (proportional to |steer|)
    steer_change_cost: float = 0.2      # per full-lock change of steering between primitives
    heuristic_weight: float = 1.5       # f = g + weight * h (1: classical A*)
    # Heuristic.
    grid_resolution: float = 0.5        # m, cell of the 2-D Dijkstra
    rs_table_resolution: float = 0.25   # m, x/y cell of the Reeds-Shepp lookup table
    rs_table_extent: float = 10.0       # m, table covers |x|, |y| <= extent in the goal frame
    # Collisions.
    margin: float = 0.05                # m, footprint inflation on every side
    collision_step: float = 0.05        # m, max arc length between checked poses
    # Analytic Reeds-Shepp shots.
    shot_every: int = 5                 # try a shot at most every N expansions ...
    shot_distance: float = 15.0         # ... when the Reeds-Shepp heuristic is below this (m);
    shot_near: float = 2.0              # m: every max(1, h / shot_near) expansions (closer: more often)
    shot_candidates: int = 6            # how many Reeds-Shepp paths (shortest first) a shot checks
    shot_targets: int = 2               # with two trees: how many nodes of the other tree a shot aims at
    direction: str = "both"             # "forward" (start -> goal), "backward" (goal -> start) or "both"
    refine_levels: int = 2              # a tree whose open list runs dry restarts on a grid twice as
                                        # fine (cells / 2, yaw bins * 2), at most this many times
    # Limits.
    time_limit_s: float = 1.0           # s, budget of one search, on the clock below
    time_limit_clock: str = "cpu"       # "cpu": this process's CPU time (steady on a shared
                                        # machine); "wall": elapsed real time
    max_expansions: int = 20000
    # Speed profile of the output trajectory.
    dt: float = 0.1                     # s, sample period
    max_speed: float = 2.5              # m/s
    max_accel: float = 2.0              # m/s^2


def load_hybrid_astar_config(path: str | os.PathLike | None = None, overrides: Iterable[str] = ()) -> HybridAStarConfig:
    """Loads :class:`HybridAStarConfig` from YAML (``None``: the dataclass defaults) plus
    ``key=value`` overrides, via :func:`jaxpark.config.load_config`."""
    from jaxpark.config import load_config
    return load_config(HybridAStarConfig, path, overrides)


# ---------------------------------------------------------------------------------------------
# NumPy separating-axis tests: the same math as jaxpark.geometry, vectorised with broadcasting.

def boxes_overlap_np(a, b):
    """:func:`jaxpark.geometry.boxes_overlap` on NumPy arrays (eager, nothing to compile)."""
    return geometry.boxes_overlap(np.asarray(a), np.asarray(b))


def _sat(dx, dy, ca, sa, hla, hwa, cb, sb, hlb, hwb):
    """Overlap of box a (cos/sin ca, sa; half extents hla, hwa) and box b at offset (dx, dy).

    The separating-axis test of :func:`jaxpark.geometry.boxes_overlap`, taking the cosines and
    sines precomputed: the search reuses them for every primitive sample and obstacle."""
    cr = np.abs(ca * cb + sa * sb)
    sr = np.abs(sa * cb - ca * sb)
    sep = np.abs(dx * ca + dy * sa) >= hla + hlb * cr + hwb * sr
    sep |= np.abs(dy * ca - dx * sa) >= hwa + hlb * sr + hwb * cr
    sep |= np.abs(dx * cb + dy * sb) >= hlb + hla * cr + hwa * sr
    sep |= np.abs(dy * cb - dx * sb) >= hwb + hla * sr + hwa * cr
    return ~sep


def box_outside_lot_np(box, lot_width, lot_height):
    """:func:`jaxpark.geometry.box_outside_lot` on NumPy arrays."""
    return geometry.box_outside_lot(np.asarray(box), lot_width, lot_height)


# ---------------------------------------------------------------------------------------------
# Arcs.

def _wrap(a):
    """Wraps radians to (-pi, pi]."""
    return math.pi - np.mod(math.pi - a, TWO_PI)


def _arc_end(x, y, yaw, kappa, d):
    """Pose after signed arc length ``d`` at curvature ``kappa`` (floats)."""
    if abs(kappa * d) < 1e-12:
        return x + d * math.cos(yaw), y + d * math.sin(yaw), yaw + kappa * d
    yaw1 = yaw + kappa * d
    return (x + (math.sin(yaw1) - math.sin(yaw)) / kappa, y - (math.cos(yaw1) - math.cos(yaw)) / kappa, yaw1)


def _arc_points(x0, y0, yaw0, kappa, d):
    """Poses after signed arc lengths ``d`` (arrays, broadcast) at curvatures ``kappa``."""
    half = 0.5 * kappa * d
    small = np.abs(half) < 1e-9
    chord = np.where(small, d, 2.0 * np.sin(half) / np.where(small, 1.0, kappa))
    heading = yaw0 + half
    return x0 + chord * np.cos(heading), y0 + chord * np.sin(heading), yaw0 + 2.0 * half


class _Path:
    """A chain of constant-curvature pieces from a start pose: curvatures and signed lengths."""

    def __init__(self, start, kappas: Sequence[float], lengths: Sequence[float]):
        self.start = tuple(float(v) for v in start)
        self.kappas = [float(k) for k in kappas]
        self.lengths = [float(d) for d in lengths]

    def merged(self, tiny: float = 1e-9) -> "_Path":
        """Drops (near) zero pieces and joins neighbours of equal curvature and gear."""
        ks, ds = [], []
        for k, d in zip(self.kappas, self.lengths):
            if abs(d) < tiny:
                continue
            if ks and abs(ks[-1] - k) < 1e-12 and (ds[-1] > 0) == (d > 0):
                ds[-1] += d
            else:
                ks.append(k)
                ds.append(d)
        return _Path(self.start, ks, ds)

    def piece_starts(self):
        poses = [self.start]
        for k, d in zip(self.kappas, self.lengths):
            poses.append(_arc_end(*poses[-1], k, d))
        return poses

    @property
    def length(self) -> float:
        return float(sum(abs(d) for d in self.lengths))

    def gear_shifts(self) -> int:
        signs = [d > 0 for d in self.lengths if abs(d) > 1e-9]
        return sum(a != b for a, b in zip(signs, signs[1:]))

    def sample(self, step: float):
        """Poses ``(x, y, yaw)`` at most ``step`` apart along the path, both ends included."""
        poses = self.piece_starts()
        rows, us = [], [np.zeros(1)]
        for (x0, y0, w0), k, d in zip(poses, self.kappas, self.lengths):
            n = max(1, math.ceil(abs(d) / step - 1e-9))
            rows.append((x0, y0, w0, k, n))
            us.append(d * (np.arange(1, n + 1) / n))
        if not rows:
            return (np.array([v]) for v in self.start)
        table = np.array(rows)
        counts = table[:, 4].astype(np.intp)
        counts[0] += 1
        x0, y0, w0, k, _ = np.repeat(table, counts, axis=0).T
        return _arc_points(x0, y0, w0, k, np.concatenate(us))


def _sample_paths(paths: Sequence[_Path], step: float):
    """``(x, y, yaw, owner)``: the poses of :meth:`_Path.sample` for several paths at once,
    ``owner`` telling which path each pose belongs to."""
    rows, us = [], []
    for q, path in enumerate(paths):
        first = True
        for (x0, y0, w0), k, d in zip(path.piece_starts(), path.kappas, path.lengths):
            n = max(1, math.ceil(abs(d) / step - 1e-9))
            rows.append((x0, y0, w0, k, n + first, q))
            us.append(d * (np.arange(1 - first, n + 1) / n))
            first = False
    if not rows:
        return np.zeros(0), np.zeros(0), np.zeros(0), np.zeros(0, np.intp)
    table = np.array(rows)
    x0, y0, w0, k, _, owner = np.repeat(table, table[:, 4].astype(np.intp), axis=0).T
    x, y, w = _arc_points(x0, y0, w0, k, np.concatenate(us))
    return x, y, w, owner.astype(np.intp)


def _rs_to_path(start, path: rs.ReedsSheppPath, radius: float) -> _Path:
    kappa = {"L": 1.0 / radius, "S": 0.0, "R": -1.0 / radius}
    return _Path(start, [kappa[t] for t in path.types], path.lengths)


# ---------------------------------------------------------------------------------------------
# Heuristics.

_RS_TABLES: dict[tuple, tuple[np.ndarray, float]] = {}


def _rs_table(radius: float, res: float, extent: float, yaw_bins: int):
    """Reeds-Shepp lengths from poses ``(x, y, yaw)`` (goal frame) to the origin, on the grid
    ``x, y in [0, extent]`` (step ``res``) x ``yaw_bins`` headings; the other quadrants follow by
    the reflect (y -> -y, yaw -> -yaw) and time-flip (x -> -x, yaw -> -yaw) symmetries.
    Cached per process; returns ``(table, build seconds)`` (0 when cached)."""
    key = (round(radius, 9), res, extent, yaw_bins)
    if key in _RS_TABLES:
        return _RS_TABLES[key][0], 0.0
    start = time.perf_counter()
    n = int(round(extent / res)) + 1
    g = np.arange(n) * res
    yaws = -math.pi + TWO_PI * np.arange(yaw_bins) / yaw_bins
    X, Y, W = np.meshgrid(g, g, yaws, indexing="ij")
    poses = np.stack([X.ravel(), Y.ravel(), W.ravel()], -1)
    # Length from the origin to the pose equals the length from the pose to the origin.
    table = rs.shortest_length(np.zeros(3), poses, radius).reshape(n, n, yaw_bins).astype(np.float32)
    elapsed = time.perf_counter() - start
    _RS_TABLES[key] = (table, elapsed)
    return table, elapsed


class _Heuristic:
    """max(Reeds-Shepp table, 2-D Dijkstra) to the goal, vectorised over poses."""

    def __init__(self, prob: "_Problem", cfg: HybridAStarConfig, target, dist=None):
        self.table, self.setup_s = _rs_table(prob.radius, cfg.rs_table_resolution, cfg.rs_table_extent, cfg.yaw_bins)
        self.res = cfg.rs_table_resolution
        self.n = self.table.shape[0]
        self.extent = cfg.rs_table_extent
        self.yaw_bins = cfg.yaw_bins
        self.gx, self.gy, self.gyaw = target
        self.gc, self.gs = math.cos(self.gyaw), math.sin(self.gyaw)
        self.off = prob.center_offset
        if dist is None:
            dist = _dijkstra(prob, cfg.grid_resolution, [target])[0][0]
        self.dist, self.gres = dist, cfg.grid_resolution

    def reeds_shepp(self, x, y, yaw):
        dx, dy = x - self.gx, y - self.gy
        lx = self.gc * dx + self.gs * dy
        ly = self.gc * dy - self.gs * dx
        return self._lookup(lx, ly, yaw - self.gyaw)

    def _lookup(self, lx, ly, lw):
        """Table lengths for poses ``(lx, ly, lw)`` in a target's frame (Euclid outside it)."""
        flip = (lx < 0) != (ly < 0)        # each mirror negates the relative heading
        lw = np.where(flip, -lw, lw)
        ax, ay = np.abs(lx), np.abs(ly)
        ix = np.rint(ax / self.res).astype(np.intp)
        iy = np.rint(ay / self.res).astype(np.intp)
        iw = np.rint((_wrap(lw) + math.pi) * (self.yaw_bins / TWO_PI)).astype(np.intp) % self.yaw_bins
        inside = (ix < self.n) & (iy < self.n)
        val = self.table[np.minimum(ix, self.n - 1), np.minimum(iy, self.n - 1), iw]
        return np.where(inside, val, np.hypot(lx, ly))

    def rs_between(self, pose, poses):
        """Reeds-Shepp lengths (table) between ``pose`` and each of ``poses [N, 3]``."""
        x0, y0, w0 = pose
        c, s_ = math.cos(w0), math.sin(w0)
        dx, dy = poses[:, 0] - x0, poses[:, 1] - y0
        return self._lookup(c * dx + s_ * dy, c * dy - s_ * dx, poses[:, 2] - w0)

    def grid(self, x, y, yaw):
        cx, cy = x + self.off * np.cos(yaw), y + self.off * np.sin(yaw)
        nx, ny = self.dist.shape
        ix = np.minimum((np.maximum(cx, 0.0) * (1.0 / self.gres)).astype(np.intp), nx - 1)
        iy = np.minimum((np.maximum(cy, 0.0) * (1.0 / self.gres)).astype(np.intp), ny - 1)
        return self.dist[ix, iy]

    def __call__(self, x, y, yaw):
        x, y, yaw = np.asarray(x, float), np.asarray(y, float), np.asarray(yaw, float)
        rsl = self.reeds_shepp(x, y, yaw)
        return np.maximum(rsl, self.grid(x, y, yaw)), rsl


def _point_box_distance(px, py, boxes):
    """Distance ``[P, N]`` from points to oriented boxes (0 inside)."""
    c, s = np.cos(boxes[:, 2]), np.sin(boxes[:, 2])
    rx, ry = px[:, None] - boxes[:, 0], py[:, None] - boxes[:, 1]
    u = np.abs(rx * c + ry * s) - 0.5 * boxes[:, 3]
    w = np.abs(ry * c - rx * s) - 0.5 * boxes[:, 4]
    return np.hypot(np.maximum(u, 0.0), np.maximum(w, 0.0))


def _dijkstra(prob: "_Problem", res: float, targets):
    """Grid distances (m) ``[len(targets), nx, ny]`` from each target's footprint centre, for the
    footprint centre, through the obstacles and walls inflated by ``width / 2 - res / sqrt(2)``
    (a cell is blocked only when no point of it can hold the centre of a collision-free
    footprint). All targets relax together, in one loop."""
    W, H = prob.lot
    nx, ny = max(1, int(math.ceil(W / res))), max(1, int(math.ceil(H / res)))
    cx = (np.arange(nx) + 0.5) * res
    cy = (np.arange(ny) + 0.5) * res
    CX, CY = np.meshgrid(cx, cy, indexing="ij")
    px, py = CX.ravel(), CY.ravel()
    clearance = 0.5 * prob.width - res / math.sqrt(2.0)
    free = np.minimum(np.minimum(px, W - px), np.minimum(py, H - py)) >= clearance
    if len(prob.boxes):
        free &= _point_box_distance(px, py, prob.boxes).min(axis=1) >= clearance
    free = np.broadcast_to(free.reshape(nx, ny), (len(targets), nx, ny)).copy()
    # Jacobi relaxation over 8 neighbours on a padded array until nothing changes.
    dist = np.full((len(targets), nx + 2, ny + 2), np.inf)
    for q, target in enumerate(targets):
        gx = target[0] + prob.center_offset * math.cos(target[2])
        gy = target[1] + prob.center_offset * math.sin(target[2])
        gi = min(max(int(gx / res), 0), nx - 1)
        gj = min(max(int(gy / res), 0), ny - 1)
        free[q, gi, gj] = True
        dist[q, gi + 1, gj + 1] = 0.0
    inner = dist[:, 1:-1, 1:-1]
    penalty = np.where(free, 0.0, np.inf)
    diag = res * math.sqrt(2.0)

    def view(di, dj):  # neighbour (i + di, j + dj) of every inner cell
        return dist[:, 1 + di:1 + di + nx, 1 + dj:1 + dj + ny]

    left, right, down, up = view(-1, 0), view(1, 0), view(0, -1), view(0, 1)
    corners = view(-1, -1), view(-1, 1), view(1, -1), view(1, 1)
    straight, diagonal = np.empty(inner.shape), np.empty(inner.shape)
    better = np.empty(inner.shape, bool)
    for _ in range(nx * ny):
        np.minimum(left, right, out=straight)
        np.minimum(straight, down, out=straight)
        np.minimum(straight, up, out=straight)
        np.minimum(corners[0], corners[1], out=diagonal)
        np.minimum(diagonal, corners[2], out=diagonal)
        np.minimum(diagonal, corners[3], out=diagonal)
        straight += res
        diagonal += diag
        np.minimum(straight, diagonal, out=straight)
        straight += penalty
        np.less(straight, inner, out=better)
        if not better.any():
            break
        np.minimum(inner, straight, out=inner)
    return inner.copy(), res


# ---------------------------------------------------------------------------------------------
# The problem: one case's car, goal and obstacles as NumPy.

class _Problem:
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
        """Whether ``margin`` covers the footprint's motion between checked poses."""
        reach = math.hypot(max(self.rear_overhang, self.length - self.rear_overhang), 0.5 * self.width)
        return cfg.margin >= 0.5 * cfg.collision_step * (1.0 + self.kmax * reach)

    def collides(self, x, y, yaw, reach: float | None = None, center=None):
        """Per pose (arrays of one shape): True where the inflated footprint leaves the lot or
        overlaps an obstacle. ``reach``/``center``: only obstacles within ``reach`` of ``center``
        (the caller's bound on how far the footprint centres are from it) are tested."""
        cw, sw = np.cos(yaw), np.sin(yaw)
        cx, cy = x + self.center_offset * cw, y + self.center_offset * sw
        acw, asw = np.abs(cw), np.abs(sw)
        hx = self.hl * acw + self.hw * asw
        hy = self.hl * asw + self.hw * acw
        W, H = self.lot
        hit = (cx - hx < 0.0) | (cx + hx > W) | (cy - hy < 0.0) | (cy + hy > H)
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
        over = _sat(ox - cx[e], oy - cy[e], cw[e], sw[e], self.hl, self.hw, oc, os_, ohl, ohw)
        return hit | over.any(axis=-1)

    def path_collides(self, path: _Path, step: float, coarse: float = 0.5) -> bool:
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

    def first_free(self, paths: Sequence[_Path], step: float, coarse: float = 0.5) -> int | None:
        """Index of the first of ``paths`` that is collision-free (see :meth:`path_collides`);
        the coarse pass runs over all of them at once."""
        if not paths:
            return None
        x, y, w, owner = _sample_paths(paths, coarse)
        hit = np.zeros(len(paths), bool)
        np.logical_or.at(hit, owner, self.collides(x, y, w))
        for q in np.flatnonzero(~hit).tolist():
            if not self.path_collides(paths[q], step, coarse=0.0):
                return q
        return None

    def subset(self, near) -> "_Problem":
        """A shallow copy that only holds the obstacles selected by ``near``."""
        sub = object.__new__(_Problem)
        sub.__dict__.update(self.__dict__)
        for name in ("ox", "oy", "oc", "os", "ohl", "ohw", "orad"):
            setattr(sub, name, getattr(self, name)[near])
        return sub


# ---------------------------------------------------------------------------------------------
# The search.

class _Primitives:
    """Local-frame samples of every (direction, steer) arc: ``[P, n]`` offsets and end poses."""

    def __init__(self, prob: _Problem, cfg: HybridAStarConfig):
        length = cfg.step_length if cfg.step_length > 0 else cfg.xy_resolution * math.sqrt(2.0)
        k = np.linspace(-prob.kmax, prob.kmax, max(1, cfg.steer_samples)) if cfg.steer_samples > 1 else np.zeros(1)
        kappas = np.concatenate([k, k])
        dirs = np.concatenate([np.ones_like(k), -np.ones_like(k)])
        n = max(1, math.ceil(length / cfg.collision_step - 1e-9))
        u = length * np.arange(1, n + 1) / n
        self.u, self.step = u, length / n
        d = dirs[:, None] * u[None, :]
        self.lx, self.ly, self.lw = _arc_points(0.0, 0.0, 0.0, kappas[:, None], d)
        self.kappas, self.dirs, self.length = kappas, dirs, length
        self.signed = dirs * length
        self.steer_frac = np.abs(kappas) / prob.kmax
        rev = np.where(dirs < 0, cfg.reverse_cost, 1.0)
        self.base_cost = length * (rev + cfg.steer_cost * self.steer_frac)
        self.reach = length  # footprint centres move at most this far from the node's centre (+ turning)
        self.reach += prob.center_offset * length * prob.kmax


@dataclasses.dataclass
class _SearchResult:
    path: _Path
    success: bool
    reason: str
    expansions: int
    shots: int
    nodes: int
    solved_by: str


def _reversed(path: _Path, end) -> _Path:
    """The same curve driven the other way: from ``end`` (the last pose of ``path``) back to its
    start, pieces in reverse order with negated lengths (an arc driven backwards keeps its
    curvature)."""
    return _Path(end, path.kappas[::-1], [-d for d in path.lengths[::-1]])


class _Search:
    """One Hybrid A* tree from ``root`` towards ``target``, advanced one expansion at a time.

    ``backward``: the tree grows from the goal and its paths are driven in reverse order, so a
    primitive driven forwards here is driven in reverse by the car (the costs are swapped).
    When ``other`` (the tree growing the other way) is set, shots aim at its nodes too: a shot
    from node ``a`` to node ``b`` of the other tree joins the two trees into a whole path; the
    other tree's root is the target itself, so a plain shot to the target is one such join.
    """

    def __init__(self, prob: _Problem, cfg: HybridAStarConfig, prims: _Primitives, root, target, backward: bool,
                 level: int = 0, heur: _Heuristic | None = None, dist=None):
        self.prob, self.cfg, self.prims = prob, cfg, prims
        self.root, self.target, self.backward = tuple(root), tuple(target), backward
        self.other: _Search | None = None
        self.heur = heur if heur is not None else _Heuristic(prob, cfg, target, dist)
        W, H = prob.lot
        # Refinement level: each halves the cell size and doubles the heading bins.
        self.level = level
        self.res, self.nyaw = cfg.xy_resolution / 2 ** level, cfg.yaw_bins * 2 ** level
        self.nx, self.ny = int(math.ceil(W / self.res)) + 1, int(math.ceil(H / self.res)) + 1
        n_cells = self.nx * self.ny * self.nyaw
        self.closed = np.zeros(n_cells, bool)
        self.best_g = np.full(n_cells, np.inf)
        dirs = -prims.dirs if backward else prims.dirs
        rev = np.where(dirs < 0, cfg.reverse_cost, 1.0)
        self.cost_per_m = rev + cfg.steer_cost * prims.steer_frac
        self.min_samples = max(1, math.ceil(cfg.min_step_length / prims.step - 1e-9))
        self.kmax = prob.kmax
        # Node storage: NumPy arrays grown by doubling; n nodes in use.
        cap = 1024
        self.pose = np.empty((cap, 3))           # x, y, yaw
        self.g = np.empty(cap)
        self.h = np.empty(cap)                   # heuristic
        self.hrs = np.empty(cap)                 # its Reeds-Shepp part
        self.d = np.empty(cap)                   # signed length of the primitive into the node
        self.parent = np.empty(cap, np.intp)
        self.prim = np.empty(cap, np.intp)
        self.cell = np.empty(cap, np.intp)
        self.n = 0
        x, y, w = (np.array([v], float) for v in self.root)
        h, hr = self.heur(x, y, w)
        self._add(self.root, 0.0, float(h[0]), float(hr[0]), 0.0, -1, -1, int(self.cell_of(x, y, w)[0]))
        self.heap = [(cfg.heuristic_weight * self.h[0], 0, 0)]
        self.counter = 1
        self.expansions = self.shots = 0
        self.since_shot = 10 ** 9
        self.best_node = 0
        self.reason = ""
        self.done = False
        self.path: _Path | None = None
        if not math.isfinite(self.h[0]):
            self.done = True
            self.reason = "goal unreachable: the 2-D grid finds no free way for the footprint centre to the spot"

    def refined(self) -> "_Search":
        """A fresh tree from the same root on a grid twice as fine (the heuristic is reused)."""
        tree = _Search(self.prob, self.cfg, self.prims, self.root, self.target, self.backward,
                       self.level + 1, self.heur)
        tree.other = self.other
        if self.other is not None:
            self.other.other = tree
        tree.expansions, tree.shots = self.expansions, self.shots  # totals carry over
        return tree

    def _add(self, pose, g, h, hr, d, parent, prim, cell) -> int:
        k = self.n
        if k == len(self.g):
            for name in ("pose", "g", "h", "hrs", "d", "parent", "prim", "cell"):
                old = getattr(self, name)
                new = np.empty((2 * len(old),) + old.shape[1:], old.dtype)
                new[:k] = old[:k]
                setattr(self, name, new)
        self.pose[k] = pose
        self.g[k], self.h[k], self.hrs[k], self.d[k] = g, h, hr, d
        self.parent[k], self.prim[k], self.cell[k] = parent, prim, cell
        self.n = k + 1
        return k

    def cell_of(self, x, y, w):
        # Poses inside the lot only (colliding ones never get here); w wrapped to (-pi, pi].
        ix = (x * (1.0 / self.res)).astype(np.intp)
        iy = (y * (1.0 / self.res)).astype(np.intp)
        iw = ((w + math.pi) * (self.nyaw / TWO_PI)).astype(np.intp) % self.nyaw
        return (ix * self.ny + iy) * self.nyaw + iw

    def chain(self, i) -> _Path:
        """The tree's path from its root to node ``i``."""
        ks, ds = [], []
        while i > 0:
            ks.append(self.prims.kappas[self.prim[i]]), ds.append(self.d[i])
            i = self.parent[i]
        return _Path(self.root, ks[::-1], ds[::-1])

    def _targets(self):
        """Poses, costs-to-target and ids of the nodes a shot may aim at."""
        if self.other is None:
            return np.array([self.target]), np.zeros(1), None
        o = self.other
        return o.pose[:o.n], o.g[:o.n], o

    def try_shot(self, i):
        """Shots from node ``i`` to the most promising target nodes; the joined path or None."""
        prob, cfg = self.prob, self.cfg
        start = tuple(self.pose[i])
        poses, cost, other = self._targets()
        if len(poses) > 1:
            length = self.heur.rs_between(start, poses)
            score = length + cost
            order = np.argsort(score)[:cfg.shot_targets]
            order = order[length[order] <= cfg.shot_distance]
        else:
            order = np.zeros(1, np.intp)
        shots, meets = [], []
        for k in order.tolist():
            goal = tuple(poses[k])
            try:
                cands = rs.all_paths(start, goal, prob.radius)
            except ValueError:
                continue
            for p in cands[:cfg.shot_candidates]:
                shots.append(_rs_to_path(start, p, prob.radius))
                meets.append((k, goal))
        q = prob.first_free(shots, cfg.collision_step)
        if q is None:
            return None
        return self.join(i, shots[q], *meets[q], other)

    def join(self, i, shot: _Path, k: int, meet, other) -> _Path:
        """The whole path from the case's start to the goal: this tree to node ``i``, ``shot``
        to ``meet`` (node ``k`` of ``other``, or the target), then the other tree to its root."""
        mine = self.chain(i)
        theirs = other.chain(k) if other is not None else _Path(meet, [], [])
        node = tuple(self.pose[i])
        if self.backward:
            # theirs: start -> meet; shot: node -> meet; mine: goal -> node.
            pieces = [theirs, _reversed(shot, meet), _reversed(mine, node)]
        else:
            # mine: start -> node; shot: node -> meet; theirs: goal -> meet.
            pieces = [mine, shot, _reversed(theirs, meet)]
        return _Path(self.prob.start, [k_ for p in pieces for k_ in p.kappas], [d for p in pieces for d in p.lengths])

    def step(self) -> bool:
        """One expansion; returns True when the search has ended (solved or exhausted)."""
        if self.done:
            return True
        prob, cfg, prims = self.prob, self.cfg, self.prims
        closed, heap = self.closed, self.heap
        while heap:
            _, _, i = heapq.heappop(heap)
            if not closed[self.cell[i]]:
                break
        else:
            self.done, self.reason = True, "open list exhausted: no collision-free path found"
            return True
        closed[self.cell[i]] = True
        self.expansions += 1
        if self.h[i] < self.h[self.best_node]:
            self.best_node = i
        # Shots, more often the closer the node is to the target.
        self.since_shot += 1
        hr = self.hrs[i]
        if self.other is not None and self.other.n > 1:
            hr = min(hr, cfg.shot_near * cfg.shot_every)  # the other tree may be near
        if hr <= cfg.shot_distance and self.since_shot >= min(cfg.shot_every, max(1.0, hr / cfg.shot_near)):
            self.since_shot = 0
            self.shots += 1
            path = self.try_shot(i)
            if path is not None:
                self.path, self.done = path, True
                return True
        # Expand with every primitive at once.
        x, y, w = self.pose[i]
        cw, sw = math.cos(w), math.sin(w)
        px = x + cw * prims.lx - sw * prims.ly
        py = y + sw * prims.lx + cw * prims.ly
        pw = w + prims.lw
        center = (x + prob.center_offset * cw, y + prob.center_offset * sw)
        hit = prob.collides(px, py, pw, prims.reach, center)
        n = hit.shape[1]
        # Each primitive runs up to its first colliding sample; one cut shorter than the whole
        # arc is kept when it is at least min_step_length long (creeping in tight spots).
        last = np.where(hit.any(axis=1), hit.argmax(axis=1), n) - 1
        ok = np.flatnonzero(last >= self.min_samples - 1)
        if not len(ok):
            return False
        last = last[ok]
        ex, ey, ew = px[ok, last], py[ok, last], _wrap(pw[ok, last])
        hv, hrs = self.heur(ex, ey, ew)
        cells = self.cell_of(ex, ey, ew)
        p_par = self.prim[i]
        length = prims.u[last]
        cost = self.cost_per_m[ok] * length + self.g[i]
        if p_par >= 0:
            cost = cost + cfg.steer_change_cost / self.kmax * np.abs(prims.kappas[ok] - prims.kappas[p_par])
            cost = cost + cfg.gear_switch_cost * (prims.dirs[ok] != prims.dirs[p_par])
        best_g, wgt = self.best_g, cfg.heuristic_weight
        signed = prims.dirs[ok] * length
        own = self.cell[i]
        for q, (j, cj, hj, gj) in enumerate(zip(ok.tolist(), cells.tolist(), hv.tolist(), cost.tolist())):
            if cj == own or closed[cj] or not hj < math.inf or gj >= best_g[cj] - 1e-9:
                continue
            best_g[cj] = gj
            k = self._add((ex[q], ey[q], ew[q]), gj, hj, hrs[q], signed[q], i, j, cj)
            heapq.heappush(heap, (gj + wgt * hj, self.counter, k))
            self.counter += 1
        return False


# ---------------------------------------------------------------------------------------------
# Speed profile.

def _piece_time(u0, u1, vc, length, a):
    t1, t3 = abs(vc - u0) / a, abs(vc - u1) / a
    d1, d3 = 0.5 * (u0 + vc) * t1, 0.5 * (vc + u1) * t3
    return t1 + t3 + max(length - d1 - d3, 0.0) / max(vc, 1e-12)


def _piece_positions(u0, u1, vc, length, a, times):
    """Arc positions at ``times`` of the profile u0 -> vc -> u1 (max accel a) over ``length``."""
    s1 = 1.0 if vc >= u0 else -1.0
    s3 = 1.0 if u1 >= vc else -1.0
    t1, t3 = abs(vc - u0) / a, abs(vc - u1) / a
    d1, d3 = 0.5 * (u0 + vc) * t1, 0.5 * (vc + u1) * t3
    t2 = max(length - d1 - d3, 0.0) / max(vc, 1e-12)
    t = np.asarray(times, float)
    p1 = u0 * np.minimum(t, t1) + 0.5 * s1 * a * np.minimum(t, t1) ** 2
    tc = np.clip(t - t1, 0.0, t2)
    tr = np.clip(t - t1 - t2, 0.0, t3)
    s = p1 + vc * tc + vc * tr + 0.5 * s3 * a * tr ** 2
    return np.minimum(s, length)


def _run_profile(pieces: Sequence[float], dt: float, vmax: float, a: float) -> np.ndarray:
    """Arc positions (m from the run's start) at dt steps 1..M of a run made of ``pieces`` whose
    boundaries must each be hit exactly by a sample; the run starts and ends at rest."""
    m = len(pieces)
    caps = np.full(m + 1, vmax)
    caps[0] = caps[-1] = 0.0
    for j in range(1, m):
        caps[j] = min(vmax, 0.9 * min(pieces[j - 1], pieces[j]) / dt)
    for _ in range(60):
        u = caps.copy()
        for j in range(1, m + 1):
            u[j] = min(u[j], math.sqrt(u[j - 1] ** 2 + 2 * a * pieces[j - 1]))
        for j in range(m - 1, -1, -1):
            u[j] = min(u[j], math.sqrt(u[j + 1] ** 2 + 2 * a * pieces[j]))
        plans, bad = [], []
        for j, ell in enumerate(pieces):
            u0, u1 = u[j], u[j + 1]
            vpeak = min(vmax, math.sqrt(a * ell + 0.5 * (u0 * u0 + u1 * u1)))
            vpeak = max(vpeak, u0, u1)
            tmin = _piece_time(u0, u1, vpeak, ell, a)
            n = max(1, math.ceil(tmin / dt - 1e-9))
            dur = n * dt
            vc = vpeak
            if dur - tmin > 1e-12:
                vlo = math.sqrt(max(0.0, 0.5 * (u0 * u0 + u1 * u1) - a * ell))
                lo = max(vlo, 1e-9) * (1 + 1e-9) + 1e-12
                if _piece_time(u0, u1, lo, ell, a) < dur:
                    bad.append(j)
                    continue
                hi = vpeak
                for _ in range(40):
                    mid = 0.5 * (lo + hi)
                    if _piece_time(u0, u1, mid, ell, a) > dur:
                        lo = mid
                    else:
                        hi = mid
                vc = 0.5 * (lo + hi)
            plans.append((u0, u1, vc, ell, n))
        if not bad:
            break
        for j in bad:
            for b in (j, j + 1):
                if 0 < b < m:
                    caps[b] = 0.6 * u[b]
    else:  # pragma: no cover - caps shrink to 0 (stop at each boundary), which always works
        raise RuntimeError("speed profile did not converge")
    out, offset = [], 0.0
    for u0, u1, vc, ell, n in plans:
        pos = _piece_positions(u0, u1, vc, ell, a, dt * np.arange(1, n + 1))
        pos[-1] = ell
        out.append(offset + pos)
        offset += ell
    return np.concatenate(out)


def _timed_trajectory(path: _Path, wheelbase: float, cfg: HybridAStarConfig):
    """Samples ``path`` every dt under the speed profile; returns the six column arrays."""
    path = path.merged()
    sx, sy, sw = path.start
    xs, ys, ws, vs, steers = [sx], [sy], [sw], [0.0], [0.0]
    starts = path.piece_starts()
    # Gear runs: maximal stretches of pieces of one driving direction.
    i, n = 0, len(path.lengths)
    while i < n:
        j = i
        sign = 1.0 if path.lengths[i] > 0 else -1.0
        while j + 1 < n and (path.lengths[j + 1] > 0) == (sign > 0):
            j += 1
        ks = path.kappas[i:j + 1]
        ls = [abs(d) for d in path.lengths[i:j + 1]]
        cum = np.concatenate([[0.0], np.cumsum(ls)])
        # Snap points: where the curvature changes sign, possibly across straight pieces (at the
        # end of the last arc of the old sign), so no dt interval holds arcs of both signs.
        snaps, last_sign, last_end = [0.0], 0.0, 0.0
        for q, kq in enumerate(ks):
            if kq != 0.0:
                if kq * last_sign < 0 and last_end > snaps[-1]:
                    snaps.append(last_end)
                last_sign, last_end = math.copysign(1.0, kq), cum[q + 1]
        snaps.append(cum[-1])
        pieces = np.diff(snaps)
        pos = _run_profile(list(pieces), cfg.dt, cfg.max_speed, cfg.max_accel)
        prev = np.concatenate([[0.0], pos[:-1]])
        # Pose at each position: the piece holding it, then the exact arc.
        q = np.clip(np.searchsorted(cum, pos, side="left") - 1, 0, len(ks) - 1)
        base = np.array(starts[i:j + 1])
        kq = np.asarray(ks)[q]
        px, py, pw = _arc_points(base[q, 0], base[q, 1], base[q, 2], kq, sign * (pos - cum[q]))
        # Curvature of each interval at its middle, for the steering column.
        mq = np.clip(np.searchsorted(cum, 0.5 * (pos + prev), side="left") - 1, 0, len(ks) - 1)
        steer = np.arctan(wheelbase * np.asarray(ks)[mq])
        xs.extend(px), ys.extend(py), ws.extend(pw)
        vs.extend(sign * (pos - prev) / cfg.dt), steers.extend(steer)
        # Come to rest: one stationary sample.
        xs.append(px[-1]), ys.append(py[-1]), ws.append(pw[-1]), vs.append(0.0), steers.append(steer[-1])
        i = j + 1
    t = cfg.dt * np.arange(len(xs))
    return t, np.array(xs), np.array(ys), _wrap(np.array(ws)), np.array(vs), np.array(steers)


# ---------------------------------------------------------------------------------------------
# Public entry point.

def _direct_shot(prob: _Problem, cfg: HybridAStarConfig) -> _Path | None:
    """A collision-free Reeds-Shepp path straight from the start to the goal, if one is."""
    try:
        cands = rs.all_paths(prob.start, prob.goal, prob.radius)
    except ValueError:
        return None
    shots = [_rs_to_path(prob.start, p, prob.radius) for p in cands[:cfg.shot_candidates] if p.length <= cfg.shot_distance]
    q = prob.first_free(shots, cfg.collision_step) if shots else None
    return None if q is None else shots[q]


def _run_searches(prob: _Problem, cfg: HybridAStarConfig, prims: _Primitives, clock, clock_start) -> _SearchResult:
    """A direct shot, then the forward and/or backward trees, interleaved one expansion each.
    A tree is only built (2-D Dijkstra and all) when it is first needed."""
    shot = _direct_shot(prob, cfg)
    if shot is not None:
        return _SearchResult(shot, True, "", 0, 1, 1, "direct shot")
    kinds = {"forward": [False], "backward": [True], "both": [False, True]}[cfg.direction]
    searches: list[_Search] = []
    # The 2-D distance fields of all trees, relaxed together.
    # (The forward tree aims at the goal, the backward tree at the start.)
    fields = _dijkstra(prob, cfg.grid_resolution, [prob.start if b else prob.goal for b in kinds])[0]

    def build(backward: bool) -> _Search:
        root, target = (prob.goal, prob.start) if backward else (prob.start, prob.goal)
        tree = _Search(prob, cfg, prims, root, target, backward=backward, dist=fields[kinds.index(backward)])
        if not backward:
            tree.since_shot = 0  # the direct shot just failed from this very pose
        if searches:
            tree.other, searches[0].other = searches[0], tree
        searches.append(tree)
        return tree

    reason = ""
    solved = None
    while solved is None:
        if len(searches) < len(kinds):
            build(kinds[len(searches)])
        if all(s.done for s in searches):
            reason = "; ".join(f"{'backward' if s.backward else 'forward'}: {s.reason}" for s in searches)
            break
        if sum(s.expansions for s in searches) >= cfg.max_expansions:
            reason = f"expansion limit ({cfg.max_expansions}) reached"
            break
        if clock() - clock_start > cfg.time_limit_s:
            reason = f"time limit ({cfg.time_limit_s} s of {cfg.time_limit_clock} time) reached"
            break
        for q, s in enumerate(searches):
            if s.step():
                if s.path is not None:
                    solved = s
                    break
                if s.level < cfg.refine_levels and "exhausted" in s.reason:
                    searches[q] = s.refined()  # cells too coarse for a tight spot: refine
    if solved is not None:
        path = solved.path
    else:
        fwd = [s for s in searches if not s.backward]
        path = fwd[0].chain(fwd[0].best_node) if fwd else _Path(prob.start, [], [])
    return _SearchResult(path, solved is not None, reason, sum(s.expansions for s in searches),
                         1 + sum(s.shots for s in searches), 1 + sum(s.n for s in searches),
                         "" if solved is None else ("backward tree" if solved.backward else "forward tree"))


def plan(case, config: HybridAStarConfig | None = None) -> Trajectory:
    """Plans a parking manoeuvre for ``case`` with Hybrid A* and returns a timed
    :class:`~jaxpark.trajectory.Trajectory` (``method="hybrid_astar"``).

    ``time_s`` is the planning wall time (setup of the 2-D heuristic, search, shot and timing;
    the once-per-process Reeds-Shepp table is reported separately as ``info["setup_s"]``).
    ``success`` says the search reached the goal pose with a collision-free path; it never raises
    for an unsolved case: the best partial path (the expanded node closest to the goal by the
    heuristic) is returned with ``success=False`` and ``info["failure"]`` set.
    """
    cfg = config if config is not None else HybridAStarConfig()
    if isinstance(cfg, dict):
        from jaxpark.config import from_dict
        cfg = from_dict(HybridAStarConfig, cfg)
    if cfg.direction not in ("forward", "backward", "both"):
        raise ValueError(f"direction must be 'forward', 'backward' or 'both', got {cfg.direction!r}")
    if cfg.time_limit_clock not in ("cpu", "wall"):
        raise ValueError(f"time_limit_clock must be 'cpu' or 'wall', got {cfg.time_limit_clock!r}")
    prob = _Problem(case, cfg)
    table_before = time.perf_counter()
    _rs_table(prob.radius, cfg.rs_table_resolution, cfg.rs_table_extent, cfg.yaw_bins)
    setup_s = time.perf_counter() - table_before
    t_start = time.perf_counter()
    cpu_start = time.process_time()
    prims = _Primitives(prob, cfg)
    clock = time.process_time if cfg.time_limit_clock == "cpu" else time.perf_counter
    clock_start = cpu_start if cfg.time_limit_clock == "cpu" else t_start
    result = _run_searches(prob, cfg, prims, clock, clock_start)
    t, x, y, yaw, v, steer = _timed_trajectory(result.path, prob.wheelbase, cfg)
    time_s = time.perf_counter() - t_start
    cpu_s = time.process_time() - cpu_start
    path = result.path.merged()
    max_k = max((abs(k) for k in path.kappas), default=0.0)
    info = {
        "expansions": result.expansions, "nodes": result.nodes, "shots": result.shots,
        "solved_by": result.solved_by, "cpu_s": cpu_s,
        "path_length_m": path.length, "gear_shifts": path.gear_shifts(),
        "max_curvature": max_k, "curvature_limit": prob.curvature_limit, "setup_s": setup_s,
        "goal": list(prob.goal), "margin": cfg.margin, "sweep_covered": prob.sweep_covered(cfg),
        "moving_obstacles": (f"{prob.n_moving} moving obstacle(s) seen as static boxes at their t = 0 place "
                             "(static planner)") if prob.n_moving else "none",
    }
    if not result.success:
        info["failure"] = result.reason
    return Trajectory(t=t, x=x, y=y, yaw=yaw, v=v, steer=steer, success=result.success, collision=False,
                      time_s=time_s, method="hybrid_astar", info=info)
