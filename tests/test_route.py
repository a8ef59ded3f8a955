"""The route map (jaxpark.route) against Hybrid A*'s NumPy Dijkstra and closed forms, and its
place in the env: the observation, the reward's route_progress and the auto-reset."""

from __future__ import annotations

import math

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxpark
from jaxpark import env as E, route
from jaxpark.cases import pad_case
from jaxpark.planners.hybrid_astar.config import HybridAStarConfig
from jaxpark.planners.hybrid_astar.heuristic import dijkstra
from jaxpark.planners.hybrid_astar.problem import Problem


def _lots(scenario, n, seed):
    params = jaxpark.make(scenario).params
    keys = jax.random.split(jax.random.key(seed), n)
    return jax.vmap(lambda k: E.sample_lot(params, k))(keys)


def _one(batch, i):
    return jax.tree_util.tree_map(lambda a: a[i], batch)


@pytest.mark.parametrize("scenario, cell", [("mixed", 0.5), ("parallel", 0.5), ("perpendicular", 1.0), ("tpcap", 0.5)])
def test_route_field_is_hybrid_astars_numpy_dijkstra(scenario, cell):
    """Cell by cell, the JAX field equals the NumPy Dijkstra of Hybrid A*'s heuristic (same
    inflation rule, same goal cell): the same cells reached, the same distances. (Hybrid A*
    also plans round the pedestrians where they stand; the map leaves them out.)"""
    lots = _lots(scenario, 6, 11)
    lot = _one(lots, 0)
    shape = route.grid_shape(float(lot.lot[0]), float(lot.lot[1]), cell)
    fields = jax.jit(jax.vmap(lambda c: route.route_field(c, shape, cell)))(lots)
    reached = 0
    for i in range(6):
        case = _one(lots, i)
        prob = Problem(case.replace(moving_mask=np.zeros_like(case.moving_mask)), HybridAStarConfig())
        want = dijkstra(prob, cell, [prob.goal])[0][0]
        got = np.asarray(fields[i])
        assert got.shape == want.shape
        np.testing.assert_array_equal(np.isfinite(got), np.isfinite(want), err_msg=f"{scenario} lot {i}")
        finite = np.isfinite(want)
        np.testing.assert_allclose(got[finite], want[finite], rtol=1e-5, atol=1e-4)
        reached += finite.mean()
    assert reached / 6 > 0.5   # the lots are mostly reachable: the test compares real fields


def _empty_lot(spot=(15.25, 10.25, 0.0, 5.0, 2.5)):
    case = _one(_lots("perpendicular", 1, 0), 0)
    case = case.replace(obstacle_mask=np.zeros_like(case.obstacle_mask), spot=np.asarray(spot, np.float32))
    return case


def test_an_empty_lot_gives_the_octile_distance_and_a_wall_cuts_it_off():
    cell = 0.5
    case = _empty_lot()
    shape = route.grid_shape(20.0, 20.0, cell)
    field = np.asarray(route.route_field(case, shape, cell))
    gi, gj = int(15.25 / cell), int(10.25 / cell)
    i, j = np.meshgrid(np.arange(shape[0]), np.arange(shape[1]), indexing="ij")
    di, dj = np.abs(i - gi), np.abs(j - gj)
    octile = cell * (np.maximum(di, dj) - np.minimum(di, dj)) + cell * math.sqrt(2) * np.minimum(di, dj)
    # within half a width of the walls the centre cannot go (clearance 1 - 0.35 m)
    free = np.asarray(route.free_cells(case, shape, cell))
    assert not free[0].any() and free[1:-1, 1:-1].all()
    np.testing.assert_allclose(field[free], octile[free], rtol=1e-5)
    # a wall of boxes across the whole lot at x = 10 m: nothing beyond it is reached
    boxes = np.zeros_like(case.obstacles)
    mask = np.zeros_like(case.obstacle_mask)
    boxes[0] = [10.0, 10.0, 0.0, 0.4, 20.0]
    mask[0] = True
    walled = case.replace(obstacles=boxes, obstacle_mask=mask)
    field = np.asarray(route.route_field(walled, shape, cell))
    assert np.isinf(field[:18]).all() and np.isfinite(field[24:-2, 2:-2]).all()
    # a lot that is not needed does not relax: only the spot's cell is reached
    lazy = np.asarray(route.route_field(case, shape, cell, needed=jnp.asarray(False)))
    assert np.isfinite(lazy).sum() == 1 and lazy[gi, gj] == 0.0


