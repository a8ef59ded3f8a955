"""An independent NumPy (float64) reference of the jaxpark simulator, written from DESIGN.md.

Nothing here imports jaxpark. Formulations are deliberately different from the library's:

- boxes overlap: separating axes found from the corner polygons (edge directions of the
  corners) and *all eight corners projected* on each axis (the library projects half-extents);
- ray / box: ray-segment intersection with the four edges (the library uses the slab method);
- point in box: signs of cross products with the counter-clockwise edges;
- the LiDAR, the occupancy grid, moving obstacles, the bicycle step, reward and success follow
  DESIGN.md §1-§5 and the env / vehicle docstrings.

Boxes are ``(x, y, yaw, length, width)`` by centre (DESIGN §1). All functions broadcast over
leading axes where that is cheap.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

DEG = math.pi / 180.0


# ----------------------------------------------------------------------------------------------
# Angles, cars.

def wrap(a):
    """Wraps to (-pi, pi]."""
    a = np.asarray(a, np.float64)
    r = np.mod(a + np.pi, 2 * np.pi) - np.pi
    return np.where(r <= -np.pi, r + 2 * np.pi, r)


def angle_diff(a, b):
    return wrap(np.asarray(a, np.float64) - np.asarray(b, np.float64))


@dataclasses.dataclass(frozen=True)
class RefCar:
    length: float
    width: float
    wheelbase: float
    rear_overhang: float
    max_steer: float

    @property
    def front_overhang(self):
        return self.length - self.wheelbase - self.rear_overhang

    def body_corners(self, x, y, yaw):
        """Footprint corners ``[..., 4, 2]`` from the body frame: -rear .. wheelbase+front, ±w/2
        (counter-clockwise from rear-right)."""
        x, y, yaw = (np.asarray(v, np.float64) for v in (x, y, yaw))
        back, front = -self.rear_overhang, self.wheelbase + self.front_overhang
        along = np.array([back, front, front, back])
        across = np.array([-0.5, -0.5, 0.5, 0.5]) * self.width
        c, s = np.cos(yaw)[..., None], np.sin(yaw)[..., None]
        return np.stack([x[..., None] + along * c - across * s, y[..., None] + along * s + across * c], -1)

    def footprint(self, x, y, yaw):
        """Footprint box ``[..., 5]`` (centre of the corner rectangle)."""
        corners = self.body_corners(x, y, yaw)
        centre = corners.mean(axis=-2)
        yaw = np.broadcast_to(np.asarray(yaw, np.float64), centre.shape[:-1])
        return np.concatenate([centre, yaw[..., None], np.full(yaw.shape + (1,), self.length),
                               np.full(yaw.shape + (1,), self.width)], -1)

    def footprint_centre(self, x, y, yaw):
        return self.body_corners(x, y, yaw).mean(axis=-2)


DEFAULT_CAR = RefCar(length=3.57, width=1.63, wheelbase=2.30, rear_overhang=0.55, max_steer=30 * DEG)
TPCAP_CAR = RefCar(length=2.8 + 0.96 + 0.929, width=1.942, wheelbase=2.8, rear_overhang=0.929, max_steer=0.75)


def ref_car(car) -> RefCar:
    """A RefCar from anything with the five attributes (e.g. a jaxpark Car)."""
    return RefCar(*(float(np.asarray(getattr(car, k))) for k in ("length", "width", "wheelbase", "rear_overhang", "max_steer")))


# ----------------------------------------------------------------------------------------------
# The car model (DESIGN §2). The documented order of vehicle.bicycle_step: the new speed and the
# steering are applied first, then the rear axle moves new_v * dt along the *old* heading, and
# the heading turns by new_v / L * tan(steer) * dt.

def sanitize(action):
    a = np.asarray(action, np.float64)
    nan = np.isnan(a)
    return np.clip(np.where(nan, 0.0, a), -1.0, 1.0), bool(np.any(nan))


def bicycle_step(car: RefCar, x, y, yaw, v, action, dt=0.1, max_speed=2.5, max_accel=2.0):
    a, _ = sanitize(action)
    steer = a[0] * car.max_steer
    v_new = float(np.clip(v + a[1] * max_accel * dt, -max_speed, max_speed))
    x_new = x + v_new * math.cos(yaw) * dt
    y_new = y + v_new * math.sin(yaw) * dt
    yaw_new = float(wrap(yaw + v_new / car.wheelbase * math.tan(steer) * dt))
    return x_new, y_new, yaw_new, v_new, steer


# ----------------------------------------------------------------------------------------------
# Boxes.

def box_corners(box):
    """Corners ``[..., 4, 2]``: rear-right, front-right, front-left, rear-left (counter-clockwise)."""
    b = np.asarray(box, np.float64)
    x, y, yaw, l, w = (b[..., i] for i in range(5))
    u = np.stack([np.cos(yaw), np.sin(yaw)], -1)        # along
    n = np.stack([-np.sin(yaw), np.cos(yaw)], -1)       # across (left)
    centre = np.stack([x, y], -1)
    hl, hw = (0.5 * l)[..., None], (0.5 * w)[..., None]
    return np.stack([centre - hl * u - hw * n, centre + hl * u - hw * n,
                     centre + hl * u + hw * n, centre - hl * u + hw * n], -2)


def _cross(a, b):
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def overlap_depth(a, b):
    """Signed penetration of two boxes (broadcast): > 0 interpenetrating, <= 0 apart or touching.

    For each of the four candidate axes (the edge directions of both corner polygons) all eight
    corners are projected; the boxes interpenetrate when every pair of projected intervals
    overlaps with positive length. The value is the smallest overlap over the axes.
    """
    ca, cb = box_corners(a), box_corners(b)
    ca, cb = np.broadcast_arrays(ca, cb)
    axes = np.stack([ca[..., 1, :] - ca[..., 0, :], ca[..., 3, :] - ca[..., 0, :],
                     cb[..., 1, :] - cb[..., 0, :], cb[..., 3, :] - cb[..., 0, :]], -2)   # [..., 4, 2]
    axes = axes / np.linalg.norm(axes, axis=-1, keepdims=True)
    pa = np.einsum("...kd,...cd->...kc", axes, ca)   # [..., 4 axes, 4 corners]
    pb = np.einsum("...kd,...cd->...kc", axes, cb)
    overlap = np.minimum(pa.max(-1), pb.max(-1)) - np.maximum(pa.min(-1), pb.min(-1))
    return overlap.min(-1)


def boxes_overlap(a, b, eps=1e-9):
    """Interpenetration by more than ``eps`` (float64 round-off of touching boxes is not)."""
    return overlap_depth(a, b) > eps


def points_in_box(px, py, box, tol=1e-9):
    """Inside-or-on test by cross products with the counter-clockwise edges."""
    c = box_corners(box)                                  # [..., 4, 2]
    p = np.stack([np.asarray(px, np.float64), np.asarray(py, np.float64)], -1)[..., None, :]
    edges = np.roll(c, -1, axis=-2) - c
    return np.all(_cross(edges, p - c) >= -tol, axis=-1)


def corners_outside_lot(corners, lot_w, lot_h):
    """True where any corner lies strictly outside [0, W] x [0, H]."""
    c = np.asarray(corners, np.float64)
    return np.any((c[..., 0] < 0) | (c[..., 0] > lot_w) | (c[..., 1] < 0) | (c[..., 1] > lot_h), axis=-1)


def wall_margin(corners, lot_w, lot_h):
    """Smallest distance of any corner to the lot border (negative outside)."""
    c = np.asarray(corners, np.float64)
    return np.min(np.stack([c[..., 0], lot_w - c[..., 0], c[..., 1], lot_h - c[..., 1]], -1), axis=(-1, -2))


def box_outside_lot(box, lot_w, lot_h):
    return corners_outside_lot(box_corners(box), lot_w, lot_h)


# ----------------------------------------------------------------------------------------------
# Rays.

def _ray_segments(ox, oy, dx, dy, p, q):
    """Distance along unit rays to segments p->q (``[..., S, 2]``); inf on a miss or parallel."""
    o = np.stack([np.asarray(ox, np.float64), np.asarray(oy, np.float64)], -1)[..., None, :]
    d = np.stack([np.asarray(dx, np.float64), np.asarray(dy, np.float64)], -1)[..., None, :]
    e = q - p
    w = p - o
    denom = _cross(d, e)
    ok = np.abs(denom) > 1e-15
    safe = np.where(ok, denom, 1.0)
    t = _cross(w, e) / safe
    u = _cross(w, d) / safe
    hit = ok & (t >= 0.0) & (u >= -1e-12) & (u <= 1.0 + 1e-12)
    return np.where(hit, t, np.inf).min(-1)


def ray_box_distance(ox, oy, dx, dy, box):
    """Distance along unit rays to boxes (broadcast); 0 when the origin is inside; inf on a miss."""
    c = box_corners(box)
    t = _ray_segments(ox, oy, dx, dy, c, np.roll(c, -1, axis=-2))
    return np.where(points_in_box(ox, oy, box), 0.0, t)


def ray_wall_distance(ox, oy, dx, dy, lot_w, lot_h):
    """Distance from a point inside the lot to its border along unit rays."""
    c = np.array([[0.0, 0.0], [lot_w, 0.0], [lot_w, lot_h], [0.0, lot_h]])
    return _ray_segments(ox, oy, dx, dy, c, np.roll(c, -1, axis=0))


def lidar(ox, oy, yaw, boxes, mask, lot, n_rays=64, max_range=10.0):
    """Noise-free LiDAR (DESIGN §2): ray i at yaw + 2 pi i / n from (ox, oy); walls + boxes."""
    ang = yaw + 2.0 * np.pi * np.arange(n_rays) / n_rays
    dx, dy = np.cos(ang), np.sin(ang)
    dist = ray_wall_distance(ox, oy, dx, dy, lot[0], lot[1])
    boxes = np.asarray(boxes, np.float64)[np.asarray(mask, bool)]
    if len(boxes):
        d = ray_box_distance(ox, oy, dx[:, None], dy[:, None], boxes[None, :, :])   # [R, B]
        dist = np.minimum(dist, d.min(-1))
    return np.where(dist < max_range, dist, max_range)


def occupancy_grid(cx, cy, yaw, boxes, mask, lot, grid_size=16, cell=1.0):
    """grid[i, j]: cell i forward, j left of (cx, cy) along yaw, index 0 rear-most / right-most;
    occupied when the cell centre is inside a box (or on it) or strictly outside the lot."""
    k = (np.arange(grid_size) - 0.5 * (grid_size - 1)) * cell
    fwd, left = k[:, None] * np.ones((1, grid_size)), np.ones((grid_size, 1)) * k[None, :]
    c, s = math.cos(yaw), math.sin(yaw)
    px = cx + fwd * c - left * s
    py = cy + fwd * s + left * c
    occ = (px < 0) | (px > lot[0]) | (py < 0) | (py > lot[1])
    boxes = np.asarray(boxes, np.float64)[np.asarray(mask, bool)]
    for b in boxes:
        occ |= points_in_box(px, py, b)
    return occ.astype(np.float64)


# ----------------------------------------------------------------------------------------------
# Moving obstacles (DESIGN §5): constant velocity; a component flips sign when the centre would
# leave the lot; a pedestrian about to enter a static box it is not already in turns back and
# stays put for the step; one heading for the car that would come within `yield_margin` of its
# footprint waits; yaw kept. Written pedestrian by pedestrian.

def move_obstacles(moving, lot, dt=0.1, static=None, car_box=None, yield_margin=0.3):
    m = np.array(moving, np.float64, copy=True)
    static = np.zeros((0, 5)) if static is None else np.asarray(static, np.float64).reshape(-1, 5)
    for i in range(len(m)):
        x, y, yaw, length, width, vx, vy = m[i]
        if not 0.0 <= x + vx * dt <= lot[0]:
            vx = -vx
        if not 0.0 <= y + vy * dt <= lot[1]:
            vy = -vy
        nx, ny = x + vx * dt, y + vy * dt
        here = np.array([x, y, yaw, length, width])
        there = np.array([nx, ny, yaw, length, width])
        if any(boxes_overlap(there, b) and not boxes_overlap(here, b) for b in static):
            vx, vy, nx, ny = -vx, -vy, x, y
        if car_box is not None:
            grown = np.asarray(car_box, np.float64) + np.array([0, 0, 0, 2 * yield_margin, 2 * yield_margin])
            heading_for_car = vx * (car_box[0] - x) + vy * (car_box[1] - y) > 0
            if heading_for_car and boxes_overlap(np.array([nx, ny, yaw, length, width]), grown):
                nx, ny = x, y
        m[i] = [nx, ny, yaw, length, width, vx, vy]
    return m


# ----------------------------------------------------------------------------------------------
# Reward, success, one env transition (DESIGN §2, §4; env.py docstring).

@dataclasses.dataclass(frozen=True)
class RefParams:
    dt: float = 0.1
    max_speed: float = 2.5
    max_accel: float = 2.0
    max_steps: int = 1000
    n_rays: int = 64
    lidar_range: float = 10.0
    grid_size: int = 16
    grid_cell: float = 1.0
    strict_yaw: float = 5 * DEG
    strict_speed: float = 0.2
    loose_distance: float = 0.5
    loose_yaw: float = 10 * DEG
    w_distance: float = 0.01
    w_heading: float = 0.01
    w_collision: float = 10.0
    w_time: float = 0.01
    w_progress: float = 1.0
    w_heading_progress: float = 0.5
    w_success: float = 10.0
    w_rs_progress: float = 0.0


@dataclasses.dataclass
class RefCase:
    car: RefCar
    lot: np.ndarray
    start: np.ndarray
    spot: np.ndarray
    obstacles: np.ndarray        # only the real ones
    moving: np.ndarray           # [M, 7], only the real ones


def ref_case(case) -> RefCase:
    """A RefCase from an unbatched jaxpark Case (masks applied)."""
    obs = np.asarray(case.obstacles, np.float64)[np.asarray(case.obstacle_mask, bool)]
    mov = np.asarray(case.moving, np.float64)[np.asarray(case.moving_mask, bool)]
    return RefCase(ref_car(case.car), np.asarray(case.lot, np.float64), np.asarray(case.start, np.float64),
                   np.asarray(case.spot, np.float64), obs.reshape(-1, 5), mov.reshape(-1, 7))


def parking_errors(car: RefCar, x, y, yaw, spot):
    """(dist, yaw_error, inside, corners): footprint centre to spot centre, wrapped heading error,
    whether all four footprint corners lie in the spot."""
    corners = car.body_corners(x, y, yaw)
    centre = corners.mean(0)
    dist = float(np.hypot(centre[0] - spot[0], centre[1] - spot[1]))
    err = float(angle_diff(yaw, spot[2]))
    inside = bool(np.all(points_in_box(corners[:, 0], corners[:, 1], spot)))
    return dist, err, inside, corners


def collision(car: RefCar, x, y, yaw, case: RefCase, moving):
    """(collided, margin): margin is how far from the decision the geometry is (for tolerances)."""
    corners = car.body_corners(x, y, yaw)
    foot = car.footprint(x, y, yaw)
    wm = wall_margin(corners, case.lot[0], case.lot[1])
    depths = [-np.inf]
    if len(case.obstacles):
        depths.append(overlap_depth(foot[None], case.obstacles).max())
    if len(moving):
        depths.append(overlap_depth(foot[None], moving[:, :5]).max())
    depth = max(depths)
    hit = (wm < 0) or (depth > 0)
    margin = min(abs(wm), abs(depth))
    return bool(hit), float(margin)


def transition(p: RefParams, case: RefCase, veh, moving, steps, action):
    """One running-episode transition. ``veh`` = (x, y, yaw, v). Returns a dict."""
    car = case.car
    d0, e0, _, _ = parking_errors(car, veh[0], veh[1], veh[2], case.spot)
    x, y, yaw, v, steer = bicycle_step(car, *veh, action, p.dt, p.max_speed, p.max_accel)
    moving = move_obstacles(moving, case.lot, p.dt, case.obstacles, car.footprint(x, y, yaw)) if len(moving) else moving
    coll, margin = collision(car, x, y, yaw, case, moving)
    dist, err, inside, corners = parking_errors(car, x, y, yaw, case.spot)
    strict = inside and abs(err) <= p.strict_yaw and abs(v) <= p.strict_speed and not coll
    loose = dist <= p.loose_distance and abs(err) <= p.loose_yaw and not coll
    steps = steps + 1
    terminated = strict or coll
    truncated = steps >= p.max_steps and not terminated
    reward = (-p.w_distance * dist - p.w_heading * abs(err) - p.w_collision * coll - p.w_time
              + p.w_progress * (d0 - dist) + p.w_heading_progress * (abs(e0) - abs(err)) + p.w_success * strict)
    rs_dist = 0.0
    if p.w_rs_progress:
        rs_dist = rs_to_spot(car, x, y, yaw, case.spot)
        reward += p.w_rs_progress * (rs_to_spot(car, *veh[:3], case.spot) - rs_dist)
    # How close the success decisions are to their thresholds (for tolerant comparisons).
    spot_margin = float(np.min(np.abs(_in_spot_margins(corners, case.spot))))
    success_margin = min(spot_margin, abs(abs(err) - p.strict_yaw), abs(abs(v) - p.strict_speed),
                         abs(dist - p.loose_distance), abs(abs(err) - p.loose_yaw))
    return dict(x=x, y=y, yaw=yaw, v=v, steer=steer, moving=moving, collision=coll, collision_margin=margin,
                dist=dist, yaw_error=err, inside=inside, strict=strict, loose=loose, steps=steps,
                terminated=terminated, truncated=truncated, done=terminated or truncated, reward=reward,
                success_margin=success_margin, rs_dist=rs_dist)


def _in_spot_margins(corners, spot):
    c, s = math.cos(spot[2]), math.sin(spot[2])
    rx, ry = corners[:, 0] - spot[0], corners[:, 1] - spot[1]
    u, w = rx * c + ry * s, -rx * s + ry * c
    return np.concatenate([0.5 * spot[3] - np.abs(u), 0.5 * spot[4] - np.abs(w)])


def parked_rear_axle(car: RefCar, spot):
    """Rear-axle pose (x, y, yaw) of the car centred in the spot with the spot's heading."""
    off = 0.5 * car.length - car.rear_overhang
    return spot[0] - off * math.cos(spot[2]), spot[1] - off * math.sin(spot[2]), spot[2]


