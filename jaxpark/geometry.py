"""Planar geometry on oriented boxes: corners, separating-axis overlap, ray casts, point tests.

A box is an array ``f32[..., 5]`` holding ``(x, y, yaw, length, width)``: its **centre**, its
heading (radians, counter-clockwise from +x) and its extent along / across that heading (metres).
Every function is a pure function of arrays that broadcasts over leading axes, so it can be
jitted and vmapped freely. Touching boxes (zero gap) do not overlap; any positive penetration does.

The functions are written once for both array modules: given NumPy arrays (or Python floats)
they compute in NumPy, eagerly and without compiling (planners and trajectory checks on the
host); given JAX arrays or tracers they compute in ``jax.numpy``.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

INF = np.inf


def array_module(*values):
    """``jax.numpy`` if any value is a JAX array or tracer, else ``numpy``."""
    return jnp if any(isinstance(v, jax.Array) for v in values) else np


def materialized(x):
    """``x`` (a JAX array of a 32-bit type), computed into memory at this point.

    XLA fuses cheap elementwise work (trigonometry included) into its consumers and recomputes
    it for every element they read, and XLA CPU removes ``jax.lax.optimization_barrier`` before
    fusing: a per-row result unpacked into 16 cells is computed 16 times, a per-box cosine once
    per (box, pair). XLA does not fuse across a while loop, and cannot remove this one: its trip
    count (0 unless the first word is 0x9E3779B9, then 1) depends on the data, and its body,
    the identity in its one run, does not visibly pass ``x`` through (a carry passed through
    unchanged would be hoisted out of the loop). It returns ``x`` bit for bit.
    """
    words = jax.lax.bitcast_convert_type(x, jnp.uint32)
    count = (words.reshape(-1)[0] == jnp.uint32(0x9E3779B9)).astype(jnp.int32)
    body = lambda c: (c[0] - 1, jnp.where(c[0] > 1, c[1] + jnp.uint32(1), c[1]))
    words = jax.lax.while_loop(lambda c: c[0] > 0, body, (count, words))[1]
    return jax.lax.bitcast_convert_type(words, x.dtype)


def wrap_angle(angle):
    """Wraps radians to (-pi, pi]."""
    xp = array_module(angle)
    wrapped = xp.mod(angle + np.pi, 2.0 * np.pi) - np.pi
    return xp.where(wrapped == -np.pi, np.pi, wrapped)


def make_box(x, y, yaw, length, width):
    """Stacks box fields (each broadcastable) into ``f32[..., 5]``."""
    xp = array_module(x, y, yaw, length, width)
    return xp.stack(xp.broadcast_arrays(*map(xp.asarray, (x, y, yaw, length, width))), axis=-1)


def box_corners(box):
    """Corners ``f32[..., 4, 2]`` of boxes ``f32[..., 5]``, counter-clockwise from rear-right."""
    xp = array_module(box)
    x, y, yaw, length, width = (box[..., i] for i in range(5))
    c, s = xp.cos(yaw), xp.sin(yaw)
    along = xp.array([-0.5, 0.5, 0.5, -0.5])
    across = xp.array([-0.5, -0.5, 0.5, 0.5])
    lx = along * length[..., None]
    ly = across * width[..., None]
    cx = x[..., None] + lx * c[..., None] - ly * s[..., None]
    cy = y[..., None] + lx * s[..., None] + ly * c[..., None]
    return xp.stack([cx, cy], axis=-1)


def boxes_overlap(a, b, trig_a=None, trig_b=None):
    """True where boxes ``a`` and ``b`` (``f32[..., 5]``, broadcast) strictly interpenetrate.

    Separating-axis test on the four edge normals: the boxes are apart when, on some axis, the
    distance between the projected centres is at least the sum of the projected half-extents.
    ``trig_a`` / ``trig_b``: optional ``(cos, sin)`` of the boxes' headings, computed once by the
    caller (the simulator caches those of its static boxes); the same numbers as without them.
    """
    xp = array_module(a, b)
    dx = b[..., 0] - a[..., 0]
    dy = b[..., 1] - a[..., 1]
    ca, sa = trig_a if trig_a is not None else (xp.cos(a[..., 2]), xp.sin(a[..., 2]))
    cb, sb = trig_b if trig_b is not None else (xp.cos(b[..., 2]), xp.sin(b[..., 2]))
    hla, hwa = 0.5 * a[..., 3], 0.5 * a[..., 4]
    hlb, hwb = 0.5 * b[..., 3], 0.5 * b[..., 4]
    # cos/sin of the relative heading: |u_a . u_b| etc. for the projected half-extents.
    cr = xp.abs(ca * cb + sa * sb)
    sr = xp.abs(sa * cb - ca * sb)
    # Axes of a: (ca, sa) and (-sa, ca).
    sep_a0 = xp.abs(dx * ca + dy * sa) >= hla + hlb * cr + hwb * sr
    sep_a1 = xp.abs(-dx * sa + dy * ca) >= hwa + hlb * sr + hwb * cr
    # Axes of b.
    sep_b0 = xp.abs(dx * cb + dy * sb) >= hlb + hla * cr + hwa * sr
    sep_b1 = xp.abs(-dx * sb + dy * cb) >= hwb + hla * sr + hwa * cr
    return ~(sep_a0 | sep_a1 | sep_b0 | sep_b1)


def box_outside_lot(box, lot_width, lot_height):
    """True where any corner of ``box`` (``f32[..., 5]``) lies strictly outside [0, W] x [0, H]."""
    xp = array_module(box, lot_width, lot_height)
    x, y, yaw, length, width = (box[..., i] for i in range(5))
    c, s = xp.abs(xp.cos(yaw)), xp.abs(xp.sin(yaw))
    half_x = 0.5 * (length * c + width * s)
    half_y = 0.5 * (length * s + width * c)
    return (x - half_x < 0.0) | (x + half_x > lot_width) | (y - half_y < 0.0) | (y + half_y > lot_height)


def ray_box_distance(ox, oy, dir_x, dir_y, box):
    """Distance from ray origins to oriented boxes along unit directions (``inf`` on a miss).

    Slab test in the box frame. All arguments broadcast; ``box`` is ``f32[..., 5]``. A ray that
    starts inside a box reads 0.
    """
    xp = array_module(ox, oy, dir_x, dir_y, box)
    c, s = xp.cos(box[..., 2]), xp.sin(box[..., 2])
    rx, ry = ox - box[..., 0], oy - box[..., 1]
    # Origin and direction in the box frame.
    px, py = rx * c + ry * s, -rx * s + ry * c
    qx, qy = dir_x * c + dir_y * s, -dir_x * s + dir_y * c
    hl, hw = 0.5 * box[..., 3], 0.5 * box[..., 4]
    tiny = 1e-12
    inv_x = 1.0 / xp.where(xp.abs(qx) < tiny, xp.copysign(tiny, qx), qx)
    inv_y = 1.0 / xp.where(xp.abs(qy) < tiny, xp.copysign(tiny, qy), qy)
    tx1, tx2 = (-hl - px) * inv_x, (hl - px) * inv_x
    ty1, ty2 = (-hw - py) * inv_y, (hw - py) * inv_y
    t_near = xp.maximum(xp.minimum(tx1, tx2), xp.minimum(ty1, ty2))
    t_far = xp.minimum(xp.maximum(tx1, tx2), xp.maximum(ty1, ty2))
    hit = t_far >= xp.maximum(t_near, 0.0)
    return xp.where(hit, xp.maximum(t_near, 0.0), INF)


def ray_wall_distance(ox, oy, dir_x, dir_y, lot_width, lot_height):
    """Distance from origins inside the lot [0, W] x [0, H] to its border along unit directions."""
    xp = array_module(ox, oy, dir_x, dir_y, lot_width, lot_height)
    tiny = 1e-12
    tx = xp.where(dir_x > tiny, (lot_width - ox) / xp.maximum(dir_x, tiny),
                   xp.where(dir_x < -tiny, -ox / xp.minimum(dir_x, -tiny), INF))
    ty = xp.where(dir_y > tiny, (lot_height - oy) / xp.maximum(dir_y, tiny),
                   xp.where(dir_y < -tiny, -oy / xp.minimum(dir_y, -tiny), INF))
    return xp.maximum(xp.minimum(tx, ty), 0.0)


def points_in_box(px, py, box):
    """True where points ``(px, py)`` lie inside (or on) boxes ``f32[..., 5]`` (broadcast)."""
    xp = array_module(px, py, box)
    c, s = xp.cos(box[..., 2]), xp.sin(box[..., 2])
    rx, ry = px - box[..., 0], py - box[..., 1]
    u, w = rx * c + ry * s, -rx * s + ry * c
    return (xp.abs(u) <= 0.5 * box[..., 3]) & (xp.abs(w) <= 0.5 * box[..., 4])


def box_inside_box(inner, outer):
    """True where all four corners of ``inner`` lie inside (or on) ``outer`` (``f32[..., 5]``)."""
    xp = array_module(inner, outer)
    corners = box_corners(inner)
    return xp.all(points_in_box(corners[..., 0], corners[..., 1], outer[..., None, :]), axis=-1)


def rotate_about(x, y, yaw, angle, cx, cy):
    """Rotates poses ``(x, y, yaw)`` by ``angle`` about the point ``(cx, cy)``."""
    xp = array_module(x, y, yaw, angle, cx, cy)
    c, s = xp.cos(angle), xp.sin(angle)
    dx, dy = x - cx, y - cy
    return cx + c * dx - s * dy, cy + s * dx + c * dy, wrap_angle(yaw + angle)


# ----------------------------------------------------------------------------------------------
# Simple polygons, convex or not, as padded vertex arrays.
#
# A polygon is ``f32[..., V, 2]``: its vertices in order (clockwise or counter-clockwise, not
# closed), padded to ``V`` by repeating the **first** vertex. Edge ``i`` runs from vertex ``i`` to
# vertex ``i + 1`` (the last to the first), so the padding adds only zero-length edges, which no
# test below counts. All tests are exact edge tests, so non-convex polygons and 0.01 m slivers
# need no decomposition.

def pad_polygon(points, n_vertices: int) -> np.ndarray:
    """``f64[n_vertices, 2]``: the vertices ``points`` (``[n, 2]``, ``3 <= n <= n_vertices``)
    padded by repeating the first one."""
    points = np.asarray(points, np.float64).reshape(-1, 2)
    if not 3 <= len(points) <= n_vertices:
        raise ValueError(f"a polygon needs 3 to {n_vertices} vertices, got {len(points)}")
    return np.concatenate([points, np.repeat(points[:1], n_vertices - len(points), axis=0)])


def polygon_edges(poly):
    """``(p, q)``, each ``f32[..., V, 2]``: the start and end of every edge of ``poly``."""
    xp = array_module(poly)
    return poly, xp.roll(poly, -1, axis=-2)


def points_in_polygon(px, py, poly):
    """True where points ``(px, py)`` lie strictly inside polygons ``f32[..., V, 2]`` (even-odd
    crossing rule; points on an edge may read either way). ``px, py`` broadcast against ``poly``'s
    leading axes."""
    xp = array_module(px, py, poly)
    p, q = polygon_edges(poly)
    ax, ay, bx, by = p[..., 0], p[..., 1], q[..., 0], q[..., 1]
    px, py = xp.asarray(px)[..., None], xp.asarray(py)[..., None]
    straddles = (ay > py) != (by > py)
    dy = xp.where(straddles, by - ay, 1.0)
    x_cross = ax + (py - ay) * (bx - ax) / dy
    crossings = xp.sum(straddles & (px < x_cross), axis=-1)
    return crossings % 2 == 1


def box_polygon_overlap(box, poly):
    """True where boxes ``f32[..., 5]`` and polygons ``f32[..., V, 2]`` (leading axes broadcast)
    strictly interpenetrate; touching does not count.

    The two overlap exactly when some edge of the polygon enters the box's interior (separating
    axes on the edge as a segment: the box's two axes and the edge's normal) or, if no edge does,
    when the box's centre lies inside the polygon (the box is then wholly inside it)."""
    xp = array_module(box, poly)
    p, q = polygon_edges(poly)
    bx, by = box[..., 0][..., None], box[..., 1][..., None]
    c, s = xp.cos(box[..., 2])[..., None], xp.sin(box[..., 2])[..., None]
    hl, hw = 0.5 * box[..., 3][..., None], 0.5 * box[..., 4][..., None]
    mx, my = 0.5 * (p[..., 0] + q[..., 0]) - bx, 0.5 * (p[..., 1] + q[..., 1]) - by
    ex, ey = q[..., 0] - p[..., 0], q[..., 1] - p[..., 1]
    # Box axes u = (c, s), w = (-s, c): centre offset vs box half-extent + segment half-extent.
    sep_u = xp.abs(mx * c + my * s) >= hl + 0.5 * xp.abs(ex * c + ey * s)
    sep_w = xp.abs(-mx * s + my * c) >= hw + 0.5 * xp.abs(-ex * s + ey * c)
    # The edge's normal n = (-ey, ex), unnormalised on both sides (a zero-length edge separates).
    sep_n = xp.abs(-mx * ey + my * ex) >= hl * xp.abs(-c * ey + s * ex) + hw * xp.abs(s * ey + c * ex)
    edge_enters = ~(sep_u | sep_w | sep_n)
    return xp.any(edge_enters, axis=-1) | points_in_polygon(box[..., 0], box[..., 1], poly)


