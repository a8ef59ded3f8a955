"""Random parking lots for the paper's three scenarios, as pure jittable ``key -> Case`` functions.

Every lot is built in a canonical frame (the parking row along the bottom wall), then turned by a
random multiple of 90 degrees about the lot centre (square lots) and mirrored at random, so a
policy sees spots on every side. Starts are collision-free by construction where possible; as a
last guarantee any obstacle that would overlap the start footprint or the spot is removed, so a
generated lot *always* starts collision-free and leaves the spot free.

- ``perpendicular``: a row of bays along one wall, neighbour cars in the adjacent bays with a
  2.2-2.8 m gap around the spot, a second row across the aisle, the start in the aisle.
- ``parallel``: cars along the curb with a gap of 1.35-1.6 car lengths around the spot, cars on the
  far curb, the start in the lane.
- ``mixed``: a bay or a curb spot (half each), pillars and cones, now and then pedestrian-sized
  moving boxes (0.4-1.2 m/s), and a start anywhere free in the lot.
- ``tpcap``: lots in the spirit of the TPCAP benchmark (:mod:`jaxpark.tpcap`), made of polygons:
  a marked perpendicular bay or curb gap sized for the car among parked cars drawn as jittered,
  slightly turned quadrilaterals, kerb slabs, a notched (non-convex) kerb behind the row, parked
  cars on the far side, and convex, star-shaped and L-shaped islands and pillars in the open
  middle; the row is tilted by up to 6 degrees; the start is anywhere free, at least 4 m from the
  spot, at any heading. It uses the lot size it is given (TPCAP lots are 16-54 m; the shipped
  ``configs/sac_tpcap.yaml`` uses 28 x 28 m). Validity is guaranteed as for the others: every
  neighbour is placed by construction outside the spot (its extent along the row, grown by the
  largest vertex jitter, chained away from the spot's edge), and as a last guarantee any polygon
  or box that overlaps the (inflated) start footprint or the spot is removed.
"""

from __future__ import annotations

import math
from typing import Callable

import jax
import jax.numpy as jnp

from jaxpark import geometry
from jaxpark.cases import Case, pad_case
from jaxpark.vehicle import Car

SPOT_LENGTH, SPOT_WIDTH = 4.0, 2.0
WALL_MARGIN = 0.3
#: Obstacle capacity each generator fills: (static boxes, moving boxes) or, for a scenario with
#: polygons, (static boxes, moving boxes, polygons, vertices per polygon).
CAPACITY = {"perpendicular": (12, 0), "parallel": (10, 0), "mixed": (18, 4), "tpcap": (2, 0, 19, 8)}
#: The paper's three scenarios (what the adapters, make_cases and the benchmarks iterate over).
PAPER_SCENARIOS = ("perpendicular", "parallel", "mixed")
SCENARIOS = PAPER_SCENARIOS
#: Every registered generator, the polygon ones included.
ALL_SCENARIOS = tuple(CAPACITY)


class _Draws:
    """Hands out slices of one vector of uniform draws, so a whole lot costs one PRNG call.

    (Dozens of small ``jax.random`` calls, each with its own key split, made lot sampling the most
    expensive part of an auto-resetting step on CPU.)
    """

    def __init__(self, key, n: int):
        self.values = jax.random.uniform(key, (n,), jnp.float32)
        self.used = 0

    def uniform(self, low=0.0, high=1.0, shape=()):
        size = math.prod(shape)
        if self.used + size > self.values.shape[0]:
            raise RuntimeError(f"lot generator needs more than {self.values.shape[0]} random draws")
        u = self.values[self.used:self.used + size].reshape(shape)
        self.used += size
        return low + (high - low) * u

    def bernoulli(self, p, shape=()):
        return self.uniform(shape=shape) < p

    def flip(self, shape=()):
        """Random 0 or pi headings."""
        return jnp.pi * self.bernoulli(0.5, shape).astype(jnp.float32)

    def car_sizes(self, n):
        return self.uniform(3.6, 4.7, (n,)), self.uniform(1.65, 1.9, (n,))


def _chain_offsets(first_gap, lengths, gaps):
    """Centre offsets of boxes chained away from a gap: the first at ``first_gap + l0 / 2``, the
    next ones after ``gaps[1:]`` of free space each."""
    gaps = gaps.at[0].set(0.0)
    edges = first_gap + jnp.cumsum(gaps + lengths) - lengths
    return edges + 0.5 * lengths


