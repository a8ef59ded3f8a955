"""A LiDAR safety shield: brakes when a commanded action would drive the car into a LiDAR return.

Automated-parking systems run an emergency-braking layer under the planner; this is that layer
for any policy, as a pure function of what the car itself knows: its signed speed and the
(noisy) LiDAR ranges of the latest observation. Nothing here reads the obstacle list.

The check, once per decision (an action held for ``repeat`` steps of ``dt``):

1. The commanded steering angle is applied at once and held (:func:`jaxpark.vehicle.bicycle_step`),
   so the rear axle follows one circular arc of curvature ``tan(steer) / wheelbase``. Along it the
   car covers the signed distances of the ``repeat`` held steps, then the distance of a full
   brake from the speed it has reached (``v**2 / (2 max_accel)``).
2. The footprint is placed at ``N_SAMPLES`` arc positions spanning that motion, and the distance
   of each LiDAR return (rays shorter than ``lidar_range``) to it is measured.
3. A return that the motion brings within reach of the footprint (``margin`` plus a share
   ``gap`` of the angle to the neighbouring rays) *and* nearer than it is now triggers the
   shield; the throttle is then replaced by the one that, held, brakes to a stop fastest without
   reversing (the steering is kept if braking along its arc is clear, else the car's current
   steering, whose arc the previous decision cleared). Returns the car is already close to but not approaching, such as
   neighbours beside a bay, never trigger it, so the car can still park between them.
4. With ``substitute="nearest"`` the shield replaces a triggered action by the safe action nearest
   to it instead (a minimal intervention): of a fixed grid of ``SUBSTITUTE_STEERS x
   SUBSTITUTE_THROTTLES`` actions, each checked the same way, the clear one closest to the
   commanded action (Euclidean, in normalised units; the grid holds full-brake throttles too);
   the brake above when none is clear. A brake stops a car that a cone blocks on one side; the
   nearest safe action steers it away from the cone, so a policy that keeps asking for the
   blocked motion is not left standing there.

5. With a ``static_map`` (``EnvConfig.shield_map``) the shield also sweeps the same footprints
   against the lot's static boxes, polygons and walls, the map that the finish and Hybrid A*
   plan on: a motion triggers it when it brings the footprint within ``margin`` of the map
   while the car is not within ``margin`` now, or when it touches the map (``CONTACT_SLACK``:
   the samples are up to ~0.1 m apart). The LiDAR's noise (5 cm) hides an obstacle inside the
   margin; the map does not. Moving obstacles stay the LiDAR's to see.
6. With ``pedestrians`` too (``shield_map`` on a lot with moving obstacles), the footprint at every
   ``dt`` of the held action and of the brake after it is checked against the pedestrians as the
   finish predicts them (:class:`jaxpark.pedestrians.Pedestrians`, the simulator's own law,
   yielding to the car), within ``margin``.
7. With ``EnvConfig.shield_recover = K`` (:func:`recovery`, applied by the decision loop), a car
   the shield has stopped for ``K`` decisions in a row backs off for the next ``K``: the
   policy's throttle reversed (at least ``BACK_OFF_THROTTLE``), its steering kept, each decision
   still checked here. A deterministic policy that keeps commanding a blocked motion otherwise
   gets the same few substitutes over and over, and the car rocks in place (a deadlock: most
   of ``sac_mixed``'s timeouts, docs/results.md §12); backed off, it sees the lot from elsewhere.

The ranges are measured from the footprint centre, ray ``i`` at ``yaw + 2 pi i / n_rays``
(:mod:`jaxpark.sensors`). Rays fan out, so an obstacle thinner than the gap between two rays can
slip through; the shield is a safety net, not a guarantee, and the simulator's collision check
(and :func:`jaxpark.trajectory.check_trajectory`) stay the judges of every trajectory.
"""

from __future__ import annotations

import math

from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxpark.geometry import StaticMap
from jaxpark.pedestrians import Pedestrians
from jaxpark.sensors import ray_angles
from jaxpark.vehicle import Car, sanitize_action