def ray_polygon_distance(ox, oy, dir_x, dir_y, poly):
    """Distance from ray origins along unit directions to polygons ``f32[..., V, 2]`` (``inf`` on a
    miss, 0 from inside). Arguments broadcast against ``poly``'s leading axes."""
    xp = array_module(ox, oy, dir_x, dir_y, poly)
    p, q = polygon_edges(poly)
    ox, oy = xp.asarray(ox)[..., None], xp.asarray(oy)[..., None]
    dx, dy = xp.asarray(dir_x)[..., None], xp.asarray(dir_y)[..., None]
    ex, ey = q[..., 0] - p[..., 0], q[..., 1] - p[..., 1]
    wx, wy = p[..., 0] - ox, p[..., 1] - oy
    denom = dx * ey - dy * ex                     # cross(d, e); 0 when parallel
    ok = xp.abs(denom) > 1e-12
    inv = 1.0 / xp.where(ok, denom, 1.0)
    t = (wx * ey - wy * ex) * inv                 # along the ray
    u = (wx * dy - wy * dx) * inv                 # along the edge, in [0, 1] on it
    hit = ok & (t >= 0.0) & (u >= 0.0) & (u <= 1.0)
    dist = xp.min(xp.where(hit, t, INF), axis=-1)
    return xp.where(points_in_polygon(ox[..., 0], oy[..., 0], poly), 0.0, dist)


