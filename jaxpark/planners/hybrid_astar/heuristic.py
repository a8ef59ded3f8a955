"""The search heuristic: max(obstacle-free Reeds-Shepp length, 2-D grid Dijkstra distance).

- The Reeds-Shepp length to the target comes from a per-radius lookup table in the target's
  frame (:func:`rs_table`), built once per process and cached; its build time is reported as
  ``setup_s``. Beyond the table's extent a coarser table (``rs_far_resolution``) that reaches
  across the whole lot (:func:`far_extent`) stands in, so that far from the target the heading
  still counts (a car facing away from a goal 40 m off must turn round); beyond both (or with
  ``rs_far_resolution = 0``) the Euclidean distance.
- The 2-D Dijkstra distance (:func:`dijkstra`) runs from the target through the obstacles (boxes
  and polygons), for the footprint centre, with the obstacles inflated by half the car's width
  (less half a cell diagonal, so that the grid never blocks a centre path that is really free),
  on a grid that covers the case's lot, whatever its size.
"""

from __future__ import annotations

import math
import time

import numpy as np

from jaxpark import reeds_shepp as rs

from .arcs import TWO_PI, wrap
from .config import HybridAStarConfig
from .problem import Problem

__all__ = ["rs_table", "far_extent", "rs_tables", "Heuristic", "point_box_distance", "point_edge_distance", "dijkstra"]

_RS_TABLES: dict[tuple, tuple[np.ndarray, float]] = {}


def rs_table(radius: float, res: float, extent: float, yaw_bins: int):
    """Reeds-Shepp lengths from poses ``(x, y, yaw)`` (goal frame) to the origin, on the grid
    ``x, y in [0, extent]`` (step ``res``) x ``yaw_bins`` headings; the other quadrants follow by
    the reflect (y -> -y, yaw -> -yaw) and time-flip (x -> -x, yaw -> -yaw) symmetries.
    Cached per process (a cached table of a larger extent serves a smaller one); returns
    ``(table, build seconds)`` (0 when cached)."""
    key = (round(radius, 9), res, extent, yaw_bins)
    if key in _RS_TABLES:
        return _RS_TABLES[key][0], 0.0
    n = int(round(extent / res)) + 1
    for (r, res_, ext, bins), (table, _) in _RS_TABLES.items():
        if (r, res_, bins) == (key[0], key[1], key[3]) and ext >= extent:
            return table[:n, :n], 0.0   # a larger table holds this one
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


def far_extent(lot) -> float:
    """m: the extent of the far table for a lot ``(W, H)``: its diagonal, rounded up to 10 m
    (so that lots of similar size share one cached table)."""
    return 10.0 * math.ceil(math.hypot(*lot) / 10.0 - 1e-9)


def rs_tables(prob: Problem, cfg: HybridAStarConfig):
    """``(near table, far table or None, build seconds)`` for ``prob`` (both cached)."""
    table, near_s = rs_table(prob.radius, cfg.rs_table_resolution, cfg.rs_table_extent, cfg.yaw_bins)
    far, far_s = None, 0.0
    extent = far_extent(prob.lot)
    if cfg.rs_far_resolution > 0 and extent > cfg.rs_table_extent:
        far, far_s = rs_table(prob.radius, cfg.rs_far_resolution, extent, cfg.yaw_bins)
    return table, far, near_s + far_s