#: Footprint positions checked along the predicted arc (spacing ~0.15 m at full speed).
N_SAMPLES = 16
#: The grid of substitute actions of ``substitute="nearest"`` (normalised steering, throttle).
SUBSTITUTE_STEERS = (-1.0, -2.0 / 3.0, -1.0 / 3.0, 0.0, 1.0 / 3.0, 2.0 / 3.0, 1.0)
SUBSTITUTE_THROTTLES = (-1.0, -0.3, 0.3, 1.0)
#: The ways a triggered shield may replace an action.
SUBSTITUTES = ("brake", "nearest")
#: m by which the footprint grows for the map's contact test (the sweep's sample spacing).
CONTACT_SLACK = 0.01
#: The least throttle (normalised) of a back-off (``EnvConfig.shield_recover``).
BACK_OFF_THROTTLE = 0.6


class _MapView(NamedTuple):
    """A :class:`StaticMap` seen from the car's rear-axle ``pose`` ``f32[3]``, with ``grow``, the
    growth (m) of the footprint that meets the map: the larger of the margin and the contact
    slack for a car outside the margin now (hits grow with the growth); for one inside it, where
    the margin is already crossed, the contact slack, or 0 if it touches the map already."""

    static_map: StaticMap
    pose: jnp.ndarray
    grow: jnp.ndarray


def _map_view(car: Car, static_map: StaticMap, pose, margin) -> _MapView:
    now = car.footprint(pose[0], pose[1], pose[2])
    contact = jnp.where(static_map.hits(now, CONTACT_SLACK), 0.0, CONTACT_SLACK)
    grow = jnp.where(static_map.hits(now, margin), contact, jnp.maximum(margin, CONTACT_SLACK))
    return _MapView(static_map, pose, grow)


def _map_meets(car: Car, view: _MapView, x, y, yaw):
    """Whether the sweep's poses ``(x, y, yaw)`` (car frame, each ``f32[S]``) come within
    the margin of the map from outside it, or touch it (a car touching it now: overlap it):
    one overlap test of the footprints grown by ``view.grow``."""
    c, s = jnp.cos(view.pose[2]), jnp.sin(view.pose[2])
    feet = car.footprint(view.pose[0] + c * x - s * y, view.pose[1] + s * x + c * y, view.pose[2] + yaw)
    return jnp.any(view.static_map.hits(feet, view.grow))


def substitute_grid():
    """The grid of substitute actions of ``substitute="nearest"``, ``f32[K, 2]`` rows
    ``(steer, throttle)``, ``K = len(SUBSTITUTE_STEERS) * len(SUBSTITUTE_THROTTLES)``."""
    steer, throttle = jnp.meshgrid(jnp.asarray(SUBSTITUTE_STEERS), jnp.asarray(SUBSTITUTE_THROTTLES), indexing="ij")
    return jnp.stack([steer.ravel(), throttle.ravel()], axis=-1).astype(jnp.float32)


def _arc_poses(curvature, s):
    """Rear-axle poses ``(x, y, yaw)`` after signed arc length ``s`` (m) from the origin heading
    along +x, on a circle of signed ``curvature`` (1/m); exact also for curvature 0."""
    theta = curvature * s
    x = s * jnp.sinc(theta / jnp.pi)
    y = s * 0.5 * theta * jnp.sinc(theta / (2.0 * jnp.pi)) ** 2
    return x, y, theta


def _box_distance(px, py, half_length, half_width):
    """Signed distance (m) of points from an axis-aligned box centred at the origin (< 0 inside)."""
    dx, dy = jnp.abs(px) - half_length, jnp.abs(py) - half_width
    outside = jnp.hypot(jnp.maximum(dx, 0.0), jnp.maximum(dy, 0.0))
    return outside + jnp.minimum(jnp.maximum(dx, dy), 0.0)