def drop_repeated_vertices(points, tolerance: float = 1e-9) -> np.ndarray:
    """``f64[k, 2]``: ``points`` without vertices that repeat the one before them (cyclically),
    which only add zero-length edges (TPCAP files have such)."""
    pts = np.asarray(points, np.float64).reshape(-1, 2)
    keep = np.hypot(*(pts - np.roll(pts, 1, axis=0)).T) > tolerance
    return pts[keep] if keep.any() else pts[:1]


def heading_trig(boxes):
    """``f32[2, ...]``: the cos and sin of the headings of boxes ``f32[..., 5]``."""
    xp = array_module(boxes)
    return xp.stack([xp.cos(boxes[..., 2]), xp.sin(boxes[..., 2])])


def split_trig(trig, n_static: int):
    """``(static f32[2, N], moving f32[2, M])``: a case's cached box cos and sin ``f32[2, N + M]``
    (:func:`jaxpark.env.box_trig`: the static boxes first) split in two; ``None`` stays ``None``."""
    return None if trig is None else (trig[:, :n_static], trig[:, n_static:])


def overlaps_static(box, boxes, box_mask, polygons, polygon_mask, box_trig=None):
    """True where boxes ``f32[..., 5]`` strictly overlap any of the masked static boxes
    ``f32[N, 5]`` (``box_mask: bool[N]``) or polygons ``f32[P, V, 2]`` (``polygon_mask: bool[P]``):
    the one static-obstacle test of the simulator, the finish, the curriculum and the trajectory
    check (``*case.static_obstacles()`` gives the four arrays). With no polygon slots (``P = 0``)
    only the boxes are tested. ``box_trig``: optional :func:`heading_trig` of ``boxes``."""
    xp = array_module(box, boxes, polygons)
    hit = xp.any(boxes_overlap(box[..., None, :], boxes, trig_b=box_trig) & box_mask, axis=-1)
    if polygons.shape[-3]:
        hit = hit | xp.any(box_polygon_overlap(box[..., None, :], polygons) & polygon_mask, axis=-1)
    return hit


