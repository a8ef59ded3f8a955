"""The route map: how far the spot is for the car's centre, around the static obstacles.

The Reeds-Shepp distance of the progress reward (``reward.rs_progress``) ignores the obstacles:
behind a pillar or a row of cones, driving round them first makes it longer, so a policy paid
for shortening it learns to wait in front of them. The route map is the other half of Hybrid
A*'s heuristic (:func:`jaxpark.planners.hybrid_astar.heuristic.dijkstra`, its NumPy
reference): a grid of ``route_cell`` m over the lot holding, for each cell, the 8-connected grid
distance (m) from the spot's centre to the cell's centre through the cells that can hold the
footprint centre (the walls and static boxes and polygons inflated by half the car's width, less
half a cell diagonal). ``max(Reeds-Shepp, route)`` is a tighter lower bound on the length still
to drive than either, and the progress reward ``reward.route_progress`` pays for shortening it.

Pure JAX, per lot, vmappable: :func:`route_field` runs a Jacobi relaxation in a
``lax.while_loop`` until nothing changes (under ``vmap``, until no lot changes; a lot with
``needed`` False does not iterate, so a batch in which no episode restarts pays only the free
mask). Moving obstacles are not on the map.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp

from jaxpark import geometry

__all__ = ["grid_shape", "free_cells", "route_field", "route_distance", "route_direction"]


def grid_shape(lot_width: float, lot_height: float, cell: float) -> tuple[int, int]:
    """``(nx, ny)``: cells of side ``cell`` covering a ``lot_width x lot_height`` lot (m)."""
    return max(1, int(math.ceil(lot_width / cell - 1e-9))), max(1, int(math.ceil(lot_height / cell - 1e-9)))


def _cell_centres(shape, cell):
    nx, ny = shape
    cx = (jnp.arange(nx, dtype=jnp.float32) + 0.5) * cell
    cy = (jnp.arange(ny, dtype=jnp.float32) + 0.5) * cell
    return jnp.meshgrid(cx, cy, indexing="ij")


def _point_box_distance(px, py, boxes):
    """``f32[..., N]``: distance from points to oriented boxes ``f32[N, 5]`` (0 inside)."""
    c, s = jnp.cos(boxes[:, 2]), jnp.sin(boxes[:, 2])
    rx, ry = px[..., None] - boxes[:, 0], py[..., None] - boxes[:, 1]
    u = jnp.abs(rx * c + ry * s) - 0.5 * boxes[:, 3]
    w = jnp.abs(ry * c - rx * s) - 0.5 * boxes[:, 4]
    return jnp.hypot(jnp.maximum(u, 0.0), jnp.maximum(w, 0.0))


def _point_polygon_distance(px, py, polygons):
    """``f32[..., P]``: distance from points to the edges of polygons ``f32[P, V, 2]`` (padded
    polygons repeat a vertex, a zero-length edge, which only adds a vertex distance)."""
    a = polygons
    b = jnp.roll(polygons, -1, axis=1)
    ex, ey = b[..., 0] - a[..., 0], b[..., 1] - a[..., 1]
    qx, qy = px[..., None, None] - a[..., 0], py[..., None, None] - a[..., 1]
    t = jnp.clip((qx * ex + qy * ey) / jnp.maximum(ex * ex + ey * ey, 1e-12), 0.0, 1.0)
    return jnp.hypot(qx - t * ex, qy - t * ey).min(axis=-1)


def free_cells(case, shape, cell: float):
    """``bool[nx, ny]``: the cells whose centre is at least ``width / 2 - cell / sqrt(2)`` (m)
    from the walls and every static box and polygon, and not inside a polygon."""
    px, py = _cell_centres(shape, cell)
    clearance = 0.5 * case.car.width - cell / math.sqrt(2.0)
    lot_w, lot_h = case.lot[0], case.lot[1]
    free = jnp.minimum(jnp.minimum(px, lot_w - px), jnp.minimum(py, lot_h - py)) >= clearance
    if case.obstacles.shape[0]:
        near = (_point_box_distance(px, py, case.obstacles) < clearance) & case.obstacle_mask
        free &= ~jnp.any(near, axis=-1)
    if case.polygons.shape[0]:
        near = _point_polygon_distance(px, py, case.polygons) < clearance
        inside = geometry.points_in_polygon(px[..., None], py[..., None], case.polygons)
        free &= ~jnp.any((near | inside) & case.polygon_mask, axis=-1)
    return free


def route_field(case, shape: tuple[int, int], cell: float, needed=True):
    """``f32[nx, ny]``: grid distance (m) from the spot centre's cell to every cell through
    :func:`free_cells` (8 neighbours, ``cell`` or ``cell * sqrt(2)`` per move); ``inf`` where the
    spot cannot be reached. The spot's own cell counts as free. ``needed`` False (a traced bool
    is fine): the loop does not run and the field is all ``inf`` but the spot's cell."""
    nx, ny = shape
    free = free_cells(case, shape, cell)
    gi = jnp.clip(jnp.floor(case.spot[0] / cell).astype(jnp.int32), 0, nx - 1)
    gj = jnp.clip(jnp.floor(case.spot[1] / cell).astype(jnp.int32), 0, ny - 1)
    free = free.at[gi, gj].set(True)
    penalty = jnp.where(free, 0.0, jnp.inf).astype(jnp.float32)
    dist = jnp.full(shape, jnp.inf, jnp.float32).at[gi, gj].set(0.0)
    diag = cell * math.sqrt(2.0)

    def relax(d):
        p = jnp.pad(d, 1, constant_values=jnp.inf)
        view = lambda di, dj: p[1 + di:1 + di + nx, 1 + dj:1 + dj + ny]
        straight = jnp.minimum(jnp.minimum(view(-1, 0), view(1, 0)), jnp.minimum(view(0, -1), view(0, 1)))
        diagonal = jnp.minimum(jnp.minimum(view(-1, -1), view(-1, 1)), jnp.minimum(view(1, -1), view(1, 1)))
        return jnp.minimum(d, jnp.minimum(straight + cell, diagonal + diag) + penalty)

    def body(carry):
        d, _ = carry
        new = relax(d)
        return new, jnp.any(new < d)

    dist, _ = jax.lax.while_loop(lambda c: c[1], body, (dist, jnp.asarray(needed, bool)))
    return dist


