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
#: (static, moving) obstacle capacity each generator fills.
CAPACITY = {"perpendicular": (12, 0), "parallel": (10, 0), "mixed": (18, 4)}
SCENARIOS = tuple(CAPACITY)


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

    vx = jnp.where(mirror, -case.moving[:, 5], case.moving[:, 5])
    vy = case.moving[:, 6]
    moving = jnp.concatenate([boxes(case.moving[:, :5]), jnp.stack([c * vx - s * vy, s * vx + c * vy], -1)], -1)
    return case.replace(start=jnp.stack(pose(*case.start)), spot=boxes(case.spot),
                        obstacles=boxes(case.obstacles), moving=moving)


def _inflate(box, margin):
    return box.at[..., 3:5].add(2.0 * margin)


def _clear_start_and_spot(case: Case, start_margin=0.2, moving_margin=1.0) -> Case:
    """Removes any obstacle that overlaps the (inflated) start footprint or the spot."""
    start_box = case.car.footprint(*case.start)
    static_hit = geometry.boxes_overlap(_inflate(start_box, start_margin), case.obstacles) | \
        geometry.boxes_overlap(case.spot, case.obstacles)
    moving_hit = geometry.boxes_overlap(_inflate(start_box, moving_margin), case.moving[:, :5]) | \
        geometry.boxes_overlap(_inflate(case.spot, 0.1), case.moving[:, :5])
    return case.replace(obstacle_mask=case.obstacle_mask & ~static_hit,
                        moving_mask=case.moving_mask & ~moving_hit)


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


GENERATORS: dict[str, Callable] = {"perpendicular": perpendicular, "parallel": parallel, "mixed": mixed}


def generator(name: str) -> Callable:
    """The generator ``(key, car, lot) -> Case`` of a scenario."""
    if name not in GENERATORS:
        raise ValueError(f"unknown scenario {name!r}; choose one of {list(GENERATORS)}")
    return GENERATORS[name]


def sample_case(name: str, key, car: Car, lot=(20.0, 20.0), capacity: tuple[int, int] | None = None) -> Case:
    """One random lot of scenario ``name``, padded to ``capacity`` (static, moving) if given."""
    case = generator(name)(key, car, jnp.asarray(lot, jnp.float32))
    return pad_case(case, *capacity) if capacity is not None else case


def sample_cases(name: str, n: int, seed: int = 0, car: Car | None = None, lot=(20.0, 20.0),
                 capacity: tuple[int, int] | None = None) -> list[Case]:
    """``n`` random lots of scenario ``name`` as a list of named cases (``NAME-000``, ...)."""
    from jaxpark.cases import unstack_cases
    from jaxpark.vehicle import car_preset

    car = car if car is not None else car_preset("default")
    keys = jax.random.split(jax.random.key(seed), n)
    batch = jax.jit(jax.vmap(lambda k: sample_case(name, k, car, lot, capacity)))(keys)
    prefix = {"perpendicular": "perp", "parallel": "para", "mixed": "mixed"}[name]
    return unstack_cases(batch, [f"{prefix}-{i:03d}" for i in range(n)], scenario=name)