def _far_row(d: _Draws, lot, n, across_row: bool):
    """Parked cars along the top wall: nose-to-wall bays (``across_row``) or a curb line."""
    length, width = d.car_sizes(n)
    along, deep = (width, length) if across_row else (length, width)
    gaps = d.uniform(0.6, 2.4 if across_row else 1.4, (n,))
    x = d.uniform(0.5, 2.5) + _chain_offsets(0.0, along, gaps)
    y = lot[1] - WALL_MARGIN - 0.5 * deep
    yaw = (-0.5 * jnp.pi if across_row else 0.0) + d.flip((n,))
    return geometry.make_box(x, y, yaw, length, width), d.bernoulli(0.55, (n,))


def _bay_row(d: _Draws, lot):
    """Spot and neighbours of a perpendicular row along the bottom wall; returns spot, boxes, mask."""
    spot_x = d.uniform(4.5, lot[0] - 4.5)
    spot_y = WALL_MARGIN + 0.5 * SPOT_LENGTH + d.uniform(0.0, 0.3)
    spot_yaw = 0.5 * jnp.pi + d.flip()          # reverse in (face the aisle) or nose in
    spot = geometry.make_box(spot_x, spot_y, spot_yaw, SPOT_LENGTH, SPOT_WIDTH)
    length, width = d.car_sizes(6)
    gap, pitch = d.uniform(2.2, 2.8), d.uniform(2.5, 2.9)
    rank = jnp.array([0, 1, 2, 0, 1, 2], jnp.float32)
    side = jnp.array([1, 1, 1, -1, -1, -1], jnp.float32)
    x = spot_x + side * (0.5 * gap + 0.5 * width + rank * pitch)
    y = WALL_MARGIN + 0.5 * length + d.uniform(0.0, 0.3, (6,))
    yaw = 0.5 * jnp.pi + d.flip((6,)) + jnp.deg2rad(d.uniform(-2.0, 2.0, (6,)))
    present = d.bernoulli(jnp.where(rank == 0, 0.85, 0.7), (6,))
    return spot, geometry.make_box(x, y, yaw, length, width), present


def _curb_row(d: _Draws, car: Car, lot):
    """Spot and neighbours of a parallel curb along the bottom wall; returns spot, boxes, mask."""
    spot_x = d.uniform(6.0, lot[0] - 6.0)
    spot_y = WALL_MARGIN + 0.5 * SPOT_WIDTH + d.uniform(0.0, 0.2)
    spot = geometry.make_box(spot_x, spot_y, d.flip(), SPOT_LENGTH, SPOT_WIDTH)
    gap = d.uniform(1.35, 1.6) * jnp.maximum(car.length, SPOT_LENGTH / 1.35)
    length, width = d.car_sizes(6)
    gaps = d.uniform(0.7, 1.5, (6,))
    yaw = d.flip((6,)) + jnp.deg2rad(d.uniform(-2.0, 2.0, (6,)))
    # Chain the cars by their extent along the curb, so a slight turn never eats into the gap.
    extent = length * jnp.abs(jnp.cos(yaw)) + width * jnp.abs(jnp.sin(yaw))
    ahead = _chain_offsets(0.5 * gap, extent[:3], gaps[:3])
    behind = _chain_offsets(0.5 * gap, extent[3:], gaps[3:])
    x = spot_x + jnp.concatenate([ahead, -behind])
    y = WALL_MARGIN + 0.5 * width + d.uniform(0.0, 0.15, (6,))
    present = d.bernoulli(jnp.array([0.9, 0.7, 0.7, 0.9, 0.7, 0.7]), (6,))
    return spot, geometry.make_box(x, y, yaw, length, width), present