def route_distance(field, cell: float, px, py):
    """m: the route distance of the point ``(px, py)``: the least ``field[c] + |p - centre(c)|``
    over the 3 x 3 cells ``c`` around the one holding the point (``inf`` when none is reached)."""
    nx, ny = field.shape
    i = jnp.floor(px / cell).astype(jnp.int32)
    j = jnp.floor(py / cell).astype(jnp.int32)
    offsets = jnp.arange(-1, 2)
    ii = i + offsets[:, None]
    jj = j + offsets[None, :]
    inside = (ii >= 0) & (ii < nx) & (jj >= 0) & (jj < ny)
    values = field[jnp.clip(ii, 0, nx - 1), jnp.clip(jj, 0, ny - 1)]
    reach = jnp.hypot((ii + 0.5) * cell - px, (jj + 0.5) * cell - py)
    return jnp.min(jnp.where(inside, values + reach, jnp.inf))


def route_direction(field, cell: float, px, py):
    """``f32[2]``: the unit direction (world frame) in which the route distance falls fastest
    at ``(px, py)``, from central differences half a cell apart; 0 where it is flat or
    unreached."""
    h = 0.5 * cell
    f = lambda x, y: route_distance(field, cell, x, y)
    here = f(px, py)
    def side(x, y):  # an unreached side counts as no change
        v = f(x, y)
        return jnp.where(jnp.isfinite(v), v, here)
    gx = side(px + h, py) - side(px - h, py)
    gy = side(px, py + h) - side(px, py - h)
    g = jnp.stack([gx, gy])
    g = jnp.where(jnp.isfinite(g), g, 0.0)
    norm = jnp.hypot(g[0], g[1])
    return jnp.where(norm > 1e-6, -g / jnp.maximum(norm, 1e-6), 0.0)
