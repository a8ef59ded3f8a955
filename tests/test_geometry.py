"""Geometry: boxes, separating axes, ray casts, point tests — against the NumPy reference."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import reference as ref
from jaxpark import geometry as g

f32 = lambda a: jnp.asarray(a, jnp.float32)
overlap = jax.jit(g.boxes_overlap)
outside = jax.jit(g.box_outside_lot)
ray_box = jax.jit(g.ray_box_distance)
inside_box = jax.jit(g.box_inside_box)
in_box = jax.jit(g.points_in_box)


def box(x, y, yaw, l, w):
    return np.array([x, y, yaw, l, w], np.float64)


# ----------------------------------------------------------------------------------------------
# Hand-made collision cases.

@pytest.mark.parametrize("a,b,expected", [
    # touching edge to edge (zero gap) is not a collision
    (box(0, 0, 0, 2, 2), box(2, 0, 0, 2, 2), False),
    (box(0, 0, 0, 2, 2), box(0, 2, 0, 2, 2), False),
    (box(0, 0, 0, 4, 2), box(0, -1.5, 0, 4, 1), False),
    (box(0, 0, 0, 2, 2), box(2, 2, 0, 2, 2), False),          # corner to corner
    (box(0, 0, 0, 2, 2), box(-2, 0, math.pi, 2, 2), False),   # touching, flipped heading
    # overlapping
    (box(0, 0, 0, 2, 2), box(1.9, 0, 0, 2, 2), True),
    (box(0, 0, 0, 2, 2), box(1.0, 1.0, 0, 2, 2), True),
    (box(0, 0, 0, 4, 0.2), box(0, 0, math.pi / 2, 4, 0.2), True),   # a cross: no corner inside the other
    # rotated
    (box(0, 0, math.pi / 4, 2, 2), box(2.3, 0, 0, 2, 2), True),      # diamond tip reaches x = 1.414
    (box(0, 0, math.pi / 4, 2, 2), box(2.5, 0, 0, 2, 2), False),     # tip at 1.414 < 1.5
    (box(0, 0, 0.3, 4, 1), box(0.5, 1.2, -0.4, 3, 0.5), True),
    # contained (no edges cross)
    (box(5, 5, 0.2, 10, 10), box(5.5, 4.5, 1.0, 1, 0.5), True),
    (box(5.5, 4.5, 1.0, 1, 0.5), box(5, 5, 0.2, 10, 10), True),
    (box(0, 0, 0, 2, 2), box(0, 0, 0, 2, 2), True),                 # identical
    # far
    (box(0, 0, 0, 2, 2), box(50, -30, 1.0, 3, 1), False),
    (box(0, 0, 0.7, 4, 1.7), box(4.5, 3.0, 0.7, 4, 1.7), False),
])
def test_collision_cases(a, b, expected):
    assert bool(overlap(f32(a), f32(b))) is expected
    assert bool(overlap(f32(b), f32(a))) is expected
    assert bool(ref.boxes_overlap(a, b)) is expected


def test_rotated_small_gap_and_small_penetration():
    """Touching in float32 is ambiguous for rotated boxes; 1 mm either side is not."""
    yaw = 0.6
    u = np.array([math.cos(yaw), math.sin(yaw)])
    for gap, expected in ((1e-3, False), (-1e-3, True)):
        centre = (4.0 + gap) * u            # lengths 4 and 4 along the common heading
        a = box(0, 0, yaw, 4, 1.5)
        b = box(centre[0], centre[1], yaw, 4, 1.0)
        assert bool(overlap(f32(a), f32(b))) is expected
        assert bool(ref.boxes_overlap(a, b)) is expected


def _random_boxes(rng, n, span=6.0):
    return np.c_[rng.uniform(-span, span, (n, 2)), rng.uniform(-4, 4, n), rng.uniform(0.1, 5.0, (n, 2))]


def test_sat_matches_reference_on_random_pairs():
    rng = np.random.default_rng(1)
    n = 20000
    a = _random_boxes(rng, n, 3.0)
    b = _random_boxes(rng, n, 3.0)
    a32, b32 = a.astype(np.float32), b.astype(np.float32)
    got = np.asarray(overlap(f32(a32), f32(b32)))
    depth = ref.overlap_depth(a32.astype(np.float64), b32.astype(np.float64))
    decided = np.abs(depth) > 1e-4         # leave float32 ties out
    assert decided.mean() > 0.99
    want = depth > 0
    assert 0.2 < want.mean() < 0.8        # a real mix of both answers
    bad = np.flatnonzero(decided & (got != want))
    assert bad.size == 0, f"{bad.size} disagreements, e.g. a={a32[bad[0]]}, b={b32[bad[0]]}, depth={depth[bad[0]]}"
    # symmetric
    np.testing.assert_array_equal(got, np.asarray(overlap(f32(b32), f32(a32))))


def test_numpy_and_jax_paths_agree():
    """The geometry runs on NumPy inputs too (host-side checks); both paths give the same answers."""
    rng = np.random.default_rng(12)
    a = _random_boxes(rng, 5000, 3.0).astype(np.float32)
    b = _random_boxes(rng, 5000, 3.0).astype(np.float32)
    depth = ref.overlap_depth(a.astype(np.float64), b.astype(np.float64))
    ok = np.abs(depth) > 1e-4
    np_result = g.boxes_overlap(a, b)
    assert isinstance(np_result, np.ndarray)
    np.testing.assert_array_equal(np_result[ok], np.asarray(overlap(f32(a), f32(b)))[ok])
    np.testing.assert_array_equal(np_result[ok], (depth > 0)[ok])
    np.testing.assert_allclose(g.box_corners(a), np.asarray(jax.jit(g.box_corners)(f32(a))), atol=1e-5)
    shifted = a + np.float32([8, 8, 0, 0, 0])
    margin = np.abs(ref.wall_margin(ref.box_corners(shifted.astype(np.float64)), 20.0, 20.0))
    ok = margin > 1e-4
    out = g.box_outside_lot(shifted, 20.0, 20.0)
    np.testing.assert_array_equal(out[ok], np.asarray(outside(f32(shifted), f32(20.0), f32(20.0)))[ok])


def test_box_corners_match_reference():
    rng = np.random.default_rng(2)
    boxes = _random_boxes(rng, 500).astype(np.float32)
    got = np.asarray(jax.jit(g.box_corners)(f32(boxes)))
    np.testing.assert_allclose(got, ref.box_corners(boxes.astype(np.float64)), atol=1e-5)
    # counter-clockwise: positive signed area l * w
    c = got.astype(np.float64)
    area = 0.5 * np.sum(c[:, :, 0] * np.roll(c[:, :, 1], -1, 1) - np.roll(c[:, :, 0], -1, 1) * c[:, :, 1], axis=1)
    np.testing.assert_allclose(area, boxes[:, 3] * boxes[:, 4], rtol=1e-4)


def test_points_in_box_matches_reference():
    rng = np.random.default_rng(3)
    boxes = _random_boxes(rng, 4000).astype(np.float32)
    pts = (boxes[:, :2] + rng.uniform(-3, 3, (4000, 2))).astype(np.float32)
    got = np.asarray(in_box(f32(pts[:, 0]), f32(pts[:, 1]), f32(boxes)))
    b64 = boxes.astype(np.float64)
    want = ref.points_in_box(pts[:, 0].astype(np.float64), pts[:, 1].astype(np.float64), b64)
    # distance of each point from the boundary, to skip float32 ties
    c, s = np.cos(b64[:, 2]), np.sin(b64[:, 2])
    rx, ry = pts[:, 0] - b64[:, 0], pts[:, 1] - b64[:, 1]
    margin = np.minimum(np.abs(np.abs(rx * c + ry * s) - b64[:, 3] / 2), np.abs(np.abs(-rx * s + ry * c) - b64[:, 4] / 2))
    ok = margin > 1e-4
    assert 0.1 < want[ok].mean() < 0.9
    np.testing.assert_array_equal(got[ok], want[ok])
    # boundary counts as inside
    assert bool(in_box(f32(1.0), f32(0.0), f32([0, 0, 0, 2, 2])))


def test_box_inside_box():
    spot = f32([10, 2.5, math.pi / 2, 4, 2])
    assert bool(inside_box(f32([10, 2.5, math.pi / 2, 3.57, 1.63]), spot))
    assert not bool(inside_box(f32([10, 2.8, math.pi / 2, 3.57, 1.63]), spot))
    assert not bool(inside_box(f32([10, 2.5, math.pi / 2 + 0.3, 3.57, 1.63]), spot))
    # random pairs against the reference (all four corners in the outer box), float32 ties left out
    rng = np.random.default_rng(7)
    n = 4000
    outer = np.c_[rng.uniform(-2, 2, (n, 2)), rng.uniform(-4, 4, n), rng.uniform(2.0, 5.0, (n, 2))].astype(np.float32)
    inner = np.c_[outer[:, :2] + rng.uniform(-1, 1, (n, 2)), outer[:, 2] + rng.normal(0, 0.2, n),
                  outer[:, 3:] * rng.uniform(0.3, 1.0, (n, 2))].astype(np.float32)
    got = np.asarray(inside_box(f32(inner), f32(outer)))
    o64, c = outer.astype(np.float64), ref.box_corners(inner.astype(np.float64))
    want = np.all(ref.points_in_box(c[..., 0], c[..., 1], o64[:, None, :]), axis=1)
    cs, sn = np.cos(o64[:, 2])[:, None], np.sin(o64[:, 2])[:, None]
    rx, ry = c[..., 0] - o64[:, :1], c[..., 1] - o64[:, 1:2]
    margin = np.minimum(np.abs(np.abs(rx * cs + ry * sn) - o64[:, 3:4] / 2),
                        np.abs(np.abs(-rx * sn + ry * cs) - o64[:, 4:5] / 2)).min(1)
    ok = margin > 1e-4
    assert 0.2 < want[ok].mean() < 0.8
    np.testing.assert_array_equal(got[ok], want[ok])


# ----------------------------------------------------------------------------------------------
# Ray casts.

def test_ray_box_distance_matches_reference():
    rng = np.random.default_rng(4)
    n = 20000
    boxes = np.c_[rng.uniform(-5, 5, (n, 2)), rng.uniform(-4, 4, n), rng.uniform(0.2, 4.0, (n, 2))].astype(np.float32)
    origins = (boxes[:, :2] + rng.uniform(-5, 5, (n, 2))).astype(np.float32)
    ang = rng.uniform(-math.pi, math.pi, n)
    dirs = np.c_[np.cos(ang), np.sin(ang)].astype(np.float32)
    got = np.asarray(ray_box(f32(origins[:, 0]), f32(origins[:, 1]), f32(dirs[:, 0]),
                                                 f32(dirs[:, 1]), f32(boxes)), np.float64)
    o, d, b = origins.astype(np.float64), dirs.astype(np.float64), boxes.astype(np.float64)
    want = ref.ray_box_distance(o[:, 0], o[:, 1], d[:, 0], d[:, 1], b)
    hit_got, hit_want = np.isfinite(got), np.isfinite(want)
    # grazing rays (passing within 1e-4 of a corner) may go either way in float32
    corners = ref.box_corners(b)
    rel = corners - o[:, None, :]
    perp = np.abs(rel[..., 0] * d[:, None, 1] - rel[..., 1] * d[:, None, 0]).min(1)
    clear = perp > 1e-4
    assert 0.1 < hit_want.mean() < 0.9
    np.testing.assert_array_equal(hit_got[clear], hit_want[clear])
    both = hit_got & hit_want
    np.testing.assert_allclose(got[both], want[both], atol=1e-4)
    inside = ref.points_in_box(o[:, 0], o[:, 1], b)
    assert inside.sum() > 50 and np.all(got[inside & clear] == 0.0)


def test_ray_box_axis_aligned_exact():
    b = f32([5.0, 0.0, 0.0, 2.0, 2.0])
    assert float(ray_box(f32(0.0), f32(0.0), f32(1.0), f32(0.0), b)) == pytest.approx(4.0)
    assert float(ray_box(f32(0.0), f32(0.0), f32(-1.0), f32(0.0), b)) == math.inf
    assert float(ray_box(f32(0.0), f32(3.0), f32(1.0), f32(0.0), b)) == math.inf
    assert float(ray_box(f32(5.0), f32(0.5), f32(0.0), f32(1.0), b)) == 0.0


def test_ray_wall_distance_matches_reference():
    rng = np.random.default_rng(5)
    n = 5000
    o = rng.uniform(0.01, 19.99, (n, 2)).astype(np.float32)
    ang = rng.uniform(-math.pi, math.pi, n)
    ang[:8] = [0, math.pi / 2, math.pi, -math.pi / 2, math.pi / 4, 3 * math.pi / 4, -math.pi / 4, -3 * math.pi / 4]
    d = np.c_[np.cos(ang), np.sin(ang)].astype(np.float32)
    got = np.asarray(jax.jit(g.ray_wall_distance)(f32(o[:, 0]), f32(o[:, 1]), f32(d[:, 0]), f32(d[:, 1]),
                                                  f32(20.0), f32(20.0)), np.float64)
    o64, d64 = o.astype(np.float64), d.astype(np.float64)
    want = ref.ray_wall_distance(o64[:, 0], o64[:, 1], d64[:, 0], d64[:, 1], 20.0, 20.0)
    np.testing.assert_allclose(got, want, atol=2e-4)
    # the end point lies on the border
    end = o64 + got[:, None] * d64
    on_border = np.min(np.abs(np.c_[end, 20.0 - end]), axis=1)
    assert np.all(on_border < 1e-3)


# ----------------------------------------------------------------------------------------------
# Lot border and angles.

def test_box_outside_lot():
    lot = (f32(20.0), f32(20.0))
    inside = f32([[10, 10, 0.3, 4, 2], [2, 1, 0, 4, 2], [18, 19, 0, 4, 2], [1.0001, 10, math.pi, 2, 4], [1.001, 10, math.pi / 2, 4, 2]])
    # touching the wall (corner exactly on the border) is still inside
    assert not np.any(np.asarray(outside(inside, *lot)))
    outside_boxes = f32([[1.9, 10, 0, 4, 2], [10, 0.9, 0, 4, 2], [19, 10, 0.0, 2.1, 1], [10, 19.5, 0.4, 1, 1],
                   [1.2, 1.2, math.pi / 4, 2, 2], [-5, 10, 0, 1, 1], [10, 25, 0, 1, 1]])
    assert np.all(np.asarray(outside(outside_boxes, *lot)))
    rng = np.random.default_rng(6)
    boxes = np.c_[rng.uniform(-1, 21, (5000, 2)), rng.uniform(-4, 4, 5000), rng.uniform(0.1, 5, (5000, 2))].astype(np.float32)
    got = np.asarray(outside(f32(boxes), *lot))
    want = ref.box_outside_lot(boxes.astype(np.float64), 20.0, 20.0)
    margin = np.abs(ref.wall_margin(ref.box_corners(boxes.astype(np.float64)), 20.0, 20.0))
    ok = margin > 1e-4
    assert 0.2 < want.mean() < 0.9
    np.testing.assert_array_equal(got[ok], want[ok])


def test_wrap_angle_range():
    a = np.linspace(-20, 20, 10001).astype(np.float32)
    wrap = jax.jit(g.wrap_angle)
    w = np.asarray(wrap(f32(a)), np.float64)
    assert np.all(w > -math.pi) and np.all(w <= math.pi + 1e-6)
    np.testing.assert_allclose(np.cos(w), np.cos(a.astype(np.float64)), atol=2e-5)
    ends = np.asarray(wrap(f32([math.pi, -math.pi, 3 * math.pi])))
    np.testing.assert_allclose(ends, math.pi, rtol=1e-6)
    assert g.wrap_angle(-math.pi) == pytest.approx(math.pi)       # NumPy / Python path too


def test_static_map_hits_is_walls_or_boxes_grown_like_the_reference():
    """StaticMap.hits: a footprint grown by ``grow`` on every side leaves the lot or overlaps a
    masked box (the reference's SAT and wall test), on NumPy and JAX arrays alike."""
    rng = np.random.default_rng(3)
    boxes = np.stack([rng.uniform(0, 20, 6), rng.uniform(0, 20, 6), rng.uniform(-3, 3, 6),
                      rng.uniform(0.3, 3, 6), rng.uniform(0.3, 3, 6)], -1)
    mask = np.array([True, True, True, True, False, True])
    static_map = g.StaticMap(np.array([20.0, 20.0]), boxes, mask, np.zeros((0, 4, 2)), np.zeros((0,), bool))
    feet = np.stack([rng.uniform(-1, 21, 400), rng.uniform(-1, 21, 400), rng.uniform(-3, 3, 400),
                     np.full(400, 3.57), np.full(400, 1.63)], -1)
    for grow in (0.0, 0.06, 0.5):
        grown = feet.copy()
        grown[:, 3:5] += 2 * grow
        want = np.array([ref.box_outside_lot(f, 20.0, 20.0) or any(ref.boxes_overlap(f, b) for b in boxes[mask])
                         for f in grown])
        np.testing.assert_array_equal(static_map.hits(feet, grow), want)
        jax_map = g.StaticMap(*(jnp.asarray(a) for a in static_map[:5]))
        np.testing.assert_array_equal(np.asarray(jax.jit(jax_map.hits)(jnp.asarray(feet, jnp.float32), grow)), want)
    assert 50 < int(want.sum()) < 350         # both outcomes are exercised
