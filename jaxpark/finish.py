"""The Reeds-Shepp finish: an analytic path to the parked pose, checked before it is taken.

At each decision, when the finish is on (``EnvConfig.finish = "reeds_shepp"``) and the parked
pose (the car centred in the spot, on the spot's heading) is within ``finish_reach`` metres of
Reeds-Shepp path, the ``finish_candidates`` shortest paths (:func:`jaxpark.reeds_shepp.
candidate_paths_jax`, at 1.05 x the car's minimum turning radius so the bicycle can follow them)
are checked, shortest first, and after them, once the car is within ``NEAREST_REACH`` of the
parked pose, the ``NEAREST_CANDIDATES`` shortest to the nearest strictly parked pose
(:func:`nearest_parked_pose`: a car a few centimetres off in a tight bay drives straight in
instead of needing an S-bend that touches a neighbour):

- **static**: the footprint, inflated by ``finish_margin`` on every side, every 0.1 m of the path
  against the lot's static boxes and walls (the map Hybrid A* gets: a cone between two LiDAR
  rays is on it);
- **driven**: the path taken (the shortest clear one) once more, as the car will drive it: the
  env's own bicycle at the path's per-``dt`` speed and steering (:func:`driven_poses`), at
  ``DRIVEN_SUBSTEPS`` poses per step, inflated by ``DRIVEN_MARGIN`` against the same map (a car
  that joins an arc at speed cuts it by centimetres, and the path's samples do not see between
  the steps, which ``check_trajectory`` interpolates);
- **moving**: the footprint at every ``dt`` of the speed profile the car will drive against the
  moving obstacles predicted by the simulator's own motion law
  (:meth:`jaxpark.pedestrians.Pedestrians.meet`), each inflated by ``PEDESTRIAN_MARGIN``.

When none of them is clear and ``finish_detour`` is set (metres), the car tries one move first:
:func:`detour_paths` (``finish_detour`` metres forward or in reverse on a left arc, a straight
or a right arc, then one of the ``DETOUR_CANDIDATES`` shortest Reeds-Shepp paths from there),
checked the same way. A car wedged beside a neighbour, whose every direct path swings a corner
into it, backs off or pulls forward first.

The first statically clear path is driven if its driven steps are clear too and no pedestrian
is predicted on it (otherwise the policy drives this decision): the decision's
``repeat`` steps get that path's per-``dt`` steering and throttle
(:func:`jaxpark.reeds_shepp.path_controls_jax`, from the car's pose and speed), in place of the
policy's action and without the shield (the path is checked against
more than the shield sees). The next decision plans again from where the car is, so tracking
errors are corrected and a pedestrian who steps into the path hands the car back to the
policy. Everything is pure JAX with static shapes, so it runs inside the one decision loop
(:func:`jaxpark.decisions.drive`) under ``jit`` and ``vmap``: training, evaluation, ``plan``,
``render`` and Table II all use it.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxpark import geometry, reeds_shepp
from jaxpark.pedestrians import Pedestrians

FINISHES = ("none", "reeds_shepp")
#: Paths are planned at this multiple of the car's minimum turning radius: at the radius itself
#: the bicycle has no steering left to follow them (see ``path_controls_jax``).
RADIUS_SCALE = 1.05
#: Arc length (m) between the poses checked against static obstacles.
CHECK_STEP = 0.1
#: Metres by which predicted moving obstacles are inflated on every side.
PEDESTRIAN_MARGIN = 0.25
#: m: a lot whose shortest path is longer than ``finish_reach`` by more than this is not searched.
SHORTEST_SLACK = 1e-3
#: Candidates to the nearest strictly parked pose, checked after the ``finish_candidates`` to the
#: centred one (:func:`nearest_parked_pose`).
NEAREST_CANDIDATES = 2
#: m: the nearest strictly parked pose is tried only this close to the centred one.
NEAREST_REACH = 1.0
#: m kept between the footprint and the spot's edges by :func:`nearest_parked_pose` (tracking error).
TRACKING_SLACK = 0.05
#: m a car arriving too fast may run past the end of a path's first gear run (braking at once):
#: a path it reaches one step early is still driven, not handed back to the policy.
OVERSHOOT = 0.01
#: Share of the strict heading tolerance :func:`nearest_parked_pose` may use.
YAW_SHARE = 0.5
#: Reeds-Shepp candidates from the end of each detour (``finish_detour``).
DETOUR_CANDIDATES = 1
#: Poses checked per ``dt`` of the steps a finish drives (as ``check_trajectory`` interpolates them).
DRIVEN_SUBSTEPS = 4
#: m by which the footprint is inflated at the driven poses (they are exact, up to rounding).
DRIVEN_MARGIN = 0.01


class FinishPlan(NamedTuple):
    """What :func:`plan_finish` found: ``found`` (a clear path within reach), ``actions``
    ``f32[repeat, 2]`` (its first ``repeat`` steps as env actions), ``length`` (m) and the index
    of the candidate taken (``-1`` when none)."""

    found: jnp.ndarray
    actions: jnp.ndarray
    length: jnp.ndarray
    candidate: jnp.ndarray


def control_steps(reach: float, max_accel: float, dt: float) -> int:
    """Steps enough to drive any path up to ``reach`` metres of up to five gear runs from rest
    (each run accelerating and braking at ``max_accel``), plus rounding."""
    return int(math.ceil(2.0 * math.sqrt(5.0 * reach / max_accel) / dt)) + 5


def parked_pose(car, spot):
    """The rear-axle pose ``f32[3]`` of the car centred in ``spot`` on the spot's heading."""
    x, y = car.rear_axle_from_center(spot[0], spot[1], spot[2])
    return jnp.stack([x, y, spot[2]])


