"""Tracked moving obstacles in the observation (EnvConfig.track_moving) against a hand computation."""

import math

import jax
import numpy as np
import pytest

import jaxpark
from jaxpark import env as envlib

import casekit

PEDESTRIANS = [  # centre, size, ground velocity
    {"x": 9.0, "y": 8.0, "yaw": 0.0, "length": 0.5, "width": 0.5, "vx": 0.8, "vy": 0.0},      # 4.7 m ahead
    {"x": 6.0, "y": 10.0, "yaw": 0.0, "length": 0.5, "width": 0.5, "vx": 0.0, "vy": -1.0},    # 2.6 m, left
    {"x": 19.5, "y": 19.5, "yaw": 0.0, "length": 0.5, "width": 0.5, "vx": 0.5, "vy": 0.5},    # beyond 10 m
]


def _tracks(n_tracked, yaw=0.3, moving=PEDESTRIANS, tmp_path=None):
    case = casekit.load_one(tmp_path, casekit.case_dict(start={"x": 4.0, "y": 8.0, "yaw": yaw}, moving=moving))
    env = jaxpark.make("perpendicular", jaxpark.EnvConfig(track_moving=n_tracked, max_moving=4))
    state = env.reset_to(case, jax.random.PRNGKey(0))
    return env, case, state


def _by_hand(case, yaw, peds, max_speed):
    car = case.car
    off = 0.5 * car.length - car.rear_overhang
    cx, cy = 4.0 + off * math.cos(yaw), 8.0 + off * math.sin(yaw)
    rows = []
    for p in peds:
        dx, dy = p["x"] - cx, p["y"] - cy
        if math.hypot(dx, dy) > 10.0:
            continue
        c, s = math.cos(yaw), math.sin(yaw)
        rows.append((math.hypot(dx, dy), [(dx * c + dy * s) / 10, (-dx * s + dy * c) / 10,
                                          (p["vx"] * c + p["vy"] * s) / max_speed,
                                          (-p["vx"] * s + p["vy"] * c) / max_speed, 1.0]))
    return [r for _, r in sorted(rows, key=lambda t: t[0])]


@pytest.mark.parametrize("n_tracked", [1, 3, 6])
def test_tracks_are_the_nearest_moving_boxes_in_the_car_frame(n_tracked, tmp_path):
    env, case, state = _tracks(n_tracked, tmp_path=tmp_path)
    base = envlib.OBS_HEAD + env.params.n_rays + env.params.grid_size ** 2
    assert env.obs_dim == base + 5 * n_tracked and state.obs.shape == (env.obs_dim,)
    got = np.asarray(state.obs[base:]).reshape(n_tracked, 5)
    want = _by_hand(case, 0.3, PEDESTRIANS, float(env.params.max_speed))[:n_tracked]
    want += [[0.0] * 5] * (n_tracked - len(want))     # the far one and empty slots read 0
    np.testing.assert_allclose(got, np.asarray(want), atol=1e-5)
    # The rest of the observation is the one without tracks.
    plain = jaxpark.make("perpendicular", jaxpark.EnvConfig(max_moving=4)).reset_to(case, jax.random.PRNGKey(0))
    np.testing.assert_array_equal(np.asarray(state.obs[:base]), np.asarray(plain.obs))


def test_tracks_follow_the_pedestrians_through_a_step(tmp_path):
    env, case, state = _tracks(2, yaw=0.0, tmp_path=tmp_path)
    nxt = env.step(state, jax.numpy.zeros(2))
    moved = [dict(p, x=p["x"] + 0.1 * p["vx"], y=p["y"] + 0.1 * p["vy"]) for p in PEDESTRIANS]
    want = _by_hand(case, 0.0, moved, float(env.params.max_speed))[:2]
    np.testing.assert_allclose(np.asarray(nxt.obs[-10:]).reshape(2, 5), np.asarray(want), atol=1e-5)


def test_a_lot_without_moving_obstacles_has_empty_tracks(tmp_path):
    env, _, state = _tracks(2, moving=[], tmp_path=tmp_path)
    assert np.all(np.asarray(state.obs[-10:]) == 0.0)
    perp = jaxpark.make("perpendicular", jaxpark.EnvConfig(track_moving=2))   # no moving slots at all
    assert perp.params.max_moving == 0
    base = envlib.OBS_HEAD + perp.params.n_rays + perp.params.grid_size ** 2
    for seed in (1, 2):
        obs = np.asarray(perp.reset(jax.random.PRNGKey(seed)).obs)
        assert obs.shape == (perp.obs_dim,) == (base + 10,)
        np.testing.assert_array_equal(obs[base:], np.zeros(10))      # both track slots exactly 0
        assert np.any(obs[:base] != 0.0)                              # (the rest is a real observation)


def test_negative_track_moving_is_rejected():
    with pytest.raises(ValueError, match="track_moving"):
        jaxpark.make("mixed", jaxpark.EnvConfig(track_moving=-1))