class Heuristic:
    """max(Reeds-Shepp table, 2-D Dijkstra) to ``target``, vectorised over poses.

    ``dist``: the 2-D distance field to ``target`` if already computed (:func:`dijkstra`)."""

    def __init__(self, prob: Problem, cfg: HybridAStarConfig, target, dist=None):
        self.table, self.far, self.setup_s = rs_tables(prob, cfg)
        self.res = cfg.rs_table_resolution
        self.n = self.table.shape[0]
        self.far_res = cfg.rs_far_resolution
        self.far_n = 0 if self.far is None else self.far.shape[0]
        self.extent = cfg.rs_table_extent
        self.yaw_bins = cfg.yaw_bins
        self.gx, self.gy, self.gyaw = target
        self.gc, self.gs = math.cos(self.gyaw), math.sin(self.gyaw)
        self.off = prob.center_offset
        if dist is None:
            dist = dijkstra(prob, cfg.grid_resolution, [target])[0][0]
        self.dist, self.gres = dist, cfg.grid_resolution

    def reeds_shepp(self, x, y, yaw):
        """Table Reeds-Shepp lengths from poses to the target."""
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
        iw = np.rint((wrap(lw) + math.pi) * (self.yaw_bins / TWO_PI)).astype(np.intp) % self.yaw_bins
        inside = (ix < self.n) & (iy < self.n)
        val = self.table[np.minimum(ix, self.n - 1), np.minimum(iy, self.n - 1), iw]
        if self.far is None or inside.all():
            return np.where(inside, val, np.hypot(lx, ly))
        n = self.far_n
        fx = np.rint(ax / self.far_res).astype(np.intp)
        fy = np.rint(ay / self.far_res).astype(np.intp)
        far = np.where((fx < n) & (fy < n), self.far[np.minimum(fx, n - 1), np.minimum(fy, n - 1), iw],
                       np.hypot(lx, ly))
        return np.where(inside, val, far)

    def rs_between(self, pose, poses):
        """Reeds-Shepp lengths (table) between ``pose`` and each of ``poses [N, 3]``."""
        x0, y0, w0 = pose
        c, s_ = math.cos(w0), math.sin(w0)
        dx, dy = poses[:, 0] - x0, poses[:, 1] - y0
        return self._lookup(c * dx + s_ * dy, c * dy - s_ * dx, poses[:, 2] - w0)

    def grid(self, x, y, yaw):
        """2-D Dijkstra distances of the footprint centres of poses."""
        cx, cy = x + self.off * np.cos(yaw), y + self.off * np.sin(yaw)
        nx, ny = self.dist.shape
        ix = np.minimum((np.maximum(cx, 0.0) * (1.0 / self.gres)).astype(np.intp), nx - 1)
        iy = np.minimum((np.maximum(cy, 0.0) * (1.0 / self.gres)).astype(np.intp), ny - 1)
        return self.dist[ix, iy]

    def __call__(self, x, y, yaw):
        """``(h, h_rs)``: the heuristic and its Reeds-Shepp part, per pose."""
        x, y, yaw = np.asarray(x, float), np.asarray(y, float), np.asarray(yaw, float)
        rsl = self.reeds_shepp(x, y, yaw)
        return np.maximum(rsl, self.grid(x, y, yaw)), rsl


def point_box_distance(px, py, boxes):
    """Distance ``[P, N]`` from points to oriented boxes (0 inside)."""
    c, s = np.cos(boxes[:, 2]), np.sin(boxes[:, 2])
    rx, ry = px[:, None] - boxes[:, 0], py[:, None] - boxes[:, 1]
    u = np.abs(rx * c + ry * s) - 0.5 * boxes[:, 3]
    w = np.abs(ry * c - rx * s) - 0.5 * boxes[:, 4]
    return np.hypot(np.maximum(u, 0.0), np.maximum(w, 0.0))


def point_edge_distance(px, py, ax, ay, bx, by, chunk: int = 1 << 20):
    """Distance ``[P]`` from points to the nearest of the segments ``a -> b`` (``[E]``), in chunks
    of about ``chunk`` point-segment pairs."""
    out = np.full(len(px), np.inf)
    if not len(ax):
        return out
    ex, ey = bx - ax, by - ay
    inv = 1.0 / np.maximum(ex * ex + ey * ey, 1e-300)
    step = max(1, chunk // len(ax))
    for lo in range(0, len(px), step):
        qx, qy = px[lo:lo + step, None] - ax, py[lo:lo + step, None] - ay
        t = np.clip((qx * ex + qy * ey) * inv, 0.0, 1.0)
        out[lo:lo + step] = np.hypot(qx - t * ex, qy - t * ey).min(axis=1)
    return out


def dijkstra(prob: Problem, res: float, targets):
    """Grid distances (m) ``[len(targets), nx, ny]`` from each target's footprint centre, for the
    footprint centre, through the obstacles and walls inflated by ``width / 2 - res / sqrt(2)``
    (a cell is blocked only when no point of it can hold the centre of a collision-free
    footprint). All targets relax together, in one loop. Returns ``(distances, res)``."""
    W, H = prob.lot
    nx, ny = max(1, int(math.ceil(W / res))), max(1, int(math.ceil(H / res)))
    cx = (np.arange(nx) + 0.5) * res
    cy = (np.arange(ny) + 0.5) * res
    CX, CY = np.meshgrid(cx, cy, indexing="ij")
    px, py = CX.ravel(), CY.ravel()
    clearance = 0.5 * prob.width - res / math.sqrt(2.0)
    free = np.minimum(np.minimum(px, W - px), np.minimum(py, H - py)) >= clearance
    if len(prob.boxes):
        free &= point_box_distance(px, py, prob.boxes).min(axis=1) >= clearance
    if len(prob.eax):
        free &= point_edge_distance(px, py, prob.eax, prob.eay, prob.ebx, prob.eby) >= clearance
        free &= ~prob.centres_inside(px, py, np.ones(len(prob.pcx), bool))  # every polygon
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
