"""The lattice guide (EnvConfig.guide, jaxpark.guide): its value against Dijkstra in NumPy, its
free states against sampled footprints, and a car walled off from its spot that the guide takes
round the wall where the back-off alone rocks in place."""

from __future__ import annotations

import heapq
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import casekit
import jaxpark
from jaxpark import decisions, guide, scenarios
from jaxpark.env import reset_to


@pytest.fixture(scope="module")
def mixed_lot():
    return scenarios.sample_cases("mixed", 1, 3)[0].strip()


def _dijkstra(terminal, cost, successor):
    """Least cost to a goal from every state (NumPy, heapq): edges s -> successor[s, p] of
    cost[s, p], searched backwards from the goals at their terminal cost."""
    terminal = terminal.reshape(-1)
    cost, successor = cost.reshape(len(terminal), -1), successor.reshape(len(terminal), -1)
    preds = [[] for _ in range(len(terminal))]
    for s, p in zip(*np.nonzero(np.isfinite(cost))):
        preds[successor[s, p]].append((s, float(cost[s, p])))
    dist = terminal.astype(np.float64).copy()
    heap = [(d, s) for s, d in enumerate(dist) if np.isfinite(d)]
    heapq.heapify(heap)
    while heap:
        d, t = heapq.heappop(heap)
        if d > dist[t]:
            continue
        for s, c in preds[t]:
            if d + c < dist[s]:
                dist[s] = d + c
                heapq.heappush(heap, (d + c, s))
    return dist


def test_the_value_is_the_least_cost_to_a_goal_as_dijkstra_finds_it(mixed_lot):
    n = guide.cells_for(20.0)
    graph = jax.jit(lambda c: guide.lattice_graph(c, n))(mixed_lot)
    value = np.asarray(jax.jit(guide.value_iteration)(graph)).reshape(-1)
    want = _dijkstra(*(np.asarray(a) for a in graph))
    finite = np.isfinite(want)
    assert 0.05 < finite.mean() < 0.95                      # a lot with walls in it, not all reachable
    np.testing.assert_array_equal(np.isfinite(value), finite)
    np.testing.assert_allclose(value[finite], want[finite], rtol=1e-5, atol=1e-4)
    assert np.isfinite(np.asarray(graph.terminal)).sum() > 0
    # a goal costs at most the length of its clear path, a shortest path within TERMINAL (one candidate)
    goals = np.isfinite(np.asarray(graph.terminal).reshape(-1))
    assert np.all(value[goals] <= np.asarray(graph.terminal).reshape(-1)[goals] + 1e-6)
    assert np.all(np.asarray(graph.terminal).reshape(-1)[goals] <= guide.TERMINAL + 1e-6)


def test_free_states_keep_clear_of_the_obstacles_and_the_walls(mixed_lot):
    """A state is not free where a point of its grown footprint (sampled on a 5 cm grid, in
    NumPy) lies in an obstacle box or outside the lot; it is free where the grown footprint's
    circumcircle meets no obstacle's and stays in the lot."""
    n = guide.cells_for(20.0)
    free = np.asarray(jax.jit(lambda c: guide.free_states(c, n))(mixed_lot))
    car = mixed_lot.car
    length, width = float(car.length) + 2 * guide.MARGIN, float(car.width) + 2 * guide.MARGIN
    boxes = np.asarray(mixed_lot.obstacles)[np.asarray(mixed_lot.obstacle_mask)]
    assert len(boxes) and not np.asarray(mixed_lot.polygon_mask).any()
    u, w = np.meshgrid(np.linspace(-length / 2, length / 2, int(length / 0.05) + 1),
                       np.linspace(-width / 2, width / 2, int(width / 0.05) + 1))
    rng = np.random.default_rng(0)
    cell = 20.0 / n
    seen = {True: 0, False: 0}
    for i, j, h in zip(rng.integers(0, n, 3000), rng.integers(0, n, 3000), rng.integers(0, guide.HEADINGS, 3000)):
        x, y, yaw = (i + 0.5) * cell, (j + 0.5) * cell, h * 2 * math.pi / guide.HEADINGS
        off = 0.5 * float(car.length) - float(car.rear_overhang)
        cx, cy = x + off * math.cos(yaw), y + off * math.sin(yaw)
        px = cx + u * math.cos(yaw) - w * math.sin(yaw)
        py = cy + u * math.sin(yaw) + w * math.cos(yaw)
        inside = (px < 0) | (px > 20) | (py < 0) | (py > 20)
        for bx, by, byaw, bl, bw in boxes[:, :5]:
            lu = (px - bx) * math.cos(byaw) + (py - by) * math.sin(byaw)
            lw = -(px - bx) * math.sin(byaw) + (py - by) * math.cos(byaw)
            inside |= (np.abs(lu) < bl / 2 - 1e-3) & (np.abs(lw) < bw / 2 - 1e-3)
        if inside.any():
            assert not free[i, j, h], (i, j, h)
            seen[False] += 1
        radius = math.hypot(length, width) / 2
        far = all(math.hypot(cx - bx, cy - by) > radius + math.hypot(bl, bw) / 2 + 1e-3
                  for bx, by, _, bl, bw in boxes[:, :5])
        if far and radius < cx < 20 - radius and radius < cy < 20 - radius:
            assert free[i, j, h], (i, j, h)
            seen[True] += 1
    assert seen[True] > 300 and seen[False] > 300


