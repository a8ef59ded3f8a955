"""Sensors: a ray-cast LiDAR with Gaussian range noise and an ego-centred occupancy grid.

Both see the lot walls, the static boxes and the moving boxes. They are pure functions of
arrays; obstacle arrays are padded and come with boolean masks.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from jaxpark import geometry


def ray_angles(n_rays: int) -> np.ndarray:
    """Ray offsets ``f32[n_rays]`` from the heading: ray ``i`` points at ``yaw + 2 pi i / n_rays``."""
    return (2.0 * np.pi * np.arange(n_rays) / n_rays).astype(np.float32)


def _boxes_in_sensor_frame(origin_x, origin_y, yaw, boxes):
    """Per-box coefficients ``f32[6, B]``: the sensor origin in each box frame ``(px, py)``, the
    heading of the sensor relative to the box ``(cos, sin)`` and the half-extents ``(hl, hw)``.

    They are computed once per box and kept behind an optimisation barrier, so that XLA does not
    re-evaluate the trigonometry inside the (rays x boxes) or (cells x boxes) loops it fuses
    (measured: 10-25x faster on CPU). LiDAR and grid share them when centred at the same point.
    """
    c, s = jnp.cos(boxes[:, 2]), jnp.sin(boxes[:, 2])
    cy, sy = jnp.cos(yaw), jnp.sin(yaw)
    rx, ry = origin_x - boxes[:, 0], origin_y - boxes[:, 1]
    coef = jnp.stack([rx * c + ry * s, -rx * s + ry * c, cy * c + sy * s, sy * c - cy * s,
                      0.5 * boxes[:, 3], 0.5 * boxes[:, 4]])
    return jax.lax.optimization_barrier(coef)


def _lidar(origin_x, origin_y, yaw, coef, mask, lot, n_rays, max_range, noise_std, key):
    offsets = ray_angles(n_rays)
    cos_off, sin_off = np.cos(offsets), np.sin(offsets)
    c, s = jnp.cos(yaw), jnp.sin(yaw)
    dist = geometry.ray_wall_distance(origin_x, origin_y, c * cos_off - s * sin_off,
                                      s * cos_off + c * sin_off, lot[0], lot[1])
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
    noisy = dist + noise_std * jax.random.normal(key, (n_rays,), dist.dtype)
    return jnp.where(hit, jnp.clip(noisy, 0.0, max_range), max_range)


def lidar(origin_x, origin_y, yaw, boxes, mask, lot, n_rays: int, max_range, noise_std, key):
    """LiDAR ranges ``f32[n_rays]`` (metres) from a point inside the lot.

    Args:
      origin_x, origin_y, yaw: sensor position (m) and heading (rad), scalars.
      boxes: ``f32[B, 5]`` obstacle boxes (static and moving together); ``mask: bool[B]``.
      lot: ``f32[2]`` lot width and height; its border is a wall.
      n_rays: number of rays over 360 degrees (static); ray ``i`` points at ``yaw + 2 pi i / n``.
      max_range: range (m); a ray that hits nothing reads ``max_range``.
      noise_std: std (m) of the Gaussian noise added to each hit distance; ``key`` draws it.

    Exact slab test of every ray against every box, written as ``[B, R]`` arrays in the box
    frames so that it vectorises.
    """
    coef = _boxes_in_sensor_frame(origin_x, origin_y, yaw, boxes)
    return _lidar(origin_x, origin_y, yaw, coef, mask, lot, n_rays, max_range, noise_std, key)


def grid_lattice(grid_size: int) -> tuple[np.ndarray, np.ndarray]:
    """Cell-centre offsets (forward, left) in cells, each ``f32[grid_size, grid_size]``."""
    index = np.arange(grid_size, dtype=np.float32) - 0.5 * (grid_size - 1)
    forward, left = np.meshgrid(index, index, indexing="ij")
    return forward, left


def _grid(center_x, center_y, yaw, coef, mask, lot, grid_size, cell_size):
    forward, left = grid_lattice(grid_size)
    c, s = jnp.cos(yaw) * cell_size, jnp.sin(yaw) * cell_size
    px = center_x + forward * c - left * s
    py = center_y + forward * s + left * c
    occupied = (px < 0.0) | (px > lot[0]) | (py < 0.0) | (py > lot[1])
    if coef.shape[1]:
        u0, w0, cr, sr, hl, hw = coef
        cr, sr = cr * cell_size, sr * cell_size
        # Cell centres in each box frame, [G * G, B].
        fwd, lft = forward.reshape(-1, 1), left.reshape(-1, 1)
        u = u0 + fwd * cr - lft * sr
        w = w0 + fwd * sr + lft * cr
        inside = (jnp.abs(u) <= hl) & (jnp.abs(w) <= hw) & mask
        occupied = occupied | jnp.any(inside, axis=1).reshape(grid_size, grid_size)
    return occupied.astype(jnp.float32)


def occupancy_grid(center_x, center_y, yaw, boxes, mask, lot, grid_size: int, cell_size):
    """Ego-centred occupancy grid ``f32[grid_size, grid_size]`` of 0/1 cells.

    The grid is centred at ``(center_x, center_y)`` and aligned with ``yaw``: ``grid[i, j]`` is the
    cell ``i`` steps forward and ``j`` steps to the left (index 0 = rearmost / rightmost), cells of
    ``cell_size`` metres. A cell is occupied when its centre lies inside a box or outside the lot.
    """
    coef = _boxes_in_sensor_frame(center_x, center_y, yaw, boxes)
    return _grid(center_x, center_y, yaw, coef, mask, lot, grid_size, cell_size)


def sense(x, y, yaw, boxes, mask, lot, n_rays: int, max_range, noise_std, grid_size: int, cell_size, key):
    """``(lidar(...), occupancy_grid(...))`` from the same point, sharing the per-box work."""
    coef = _boxes_in_sensor_frame(x, y, yaw, boxes)
    return (_lidar(x, y, yaw, coef, mask, lot, n_rays, max_range, noise_std, key),
            _grid(x, y, yaw, coef, mask, lot, grid_size, cell_size))