def predicted_travel(v, throttle, max_speed, max_accel, dt, repeat: int):
    """Signed distances (m) covered after each of the ``repeat`` held steps and after the brake
    that follows, ``f32[repeat + 1]``, and the speed reached at the end of the held steps."""
    travelled, distances = jnp.zeros_like(v), []
    for _ in range(repeat):
        v = jnp.clip(v + throttle * max_accel * dt, -max_speed, max_speed)
        travelled = travelled + v * dt
        distances.append(travelled)
    distances.append(travelled + jnp.sign(v) * v * v / (2.0 * max_accel))
    return jnp.stack(distances), v


def brake_throttle(v, max_accel, dt, repeat: int = 1):
    """The throttle in [-1, 1] that, held for ``repeat`` steps of ``dt``, brings signed speed ``v``
    to 0 fastest without passing through it: exactly 0 at the end of the held steps when it can
    (a throttle that stopped the car in one step would drive it back the other way in the next)."""
    return jnp.clip(-v / (max_accel * dt * repeat), -1.0, 1.0)


def _returns(car: Car, ranges, lidar_range, margin, gap):
    """The LiDAR returns of one scan, computed once per decision: their positions ``(px, py)`` in
    the rear-axle frame, whether each ray hit something, its distance to the footprint now, and
    its reach (``margin + gap * r * sin(pi / n_rays)``), each ``f32[n_rays]``."""
    n_rays = ranges.shape[-1]
    angles = ray_angles(n_rays)
    offset = car.length * 0.5 - car.rear_overhang
    px = ranges * jnp.cos(angles) + offset
    py = ranges * jnp.sin(angles)
    seen = ranges < lidar_range - 1e-3
    now = _box_distance(px - offset, py, 0.5 * car.length, 0.5 * car.width)
    # A return stands for the surface around it, up to half the angle to the next ray.
    reach = margin + ranges * (gap * math.sin(math.pi / n_rays))
    return px, py, seen, now, reach


def back_off(action):
    """``f32[2]``: ``action`` with its throttle reversed, at least :data:`BACK_OFF_THROTTLE` in
    size (a zero throttle becomes a forward one), its steering kept. The throttle is an
    acceleration: a car rolling on under a gentle brake is pushed on, not back (the shield still
    judges it); the deadlock this is for is a car at a crawl asked for full throttle."""
    action = jnp.asarray(action, jnp.float32)
    throttle = jnp.where(action[1] > 0, -1.0, 1.0) * jnp.maximum(jnp.abs(action[1]), BACK_OFF_THROTTLE)
    return jnp.stack([action[0], jnp.where(jnp.isnan(action[1]), action[1], throttle)])


def recovery(after: int, blocked, backing, shielded):
    """``(blocked, backing)`` after a decision: ``blocked`` (``i32[]``) counts the decisions in a
    row the shield replaced (``shielded``), those of a back-off aside; when it reaches
    ``after`` it is reset and ``backing``, the back-off decisions still to come, becomes
    ``after``; otherwise ``backing`` counts down to 0."""
    was_backing = backing > 0
    blocked = jnp.where(shielded & ~was_backing, blocked + 1, 0)
    start = blocked >= after
    backing = jnp.where(start, after, jnp.maximum(backing - 1, 0))
    return jnp.where(start, 0, blocked).astype(jnp.int32), backing.astype(jnp.int32)


def brake_steps_for(max_speed: float, max_accel: float, dt: float) -> int:
    """The ``dt`` steps a full brake from ``max_speed`` (m/s) at ``max_accel`` (m/s^2) takes, and
    one more: the static length of the shield's pedestrian prediction (``EnvParams.brake_steps``)."""
    return int(math.ceil(float(max_speed) / (float(max_accel) * float(dt)))) + 1