def test_route_distance_and_direction_in_an_empty_lot():
    """Between cells the distance is within a cell diagonal of the straight line (never less
    than it), and the direction points at the spot."""
    cell = 0.5
    case = _empty_lot()
    shape = route.grid_shape(20.0, 20.0, cell)
    field = route.route_field(case, shape, cell)
    rng = np.random.default_rng(0)
    points = rng.uniform(2.0, 18.0, (200, 2)).astype(np.float32)
    dist = jax.vmap(lambda p: route.route_distance(field, cell, p[0], p[1]))(points)
    direction = jax.vmap(lambda p: route.route_direction(field, cell, p[0], p[1]))(points)
    goal = np.array([(int(15.25 / cell) + 0.5) * cell, (int(10.25 / cell) + 0.5) * cell])
    straight = np.hypot(*(points - goal).T)
    assert np.all(np.asarray(dist) >= straight - 1e-4)
    # the octile metric overestimates straight lines by at most 8 %, plus the cell step
    assert np.all(np.asarray(dist) <= 1.0824 * straight + cell * math.sqrt(2) + 1e-4)
    far = straight > 2.0
    to_goal = (goal - points) / straight[:, None]
    cosines = np.sum(np.asarray(direction) * to_goal, axis=1)
    assert np.all(cosines[far] > 0.85), cosines[far].min()
    np.testing.assert_allclose(np.hypot(*np.asarray(direction)[far].T), 1.0, rtol=1e-5)
    # outside the reach of the map: inf, and no direction
    walled = np.full(shape, np.inf, np.float32)
    assert np.isinf(float(route.route_distance(walled, cell, 5.0, 5.0)))
    np.testing.assert_array_equal(np.asarray(route.route_direction(walled, cell, 5.0, 5.0)), [0.0, 0.0])


def _route_env(**reward):
    return jaxpark.make("mixed", lidar_noise=0.0, n_rays=16, grid_size=1, route_cell=0.5,
                        reward={"progress": 0.0, "rs_progress": 0.0, "route_progress": 1.0, **reward})


def test_the_env_observes_the_route_and_pays_for_its_progress():
    """obs gains 3 numbers; info["route_dist"] is max(Reeds-Shepp, map) from the footprint
    centre; the reward's route term is route_before - route_after (the rest as without it)."""
    env = _route_env()
    plain = jaxpark.make("mixed", lidar_noise=0.0, n_rays=16, grid_size=1,
                         reward={"progress": 0.0, "rs_progress": 1.0})
    assert env.obs_dim == plain.obs_dim + 3
    states = jax.vmap(env.reset)(jax.random.split(jax.random.key(5), 8))
    chex.assert_shape(states.route, (8, 40, 40))
    actions = jnp.asarray(np.random.default_rng(1).uniform(-1, 1, (8, 2)), jnp.float32)
    step = jax.jit(jax.vmap(env.step))
    nxt = step(states, actions)
    plain_nxt = jax.jit(jax.vmap(plain.step))(states.replace(route=None, obs=states.obs[:, :-3]), actions)
    for i in range(8):
        s, n = _one(states, i), _one(nxt, i)
        car = s.case.car
        foot = np.asarray(car.footprint(n.vehicle.x, n.vehicle.y, n.vehicle.yaw))
        field = np.asarray(s.route)
        d = float(route.route_distance(field, 0.5, foot[0], foot[1]))
        rs = float(n.info["rs_dist"])
        want = max(d, rs) if np.isfinite(d) else rs
        assert float(n.info["route_dist"]) == pytest.approx(want, rel=1e-5)
        # the reward: the plain env's with its rs term swapped for the route term
        p = _one(plain_nxt, i)
        swapped = float(p.reward) - (float(s.info["rs_dist"]) - rs) + (float(s.info["route_dist"]) - want)
        if not bool(n.done):
            assert float(n.reward) == pytest.approx(swapped, abs=1e-4)
        obs = np.asarray(n.obs[-3:])
        assert obs[0] == pytest.approx(min(d, 30.0) / 10.0, rel=1e-5)
        assert np.hypot(obs[1], obs[2]) == pytest.approx(1.0, abs=1e-4) or np.allclose(obs[1:], 0.0)
        np.testing.assert_allclose(np.asarray(n.obs[:-3]), np.asarray(p.obs), atol=1e-5)


def test_the_auto_reset_builds_the_new_lots_map_once():
    """A lot that restarts gets its new lot's map; one that runs on keeps its own; the step
    compiles once."""
    env = _route_env()
    states = jax.vmap(env.reset)(jax.random.split(jax.random.key(2), 4))
    done = jnp.asarray([True, False, True, False])
    states = states.replace(done=done)

    @jax.jit
    @chex.assert_max_traces(n=1)
    def step(s, a):
        return jax.vmap(jaxpark.step, in_axes=(None, 0, 0))(env.params, s, a)

    nxt = step(states, jnp.zeros((4, 2), jnp.float32))
    nxt = step(nxt, jnp.zeros((4, 2), jnp.float32))   # no retrace
    for i in range(4):
        n, s = _one(nxt, i), _one(states, i)
        want = route.route_field(n.case, env.params.route_shape, 0.5)
        np.testing.assert_array_equal(np.asarray(n.route), np.asarray(want))
        if not bool(done[i]):
            np.testing.assert_array_equal(np.asarray(n.route), np.asarray(s.route))


@pytest.mark.parametrize("overrides, words", [
    ({"route_cell": -0.5}, "route_cell"),
    ({"route_cell": float("nan")}, "route_cell"),
    ({"route_cell": 6.0}, "route_cell"),
    ({"reward": {"route_progress": 1.0}}, "route_progress needs route_cell"),
])
def test_bad_route_settings_are_refused(overrides, words):
    with pytest.raises(ValueError, match=words):
        jaxpark.make("mixed", **overrides)


def test_off_by_default():
    env = jaxpark.make("mixed", n_rays=16, grid_size=1)
    state = env.reset(jax.random.key(0))
    assert state.route is None and float(state.info["route_dist"]) == 0.0
    assert env.obs_dim == 9 + 16 + 1
