"""Box collision tests in NumPy: the simulator's geometry, vectorised for the search.

The same math as :func:`jaxpark.geometry.boxes_overlap` (separating axes on the four edge
normals) and :func:`jaxpark.geometry.box_outside_lot`, written with the cosines and sines taken
as arguments, so that the search computes them once per pose and reuses them against every
obstacle. Pure NumPy: importing this module does not import JAX.
"""

from __future__ import annotations

import numpy as np

__all__ = ["sat_overlap", "outside_lot", "boxes_overlap_np", "box_outside_lot_np"]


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
