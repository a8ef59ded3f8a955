"""The reverse curriculum of start poses, as a reset distribution of :mod:`jaxpark.autoreset`.

The training lots restart either at the scenario's own start or at a *curriculum start*: the end
of a random collision-free drive out of the parked pose (:func:`walk_start`) or, with
demonstrations (``demos.starts``), a demonstration state part of the way back from its end
(:func:`jaxpark.agents.demos.demo_start`). How far out grows with a *level* in [0, 1] that
follows the success rate of the episodes that began at such starts (:func:`update_level`).
Because the kinematic model is reversible, every walk start has a feasible path to the spot.

:func:`reset_fn` turns the curriculum at a level into the pure ``reset_fn(key, params, capacity)
-> ResetDraw`` that :func:`jaxpark.autoreset.autoreset_step` restarts episodes from; the draw's
``tag`` marks curriculum starts.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from jaxpark import geometry
from jaxpark.agents.config import CurriculumConfig
from jaxpark.autoreset import ResetDraw
from jaxpark.env import sample_lot


def walk_start(case, key, distance, n_segments: int = 4, n_sub: int = 6, n_candidates: int = 2, margin: float = 0.05):
    """A start pose at the end of a random drive of ``distance`` metres out of the parked pose.

    The drive is ``n_segments`` constant-curvature arcs (random steering, random gear, random
    share of the length; the first arc nearly straight, so the car leaves the spot along its
    axis) integrated in ``n_sub`` exact sub-steps each. A sub-step whose footprint (inflated by
    ``margin``) would leave the lot or touch a static box is skipped, so the pose is always free.
    Of ``n_candidates`` such drives the one ending farthest from the spot is kept.
    """
    car, spot = case.car, case.spot
    px, py = car.rear_axle_from_center(spot[0], spot[1], spot[2])
    parked = jnp.stack([px, py, spot[2]])

    def one(k):
        u = jax.random.uniform(k, (n_segments, 3))
        steer = (2.0 * u[:, 0] - 1.0).at[0].multiply(0.15)
        curv = jnp.tan(steer * car.max_steer) / car.wheelbase
        gear = jnp.where(u[:, 1] < 0.5, -1.0, 1.0)
        share = (0.25 + u[:, 2]) / jnp.sum(0.25 + u[:, 2])
        ds = jnp.repeat(gear * share * distance / n_sub, n_sub)
        ks = jnp.repeat(curv, n_sub)

        def body(pose, dk):
            d, kappa = dk
            x, y, yaw = pose
            mid = yaw + 0.5 * d * kappa
            new = jnp.stack([x + d * jnp.cos(mid), y + d * jnp.sin(mid), geometry.wrap_angle(yaw + d * kappa)])
            foot = car.footprint(new[0], new[1], new[2]).at[3:5].add(2.0 * margin)
            hit = geometry.box_outside_lot(foot, case.lot[0], case.lot[1])
            hit |= geometry.overlaps_static(foot, *case.static_obstacles())
            return jnp.where(hit, pose, new), None

        pose, _ = jax.lax.scan(body, parked, (ds, ks))
        return pose

    poses = jax.vmap(one)(jax.random.split(key, n_candidates))
    feet = car.footprint(poses[:, 0], poses[:, 1], poses[:, 2])
    far = jnp.argmax(jnp.hypot(feet[:, 0] - spot[0], feet[:, 1] - spot[1]))
    return poses[far]


def p_generator(cur: CurriculumConfig, level):
    """The probability of the scenario's own start at ``level``."""
    return cur.p_generator_min + (cur.p_generator_max - cur.p_generator_min) * level


def start_draw(case, key, level, cur: CurriculumConfig, demos=None) -> ResetDraw:
    """The curriculum's draw on ``case``: with probability ``1 - p_generator(level)`` its start
    replaced by a :func:`walk_start` or, given ``demos``, by a demonstration state ``U * level`` of
    the way back from its end (on that demonstration's lot, at its speed and steering; ``tag``
    True). Moving boxes near a curriculum start are removed."""
    k_choice, k_dist, k_walk = jax.random.split(key, 3)
    use = jax.random.uniform(k_choice) >= p_generator(cur, level)
    zero = jnp.zeros((), jnp.float32)
    if demos is None:
        distance = cur.walk_min + jax.random.uniform(k_dist) * level * (cur.walk_max - cur.walk_min)
        start, speed, steer = walk_start(case, k_walk, distance), zero, zero
    else:
        from jaxpark.agents.demos import demo_start
        demo_case, pose = demo_start(demos, k_walk, level)
        case = jax.tree_util.tree_map(lambda a, b: jnp.where(use, a, b), demo_case, case)
        start, speed, steer = pose[:3], jnp.where(use, pose[3], zero), jnp.where(use, pose[4], zero)
    start = jnp.where(use, start, case.start)
    foot = case.car.footprint(start[0], start[1], start[2]).at[3:5].add(2.0)
    moving_hit = geometry.boxes_overlap(foot, case.moving[:, :5])
    moving_mask = jnp.where(use, case.moving_mask & ~moving_hit, case.moving_mask)
    return ResetDraw(case=case.replace(start=start, moving_mask=moving_mask), speed=speed, steer=steer, tag=use)


def reset_fn(cur: CurriculumConfig, level, demos=None):
    """The reset distribution of the curriculum at ``level``: ``reset_fn(key, params, capacity)
    -> ResetDraw`` on a fresh lot (see :func:`start_draw`; ``demos`` makes the starts
    demonstration states)."""
    def draw(key, params, capacity=None) -> ResetDraw:
        k_lot, k_start = jax.random.split(key)
        return start_draw(sample_lot(params, k_lot, capacity), k_start, level, cur, demos)

    return draw


def update_level(cur: CurriculumConfig, level, ema, ended, succeeded, learning):
    """``(level, ema)`` after one collection step: ``ended`` / ``succeeded`` count the curriculum
    episodes that ended / parked in it. The success EMA moves ``ema`` per ended episode; while
    ``learning``, the level moves by ``level_step`` up (EMA above ``up_threshold``) or down (below
    ``down_threshold``), clipped to [0, 1]."""
    ema = jnp.clip(ema + cur.ema * (succeeded - ema * ended), 0.0, 1.0)
    move = (ema > cur.up_threshold).astype(jnp.float32) - (ema < cur.down_threshold).astype(jnp.float32)
    new_level = jnp.clip(level + cur.level_step * learning * move, 0.0, 1.0)
    return (new_level if cur.enabled else level), ema


__all__ = ["walk_start", "p_generator", "start_draw", "reset_fn", "update_level"]
