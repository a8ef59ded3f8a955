"""Polygon obstacles: exact geometry against Shapely, the sensors and the env's collision on
polygons, the ``jaxpark-cases/2`` format and its errors."""

from __future__ import annotations

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxpark
from jaxpark import geometry, sensors
from jaxpark.cases import CaseError, load_cases, polygon_arrays, polygon_vertices, save_cases

import casekit

shapely = pytest.importorskip("shapely")
from shapely.geometry import LineString, Point, Polygon  # noqa: E402


def random_polygon(rng, n_max=10):
    """A random simple polygon (star-shaped, so often non-convex) as ``f64[n, 2]``."""
    while True:
        n = int(rng.integers(3, n_max + 1))
        angles = np.sort(rng.uniform(0.0, 2 * np.pi, n))
        radii = rng.uniform(0.2, 3.0, n)
        pts = np.stack([radii * np.cos(angles), radii * np.sin(angles)], axis=1) + rng.uniform(-2, 2, 2)
        if rng.random() < 0.5:
            pts = pts[::-1]  # either orientation
        if Polygon(pts).is_valid and Polygon(pts).area > 1e-3:
            return pts


def random_box(rng):
    return np.array([rng.uniform(-3, 3), rng.uniform(-3, 3), rng.uniform(-np.pi, np.pi),
                     rng.uniform(0.05, 4.0), rng.uniform(0.01, 2.0)])


def test_box_polygon_overlap_matches_shapely_on_random_polygons():
    rng = np.random.default_rng(0)
    boxes, polys, expected = [], [], []
    for _ in range(2000):
        pts, box = random_polygon(rng), random_box(rng)
        boxes.append(box)
        polys.append(geometry.pad_polygon(pts, 12))
        expected.append(Polygon(pts).intersection(Polygon(geometry.box_corners(box))).area > 1e-9)
    boxes, polys, expected = np.array(boxes), np.array(polys), np.array(expected)
    assert 0.2 < expected.mean() < 0.8  # both outcomes are well represented
    np.testing.assert_array_equal(geometry.box_polygon_overlap(boxes, polys), expected)   # NumPy, float64
    got = jax.jit(geometry.box_polygon_overlap)(jnp.asarray(boxes, jnp.float32), jnp.asarray(polys, jnp.float32))
    # float32 may flip cases within rounding of contact; none of these is that close.
    assert np.mean(np.asarray(got) != expected) < 2e-3


def test_touching_does_not_overlap_and_any_penetration_does():
    square = geometry.pad_polygon([[0, 0], [1, 0], [1, 1], [0, 1]], 6)
    touching = np.array([1.5, 0.5, 0.0, 1.0, 0.5])          # its left side on the square's right edge
    assert not geometry.box_polygon_overlap(touching, square)
    assert geometry.box_polygon_overlap(touching - np.array([1e-3, 0, 0, 0, 0]), square)
    corner = np.array([1.5, 1.5, 0.0, 1.0, 1.0])            # its corner on the square's corner (1, 1)
    assert not geometry.box_polygon_overlap(corner, square)
    assert geometry.box_polygon_overlap(corner - np.array([1e-3, 1e-3, 0, 0, 0]), square)
    diamond = np.array([1.0 + 0.5 * np.sqrt(2), 0.5, np.pi / 4, 1.0, 1.0])   # a corner on the right edge
    assert not geometry.box_polygon_overlap(diamond + np.array([1e-9, 0, 0, 0, 0]), square)
    assert geometry.box_polygon_overlap(diamond - np.array([1e-3, 0, 0, 0, 0]), square)


def test_slivers_and_containment():
    sliver = geometry.pad_polygon([[0, 0], [5, 0], [5, 0.01], [0, 0.01]], 4)     # 0.01 m thick
    assert geometry.box_polygon_overlap(np.array([2.5, 0.0, 0.3, 1.0, 0.4]), sliver)     # across it
    assert not geometry.box_polygon_overlap(np.array([2.5, 0.211, 0.0, 1.0, 0.4]), sliver)  # 1 mm above
    big = geometry.pad_polygon([[-10, -10], [10, -10], [10, 10], [-10, 10]], 4)
    assert geometry.box_polygon_overlap(np.array([0.0, 0.0, 0.4, 1.0, 1.0]), big)   # box wholly inside
    tiny = geometry.pad_polygon([[0, 0], [0.1, 0], [0.05, 0.1]], 4)
    assert geometry.box_polygon_overlap(np.array([0.0, 0.0, 0.0, 3.0, 3.0]), tiny)  # polygon wholly inside
    # A non-convex "U": a box in the notch touches nothing.
    u_shape = geometry.pad_polygon([[0, 0], [3, 0], [3, 3], [2, 3], [2, 1], [1, 1], [1, 3], [0, 3]], 8)
    assert not geometry.box_polygon_overlap(np.array([1.5, 2.0, 0.0, 0.9, 1.5]), u_shape)
    assert geometry.box_polygon_overlap(np.array([1.5, 2.0, 0.0, 1.1, 1.5]), u_shape)