def _transform(case: Case, d: _Draws) -> Case:
    """Turns the lot by k * 90 degrees about its centre (k in {0, 2} for non-square lots) and
    mirrors it left-right with probability 1/2."""
    quarter = jnp.floor(d.uniform(0.0, 4.0 - 1e-6))
    quarter = jnp.where(case.lot[0] == case.lot[1], quarter, 2.0 * jnp.floor(quarter / 2.0))
    angle = 0.5 * jnp.pi * quarter
    mirror = d.bernoulli(0.5)
    cx, cy = 0.5 * case.lot[0], 0.5 * case.lot[1]
    c, s = jnp.cos(angle), jnp.sin(angle)

    def pose(x, y, yaw):
        x = jnp.where(mirror, case.lot[0] - x, x)
        yaw = jnp.where(mirror, jnp.pi - yaw, yaw)
        return geometry.rotate_about(x, y, yaw, angle, cx, cy)

    def boxes(b):
        x, y, yaw = pose(b[..., 0], b[..., 1], b[..., 2])
        return jnp.stack([x, y, yaw, b[..., 3], b[..., 4]], axis=-1)

    polygons = case.polygons
    if polygons.shape[-3]:
        px, py, _ = pose(polygons[..., 0], polygons[..., 1], jnp.zeros_like(polygons[..., 0]))
        polygons = jnp.stack([px, py], axis=-1)
    vx = jnp.where(mirror, -case.moving[:, 5], case.moving[:, 5])
    vy = case.moving[:, 6]
    moving = jnp.concatenate([boxes(case.moving[:, :5]), jnp.stack([c * vx - s * vy, s * vx + c * vy], -1)], -1)
    return case.replace(start=jnp.stack(pose(*case.start)), spot=boxes(case.spot),
                        obstacles=boxes(case.obstacles), moving=moving, polygons=polygons)


def _inflate(box, margin):
    return box.at[..., 3:5].add(2.0 * margin)


def _clear_start_and_spot(case: Case, start_margin=0.2, moving_margin=1.0) -> Case:
    """Removes any obstacle that overlaps the (inflated) start footprint or the spot."""
    start_box = case.car.footprint(*case.start)
    static_hit = geometry.boxes_overlap(_inflate(start_box, start_margin), case.obstacles) | \
        geometry.boxes_overlap(case.spot, case.obstacles)
    moving_hit = geometry.boxes_overlap(_inflate(start_box, moving_margin), case.moving[:, :5]) | \
        geometry.boxes_overlap(_inflate(case.spot, 0.1), case.moving[:, :5])
    polygon_mask = case.polygon_mask
    if case.polygons.shape[-3]:
        polygon_hit = geometry.box_polygon_overlap(_inflate(start_box, start_margin), case.polygons) | \
            geometry.box_polygon_overlap(case.spot, case.polygons)
        polygon_mask = polygon_mask & ~polygon_hit
    return case.replace(obstacle_mask=case.obstacle_mask & ~static_hit,
                        moving_mask=case.moving_mask & ~moving_hit, polygon_mask=polygon_mask)


def _assemble(car, lot, start_center, start_yaw, spot, boxes, mask, moving, moving_mask, name) -> Case:
    sx, sy = car.rear_axle_from_center(start_center[0], start_center[1], start_yaw)
    inside = ~geometry.box_outside_lot(boxes, lot[0], lot[1])
    return Case(car=car, lot=lot, start=jnp.stack([sx, sy, geometry.wrap_angle(start_yaw)]), spot=spot,
                obstacles=boxes, obstacle_mask=mask & inside, moving=moving, moving_mask=moving_mask,
                scenario=name)


def _bounding_radius(car: Car):
    return 0.5 * jnp.hypot(car.length, car.width)


def perpendicular(key, car: Car, lot) -> Case:
    """A perpendicular-bay lot (12 static slots, no moving obstacles)."""
    d = _Draws(key, 96)
    spot, boxes, mask = _bay_row(d, lot)
    far, far_mask = _far_row(d, lot, 6, across_row=True)
    r = _bounding_radius(car) + 0.15
    # The bay rows reach at most WALL_MARGIN + 4.7 + 0.3 from each wall; start in between.
    low, high = WALL_MARGIN + 5.0 + r, lot[1] - WALL_MARGIN - 4.7 - r
    center = jnp.stack([d.uniform(1.0 + r, lot[0] - 1.0 - r), d.uniform(low, jnp.maximum(low, high))])
    yaw = d.flip() + jnp.deg2rad(d.uniform(-30.0, 30.0))
    case = _assemble(car, lot, center, yaw, spot, jnp.concatenate([boxes, far]), jnp.concatenate([mask, far_mask]),
                     jnp.zeros((0, 7)), jnp.zeros((0,), bool), "perpendicular")
    return _clear_start_and_spot(_transform(case, d))