def rs_to_spot(car: RefCar, x, y, yaw, spot):
    """Shortest Reeds-Shepp length (m) from the rear axle to its parked pose (NumPy / math back end
    of jaxpark.reeds_shepp, itself checked against OMPL)."""
    from jaxpark.reeds_shepp import shortest_path
    return shortest_path((x, y, yaw), parked_rear_axle(car, spot), car.wheelbase / math.tan(car.max_steer)).length


def obs_head(p: RefParams, case: RefCase, x, y, yaw, v, steer):
    """The first 9 observation entries as the env docstring describes them."""
    car, spot = case.car, case.spot
    tx, ty, _ = parked_rear_axle(car, spot)
    c, s = math.cos(yaw), math.sin(yaw)
    dx, dy = tx - x, ty - y
    dist, err, _, _ = parking_errors(car, x, y, yaw, spot)
    return np.array([(dx * c + dy * s) / 10.0, (-dx * s + dy * c) / 10.0, math.cos(err), math.sin(err),
                     v / p.max_speed, steer / car.max_steer, dist / 10.0, spot[3] / car.length,
                     spot[4] / car.width])


def sensors(p: RefParams, case: RefCase, x, y, yaw, moving):
    """(lidar metres, grid) from the footprint centre with static + moving boxes."""
    cx, cy = case.car.footprint_centre(x, y, yaw)
    boxes = np.concatenate([case.obstacles.reshape(-1, 5), np.asarray(moving, np.float64).reshape(-1, 7)[:, :5]])
    mask = np.ones(len(boxes), bool)
    return (lidar(cx, cy, yaw, boxes, mask, case.lot, p.n_rays, p.lidar_range),
            occupancy_grid(cx, cy, yaw, boxes, mask, case.lot, p.grid_size, p.grid_cell))


def strict_and_loose(p: RefParams, car: RefCar, x, y, yaw, v, spot, collided=False):
    dist, err, inside, _ = parking_errors(car, x, y, yaw, spot)
    strict = inside and abs(err) <= p.strict_yaw and abs(v) <= p.strict_speed and not collided
    loose = dist <= p.loose_distance and abs(err) <= p.loose_yaw and not collided
    return strict, loose