def _walled_off(tmp_path):
    """The car at (4, 8) heading +x, 1 m in front of its bumper a wall 1 m thick from y = 5 to
    y = 15; the spot is a bay on the far side of the wall, 14 m of path away."""
    return casekit.load_one(tmp_path, casekit.case_dict(
        name="walled", moving=[],
        spot={"x": 14.0, "y": 2.5, "yaw": 1.5708, "length": 4.0, "width": 2.0},
        obstacles=[{"x": 8.5, "y": 10.0, "yaw": 0.0, "length": 1.0, "width": 10.0}]))


ENV = dict(lidar_noise=0.0, shield=True, shield_map=True, shield_substitute="nearest", shield_margin=0.06,
           shield_recover=4, finish="reeds_shepp", finish_detour=1.0)


def _run(params, case, throttle=1.0):
    """A policy that only ever says "full ahead" (or ``throttle``), one decision every 3 steps, to the end."""
    @jax.jit
    def run(case, key):
        episode = decisions.run_episode(params, lambda s: jnp.array([0.0, throttle]), reset_to(params, case, key),
                                        repeat=3, poses=True)
        return episode.final, episode.poses

    final, poses = run(case, jax.random.key(0))
    final, poses = run(case, jax.random.key(1))
    assert run._cache_size() == 1                       # compiled once
    return final, np.asarray(poses)[: int(final.info["steps"]) + 1]


def test_a_car_walled_off_from_its_spot_is_guided_round_the_wall_and_parks(tmp_path):
    case = _walled_off(tmp_path)
    params = jaxpark.make("perpendicular", guide=1, **ENV).params
    final, poses = _run(params, case)
    assert bool(final.info["success"]) and not bool(final.info["collision"])
    assert int(final.info["backoffs"]) >= 1
    # it went round an end of the wall (y < 5 or y > 15 where x = 8.5) to the far side
    beside = poses[np.abs(poses[:, 0] - 8.5) < 0.5]
    assert len(beside) and np.all((beside[:, 1] < 5.0) | (beside[:, 1] > 15.0))
    assert poses[-1, 0] > 12.0
    # the lattice computed when the guide is first due (one lot, as plan drives it): the same drive
    lazy, lazy_poses = _run(params.replace(guide_lazy=True), case)
    np.testing.assert_array_equal(lazy_poses, poses)
    stuck, _ = _run(jaxpark.make("perpendicular", **ENV).params, case)
    assert not bool(stuck.info["success"]) and not bool(stuck.info["collision"])   # rocks at the wall


def test_a_car_that_stands_still_is_guided_without_a_back_off_and_parks(tmp_path):
    # A policy that never moves is never held by the shield: no back-off, so only the stall
    # (no Reeds-Shepp progress for STALL_DECISIONS decisions) hands it to the guide.
    case = _walled_off(tmp_path)
    final, poses = _run(jaxpark.make("perpendicular", guide=2, **ENV).params, case, throttle=0.0)
    assert bool(final.info["success"]) and not bool(final.info["collision"])
    # it stood still for the first STALL_DECISIONS decisions (3 steps each), then the guide drove it off
    first_move = np.argmax(np.hypot(poses[:, 0] - poses[0, 0], poses[:, 1] - poses[0, 1]) > 1e-3)
    assert first_move == 3 * guide.STALL_DECISIONS + 1
    # without the guide it stands where it started until the time runs out
    still, still_poses = _run(jaxpark.make("perpendicular", **ENV).params, case, throttle=0.0)
    assert not bool(still.info["success"]) and bool(still.info["truncated"])
    np.testing.assert_allclose(still_poses[:, :2], poses[:1, :2].repeat(len(still_poses), 0), atol=1e-6)


def test_bad_guide_settings_are_refused():
    from jaxpark.agents.config import TrainConfig, check_train_config
    from jaxpark.env import EnvConfig
    with pytest.raises(ValueError, match="env.guide must be 0 in training .a deployment option: put guide=2 in deploy_env"):
        check_train_config(TrainConfig(env=EnvConfig(shield=True, shield_recover=4, guide=2, finish="reeds_shepp")))
    check_train_config(TrainConfig(env=EnvConfig(shield=True, shield_recover=4, finish="reeds_shepp"),
                                   deploy_env=("guide=2",)))
    with pytest.raises(ValueError, match="guide needs shield_recover"):
        jaxpark.make("perpendicular", shield=True, guide=1, finish="reeds_shepp")
    with pytest.raises(ValueError, match="guide needs finish: reeds_shepp"):
        jaxpark.make("perpendicular", shield=True, shield_recover=4, guide=1)
    from jaxpark.cli import finish_overrides
    assert finish_overrides("none") == ["finish=none", "guide=0"] and finish_overrides("policy") == []
    with pytest.raises(ValueError, match="guide must be >= 0"):
        jaxpark.make("perpendicular", shield=True, shield_recover=4, guide=-1, finish="reeds_shepp")
