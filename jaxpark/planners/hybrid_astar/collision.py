"""Box and polygon collision tests in NumPy: the simulator's geometry, vectorised for the search.

The same math as :func:`jaxpark.geometry.boxes_overlap` (separating axes on the four edge
normals) and :func:`jaxpark.geometry.box_outside_lot`, written with the cosines and sines taken
as arguments, so that the search computes them once per pose and reuses them against every
obstacle. Pure NumPy: importing this module does not import JAX.
"""

from __future__ import annotations

import numpy as np

__all__ = ["sat_overlap", "outside_lot", "boxes_overlap_np", "box_outside_lot_np", "polygon_edge_table",
           "segment_box_overlap", "points_inside", "box_polygons_overlap_np"]


def sat_overlap(dx, dy, ca, sa, hla, hwa, cb, sb, hlb, hwb):
    """Overlap of box a (cos/sin ca, sa; half extents hla, hwa) and box b at offset (dx, dy)
    (b's centre minus a's), all broadcast: the separating-axis test of
    :func:`jaxpark.geometry.boxes_overlap` with the cosines and sines precomputed."""
    cr = np.abs(ca * cb + sa * sb)
    sr = np.abs(sa * cb - ca * sb)
    sep = np.abs(dx * ca + dy * sa) >= hla + hlb * cr + hwb * sr
    sep |= np.abs(dy * ca - dx * sa) >= hwa + hlb * sr + hwb * cr
    sep |= np.abs(dx * cb + dy * sb) >= hlb + hla * cr + hwa * sr
    sep |= np.abs(dy * cb - dx * sb) >= hwb + hla * sr + hwa * cr
    return ~sep


def outside_lot(cx, cy, c, s, hl, hw, lot_width, lot_height):
    """True where a box (centre ``cx, cy``; heading cos/sin ``c, s``; half extents ``hl, hw``)
    has a corner strictly outside ``[0, W] x [0, H]`` (:func:`jaxpark.geometry.box_outside_lot`)."""
    ac, as_ = np.abs(c), np.abs(s)
    hx = hl * ac + hw * as_
    hy = hl * as_ + hw * ac
    return (cx - hx < 0.0) | (cx + hx > lot_width) | (cy - hy < 0.0) | (cy + hy > lot_height)


def boxes_overlap_np(a, b):
    """:func:`jaxpark.geometry.boxes_overlap` on NumPy boxes ``[..., 5]`` (broadcast), through the
    planner's own :func:`sat_overlap`."""
    a, b = np.asarray(a), np.asarray(b)
    return sat_overlap(b[..., 0] - a[..., 0], b[..., 1] - a[..., 1], np.cos(a[..., 2]), np.sin(a[..., 2]),
                       0.5 * a[..., 3], 0.5 * a[..., 4], np.cos(b[..., 2]), np.sin(b[..., 2]),
                       0.5 * b[..., 3], 0.5 * b[..., 4])


def box_outside_lot_np(box, lot_width, lot_height):
    """:func:`jaxpark.geometry.box_outside_lot` on NumPy boxes ``[..., 5]``, through the planner's
    own :func:`outside_lot`."""
    box = np.asarray(box)
    return outside_lot(box[..., 0], box[..., 1], np.cos(box[..., 2]), np.sin(box[..., 2]),
                       0.5 * box[..., 3], 0.5 * box[..., 4], lot_width, lot_height)


# ----------------------------------------------------------------------------------------------
# Polygons (jaxpark.geometry's padded vertex arrays), as flat lists of edges.

def polygon_edge_table(polygons):
    """The real edges of polygons ``[P, V, 2]`` (zero-length padding edges dropped), grouped by
    polygon in order: ``(ax, ay, bx, by, owner)`` (each ``[E]``; ``owner`` the polygon index)."""
    polygons = np.asarray(polygons, np.float64)
    polygons = polygons.reshape((-1,) + polygons.shape[-2:])
    a = polygons
    b = np.roll(polygons, -1, axis=1)
    owner = np.broadcast_to(np.arange(len(polygons))[:, None], polygons.shape[:2])
    real = np.hypot(b[..., 0] - a[..., 0], b[..., 1] - a[..., 1]) > 0.0
    return a[real][:, 0], a[real][:, 1], b[real][:, 0], b[real][:, 1], owner[real]


def segment_box_overlap(mx, my, ex, ey, c, s, hl, hw):
    """Whether segments (midpoint ``(mx, my)`` relative to a box's centre, direction vector
    ``(ex, ey)`` = end - start) enter the interior of boxes (heading cos/sin ``c, s``, half
    extents ``hl, hw``), all broadcast: separating axes on the box's two axes and the segment's
    normal, the test of :func:`jaxpark.geometry.box_polygon_overlap` (touching does not count)."""
    # |ex c + ey s| and |ey c - ex s| are the segment's extents along the box's axes; the same
    # two numbers weigh the box's half extents on the segment's normal.
    a = np.abs(ex * c + ey * s)
    b = np.abs(ey * c - ex * s)
    sep = np.abs(mx * c + my * s) >= hl + 0.5 * a
    sep |= np.abs(my * c - mx * s) >= hw + 0.5 * b
    sep |= np.abs(my * ex - mx * ey) >= hl * b + hw * a
    return ~sep


def points_inside(px, py, ax, ay, bx, by, starts):
    """Whether points ``(px, py)`` (any shape) lie inside polygons given by their edges
    ``a -> b`` (``[E]``, grouped by polygon, each group starting at an index of ``starts``):
    ``bool[..., len(starts)]`` by the even-odd crossing rule of
    :func:`jaxpark.geometry.points_in_polygon`."""
    px, py = np.asarray(px)[..., None], np.asarray(py)[..., None]
    straddles = (ay > py) != (by > py)
    dy = np.where(straddles, by - ay, 1.0)
    cross = straddles & (px < ax + (py - ay) * (bx - ax) / dy)
    return np.add.reduceat(cross, starts, axis=-1) % 2 == 1


def box_polygons_overlap_np(box, polygons):
    """:func:`jaxpark.geometry.box_polygon_overlap` in NumPy through the planner's own tests:
    boxes ``[..., 5]`` against each of the polygons ``[P, V, 2]`` -> ``bool[..., P]``."""
    box = np.asarray(box, np.float64)
    polygons = np.asarray(polygons, np.float64)
    ax, ay, bx, by, owner = polygon_edge_table(polygons)
    e = (Ellipsis, None)
    c, s = np.cos(box[..., 2])[e], np.sin(box[..., 2])[e]
    mx, my = 0.5 * (ax + bx) - box[..., 0][e], 0.5 * (ay + by) - box[..., 1][e]
    enters = segment_box_overlap(mx, my, bx - ax, by - ay, c, s, 0.5 * box[..., 3][e], 0.5 * box[..., 4][e])
    out = np.zeros(box.shape[:-1] + (len(polygons),), bool)
    if not len(owner):
        return out
    starts = np.flatnonzero(np.diff(owner, prepend=-1))
    ids = owner[starts]
    out[..., ids] = np.add.reduceat(enters, starts, axis=-1) > 0
    out[..., ids] |= points_inside(box[..., 0], box[..., 1], ax, ay, bx, by, starts)
    return out