class StaticMap(NamedTuple):
    """A lot's static map, what the finish, the shield's map check and Hybrid A* plan on:
    ``lot`` ``f32[2]`` (width, height, m; the walls are its border), ``boxes`` ``f32[N, 5]``,
    ``box_mask`` ``bool[N]``, ``polygons`` ``f32[P, V, 2]``, ``polygon_mask`` ``bool[P]``
    (``Case.static_obstacles()``) and optionally ``box_trig``, the boxes' :func:`heading_trig`."""

    lot: jnp.ndarray
    boxes: jnp.ndarray
    box_mask: jnp.ndarray
    polygons: jnp.ndarray
    polygon_mask: jnp.ndarray
    box_trig: tuple | None = None

    def hits(self, feet, grow=0.0):
        """``bool[...]``: the footprints ``f32[..., 5]``, grown by ``grow`` m on every side,
        leave the lot or strictly overlap a static obstacle (NumPy or JAX, like the rest here)."""
        xp = array_module(feet, grow)
        feet = xp.concatenate([feet[..., :3], feet[..., 3:5] + 2.0 * xp.asarray(grow)[..., None]], axis=-1)
        outside = box_outside_lot(feet, self.lot[0], self.lot[1])
        return outside | overlaps_static(feet, self.boxes, self.box_mask, self.polygons, self.polygon_mask,
                                         box_trig=self.box_trig)