def parallel(key, car: Car, lot) -> Case:
    """A parallel (curb) lot (10 static slots, no moving obstacles)."""
    d = _Draws(key, 80)
    spot, boxes, mask = _curb_row(d, car, lot)
    far, far_mask = _far_row(d, lot, 4, across_row=False)
    r = _bounding_radius(car) + 0.15
    low = WALL_MARGIN + 2.05 + r
    center = jnp.stack([d.uniform(1.0 + r, lot[0] - 1.0 - r), d.uniform(low, jnp.minimum(low + 4.0, lot[1] - 2.4 - r))])
    yaw = d.flip() + jnp.deg2rad(d.uniform(-20.0, 20.0))
    case = _assemble(car, lot, center, yaw, spot, jnp.concatenate([boxes, far]), jnp.concatenate([mask, far_mask]),
                     jnp.zeros((0, 7)), jnp.zeros((0,), bool), "parallel")
    return _clear_start_and_spot(_transform(case, d))


N_PILLARS, N_PEDESTRIANS, N_START_TRIES = 6, 4, 16


def mixed(key, car: Car, lot) -> Case:
    """A mixed lot: a bay or curb spot, pillars and cones, sometimes pedestrians (18 / 4 slots)."""
    d = _Draws(key, 256)
    bay_spot, bay_boxes, bay_mask = _bay_row(d, lot)
    curb_spot, curb_boxes, curb_mask = _curb_row(d, car, lot)
    use_bay = d.bernoulli(0.5)
    spot = jnp.where(use_bay, bay_spot, curb_spot)
    row = jnp.where(use_bay, bay_boxes, curb_boxes)
    row_mask = jnp.where(use_bay, bay_mask, curb_mask)
    far, far_mask = _far_row(d, lot, 6, across_row=True)
    # Pillars (0.4-0.8 m) and cones (0.3-0.4 m) in the open middle of the lot.
    size = jnp.where(d.bernoulli(0.5, (N_PILLARS,)), d.uniform(0.4, 0.8, (N_PILLARS,)), d.uniform(0.3, 0.4, (N_PILLARS,)))
    pillars = geometry.make_box(d.uniform(1.0, lot[0] - 1.0, (N_PILLARS,)), d.uniform(6.0, lot[1] - 5.5, (N_PILLARS,)),
                                d.uniform(-jnp.pi, jnp.pi, (N_PILLARS,)), size, size)
    pillar_mask = d.bernoulli(0.6, (N_PILLARS,)) & ~geometry.boxes_overlap(_inflate(spot, 1.0), pillars)
    # Pedestrians: 0.4-0.7 m boxes walking at 0.4-1.2 m/s; about one lot in three has any.
    ped_size = d.uniform(0.4, 0.7, (N_PEDESTRIANS,))
    heading = d.uniform(-jnp.pi, jnp.pi, (N_PEDESTRIANS,))
    speed = d.uniform(0.4, 1.2, (N_PEDESTRIANS,))
    peds = geometry.make_box(d.uniform(1.0, lot[0] - 1.0, (N_PEDESTRIANS,)), d.uniform(1.0, lot[1] - 1.0, (N_PEDESTRIANS,)),
                             heading, ped_size, ped_size)
    moving = jnp.concatenate([peds, jnp.stack([speed * jnp.cos(heading), speed * jnp.sin(heading)], -1)], -1)
    moving_mask = d.bernoulli(0.1, (N_PEDESTRIANS,))
    # Start: the first of several random poses anywhere in the open lot that is free.
    boxes = jnp.concatenate([row, far, pillars])
    mask = jnp.concatenate([row_mask, far_mask, pillar_mask])
    r = _bounding_radius(car) + 0.15
    centers = jnp.stack([d.uniform(1.0 + r, lot[0] - 1.0 - r, (N_START_TRIES,)),
                         d.uniform(1.0 + r, lot[1] - 1.0 - r, (N_START_TRIES,))], -1)
    yaws = d.uniform(-jnp.pi, jnp.pi, (N_START_TRIES,))
    feet = _inflate(geometry.make_box(centers[:, 0], centers[:, 1], yaws, car.length, car.width), 0.3)
    blocked = jnp.any(geometry.boxes_overlap(feet[:, None], boxes[None]) & mask, axis=1)
    blocked |= jnp.any(geometry.boxes_overlap(feet[:, None], _inflate(moving[None, :, :5], 0.7)) & moving_mask, axis=1)
    blocked |= geometry.boxes_overlap(feet, _inflate(spot, 1.0))
    first = jnp.argmin(blocked)
    case = _assemble(car, lot, centers[first], yaws[first], spot, boxes, mask, moving, moving_mask, "mixed")
    return _clear_start_and_spot(_transform(case, d))