def _timed_travel(v, throttle, max_speed, max_accel, dt, repeat: int, n_brake: int):
    """``(s, n)``: the signed distance (m) covered after each ``dt`` of the ``repeat`` held steps
    and of the full brake that follows, ``f32[repeat + n_brake]`` (``n_brake`` (static): enough
    steps to brake from ``max_speed``), and ``n``, the steps until the car stands."""
    held, v_end = predicted_travel(v, throttle, max_speed, max_accel, dt, repeat)
    k = jnp.arange(1, n_brake + 1, dtype=jnp.float32)
    speed = jnp.maximum(jnp.abs(v_end) - max_accel * dt * k, 0.0)
    braking = held[repeat - 1] + jnp.sign(v_end) * jnp.cumsum(speed) * dt
    n = repeat + jnp.sum(speed > 1e-4) + 1                     # float32: 1.4 - 7 * 0.2 > 0
    return jnp.concatenate([held[:repeat], braking]), jnp.minimum(n, repeat + n_brake)


def _pedestrians_meet(car: Car, view: _MapView, pedestrians: Pedestrians, v, steer, throttle, max_speed, max_accel,
                      dt, repeat: int, brake_steps: int, margin):
    """Whether a predicted pedestrian comes within ``margin`` of the footprint at one of the
    ``dt`` steps of ``(steer, throttle)`` held, then a brake (module docstring, point 6)."""
    s, n = _timed_travel(v, throttle, max_speed, max_accel, dt, repeat, brake_steps)
    x, y, yaw = _arc_poses(jnp.tan(steer * car.max_steer) / car.wheelbase, s)
    c, si = jnp.cos(view.pose[2]), jnp.sin(view.pose[2])
    feet = car.footprint(view.pose[0] + c * x - si * y, view.pose[1] + si * x + c * y, view.pose[2] + yaw)
    return pedestrians.meet(feet, n, dt, margin)     # a lot without pedestrians does not step through them


def _sweep_meets(car: Car, returns, v, steer, throttle, max_speed, max_accel, dt, repeat: int,
                 view: _MapView | None = None, pedestrians: Pedestrians | None = None, margin=0.0,
                 brake_steps: int = 1):
    """Whether the footprint's sweep under ``(steer, throttle)`` held, then a brake, brings one of
    ``returns`` (:func:`_returns`) within its reach and nearer than it is now, or (with a map
    ``view``) meets the static map (:func:`_map_meets`) or (with ``pedestrians`` too) a predicted
    pedestrian within ``margin`` (:func:`_pedestrians_meet`)."""
    px, py, seen, now, reach = returns
    offset = car.length * 0.5 - car.rear_overhang
    distances, _ = predicted_travel(v, throttle, max_speed, max_accel, dt, repeat)
    low = jnp.minimum(jnp.min(distances), 0.0)
    high = jnp.maximum(jnp.max(distances), 0.0)
    s = low + (high - low) * jnp.linspace(0.0, 1.0, N_SAMPLES)
    curvature = jnp.tan(steer * car.max_steer) / car.wheelbase
    x, y, yaw = _arc_poses(curvature, s)
    c, si = jnp.cos(yaw), jnp.sin(yaw)
    cx, cy = x + offset * c, y + offset * si                 # footprint centres, [S]
    rx, ry = px[None, :] - cx[:, None], py[None, :] - cy[:, None]
    local_x = rx * c[:, None] + ry * si[:, None]
    local_y = -rx * si[:, None] + ry * c[:, None]
    along = _box_distance(local_x, local_y, 0.5 * car.length, 0.5 * car.width)     # [S, R]
    closest = jnp.min(along, axis=0)
    meets = jnp.any(seen & (closest < reach) & (closest < now - 1e-3))
    if view is not None:
        meets = meets | _map_meets(car, view, x, y, yaw)
        if pedestrians is not None:
            meets = meets | _pedestrians_meet(car, view, pedestrians, v, steer, throttle, max_speed, max_accel, dt,
                                              repeat, brake_steps, jnp.maximum(margin, CONTACT_SLACK))
    return meets


def sweep_hits(car: Car, v, ranges, steer, throttle, *, lidar_range, max_speed, max_accel, dt, margin,
               gap=0.0, repeat: int = 1):
    """True when holding ``(steer, throttle)`` (normalised, clean) for ``repeat`` steps of ``dt``
    and then braking would bring a LiDAR return of ``ranges`` (``f32[n_rays]``, metres from the
    footprint centre) within reach of the footprint, and nearer than it is now; ``v`` is the
    signed speed (m/s). A return at range ``r`` reaches ``margin + gap * r * sin(pi / n_rays)``."""
    returns = _returns(car, ranges, lidar_range, margin, gap)
    return _sweep_meets(car, returns, v, steer, throttle, max_speed, max_accel, dt, repeat)