def polygon_is_simple(points) -> bool:
    """Whether the closed polygon through ``points`` (``[n, 2]``, NumPy) has positive area and no
    two non-adjacent edges that touch or cross (adjacent ones may only share their vertex)."""
    pts = np.asarray(points, np.float64).reshape(-1, 2)
    n = len(pts)
    if n < 3:
        return False
    x, y = pts[:, 0], pts[:, 1]
    if abs(0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y)) <= 1e-12:
        return False
    a, b = pts, np.roll(pts, -1, axis=0)
    cross = lambda o, p, q: (p[..., 0] - o[..., 0]) * (q[..., 1] - o[..., 1]) - (p[..., 1] - o[..., 1]) * (q[..., 0] - o[..., 0])
    i, j = np.triu_indices(n, k=1)
    adjacent = (j == i + 1) | ((i == 0) & (j == n - 1))
    i, j = i[~adjacent], j[~adjacent]
    d1, d2 = cross(a[j], b[j], a[i]), cross(a[j], b[j], b[i])
    d3, d4 = cross(a[i], b[i], a[j]), cross(a[i], b[i], b[j])
    proper = (d1 * d2 < 0) & (d3 * d4 < 0)
    def on_segment(o, p, q, d):
        return (d == 0) & (np.minimum(o[:, 0], p[:, 0]) <= q[:, 0]) & (q[:, 0] <= np.maximum(o[:, 0], p[:, 0])) \
            & (np.minimum(o[:, 1], p[:, 1]) <= q[:, 1]) & (q[:, 1] <= np.maximum(o[:, 1], p[:, 1]))
    touching = (on_segment(a[j], b[j], a[i], d1) | on_segment(a[j], b[j], b[i], d2)
                | on_segment(a[i], b[i], a[j], d3) | on_segment(a[i], b[i], b[j], d4))
    return not bool(np.any(proper | touching))