# ----------------------------------------------------------------------------------------------
# TPCAP-like lots of polygons.

#: Polygon slots of a ``tpcap`` lot: 6 row neighbours (3 a side), 2 kerb slabs (1 a side), the
#: back kerb, 6 far-side cars, 4 islands; vertex slots per polygon.
TP_ROW_CARS, TP_FAR_CARS, TP_ISLANDS, TP_VERTICES = 6, 6, 4, 8
TP_BOLLARDS = 2
#: m of the spot beyond the car: along (length) and across (width).
TP_SPOT_EXTRA_LENGTH, TP_SPOT_EXTRA_WIDTH = 0.6, 0.55
#: m each polygon vertex of a parked car may move (the chains leave room for it).
TP_JITTER = 0.1
TP_START_TRIES = 24
TP_MIN_START_DISTANCE = 4.0


def _pad_vertices(poly, n: int = TP_VERTICES):
    """Pads ``[..., k, 2]`` vertex arrays to ``n`` vertices by repeating the first (zero-length edges)."""
    first = jnp.broadcast_to(poly[..., :1, :], poly.shape[:-2] + (n - poly.shape[-2], 2))
    return jnp.concatenate([poly, first], axis=-2)


def _jittered_cars(d: _Draws, x, y, yaw, length, width):
    """Parked cars ``[n, 4, 2]``: the corners of the boxes, each moved by up to TP_JITTER."""
    corners = geometry.box_corners(geometry.make_box(x, y, yaw, length, width))
    return corners + d.uniform(-TP_JITTER, TP_JITTER, corners.shape)


def _rotated_extents(length, width, yaw):
    """Extent of boxes along x and along y (grown by the vertex jitter on each side)."""
    c, s = jnp.abs(jnp.cos(yaw)), jnp.abs(jnp.sin(yaw))
    return length * c + width * s + 2.0 * TP_JITTER, length * s + width * c + 2.0 * TP_JITTER


def _tp_car_sizes(d: _Draws, n):
    return d.uniform(4.2, 5.0, (n,)), d.uniform(1.75, 2.0, (n,))