def nearest_parked_pose(car, spot, pose, strict_yaw):
    """The rear-axle pose ``f32[3]`` at which the car at ``pose`` (rear axle ``f32[3]``) is
    strictly parked with least sideways and turning motion: centred along the spot's axis, its
    heading error clipped to ``YAW_SHARE`` of ``strict_yaw`` (rad) and its sideways offset to the
    one at which every corner stays ``TRACKING_SLACK`` inside the spot (0 where the spot has no
    room). A car a few centimetres to the side of the centred pose needs a Reeds-Shepp S-bend of
    metres to reach it; to this pose it drives straight. Centred along the axis, the pose stays
    ahead of a car that drives in at speed, so the path is still feasible when planned again."""
    sx, sy, syaw, spot_width = spot[0], spot[1], spot[2], spot[4]
    limit = YAW_SHARE * strict_yaw
    err = jnp.clip(geometry.wrap_angle(pose[2] - syaw), -limit, limit)
    half_lat = 0.5 * car.length * jnp.abs(jnp.sin(err)) + 0.5 * car.width * jnp.cos(err)
    room_lat = jnp.maximum(0.5 * spot_width - half_lat - TRACKING_SLACK, 0.0)
    centre = car.footprint(pose[0], pose[1], pose[2])
    cs, sn = jnp.cos(syaw), jnp.sin(syaw)
    across = jnp.clip(-sn * (centre[0] - sx) + cs * (centre[1] - sy), -room_lat, room_lat)
    yaw = syaw + err
    x, y = car.rear_axle_from_center(sx - sn * across, sy + cs * across, yaw)
    return jnp.stack([x, y, yaw])


def plan_finish(params, state, repeat: int) -> FinishPlan:
    """The finish of ``state`` (see the module docstring) for a decision of ``repeat`` steps.

    A Reeds-Shepp path is never shorter than the straight line, and no candidate is shorter
    than the shortest path, so lots farther than ``finish_reach`` from the parked pose by
    either measure skip the search (a real branch when one lot is driven, as ``plan`` and
    Table II do; under ``vmap`` every lot pays for it)."""
    goal = parked_pose(state.case.car, state.case.spot)
    pose = jnp.stack([state.vehicle.x, state.vehicle.y, state.vehicle.yaw])
    radius = state.case.car.min_turn_radius * RADIUS_SCALE
    none = FinishPlan(found=jnp.zeros((), bool), actions=jnp.zeros((repeat, 2), jnp.float32),
                      length=jnp.full((), jnp.inf, jnp.float32), candidate=jnp.full((), -1, jnp.int32))

    def if_close(_):
        # float32 slack: the shortest length and candidate 0 are computed apart.
        close = reeds_shepp.shortest_length_jax(pose, goal, radius) <= params.finish_reach + SHORTEST_SLACK
        return jax.lax.cond(close, lambda _: _search(params, state, repeat), lambda _: none, None)

    near = jnp.hypot(pose[0] - goal[0], pose[1] - goal[1]) <= params.finish_reach
    return jax.lax.cond(near, if_close, lambda _: none, None)


def _concat(a, b):
    """Candidates ``a`` then ``b`` (along the candidate axis)."""
    return type(a)(*(jnp.concatenate([u, v], axis=0) for u, v in zip(a, b)))


