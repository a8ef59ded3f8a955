"""Planar geometry on oriented boxes: corners, separating-axis overlap, ray casts, point tests.

A box is an array ``f32[..., 5]`` holding ``(x, y, yaw, length, width)``: its **centre**, its
heading (radians, counter-clockwise from +x) and its extent along / across that heading (metres).
Every function is a pure function of arrays that broadcasts over leading axes, so it can be
jitted and vmapped freely. Touching boxes (zero gap) do not overlap; any positive penetration does.
"""

from __future__ import annotations

import jax.numpy as jnp

INF = jnp.inf


def wrap_angle(angle):
    """Wraps radians to (-pi, pi]."""
    wrapped = jnp.mod(angle + jnp.pi, 2.0 * jnp.pi) - jnp.pi
    return jnp.where(wrapped == -jnp.pi, jnp.pi, wrapped)


def make_box(x, y, yaw, length, width):
    """Stacks box fields (each broadcastable) into ``f32[..., 5]``."""
    return jnp.stack(jnp.broadcast_arrays(*map(jnp.asarray, (x, y, yaw, length, width))), axis=-1)


def box_corners(box):
    """Corners ``f32[..., 4, 2]`` of boxes ``f32[..., 5]``, counter-clockwise from rear-right."""
    x, y, yaw, length, width = (box[..., i] for i in range(5))
    c, s = jnp.cos(yaw), jnp.sin(yaw)
    along = jnp.array([-0.5, 0.5, 0.5, -0.5])
    across = jnp.array([-0.5, -0.5, 0.5, 0.5])
    lx = along * length[..., None]
    ly = across * width[..., None]
    cx = x[..., None] + lx * c[..., None] - ly * s[..., None]
    cy = y[..., None] + lx * s[..., None] + ly * c[..., None]
    return jnp.stack([cx, cy], axis=-1)


def boxes_overlap(a, b):
    """True where boxes ``a`` and ``b`` (``f32[..., 5]``, broadcast) strictly interpenetrate.

    Separating-axis test on the four edge normals: the boxes are apart when, on some axis, the
    distance between the projected centres is at least the sum of the projected half-extents.
    """
    dx = b[..., 0] - a[..., 0]
    dy = b[..., 1] - a[..., 1]
    ca, sa = jnp.cos(a[..., 2]), jnp.sin(a[..., 2])
    cb, sb = jnp.cos(b[..., 2]), jnp.sin(b[..., 2])
    hla, hwa = 0.5 * a[..., 3], 0.5 * a[..., 4]
    hlb, hwb = 0.5 * b[..., 3], 0.5 * b[..., 4]
    # cos/sin of the relative heading: |u_a . u_b| etc. for the projected half-extents.
    cr = jnp.abs(ca * cb + sa * sb)
    sr = jnp.abs(sa * cb - ca * sb)
    # Axes of a: (ca, sa) and (-sa, ca).
    sep_a0 = jnp.abs(dx * ca + dy * sa) >= hla + hlb * cr + hwb * sr
    sep_a1 = jnp.abs(-dx * sa + dy * ca) >= hwa + hlb * sr + hwb * cr
    # Axes of b.
    sep_b0 = jnp.abs(dx * cb + dy * sb) >= hlb + hla * cr + hwa * sr
    sep_b1 = jnp.abs(-dx * sb + dy * cb) >= hwb + hla * sr + hwa * cr
    return ~(sep_a0 | sep_a1 | sep_b0 | sep_b1)


def box_outside_lot(box, lot_width, lot_height):
    """True where any corner of ``box`` (``f32[..., 5]``) lies strictly outside [0, W] x [0, H]."""
    x, y, yaw, length, width = (box[..., i] for i in range(5))
    c, s = jnp.abs(jnp.cos(yaw)), jnp.abs(jnp.sin(yaw))
    half_x = 0.5 * (length * c + width * s)
    half_y = 0.5 * (length * s + width * c)
    return (x - half_x < 0.0) | (x + half_x > lot_width) | (y - half_y < 0.0) | (y + half_y > lot_height)


def ray_box_distance(ox, oy, dir_x, dir_y, box):
    """Distance from ray origins to oriented boxes along unit directions (``inf`` on a miss).

    Slab test in the box frame. All arguments broadcast; ``box`` is ``f32[..., 5]``. A ray that
    starts inside a box reads 0.
    """
    c, s = jnp.cos(box[..., 2]), jnp.sin(box[..., 2])
    rx, ry = ox - box[..., 0], oy - box[..., 1]
    # Origin and direction in the box frame.
    px, py = rx * c + ry * s, -rx * s + ry * c
    qx, qy = dir_x * c + dir_y * s, -dir_x * s + dir_y * c
    hl, hw = 0.5 * box[..., 3], 0.5 * box[..., 4]
    tiny = 1e-12
    inv_x = 1.0 / jnp.where(jnp.abs(qx) < tiny, jnp.copysign(tiny, qx), qx)
    inv_y = 1.0 / jnp.where(jnp.abs(qy) < tiny, jnp.copysign(tiny, qy), qy)
    tx1, tx2 = (-hl - px) * inv_x, (hl - px) * inv_x
    ty1, ty2 = (-hw - py) * inv_y, (hw - py) * inv_y
    t_near = jnp.maximum(jnp.minimum(tx1, tx2), jnp.minimum(ty1, ty2))
    t_far = jnp.minimum(jnp.maximum(tx1, tx2), jnp.maximum(ty1, ty2))
    hit = t_far >= jnp.maximum(t_near, 0.0)
    return jnp.where(hit, jnp.maximum(t_near, 0.0), INF)


def ray_wall_distance(ox, oy, dir_x, dir_y, lot_width, lot_height):
    """Distance from origins inside the lot [0, W] x [0, H] to its border along unit directions."""
    tiny = 1e-12
    tx = jnp.where(dir_x > tiny, (lot_width - ox) / jnp.maximum(dir_x, tiny),
                   jnp.where(dir_x < -tiny, -ox / jnp.minimum(dir_x, -tiny), INF))
    ty = jnp.where(dir_y > tiny, (lot_height - oy) / jnp.maximum(dir_y, tiny),
                   jnp.where(dir_y < -tiny, -oy / jnp.minimum(dir_y, -tiny), INF))
    return jnp.maximum(jnp.minimum(tx, ty), 0.0)


def points_in_box(px, py, box):
    """True where points ``(px, py)`` lie inside (or on) boxes ``f32[..., 5]`` (broadcast)."""
    c, s = jnp.cos(box[..., 2]), jnp.sin(box[..., 2])
    rx, ry = px - box[..., 0], py - box[..., 1]
    u, w = rx * c + ry * s, -rx * s + ry * c
    return (jnp.abs(u) <= 0.5 * box[..., 3]) & (jnp.abs(w) <= 0.5 * box[..., 4])


def box_inside_box(inner, outer):
    """True where all four corners of ``inner`` lie inside (or on) ``outer`` (``f32[..., 5]``)."""
    corners = box_corners(inner)
    return jnp.all(points_in_box(corners[..., 0], corners[..., 1], outer[..., None, :]), axis=-1)


def rotate_about(x, y, yaw, angle, cx, cy):
    """Rotates poses ``(x, y, yaw)`` by ``angle`` about the point ``(cx, cy)``."""
    c, s = jnp.cos(angle), jnp.sin(angle)
    dx, dy = x - cx, y - cy
    return cx + c * dx - s * dy, cy + s * dx + c * dy, wrap_angle(yaw + angle)