def _tp_row(d: _Draws, car: Car, bay):
    """The spot's row in its own frame (spot centre at the origin, row along x, the wall side at
    -y): ``(spot_yaw, spot_length, spot_width, half_along, half_deep, polygons [9, V, 2], mask [9])``.

    ``bay`` (traced bool): a perpendicular bay (the spot's length across the row) or a curb gap.
    Neighbours: 3 cars a side chained away from the spot's edge by their jittered extent along the
    row; with probability 0.3 a side has a kerb slab (a trapezoid with edges across the row)
    instead. Behind the row, a kerb strip with a notch (non-convex)."""
    spot_length = car.length + TP_SPOT_EXTRA_LENGTH
    spot_width = car.width + TP_SPOT_EXTRA_WIDTH
    half_along = 0.5 * jnp.where(bay, spot_width, spot_length)
    half_deep = 0.5 * jnp.where(bay, spot_length, spot_width)
    spot_yaw = jnp.where(bay, 0.5 * jnp.pi, 0.0) + d.flip()
    # Free space between the spot's edge and the first neighbour on each side.
    curb_gap = jnp.maximum(d.uniform(1.35, 1.6) * car.length, spot_length + 0.4)
    side_gap = jnp.where(bay, d.uniform(0.3, 0.8, (2,)), jnp.broadcast_to(0.5 * curb_gap - half_along, (2,)))
    # Parked cars: 3 a side (index 0-2: +x, 3-5: -x).
    length, width = _tp_car_sizes(d, TP_ROW_CARS)
    yaw = jnp.where(bay, 0.5 * jnp.pi, 0.0) + d.flip((TP_ROW_CARS,)) + jnp.deg2rad(d.uniform(-3.0, 3.0, (TP_ROW_CARS,)))
    along, deep = _rotated_extents(length, width, yaw)
    gaps = jnp.where(bay, d.uniform(0.4, 1.0, (TP_ROW_CARS,)), d.uniform(0.6, 1.5, (TP_ROW_CARS,)))
    ahead = _chain_offsets(half_along + side_gap[0], along[:3], gaps[:3])
    behind = _chain_offsets(half_along + side_gap[1], along[3:], gaps[3:])
    x = jnp.concatenate([ahead, -behind])
    y = -half_deep + 0.1 + 0.5 * deep + d.uniform(0.0, 0.3, (TP_ROW_CARS,))
    cars = _pad_vertices(_jittered_cars(d, x, y, yaw, length, width))
    car_mask = d.bernoulli(jnp.array([0.9, 0.7, 0.6, 0.9, 0.7, 0.6]), (TP_ROW_CARS,))
    # Kerb slabs: one a side, a trapezoid whose near edge is across the row, off the spot.
    slab = d.bernoulli(0.3, (2,))
    sign = jnp.array([1.0, -1.0])
    near = sign * (half_along + side_gap)
    far = sign * (half_along + side_gap + d.uniform(5.0, 10.0, (2,)))
    depth = jnp.where(bay, d.uniform(4.5, 6.0, (2,)), d.uniform(1.8, 2.6, (2,)))
    low = -half_deep + 0.1 + d.uniform(0.0, 0.2, (2,))
    far_low = low + d.uniform(-0.3, 0.3, (2,))
    far_high = low + depth + d.uniform(-1.0, 1.0, (2,))
    slabs = jnp.stack([jnp.stack([near, low], -1), jnp.stack([far, far_low], -1),
                       jnp.stack([far, far_high], -1), jnp.stack([near, low + depth], -1)], axis=1)
    slabs = _pad_vertices(slabs)
    car_mask = car_mask & ~jnp.repeat(slab, 3)
    # The back kerb: a strip along the row behind the spot, with a notch in its top edge.
    top = -half_deep - 0.1
    kerb_depth = d.uniform(0.3, 0.8)
    bottom = top - kerb_depth
    x0, x1 = -d.uniform(5.0, 12.0), d.uniform(5.0, 12.0)
    n0 = x0 + 0.5 + d.uniform(0.0, 1.0) * (x1 - x0 - 3.0)
    n1 = n0 + d.uniform(0.8, 2.0)
    notch = top - d.uniform(0.2, 0.6) * kerb_depth
    kerb = jnp.stack([jnp.stack([x0, bottom]), jnp.stack([x1, bottom]), jnp.stack([x1, top]), jnp.stack([n1, top]),
                      jnp.stack([n1, notch]), jnp.stack([n0, notch]), jnp.stack([n0, top]), jnp.stack([x0, top])])
    polygons = jnp.concatenate([cars, slabs, kerb[None]])
    mask = jnp.concatenate([car_mask, slab, d.bernoulli(0.8, (1,))])
    return spot_yaw, spot_length, spot_width, half_deep, kerb_depth, polygons, mask