def shield_action(car: Car, v, ranges, action, *, lidar_range, max_speed, max_accel, dt, margin,
                  gap=0.0, repeat: int = 1, steer=None, substitute: str = "brake", pose=None,
                  static_map: StaticMap | None = None, pedestrians: Pedestrians | None = None,
                  brake_steps: int | None = None):
    """``(action, triggered)``: ``action`` (``f32[2]``), or a brake when :func:`sweep_hits` says
    holding it for ``repeat`` steps and then braking would run into a LiDAR return (with
    ``substitute="nearest"``: the safe action nearest to it, see the module docstring). With a
    ``static_map`` and the car's rear-axle ``pose`` ``f32[3]`` in it, a sweep that meets the map
    (module docstring, point 5) triggers it too, and with ``pedestrians`` as well a predicted
    pedestrian in the way (point 6), predicted for ``brake_steps`` (static; ``EnvParams.
    brake_steps``; ``None``: computed from ``max_speed``, ``max_accel`` and ``dt``, which must
    then be concrete) steps of the brake.

    The brake keeps the commanded steering when braking along *its* arc is clear; otherwise it
    keeps ``steer``, the car's current steering (normalised; ``None``: the commanded one). That
    arc, held and then braked, is the plan this shield cleared at the previous decision, so
    braking along it stays inside what was checked: a policy cannot swerve into an obstacle
    while it is being stopped. The prediction uses the sanitised action; a non-triggered action
    is returned as given, and a commanded NaN steering that the brake keeps stays NaN, for the
    simulator to count (a grid action that replaces it is clean)."""
    if substitute not in SUBSTITUTES:
        raise ValueError(f"shield substitute must be one of {', '.join(SUBSTITUTES)}, got {substitute!r}")
    action = jnp.asarray(action, jnp.float32)
    clean, _ = sanitize_action(action)
    returns = _returns(car, ranges, lidar_range, margin, gap)
    if static_map is not None and pose is None:
        raise ValueError("shield_action: a static_map needs the car's pose")
    if pedestrians is not None and static_map is None:
        raise ValueError("shield_action: pedestrians come with the static_map (they walk around it)")
    if pedestrians is not None and brake_steps is None:
        brake_steps = brake_steps_for(max_speed, max_accel, dt)
    view = None if static_map is None else _map_view(car, static_map, jnp.asarray(pose, jnp.float32), margin)
    sweep = lambda s, t: _sweep_meets(car, returns, v, s, t, max_speed, max_accel, dt, repeat, view, pedestrians,
                                      margin, brake_steps)
    meets = lambda throttle: sweep(clean[0], throttle)
    triggered = meets(clean[1])

    def replacement(_):
        brake = brake_throttle(v, max_accel, dt, repeat)
        if steer is None:
            keep = action[0]
        else:
            keep = jnp.where(meets(brake), jnp.clip(steer, -1.0, 1.0), action[0])
        braked = jnp.stack([keep, brake]).astype(jnp.float32)
        if substitute == "brake":
            return braked
        # The grid's actions count only when their own sweep is clear; the brake, whose arc was
        # cleared, is the fallback (the grid holds braking throttles too, on its own steerings).
        grid = substitute_grid()
        unsafe = jax.vmap(lambda a: sweep(a[0], a[1]))(grid)
        distance = jnp.where(unsafe, jnp.inf, jnp.sum((grid - clean) ** 2, axis=-1))
        return jnp.where(jnp.all(unsafe), braked, grid[jnp.argmin(distance)])

    # A real branch when one lot is driven (plan, Table II): the replacement is searched only
    # when the action is blocked; under vmap both sides run.
    return jax.lax.cond(triggered, replacement, lambda _: action, None), triggered
