"""Sensors: a ray-cast LiDAR with Gaussian range noise and an ego-centred occupancy grid.

Both see the lot walls, the static boxes and polygons and the moving boxes. They are pure
functions of arrays; obstacle arrays are padded and come with boolean masks. Polygons
(``f32[P, V, 2]``, see :mod:`jaxpark.geometry`) are optional: with none (``P = 0``, the random
box scenarios) the sensors compile exactly as without them.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import jax.scipy.special
import numpy as np

from jaxpark import geometry


def ray_angles(n_rays: int) -> np.ndarray:
    """Ray offsets ``f32[n_rays]`` from the heading: ray ``i`` points at ``yaw + 2 pi i / n_rays``."""
    return (2.0 * np.pi * np.arange(n_rays) / n_rays).astype(np.float32)


def standard_normal16(key, n: int):
    """``n`` standard-normal draws ``f32[n]`` from 16-bit uniforms (two per 32-bit random word).

    The inverse-CDF transform of ``jax.random.normal``, fed from half as many Threefry words: the
    noise of 64 LiDAR rays costs about half as much, and the draws are Gaussian to within the
    16-bit grid of the uniforms (tails cut at about 4.4 sigma), which is plenty for sensor noise.
    """
    words = jax.random.bits(key, ((n + 1) // 2,), jnp.uint32)
    halves = jnp.concatenate([words >> 16, words & 0xFFFF])[:n]
    u = (halves.astype(jnp.float32) + 0.5) * (2.0 / 65536.0) - 1.0   # in (-1, 1), never +-1
    return jnp.sqrt(2.0).astype(jnp.float32) * jax.scipy.special.erfinv(u)


def _boxes_in_sensor_frame(origin_x, origin_y, yaw, boxes, trig=None):
    """Per-box coefficients ``f32[6, B]``: the sensor origin in each box frame ``(px, py)``, the
    heading of the sensor relative to the box ``(cos, sin)`` and the half-extents ``(hl, hw)``.

    They are computed once per box (behind an optimisation barrier, which XLA CPU of jax 0.10
    drops before fusing: the stack of six rows is what keeps them in memory), so that XLA does
    not re-evaluate the trigonometry inside the (rays x boxes) loops it fuses. ``trig``: the cos
    and sin of the boxes' headings, ``f32[2, B]``, when the caller has them (the simulator caches
    them in its state). LiDAR and grid share them when centred at the same point.
    """
    c, s = (jnp.cos(boxes[:, 2]), jnp.sin(boxes[:, 2])) if trig is None else (trig[0], trig[1])
    cy, sy = jnp.cos(yaw), jnp.sin(yaw)
    rx, ry = origin_x - boxes[:, 0], origin_y - boxes[:, 1]
    coef = jnp.stack([rx * c + ry * s, -rx * s + ry * c, cy * c + sy * s, sy * c - cy * s,
                      0.5 * boxes[:, 3], 0.5 * boxes[:, 4]])
    return jax.lax.optimization_barrier(coef)


def _has_polygons(polygons) -> bool:
    return polygons is not None and polygons.shape[0] > 0


def _lidar(origin_x, origin_y, yaw, coef, mask, lot, n_rays, max_range, noise_std, key,
           polygons=None, polygon_mask=None):
    offsets = ray_angles(n_rays)
    cos_off, sin_off = np.cos(offsets), np.sin(offsets)
    c, s = jnp.cos(yaw), jnp.sin(yaw)
    dir_x, dir_y = c * cos_off - s * sin_off, s * cos_off + c * sin_off
    dist = geometry.ray_wall_distance(origin_x, origin_y, dir_x, dir_y, lot[0], lot[1])
    if _has_polygons(polygons):  # exact ray-edge tests, [R, P, V]
        to_poly = geometry.ray_polygon_distance(origin_x, origin_y, dir_x[:, None], dir_y[:, None], polygons)
        dist = jnp.minimum(dist, jnp.min(jnp.where(polygon_mask, to_poly, jnp.inf), axis=-1))
    if coef.shape[1]:
        px, py, cr, sr, hl, hw = coef[:, :, None]
        # Ray directions in each box frame, [B, R]; slab distances without per-axis branches.
        qx = cr * cos_off - sr * sin_off
        qy = sr * cos_off + cr * sin_off
        tiny = 1e-9
        ix = 1.0 / jnp.where(jnp.abs(qx) < tiny, tiny, qx)
        iy = 1.0 / jnp.where(jnp.abs(qy) < tiny, tiny, qy)
        mid_x, mid_y = -px * ix, -py * iy
        half_x, half_y = hl * jnp.abs(ix), hw * jnp.abs(iy)
        t_near = jnp.maximum(mid_x - half_x, mid_y - half_y)
        t_far = jnp.minimum(mid_x + half_x, mid_y + half_y)
        hit = (t_far >= jnp.maximum(t_near, 0.0)) & mask[:, None]
        dist = jnp.minimum(dist, jnp.min(jnp.where(hit, jnp.maximum(t_near, 0.0), jnp.inf), axis=0))
    hit = dist < max_range
    noisy = dist + noise_std * standard_normal16(key, n_rays)
    return jnp.where(hit, jnp.clip(noisy, 0.0, max_range), max_range)


def lidar(origin_x, origin_y, yaw, boxes, mask, lot, n_rays: int, max_range, noise_std, key,
          polygons=None, polygon_mask=None):
    """LiDAR ranges ``f32[n_rays]`` (metres) from a point inside the lot.

    Args:
      origin_x, origin_y, yaw: sensor position (m) and heading (rad), scalars.
      boxes: ``f32[B, 5]`` obstacle boxes (static and moving together); ``mask: bool[B]``.
      lot: ``f32[2]`` lot width and height; its border is a wall.
      n_rays: number of rays over 360 degrees (static); ray ``i`` points at ``yaw + 2 pi i / n``.
      max_range: range (m); a ray that hits nothing reads ``max_range``.
      noise_std: std (m) of the Gaussian noise added to each hit distance; ``key`` draws it.
      polygons: optional ``f32[P, V, 2]`` static polygons; ``polygon_mask: bool[P]``.

    Exact slab test of every ray against every box, written as ``[B, R]`` arrays in the box
    frames so that it vectorises, and exact ray-edge tests against the polygons.
    """
    coef = _boxes_in_sensor_frame(origin_x, origin_y, yaw, boxes)
    return _lidar(origin_x, origin_y, yaw, coef, mask, lot, n_rays, max_range, noise_std, key,
                  polygons, polygon_mask)


def grid_lattice(grid_size: int) -> tuple[np.ndarray, np.ndarray]:
    """Cell-centre offsets (forward, left) in cells, each ``f32[grid_size, grid_size]``."""
    index = np.arange(grid_size, dtype=np.float32) - 0.5 * (grid_size - 1)
    forward, left = np.meshgrid(index, index, indexing="ij")
    return forward, left


def _row_intervals(offset, slope, half, tiny=1e-9):
    """Solve ``|offset + slope * l| <= half`` for ``l``: inclusive bounds ``(lo, hi)``, empty when
    ``lo > hi``. Broadcasts; a zero slope gives the whole line or nothing."""
    inv = 1.0 / jnp.where(jnp.abs(slope) < tiny, tiny, slope)
    a, b = (-half - offset) * inv, (half - offset) * inv
    return jnp.minimum(a, b), jnp.maximum(a, b)


def _column_span(lo, hi, grid_size: int):
    """Bit ``j`` (``uint32``) set where the grid column ``j`` (lattice index ``j - (G - 1) / 2``)
    satisfies ``lo <= index <= hi``: exactly the float comparisons of the cells against the
    bounds, done once per bound. ``ceil`` / ``floor`` of the bound give the first / last column up
    to one rounding of the subtraction, and one exact comparison on each side corrects it."""
    g = grid_size
    c0 = -0.5 * (g - 1)
    first = jnp.clip(jnp.ceil(lo - c0), 0.0, g)          # first column with index >= lo
    first = jnp.where((first > 0) & (c0 + (first - 1.0) >= lo), first - 1.0, first)
    first = jnp.where((first < g) & (c0 + first < lo), first + 1.0, first)
    last = jnp.clip(jnp.floor(hi - c0), -1.0, g - 1)     # last column with index <= hi
    last = jnp.where((last < g - 1) & (c0 + (last + 1.0) <= hi), last + 1.0, last)
    last = jnp.where((last >= 0) & (c0 + last > hi), last - 1.0, last)
    one = jnp.uint32(1)
    below = lambda n: jax.lax.shift_left(one, n.astype(jnp.uint32)) - one   # bits 0 .. n-1 (n <= 32)
    return below(last + 1.0) & ~below(first)


def _grid(center_x, center_y, yaw, coef, mask, lot, grid_size, cell_size, polygons=None, polygon_mask=None):
    # Along each grid row (fixed forward index) the cells inside a box form one interval of the
    # left index, so the work is per (row, box): the interval's columns as a bit mask (grids up
    # to 32 cells wide), OR-ed over the boxes, then unpacked into the row's cells.
    if grid_size > 32:
        return _grid_by_cells(center_x, center_y, yaw, coef, mask, lot, grid_size, cell_size, polygons, polygon_mask)
    forward, left = grid_lattice(grid_size)
    rows = forward[:, 0]                                  # [G] forward index of each row
    c, s = jnp.cos(yaw) * cell_size, jnp.sin(yaw) * cell_size
    # Inside the lot: 0 <= cx + f c - l s <= W and 0 <= cy + f s + l c <= H.
    lo_x, hi_x = _row_intervals(center_x + rows * c - 0.5 * lot[0], -s, 0.5 * lot[0])
    lo_y, hi_y = _row_intervals(center_y + rows * s - 0.5 * lot[1], c, 0.5 * lot[1])
    full = jnp.uint32((1 << grid_size) - 1)
    bits = full & ~_column_span(jnp.maximum(lo_x, lo_y), jnp.minimum(hi_x, hi_y), grid_size)   # [G]
    if coef.shape[1]:
        u0, w0, cr, sr, hl, hw = coef
        cr, sr = cr * cell_size, sr * cell_size
        # Cell (f, l) in a box frame: u = u0 + f cr - l sr, w = w0 + f sr + l cr; boxes x rows.
        u0, w0, cr, sr, hl, hw, mask = (a[:, None] for a in (u0, w0, cr, sr, hl, hw, mask))
        lo_u, hi_u = _row_intervals(u0 + rows * cr, -sr, hl)
        lo_w, hi_w = _row_intervals(w0 + rows * sr, cr, hw)
        spans = _column_span(jnp.where(mask, jnp.maximum(lo_u, lo_w), jnp.inf), jnp.minimum(hi_u, hi_w), grid_size)
        for b in range(spans.shape[0]):  # unrolled: elementwise over the rows
            bits = bits | spans[b]
        bits = geometry.materialized(bits)   # once per row, not once per cell of the unpacking below
    columns = jnp.arange(grid_size, dtype=jnp.uint32)
    occupied = (jax.lax.shift_right_logical(bits[:, None], columns[None, :]) & jnp.uint32(1)) == 1
    if _has_polygons(polygons):  # cell centres in the world, crossing test per polygon: [G, G, P]
        px = center_x + forward * c - left * s
        py = center_y + forward * s + left * c
        inside = geometry.points_in_polygon(px[..., None], py[..., None], polygons) & polygon_mask
        occupied = occupied | jnp.any(inside, axis=-1)
    return occupied.astype(jnp.float32)


def _grid_by_cells(center_x, center_y, yaw, coef, mask, lot, grid_size, cell_size, polygons=None, polygon_mask=None):
    # Along each grid row (fixed forward index) the cells inside a box form one interval of the
    # left index, so the work per (cell, box) is two comparisons with per-(row, box) bounds.
    forward, left = grid_lattice(grid_size)
    rows = forward[:, 0]                                  # [G] forward index of each row
    cols = left[0, :][None, :]                            # [1, G] left index of each column
    c, s = jnp.cos(yaw) * cell_size, jnp.sin(yaw) * cell_size
    # Inside the lot: 0 <= cx + f c - l s <= W and 0 <= cy + f s + l c <= H.
    lo_x, hi_x = _row_intervals(center_x + rows * c - 0.5 * lot[0], -s, 0.5 * lot[0])
    lo_y, hi_y = _row_intervals(center_y + rows * s - 0.5 * lot[1], c, 0.5 * lot[1])
    lo_lot, hi_lot = jax.lax.optimization_barrier((jnp.maximum(lo_x, lo_y), jnp.minimum(hi_x, hi_y)))
    lo_lot, hi_lot = lo_lot[:, None], hi_lot[:, None]
    occupied = (cols < lo_lot) | (cols > hi_lot)
    if coef.shape[1]:
        u0, w0, cr, sr, hl, hw = coef
        cr, sr = cr * cell_size, sr * cell_size
        # Cell (f, l) in a box frame: u = u0 + f cr - l sr, w = w0 + f sr + l cr; rows x boxes.
        lo_u, hi_u = _row_intervals(u0 + rows[:, None] * cr, -sr, hl)
        lo_w, hi_w = _row_intervals(w0 + rows[:, None] * sr, cr, hw)
        lo, hi = jax.lax.optimization_barrier((jnp.where(mask, jnp.maximum(lo_u, lo_w), jnp.inf),
                                               jnp.minimum(hi_u, hi_w)))
        lo, hi = lo[:, None, :], hi[:, None, :]
        inside = (cols[..., None] >= lo) & (cols[..., None] <= hi)   # [G, G, B]
        occupied = occupied | jnp.any(inside, axis=-1)
    if _has_polygons(polygons):  # cell centres in the world, crossing test per polygon: [G, G, P]
        c, s = jnp.cos(yaw) * cell_size, jnp.sin(yaw) * cell_size
        px = center_x + forward * c - left * s
        py = center_y + forward * s + left * c
        inside = geometry.points_in_polygon(px[..., None], py[..., None], polygons) & polygon_mask
        occupied = occupied | jnp.any(inside, axis=-1)
    return occupied.astype(jnp.float32)


def occupancy_grid(center_x, center_y, yaw, boxes, mask, lot, grid_size: int, cell_size,
                   polygons=None, polygon_mask=None):
    """Ego-centred occupancy grid ``f32[grid_size, grid_size]`` of 0/1 cells.

    The grid is centred at ``(center_x, center_y)`` and aligned with ``yaw``: ``grid[i, j]`` is the
    cell ``i`` steps forward and ``j`` steps to the left (index 0 = rearmost / rightmost), cells of
    ``cell_size`` metres. A cell is occupied when its centre lies inside a box or a polygon, or
    outside the lot.
    """
    coef = _boxes_in_sensor_frame(center_x, center_y, yaw, boxes)
    return _grid(center_x, center_y, yaw, coef, mask, lot, grid_size, cell_size, polygons, polygon_mask)


def sense(x, y, yaw, boxes, mask, lot, n_rays: int, max_range, noise_std, grid_size: int, cell_size, key,
          polygons=None, polygon_mask=None, box_trig=None):
    """``(lidar(...), occupancy_grid(...))`` from the same point, sharing the per-box work
    (``box_trig``: optional ``f32[2, B]`` cos and sin of the boxes' headings, computed once)."""
    coef = _boxes_in_sensor_frame(x, y, yaw, boxes, box_trig)
    return (_lidar(x, y, yaw, coef, mask, lot, n_rays, max_range, noise_std, key, polygons, polygon_mask),
            _grid(x, y, yaw, coef, mask, lot, grid_size, cell_size, polygons, polygon_mask))