def _tp_islands(d: _Draws, lot, low_y):
    """Islands and pillars ``[4, V, 2]`` in the open middle: convex (vertices on an ellipse in
    angle order), star-shaped (alternating radii, non-convex) or L-shaped (non-convex)."""
    n, v = TP_ISLANDS, TP_VERTICES
    cx = d.uniform(2.0, lot[0] - 2.0, (n,))
    cy = d.uniform(low_y, jnp.maximum(low_y, lot[1] - 7.0), (n,))
    turn = d.uniform(-jnp.pi, jnp.pi, (n,))
    ct, st = jnp.cos(turn)[:, None], jnp.sin(turn)[:, None]
    # Convex: an ellipse sampled at increasing angles (jitter < half the spacing keeps the order).
    angles = 2.0 * jnp.pi * jnp.arange(v) / v + d.uniform(-0.35, 0.35, (n, v)) * (jnp.pi / v)
    ra, rb = d.uniform(0.5, 1.8, (n, 1)), d.uniform(0.4, 1.2, (n, 1))
    ellipse = jnp.stack([ra * jnp.cos(angles), rb * jnp.sin(angles)], -1)
    # Star: alternating outer / inner radii (inner < outer * cos(2 pi / v), so non-convex).
    outer = d.uniform(0.7, 1.6, (n, 1))
    radius = jnp.where(jnp.arange(v) % 2 == 0, outer, outer * d.uniform(0.35, 0.55, (n, 1)))
    star_angles = 2.0 * jnp.pi * jnp.arange(v) / v
    star = jnp.stack([radius * jnp.cos(star_angles), radius * jnp.sin(star_angles)], -1)
    # L-shape: two arms of thickness t.
    a, b = d.uniform(1.0, 2.5, (n, 1)), d.uniform(1.0, 2.5, (n, 1))
    t = d.uniform(0.4, 0.8, (n, 1))
    z = jnp.zeros((n, 1))
    ell = jnp.stack([jnp.concatenate([z, a, a, t, t, z], -1), jnp.concatenate([z, z, t, t, b, b], -1)], -1)
    ell = _pad_vertices(ell - jnp.stack([0.5 * a, 0.5 * b], -1))
    kind = jnp.floor(d.uniform(0.0, 3.0 - 1e-6, (n,)))[:, None, None]
    shape = jnp.where(kind == 0, ellipse, jnp.where(kind == 1, star, ell))
    x = cx[:, None] + ct * shape[..., 0] - st * shape[..., 1]
    y = cy[:, None] + st * shape[..., 0] + ct * shape[..., 1]
    return jnp.stack([x, y], -1), d.bernoulli(0.6, (n,))


def _tp_far_row(d: _Draws, lot):
    """Parked cars ``[6, V, 2]`` along the top wall: nose-to-wall bays or a curb line."""
    n = TP_FAR_CARS
    across = d.bernoulli(0.5)
    length, width = _tp_car_sizes(d, n)
    yaw = jnp.where(across, -0.5 * jnp.pi, 0.0) + d.flip((n,)) + jnp.deg2rad(d.uniform(-3.0, 3.0, (n,)))
    along, deep = _rotated_extents(length, width, yaw)
    gaps = jnp.where(across, d.uniform(0.5, 2.4, (n,)), d.uniform(0.6, 1.6, (n,)))
    x = d.uniform(0.5, 2.5) + _chain_offsets(0.0, along, gaps)
    y = lot[1] - WALL_MARGIN - 0.5 * deep
    return _pad_vertices(_jittered_cars(d, x, y, yaw, length, width)), d.bernoulli(0.55, (n,))