def test_points_in_polygon_and_ray_distance_match_shapely():
    rng = np.random.default_rng(1)
    for _ in range(200):
        pts = random_polygon(rng)
        shape = Polygon(pts)
        poly = geometry.pad_polygon(pts, 12)
        px, py = rng.uniform(-5, 5, 50), rng.uniform(-5, 5, 50)
        inside = geometry.points_in_polygon(px, py, poly)
        expected = np.array([shape.contains(Point(x, y)) for x, y in zip(px, py)])
        np.testing.assert_array_equal(inside, expected)
        ox, oy = rng.uniform(-6, 6, 2)
        angle = rng.uniform(-np.pi, np.pi)
        d = float(geometry.ray_polygon_distance(ox, oy, np.cos(angle), np.sin(angle), poly))
        ray = LineString([(ox, oy), (ox + 50 * np.cos(angle), oy + 50 * np.sin(angle))])
        if shape.contains(Point(ox, oy)):
            assert d == 0.0
            continue
        hit = ray.intersection(shape.exterior)
        ref = Point(ox, oy).distance(hit) if not hit.is_empty else np.inf
        assert d == pytest.approx(ref, abs=1e-9)


def test_polygon_is_simple_matches_shapely():
    rng = np.random.default_rng(2)
    for _ in range(500):
        pts = rng.uniform(-3, 3, (int(rng.integers(3, 8)), 2))
        assert geometry.polygon_is_simple(pts) == (Polygon(pts).is_valid and Polygon(pts).area > 1e-12)
    assert not geometry.polygon_is_simple([[0, 0], [1, 1], [1, 0], [0, 1]])    # a bow tie
    assert not geometry.polygon_is_simple([[0, 0], [1, 0], [2, 0]])            # no area
    padded = geometry.pad_polygon([[0, 0], [2, 0], [0, 2]], 7)
    np.testing.assert_array_equal(polygon_vertices(padded), [[0, 0], [2, 0], [0, 2]])


def test_sensors_see_polygons_as_shapely_does():
    rng = np.random.default_rng(3)
    polys = [random_polygon(rng) + np.array([10.0, 10.0]) + rng.uniform(-5, 5, 2) for _ in range(4)]
    arr, mask = polygon_arrays(polys, max_polygons=6)
    shapes = [Polygon(p) for p in polys]
    lot = np.array([20.0, 20.0], np.float32)
    ox, oy, yaw = 10.0, 10.0, 0.3
    while any(s.contains(Point(ox, oy)) for s in shapes):
        ox, oy = rng.uniform(3, 17, 2)
    empty_boxes, no_mask = jnp.zeros((0, 5)), jnp.zeros((0,), bool)
    ranges = sensors.lidar(ox, oy, yaw, empty_boxes, no_mask, lot, 90, 10.0, 0.0, jax.random.key(0),
                           jnp.asarray(arr), jnp.asarray(mask))
    border = Polygon([(0, 0), (20, 0), (20, 20), (0, 20)]).exterior
    for i, r in enumerate(np.asarray(ranges)):
        a = yaw + 2 * np.pi * i / 90
        ray = LineString([(ox, oy), (ox + 10 * np.cos(a), oy + 10 * np.sin(a))])
        ref = min([Point(ox, oy).distance(ray.intersection(g)) for g in [s.exterior for s in shapes] + [border]
                   if not ray.intersection(g).is_empty] + [10.0])
        assert r == pytest.approx(ref, abs=1e-4)
    grid = np.asarray(sensors.occupancy_grid(ox, oy, yaw, empty_boxes, no_mask, lot, 16, 0.75,
                                             jnp.asarray(arr), jnp.asarray(mask)))
    forward, left = sensors.grid_lattice(16)
    cx = ox + 0.75 * (forward * np.cos(yaw) - left * np.sin(yaw))
    cy = oy + 0.75 * (forward * np.sin(yaw) + left * np.cos(yaw))
    expected = np.array([[any(s.contains(Point(x, y)) for s in shapes) or not (0 <= x <= 20 and 0 <= y <= 20)
                          for x, y in zip(rx, ry)] for rx, ry in zip(cx, cy)])
    assert expected.sum() > 5
    np.testing.assert_array_equal(grid.astype(bool), expected)


