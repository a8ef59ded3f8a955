"""The ``tpcap`` scenario (issue 23): random TPCAP-like lots of polygons, checked on 500 vmapped lots.

- every lot is valid (:func:`jaxpark.cases.case_problems` is empty: the start is free and inside
  the lot, the spot is free and inside the lot, the car fits it) and every real polygon is simple;
- the lots are varied: bays and curb gaps both occur, some polygons are not convex, the spot
  is sized for the car and the start is some metres away;
- lots are deterministic per key; ``jaxpark.make("tpcap", car="tpcap", ...)`` resets and steps
  under one compilation; the lots round-trip through ``save_cases`` / ``load_cases`` (format
  ``jaxpark-cases/2``).
"""

import json

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxpark
from jaxpark import geometry, scenarios
from jaxpark.cases import case_problems, load_cases, polygon_vertices, save_cases
from jaxpark.vehicle import car_preset

N_LOTS = 500
LOT = (28.0, 28.0)
CAR = car_preset("tpcap")


@pytest.fixture(scope="module")
def lots():
    """500 lots as a list of cases and as the batch they were sampled in."""
    keys = jax.random.split(jax.random.key(23), N_LOTS)
    sample = jax.jit(jax.vmap(lambda k: scenarios.sample_case("tpcap", k, CAR, LOT)))
    batch = jax.device_get(sample(keys))
    cases = jaxpark.sample_cases("tpcap", N_LOTS, seed=23, car=CAR, lot=LOT)
    return batch, cases, sample, keys


def _is_convex(points):
    e = np.roll(points, -1, axis=0) - points
    cross = e[:, 0] * np.roll(e, -1, axis=0)[:, 1] - e[:, 1] * np.roll(e, -1, axis=0)[:, 0]
    return bool(np.all(cross >= -1e-9) or np.all(cross <= 1e-9))


def test_registered_with_its_capacity(lots):
    batch, cases, _, _ = lots
    assert "tpcap" in scenarios.GENERATORS and "tpcap" in scenarios.ALL_SCENARIOS
    assert scenarios.SCENARIOS == ("perpendicular", "parallel", "mixed")   # the paper's three
    n, m, p, v = scenarios.CAPACITY["tpcap"]
    assert batch.obstacles.shape == (N_LOTS, n, 5) and batch.moving.shape == (N_LOTS, m, 7)
    assert batch.polygons.shape == (N_LOTS, p, v, 2) and batch.polygon_mask.shape == (N_LOTS, p)
    assert [c.name for c in cases[:2]] == ["tpcap-000", "tpcap-001"] and cases[0].scenario == "tpcap"


def test_every_lot_is_valid_and_its_polygons_simple(lots):
    _, cases, _, _ = lots
    non_convex = 0
    for case in cases:
        assert case_problems(case) == [], (case.name, case_problems(case))
        for poly in np.asarray(case.polygons, np.float64)[np.asarray(case.polygon_mask)]:
            points = polygon_vertices(poly)
            assert geometry.polygon_is_simple(points), (case.name, points)
            non_convex += not _is_convex(points)
    assert non_convex > N_LOTS // 2          # notched kerbs, stars and L-shaped islands