def tpcap(key, car: Car, lot) -> Case:
    """A TPCAP-like lot of polygons: a bay or a curb gap (half each) among parked-car
    quadrilaterals, kerbs and islands (2 box / 19 polygon slots of 8 vertices, no moving ones)."""
    d = _Draws(key, 448)
    bay = d.bernoulli(0.5)
    spot_yaw, spot_length, spot_width, half_deep, kerb_depth, row, row_mask = _tp_row(d, car, bay)
    # Place the row: the back kerb 0.15 m off the bottom wall, the spot anywhere along it, the
    # whole row turned by up to 6 degrees about the spot's centre.
    sx = d.uniform(7.0, lot[0] - 7.0)
    sy = 0.15 + kerb_depth + 0.1 + half_deep + d.uniform(0.0, 0.3)
    tilt = jnp.deg2rad(d.uniform(-6.0, 6.0))
    c, s = jnp.cos(tilt), jnp.sin(tilt)
    row = jnp.stack([sx + c * row[..., 0] - s * row[..., 1], sy + s * row[..., 0] + c * row[..., 1]], -1)
    spot = geometry.make_box(sx, sy, geometry.wrap_angle(spot_yaw + tilt), spot_length, spot_width)
    row_top = sy + half_deep + 0.6
    far, far_mask = _tp_far_row(d, lot)
    islands, island_mask = _tp_islands(d, lot, row_top + 3.0)
    island_mask &= ~geometry.box_polygon_overlap(_inflate(spot, 1.5), islands)
    polygons = jnp.concatenate([row, far, islands])
    # Polygons wholly outside the lot (the ends of long rows) are dropped.
    low, high = jnp.min(polygons, axis=-2), jnp.max(polygons, axis=-2)
    outside = jnp.any(high <= 0.0, axis=-1) | (low[:, 0] >= lot[0]) | (low[:, 1] >= lot[1])
    polygon_mask = jnp.concatenate([row_mask, far_mask, island_mask]) & ~outside
    # Bollards (small boxes) in the open middle.
    size = d.uniform(0.3, 0.6, (TP_BOLLARDS,))
    bollards = geometry.make_box(d.uniform(1.0, lot[0] - 1.0, (TP_BOLLARDS,)),
                                 d.uniform(row_top + 1.0, jnp.maximum(row_top + 1.0, lot[1] - 6.0), (TP_BOLLARDS,)),
                                 d.uniform(-jnp.pi, jnp.pi, (TP_BOLLARDS,)), size, size)
    bollard_mask = d.bernoulli(0.4, (TP_BOLLARDS,)) & ~geometry.boxes_overlap(_inflate(spot, 1.0), bollards)
    # Start: the first of several random poses in the lot that is free and >= 4 m from the spot.
    r = _bounding_radius(car) + 0.15
    centers = jnp.stack([d.uniform(1.0 + r, lot[0] - 1.0 - r, (TP_START_TRIES,)),
                         d.uniform(1.0 + r, lot[1] - 1.0 - r, (TP_START_TRIES,))], -1)
    yaws = d.uniform(-jnp.pi, jnp.pi, (TP_START_TRIES,))
    feet = _inflate(geometry.make_box(centers[:, 0], centers[:, 1], yaws, car.length, car.width), 0.3)
    blocked = jnp.any(geometry.box_polygon_overlap(feet[:, None], polygons[None]) & polygon_mask, axis=1)
    blocked |= jnp.any(geometry.boxes_overlap(feet[:, None], bollards[None]) & bollard_mask, axis=1)
    blocked |= geometry.boxes_overlap(feet, _inflate(spot, 1.0))
    blocked |= jnp.hypot(centers[:, 0] - sx, centers[:, 1] - sy) < TP_MIN_START_DISTANCE
    first = jnp.argmin(blocked)
    start_yaw = yaws[first]
    ax, ay = car.rear_axle_from_center(centers[first, 0], centers[first, 1], start_yaw)
    case = Case(car=car, lot=lot, start=jnp.stack([ax, ay, geometry.wrap_angle(start_yaw)]), spot=spot,
                obstacles=bollards, obstacle_mask=bollard_mask, moving=jnp.zeros((0, 7)),
                moving_mask=jnp.zeros((0,), bool), polygons=polygons, polygon_mask=polygon_mask, scenario="tpcap")
    return _clear_start_and_spot(_transform(case, d))


GENERATORS: dict[str, Callable] = {"perpendicular": perpendicular, "parallel": parallel, "mixed": mixed, "tpcap": tpcap}


def generator(name: str) -> Callable:
    """The generator ``(key, car, lot) -> Case`` of a scenario."""
    if name not in GENERATORS:
        raise ValueError(f"unknown scenario {name!r}; choose one of {list(GENERATORS)}")
    return GENERATORS[name]


def sample_case(name: str, key, car: Car, lot=(20.0, 20.0), capacity: tuple[int, ...] | None = None) -> Case:
    """One random lot of scenario ``name``, padded to ``capacity`` ``(static, moving[, polygons,
    vertices])`` if given."""
    case = generator(name)(key, car, jnp.asarray(lot, jnp.float32))
    return pad_case(case, *capacity) if capacity is not None else case


def sample_cases(name: str, n: int, seed: int = 0, car: Car | None = None, lot=(20.0, 20.0),
                 capacity: tuple[int, ...] | None = None) -> list[Case]:
    """``n`` random lots of scenario ``name`` as a list of named cases (``NAME-000``, ...)."""
    from jaxpark.cases import unstack_cases
    from jaxpark.vehicle import car_preset

    car = car if car is not None else car_preset("default")
    keys = jax.random.split(jax.random.key(seed), n)
    batch = jax.jit(jax.vmap(lambda k: sample_case(name, k, car, lot, capacity)))(keys)
    prefix = {"perpendicular": "perp", "parallel": "para", "mixed": "mixed", "tpcap": "tpcap"}[name]
    return unstack_cases(batch, [f"{prefix}-{i:03d}" for i in range(n)], scenario=name)