def _polygon_case(polygons, start=(4.0, 8.0, 0.0)):
    case = casekit.case_dict(start={"x": start[0], "y": start[1], "yaw": start[2]})
    case["polygons"] = [{"vertices": p} for p in polygons]
    return case


def test_polygon_cases_round_trip_and_collide_in_the_env(tmp_path):
    wall = [[9.0, 6.0], [9.6, 6.0], [9.6, 10.0], [9.3, 8.0], [9.0, 10.0]]      # non-convex, in the car's way
    path = casekit.write(tmp_path / "p.json", [_polygon_case([wall])], fmt="jaxpark-cases/2")
    case = load_cases(path)[0]
    assert case.capacity[2:] == (1, 5) and bool(case.polygon_mask[0])
    save_cases(tmp_path / "again.json", [case])
    assert json.loads((tmp_path / "again.json").read_text())["format"] == "jaxpark-cases/2"
    again = load_cases(tmp_path / "again.json")[0]
    np.testing.assert_allclose(np.asarray(again.polygons), np.asarray(case.polygons))
    env = jaxpark.make("perpendicular", lidar_noise=0.0)
    state = env.reset_to(case, jax.random.key(0))
    assert float(state.info["lidar"][0]) == pytest.approx(9.0 - float(case.car.footprint(4.0, 8.0, 0.0)[0]), abs=1e-4)
    step = jax.jit(env.step)
    for _ in range(60):
        state = step(state, jnp.array([0.0, 1.0]))
        if bool(state.done):
            break
    front = float(case.car.wheelbase) + float(case.car.length - case.car.wheelbase - case.car.rear_overhang)
    assert bool(state.info["collision"]) and 9.0 < float(state.vehicle.x) + front < 9.3
    # Boxes-only files are still written as (and read from) version 1.
    save_cases(tmp_path / "boxes.json", [load_cases(casekit.write(tmp_path / "b.json", [casekit.case_dict()]))[0]])
    assert json.loads((tmp_path / "boxes.json").read_text())["format"] == "jaxpark-cases/1"


@pytest.mark.parametrize("polygon, field, words", [
    ([[0, 0], [1, 1], [1, 0], [0, 1]], "polygons[0].vertices", "not a simple polygon"),
    ([[0, 0], [1, 1]], "polygons[0].vertices", "3 to 16 vertices"),
    ([[0, 0], [1, 0], [1, "a"]], "polygons[0].vertices[2]", "pair of numbers"),
    ([[0, 0], [1, 0], [1, 1, 2]], "polygons[0].vertices[2]", "pair of numbers"),
    ([[9, 1], [11, 1], [11, 4], [9, 4]], "spot", "polygons[0]"),
    ([[3, 7], [6, 7], [6, 9], [3, 9]], "start", "polygons[0]"),
])
def test_bad_polygons_are_refused_with_file_case_and_field(tmp_path, polygon, field, words):
    path = casekit.write(tmp_path / "bad.json", [_polygon_case([polygon])], fmt="jaxpark-cases/2")
    with pytest.raises(CaseError) as e:
        load_cases(path)
    msg = str(e.value)
    assert str(path) in msg and "perp-001" in msg and f"'{field}'" in msg and words in msg


def test_polygons_need_version_2(tmp_path):
    path = casekit.write(tmp_path / "v1.json", [_polygon_case([[[1, 1], [2, 1], [2, 2]]])], fmt="jaxpark-cases/1")
    with pytest.raises(CaseError, match="'polygons': needs format 'jaxpark-cases/2'"):
        load_cases(path)
    many = [[float(np.cos(a)) + 15, float(np.sin(a)) + 15] for a in np.linspace(0, 6, 20)]
    path = casekit.write(tmp_path / "many.json", [_polygon_case([many])], fmt="jaxpark-cases/2")
    with pytest.raises(CaseError, match="3 to 16 vertices, got 20"):
        load_cases(path)
    assert load_cases(path, max_vertices=20)[0].capacity[3] == 20