def test_lots_are_varied_and_tpcap_like(lots):
    batch, _, _, _ = lots
    spot = batch.spot
    # the spot is a bay / gap sized for the car (not TPCAP's 0.10 m goal box): the car fits with room
    np.testing.assert_allclose(spot[:, 3], float(CAR.length) + scenarios.TP_SPOT_EXTRA_LENGTH, rtol=1e-6)
    np.testing.assert_allclose(spot[:, 4], float(CAR.width) + scenarios.TP_SPOT_EXTRA_WIDTH, rtol=1e-6)
    # bays (spot across the row, its back to a wall) and curb gaps (along the row) both occur:
    # the spot's long axis points at the nearest wall for a bay and runs along it for a gap.
    x, y, yaw = spot[:, 0], spot[:, 1], spot[:, 2]
    wall_dist = np.stack([x, LOT[0] - x, y, LOT[1] - y], -1)
    nearest = np.argmin(wall_dist, axis=-1)
    wall_normal_is_x = nearest < 2
    along_x = np.abs(np.cos(yaw)) > np.abs(np.sin(yaw))
    bay = along_x == wall_normal_is_x
    assert 0.35 < bay.mean() < 0.65, bay.mean()
    # spots on every side of the lot
    assert len(np.unique(nearest)) == 4
    # lots are not empty, and their polygon count varies
    count = batch.polygon_mask.sum(axis=1)
    assert count.mean() > 6 and len(np.unique(count)) >= 6
    # parked cars as quadrilaterals, islands with more vertices
    n_vertices = [len(polygon_vertices(p)) for p in batch.polygons[batch.polygon_mask]]
    assert {4, 6, 8} <= set(n_vertices)
    # the start is some metres from the spot, at all headings
    foot = np.asarray(CAR.footprint(batch.start[:, 0], batch.start[:, 1], batch.start[:, 2]))
    distance = np.hypot(foot[:, 0] - x, foot[:, 1] - y)
    assert np.median(distance) > 6.0 and (distance > 4.0).mean() > 0.99
    assert np.histogram(batch.start[:, 2], bins=8, range=(-np.pi, np.pi))[0].min() > N_LOTS // 20


def test_deterministic_per_key(lots):
    batch, cases, sample, keys = lots
    again = jax.device_get(sample(keys))
    for a, b in zip(jax.tree_util.tree_leaves(batch), jax.tree_util.tree_leaves(again)):
        np.testing.assert_array_equal(a, b)
    # sample_cases(name, n, seed) draws from split(key(seed), n): the same lots as the batch
    np.testing.assert_array_equal(np.asarray(cases[7].polygons), batch.polygons[7])
    assert len(np.unique(batch.start.round(4), axis=0)) == N_LOTS
    assert not np.allclose(batch.spot[0], batch.spot[1])


def test_env_resets_and_steps_compiling_once():
    env = jaxpark.make("tpcap", car="tpcap", lot_width=LOT[0], lot_height=LOT[1], lidar_noise=0.0)
    assert env.params.max_polygons == scenarios.CAPACITY["tpcap"][2]
    n = 64

    @jax.jit
    @chex.assert_max_traces(n=1)
    def rollout(keys, actions):
        first = jax.vmap(env.reset)(keys)
        def body(states, action):
            states = jax.vmap(jaxpark.step, in_axes=(None, 0, 0))(env.params, states, action)
            return states, (states.done, states.info["collision"])
        return first, *jax.lax.scan(body, first, actions)

    actions = jax.random.uniform(jax.random.key(1), (40, n, 2), minval=-1.0, maxval=1.0)
    first, states, (done, collision) = rollout(jax.random.split(jax.random.key(0), n), actions)
    assert not bool(jnp.any(first.info["collision"]))
    assert np.all(np.isfinite(np.asarray(first.obs)))
    _, states, _ = rollout(jax.random.split(jax.random.key(2), n), actions)   # no retrace
    assert np.all(np.isfinite(np.asarray(states.obs)))
    assert bool(np.any(np.asarray(collision)))   # random driving hits things (polygons or walls)


def test_save_and_load_round_trip(lots, tmp_path):
    _, cases, _, _ = lots
    path = tmp_path / "tpcap.json"
    save_cases(path, cases[:20])
    assert json.loads(path.read_text())["format"] == "jaxpark-cases/2"
    loaded = load_cases(path)
    assert [c.name for c in loaded] == [c.name for c in cases[:20]]
    for a, b in zip(cases[:20], loaded):
        np.testing.assert_allclose(np.asarray(b.start), np.asarray(a.start), atol=1e-6)
        np.testing.assert_allclose(np.asarray(b.spot), np.asarray(a.spot), atol=1e-6)
        real_a = [polygon_vertices(p) for p in np.asarray(a.polygons)[np.asarray(a.polygon_mask)]]
        real_b = [polygon_vertices(p) for p in np.asarray(b.polygons)[np.asarray(b.polygon_mask)]]
        assert len(real_a) == len(real_b)
        for pa, pb in zip(real_a, real_b):
            np.testing.assert_allclose(pb, pa, atol=1e-6)
        assert int(np.asarray(b.obstacle_mask).sum()) == int(np.asarray(a.obstacle_mask).sum())