def detour_paths(pose, goal, radius, detour: float, k: int = DETOUR_CANDIDATES) -> reeds_shepp.Candidates:
    """Paths that first drive one of six detours, ``detour`` metres forward or in reverse on a
    left arc, a straight or a right arc (at ``radius``), then one of the ``k`` shortest
    Reeds-Shepp paths from there to ``goal``: ``6 k`` candidates of five segments, shortest first
    (a word of five segments leaves no room for the detour and is not valid)."""
    codes = jnp.asarray([reeds_shepp.SEG_L, reeds_shepp.SEG_S, reeds_shepp.SEG_R] * 2, jnp.int32)
    signed = jnp.asarray([detour] * 3 + [-detour] * 3, jnp.float32)
    n = codes.shape[0]
    first_types = jnp.zeros((n, reeds_shepp.MAX_SEGMENTS), jnp.int32).at[:, 0].set(codes)
    first_lengths = jnp.zeros((n, reeds_shepp.MAX_SEGMENTS), jnp.float32).at[:, 0].set(signed)
    ends = reeds_shepp.path_poses_jax(pose, first_types, first_lengths, radius, jnp.full((n, 1), detour))[0][:, 0]
    rest = reeds_shepp.candidate_paths_jax(ends, goal, radius, k)                       # [n, k, ...]
    types = jnp.concatenate([jnp.broadcast_to(codes[:, None, None], (n, k, 1)), rest.types[..., :-1]], -1)
    lengths = jnp.concatenate([jnp.broadcast_to(signed[:, None, None], (n, k, 1)), rest.lengths[..., :-1]], -1)
    valid = rest.valid & (rest.lengths[..., -1] == 0.0)
    length = jnp.where(valid, rest.length + detour, jnp.inf)
    order = reeds_shepp.stable_order(length.reshape(-1))
    flat = lambda a: a.reshape((n * k,) + a.shape[2:])[order]
    return reeds_shepp.Candidates(types=flat(types), lengths=flat(lengths), length=flat(length), valid=flat(valid))


def driven_poses(car, pose, speed, steer, dt, substeps: int = DRIVEN_SUBSTEPS):
    """The rear-axle poses ``f32[n * substeps + 1, 3]`` the env's bicycle
    (:func:`jaxpark.vehicle.bicycle_step`) passes through from ``pose`` ``f32[3]`` when its speed
    after the update of step ``t`` is ``speed[t]`` (m/s) and its steering ``steer[t]`` (rad), ``f32[n]``
    each (a :class:`jaxpark.reeds_shepp.PathControls`' ``speed`` and ``steer``): the start, then
    ``substeps`` poses per step, linear in position and yaw, the step's end last (the poses
    ``jaxpark.trajectory.check_trajectory`` checks). Cumulative sums, not a loop of ``n`` steps:
    the heading turns by an amount that does not depend on it, and the axle moves along the
    heading before the turn. The yaw is not wrapped."""
    turn = speed * dt * jnp.tan(steer) / car.wheelbase
    yaw = pose[2] + jnp.cumsum(turn)
    before = jnp.concatenate([pose[2:3], yaw[:-1]])
    x = pose[0] + jnp.cumsum(speed * dt * jnp.cos(before))
    y = pose[1] + jnp.cumsum(speed * dt * jnp.sin(before))
    nodes = jnp.concatenate([pose[None], jnp.stack([x, y, yaw], axis=-1)])     # the start, then each step's end
    frac = jnp.arange(1, substeps + 1, dtype=jnp.float32) / substeps
    between = nodes[:-1, None, :] + jnp.diff(nodes, axis=0)[:, None, :] * frac[:, None]
    return jnp.concatenate([pose[None], between.reshape(-1, 3)])


def _skipped(search):
    """What ``search`` (``None -> (Candidates, clear bool[n])``) gives where it is not run: ``n``
    invalid, uncleared paths (the other side of a ``lax.cond``)."""
    shapes = jax.eval_shape(search, None)
    unused, clear_none = jax.tree_util.tree_map(lambda a: jnp.zeros(a.shape, a.dtype), shapes)
    return unused._replace(length=jnp.full_like(unused.length, jnp.inf)), clear_none


