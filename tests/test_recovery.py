"""The shield's back-off (EnvConfig.shield_recover, jaxpark.shield point 7): its counters by
hand, its action, a deadlocked car that backs off in the env, and the replay rows it drove."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import casekit
import jaxpark
from jaxpark import decisions, shield
from jaxpark.vehicle import car_preset

CAR = car_preset("default")


def test_the_counters_follow_the_shield_decision_by_decision():
    """K = 3: three shielded decisions in a row start a back-off of three; shielded decisions
    during it do not count; an unshielded one resets the count."""
    shielded = [1, 1, 0, 1, 1, 1, 1, 1, 1, 0, 1]
    want = [(1, 0), (2, 0), (0, 0), (1, 0), (2, 0), (0, 3), (0, 2), (0, 1), (0, 0), (0, 0), (1, 0)]
    blocked, backing = jnp.int32(0), jnp.int32(0)
    got = []
    for flag in shielded:
        blocked, backing = shield.recovery(3, blocked, backing, jnp.asarray(bool(flag)))
        got.append((int(blocked), int(backing)))
    assert got == want


@pytest.mark.parametrize("action, want", [
    ((0.4, 1.0), (0.4, -1.0)), ((-1.0, 0.2), (-1.0, -0.6)), ((0.0, -0.9), (0.0, 0.9)),
    ((0.5, -0.1), (0.5, 0.6)), ((0.0, 0.0), (0.0, 0.6)),
])
def test_back_off_reverses_the_throttle_and_keeps_the_steering(action, want):
    np.testing.assert_allclose(np.asarray(shield.back_off(jnp.asarray(action))), want, atol=1e-6)


def test_a_nan_throttle_stays_nan_for_the_simulator_to_count():
    out = np.asarray(shield.back_off(jnp.array([0.3, jnp.nan])))
    assert out[0] == pytest.approx(0.3) and np.isnan(out[1])


def _toward_box(tmp_path):
    """The car at (4, 8) heading +x, 1 m in front of its bumper a box that fills the way."""
    front = 4.0 + float(CAR.length) - float(CAR.rear_overhang)
    return casekit.load_one(tmp_path, casekit.case_dict(
        name="deadlock", moving=[],
        obstacles=[{"x": front + 1.0 + 0.5, "y": 8.0, "yaw": 0.0, "length": 1.0, "width": 4.0}]))


def _drive(env, case, decisions_n, action=(0.0, 1.0), repeat=3):
    step = jax.jit(lambda s: decisions.drive(env.params, s, jnp.asarray(action, jnp.float32), repeat))
    observe = jax.jit(lambda s, k: jaxpark.env.observe_state(env.params, s, k))
    s = env.reset_to(case, jax.random.key(0))
    rows = []
    for i in range(decisions_n):
        s = observe(step(s), jax.random.key(i))
        rows.append(dict(x=float(s.vehicle.x), shielded=bool(s.info["shielded"]), backed=bool(s.info["backed_off"]),
                         blocked=int(s.info["blocked"]), backing=int(s.info["backing"]),
                         collision=bool(s.info["collision"])))
    return rows


def test_a_car_held_at_a_box_backs_off_and_comes_back(tmp_path):
    """A policy that only ever says "full ahead" at a box: without the back-off the shield holds
    the car at the box for good; with shield_recover = 4, after 4 shielded decisions the car
    reverses for 4 (info["backed_off"]), then drives up again: never touching the box."""
    case = _toward_box(tmp_path)
    kw = dict(lidar_noise=0.0, shield=True, shield_map=True, shield_substitute="nearest", shield_margin=0.06)
    stuck = _drive(jaxpark.make("perpendicular", **kw), case, 40)
    rocking = _drive(jaxpark.make("perpendicular", shield_recover=4, **kw), case, 40)
    for rows in (stuck, rocking):
        assert not any(r["collision"] for r in rows)
    assert not any(r["backed"] for r in stuck)
    xs = [r["x"] for r in stuck[15:]]
    assert max(xs) - min(xs) < 0.3                     # held at the box
    backed = [i for i, r in enumerate(rocking) if r["backed"]]
    assert len(backed) >= 8
    first = backed[0]
    assert backed[:4] == list(range(first, first + 4))  # four decisions in a row
    assert [r["shielded"] for r in rocking[first - 4:first]] == [True] * 4
    assert rocking[first - 1]["backing"] == 4 and rocking[first + 3]["backing"] == 0
    # backing off moves the car away from the box, by more than the stuck car ever moves
    assert rocking[first - 1]["x"] - rocking[first + 3]["x"] > 0.5
    with pytest.raises(ValueError, match="shield_recover needs shield"):
        jaxpark.make("perpendicular", shield_recover=4)
    with pytest.raises(ValueError, match="shield_recover must be >= 0"):
        jaxpark.make("perpendicular", shield=True, shield_recover=-1)


def test_off_the_counters_stay_zero(tmp_path):
    case = _toward_box(tmp_path)
    rows = _drive(jaxpark.make("perpendicular", lidar_noise=0.0, shield=True), case, 20)
    assert any(r["shielded"] for r in rows)
    assert all((r["blocked"], r["backing"], r["backed"]) == (0, 0, False) for r in rows)


def test_the_replay_stores_the_back_off_it_drove(tmp_path):
    """A trainer whose env backs off stores the reversed action it drove in those rows, the
    agent's own in the others."""
    from jaxpark.agents import core, trainer
    from jaxpark.agents.config import CurriculumConfig, DemoConfig, TrainConfig
    from jaxpark.env import EnvConfig, make_params

    cfg = TrainConfig(hidden=(8,), num_envs=4, batch_size=8, buffer_size=64, learning_starts=1000, action_repeat=3,
                      env=EnvConfig(n_rays=8, grid_size=1, lidar_noise=0.0, shield=True, shield_recover=2),
                      curriculum=CurriculumConfig(enabled=False), demos=DemoConfig(enabled=False))
    algo, params = core.make_algorithm(cfg), make_params(cfg.env)
    ts = trainer.init_state(cfg, algo, params, jax.random.PRNGKey(0))
    case = _toward_box(tmp_path)
    start = jaxpark.env.reset_to(params, case, jax.random.key(0))
    # every lot is the deadlock; lots 0 and 1 are in a back-off already, lots 2 and 3 are not
    states = jax.tree_util.tree_map(lambda a: jnp.stack([a] * 4), start)
    states = states.replace(info={**states.info, "backing": jnp.array([2, 2, 0, 0], jnp.int32)})
    ts = ts.replace(env_states=states)
    nxt, rows = jax.jit(lambda ts, k: trainer.collect(cfg, algo, params, ts, k))(ts, jax.random.PRNGKey(2))
    backed = np.asarray(nxt.env_states.info["backed_off"])
    np.testing.assert_array_equal(backed, [True, True, False, False])
    uniform, _ = algo.explore(ts.agent, ts.env_states.obs, jax.random.PRNGKey(2), jnp.array(True))
    stored, drove, uniform = (np.asarray(a) for a in (rows["action"], nxt.env_states.info["action"], uniform))
    np.testing.assert_allclose(stored[:2], drove[:2], atol=1e-6)               # what it drove
    np.testing.assert_allclose(stored[:2, 0], uniform[:2, 0], atol=1e-6)        # the agent's steering,
    assert np.all(np.sign(stored[:2, 1]) == -np.sign(uniform[:2, 1]))           # its throttle reversed
    np.testing.assert_allclose(stored[2:], uniform[2:], atol=1e-6)              # the agent's own