def _search(params, state, repeat: int) -> FinishPlan:
    case, car, vehicle = state.case, state.case.car, state.vehicle
    k, reach = params.finish_candidates, params.finish_reach
    pose = jnp.stack([vehicle.x, vehicle.y, vehicle.yaw])
    goal = parked_pose(car, case.spot)
    radius = car.min_turn_radius * RADIUS_SCALE
    n_check = reeds_shepp.n_samples_for(params.finish_reach, CHECK_STEP)
    static_map = case.static_map(state.box_trig)

    def statically_clear(paths):
        samples = reeds_shepp.sample_paths_jax(pose, paths.types, paths.lengths, radius, CHECK_STEP, n_check)
        feet = car.footprint(samples.pose[..., 0], samples.pose[..., 1], samples.pose[..., 2])
        hits = static_map.hits(feet, params.finish_margin) & samples.mask
        return paths.valid & (paths.length <= reach) & ~jnp.any(hits, axis=-1)

    direct = reeds_shepp.candidate_paths_jax(pose, goal, radius, k)

    def to_nearest(_):
        paths = reeds_shepp.candidate_paths_jax(pose, nearest_parked_pose(car, case.spot, pose, params.strict_yaw),
                                                radius, NEAREST_CANDIDATES)
        return paths, statically_clear(paths)

    # A real branch when one lot is driven: the paths to the nearest parked pose only within reach of it.
    in_spot = jnp.hypot(pose[0] - goal[0], pose[1] - goal[1]) <= NEAREST_REACH
    nearest, nearest_clear = jax.lax.cond(in_spot, to_nearest, lambda _: _skipped(to_nearest), None)
    cand, clear = _concat(direct, nearest), jnp.concatenate([statically_clear(direct), nearest_clear])
    if params.finish_detour > 0.0:  # no path clear: one detour first, then Reeds-Shepp
        def with_detours(_):
            detours = detour_paths(pose, goal, radius, params.finish_detour)
            return detours, statically_clear(detours)

        # A real branch when one lot is driven: the detours are built only when no path is clear.
        detours, detour_clear = jax.lax.cond(jnp.any(clear), lambda _: _skipped(with_detours), with_detours, None)
        cand, clear = _concat(cand, detours), jnp.concatenate([clear, detour_clear])

    n_steps = params.finish_steps
    max_curvature = jnp.tan(car.max_steer) / car.wheelbase
    pick = jnp.argmax(clear)                     # the shortest statically clear path

    def drive_it(_):
        plan = reeds_shepp.path_controls_jax(pose, cand.types[pick], cand.lengths[pick], radius, car.wheelbase,
                                             params.max_speed, params.max_accel, params.dt, n_steps,
                                             v0=vehicle.v, max_curvature=max_curvature, overshoot=OVERSHOOT)
        # The poses the bicycle will drive, not the path's: a car that joins an arc at speed
        # cuts it by centimetres, and the 0.1 m samples of the path do not see between steps.
        driven = driven_poses(car, pose, plan.speed, plan.steer, params.dt)
        driven_feet = car.footprint(driven[:, 0], driven[:, 1], driven[:, 2])
        under_way = jnp.concatenate([jnp.zeros((1,), bool), jnp.repeat(plan.active, DRIVEN_SUBSTEPS)])  # not the start
        ok = plan.feasible & ~jnp.any(static_map.hits(driven_feet, DRIVEN_MARGIN) & under_way)
        if state.moving.shape[0]:  # a pedestrian predicted on the path: no finish this decision
            drive_feet = car.footprint(plan.pose[:, 0], plan.pose[:, 1], plan.pose[:, 2])
            ok = ok & ~Pedestrians.of(state).meet(drive_feet, plan.n_active, params.dt, PEDESTRIAN_MARGIN)
        steer = plan.steer[:repeat] / car.max_steer
        throttle = plan.accel[:repeat] / params.max_accel
        return ok, jnp.clip(jnp.stack([steer, throttle], axis=-1), -1.0, 1.0)

    def no_path(_):
        return jnp.zeros((), bool), jnp.zeros((repeat, 2), jnp.float32)

    # A real branch when one lot is driven (plan, Table II); under vmap both sides run.
    found, actions = jax.lax.cond(jnp.any(clear), drive_it, no_path, None)
    return FinishPlan(found=found, actions=actions,
                      length=jnp.where(found, cand.length[pick], jnp.inf).astype(jnp.float32),
                      candidate=jnp.where(found, pick, -1).astype(jnp.int32))


__all__ = ["FINISHES", "RADIUS_SCALE", "CHECK_STEP", "PEDESTRIAN_MARGIN", "NEAREST_CANDIDATES", "DETOUR_CANDIDATES",
           "DRIVEN_SUBSTEPS", "DRIVEN_MARGIN", "FinishPlan", "control_steps", "driven_poses", "parked_pose",
           "nearest_parked_pose", "detour_paths", "plan_finish"]
