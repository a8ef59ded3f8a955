"""The layers under every driver: the gymnax-shaped core, the decision loop and the auto-reset.

- a loop written outside the package, with only ``jaxpark.reset_env`` / ``jaxpark.step_env`` and
  its own reset logic, runs 4096 lots under ``jit(vmap(...))`` and agrees with ``jaxpark.step``
  on the same keys wherever no lot restarts, and compiles once;
- ``step_env`` never resets and never shields; ``autoreset_step`` takes any reset distribution;
- ``run_episode``'s records are the states it drove through.
"""

import types

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxpark
from jaxpark import autoreset, decisions
from jaxpark.env import advance, first_state, observe_state

import casekit


def test_an_outside_loop_over_4096_lots_agrees_with_jaxpark_step():
    env = jaxpark.make("perpendicular")
    params = env.params
    n = 4096

    @jax.jit
    @chex.assert_max_traces(n=1)
    def user_step(step_keys, reset_keys, states, actions):
        """A user's own loop: step the core, and reset finished lots with reset_env."""
        def one(k_step, k_reset, state, action):
            stepped = jaxpark.step_env(k_step, state, action, params)
            fresh = jaxpark.reset_env(k_reset, params)
            return jax.tree_util.tree_map(lambda a, b: jnp.where(state.done, a, b), fresh, stepped)
        return jax.vmap(one)(step_keys, reset_keys, states, actions)

    reference = jax.jit(jax.vmap(jaxpark.step, in_axes=(None, 0, 0)))
    states = jax.jit(jax.vmap(jaxpark.reset_env, in_axes=(0, None)))(jax.random.split(jax.random.key(0), n), params)
    actions = jax.random.uniform(jax.random.key(1), (6, n, 2), minval=-1.0, maxval=1.0)
    compared = 0
    for t in range(6):
        # jaxpark.step observes with the third key of state.key's split; give the core that key.
        keys = jax.vmap(lambda k: jax.random.split(k, 3))(states.key)
        ref = reference(params, states, actions[t])
        mine = user_step(keys[:, 2], keys[:, 1], states, actions[t])
        running = ~np.asarray(states.done)
        for name, a, b in (("obs", mine.obs, ref.obs), ("x", mine.vehicle.x, ref.vehicle.x),
                           ("yaw", mine.vehicle.yaw, ref.vehicle.yaw), ("v", mine.vehicle.v, ref.vehicle.v),
                           ("reward", mine.reward, ref.reward), ("done", mine.done, ref.done)):
            # Two compiled programs may fuse float ops differently: agreement to float32 rounding.
            np.testing.assert_allclose(np.asarray(a)[running], np.asarray(b)[running], rtol=1e-5, atol=1e-6,
                                       err_msg=name)
        compared += int(running.sum())
        states = mine.replace(key=ref.key)
    assert compared > 5 * n   # only the lots that ended (collided) are not compared


def test_step_env_neither_resets_nor_shields(tmp_path):
    case = casekit.load_one(tmp_path, casekit.case_dict(moving=[]))
    shielded = jaxpark.make("perpendicular", lidar_noise=0.0, shield=True, max_steps=3)
    state = shielded.reset_to(case, jax.random.key(0))
    full = jnp.array([0.0, 1.0])
    for _ in range(5):
        state = jaxpark.step_env(jax.random.key(1), state, full, shielded.params)
    # Truncated at 3 steps, then stepped on twice more as it is: the core has no auto-reset.
    assert int(state.info["steps"]) == 5 and bool(state.done) and bool(state.info["truncated"])
    np.testing.assert_allclose(float(state.vehicle.v), 5 * 0.2, atol=1e-6)   # never braked
    assert not bool(state.info["shielded"])


def test_autoreset_takes_any_reset_distribution(tmp_path):
    """A custom reset distribution: the given case, the car already rolling backwards."""
    env = jaxpark.make("perpendicular", lidar_noise=0.0, max_steps=2)
    case = casekit.load_one(tmp_path, casekit.case_dict(moving=[]))
    start = env.reset_to(case, jax.random.key(0))

    def backwards(key, params, capacity):
        return autoreset.ResetDraw(case=start.case, speed=jnp.float32(-0.7), steer=jnp.float32(0.1),
                                   tag=jnp.ones((), bool))

    step = jax.jit(lambda s, a: autoreset.autoreset_step(env.params, s, a, 1, backwards))
    s, tag = step(start, jnp.zeros(2))
    s, tag = step(s, jnp.zeros(2))
    assert bool(s.done) and not bool(tag)
    s, tag = step(s, jnp.zeros(2))      # the restart: the draw's speed and steering, tagged
    assert bool(tag) and not bool(s.done) and int(s.info["steps"]) == 0
    np.testing.assert_allclose([float(s.vehicle.v), float(s.vehicle.steer)], [-0.7, 0.1], atol=1e-7)
    np.testing.assert_allclose([float(s.vehicle.x), float(s.vehicle.y)], np.asarray(case.start[:2]), atol=1e-6)


def test_run_episode_records_the_states_it_drives_through(tmp_path):
    env = jaxpark.make("perpendicular", lidar_noise=0.05)
    case = casekit.load_one(tmp_path, casekit.case_dict(moving=[]))
    state = env.reset_to(case, jax.random.key(4))
    act = lambda s: jnp.array([0.5, 0.6]) - 0.05 * s.obs[:2]
    ep = jax.jit(lambda s: decisions.run_episode(env.params, act, s, 3, 60, poses=True, transitions=True))(state)
    # The same decisions by hand: drive, then observe with the decision key.
    decide = jax.jit(lambda s: observe_state(env.params, decisions.drive(env.params, s, act(s), 3), decisions.decision_key(s)))
    s, rows, obs = state, [], []
    while int(s.info["steps"]) < 60 and not bool(s.done):
        obs.append(np.asarray(s.obs))
        s = decide(s)
        rows.append([float(s.vehicle.x), float(s.vehicle.y)])
    n_dec = len(obs)
    tr = jax.device_get(ep.transitions)
    assert tr["valid"][:n_dec].all() and not tr["valid"][n_dec:].any()
    np.testing.assert_allclose(tr["obs"][:n_dec], np.stack(obs), atol=1e-5)   # one loop vs decision by decision
    np.testing.assert_allclose(tr["next_obs"][n_dec - 1], np.asarray(s.obs), atol=1e-5)
    steps = int(ep.final.info["steps"])
    assert steps == int(s.info["steps"])
    # Every third pose is the state after a decision.
    np.testing.assert_allclose(np.asarray(ep.poses)[3:steps + 1:3, :2], np.asarray(rows)[:steps // 3], atol=1e-5)
    np.testing.assert_allclose(float(ep.ret), float(np.sum(tr["reward"][:n_dec])), rtol=1e-5)


def test_evaluate_fresh_is_the_decision_loop_on_reset_env_lots():
    env = jaxpark.make("parallel", n_rays=16, grid_size=2, max_steps=40)
    policy = lambda w, obs: jnp.tanh(w * obs[..., :2])
    metrics = decisions.evaluate_fresh(env.params, policy, 2, 8)(jnp.float32(0.5), jax.random.key(9))
    keys = jax.random.split(jax.random.key(9), 8)
    decide = jax.jit(lambda s: observe_state(env.params, decisions.drive(env.params, s, policy(0.5, s.obs), 2),
                                             decisions.decision_key(s)))
    steps = []
    for k in keys:
        s = jaxpark.reset_env(k, env.params)
        while not bool(s.done):
            s = decide(s)
        steps.append(int(s.info["steps"]))
    assert float(metrics["mean_steps"]) == pytest.approx(np.mean(steps))


def test_first_state_and_advance_are_the_reset_and_step_of_a_case(tmp_path):
    env = jaxpark.make("perpendicular", lidar_noise=0.0)
    case = casekit.load_one(tmp_path, casekit.case_dict(moving=[]))
    state = env.reset_to(case, jax.random.key(0))
    again = observe_state(env.params, first_state(env.params, state.case, state.key), jax.random.key(7))
    np.testing.assert_allclose(np.asarray(again.obs), np.asarray(state.obs), atol=1e-6)   # no noise: same scan
    stepped = advance(env.params, state, jnp.array([0.0, 1.0]))
    assert float(stepped.vehicle.v) == pytest.approx(0.2) and int(stepped.info["steps"]) == 1
    np.testing.assert_array_equal(np.asarray(stepped.obs), np.asarray(state.obs))   # obs not yet updated


def test_rollout_cases_compiles_ahead_and_runs_each_case_once(tmp_path):
    """Each batch runs exactly once (the rollout is compiled ahead, not run twice to time it):
    the policy is called as often as when every case is rolled out on its own, and the timing
    splits compile from run."""
    env = jaxpark.make("perpendicular", lidar_noise=0.0, max_steps=30)
    start = casekit.case_dict()["start"]
    cases = [casekit.load_one(tmp_path, casekit.case_dict(moving=[], start={**start, "x": 9.0 + i}), name=f"{i}.json")
             for i in range(3)]
    calls = []

    def policy(obs):
        jax.debug.callback(lambda: calls.append(1))
        return jnp.array([0.0, 0.5])

    for case, key in zip(cases, decisions.case_keys(0, 3)):
        decisions.rollout(env.params, policy, case, key=key)
    alone = len(calls)
    calls.clear()
    timing = {}
    rows = list(decisions.rollout_cases(env.params, policy, cases, seed=0, batch=1, timing=timing))
    assert [i for i, _, _ in rows] == [0, 1, 2] and alone > 0
    assert len(calls) == alone
    assert timing["compile_s"] > 0.0 and timing["run_s"] > 0.0


def test_a_policy_s_weights_are_an_argument_of_its_rollout(tmp_path):
    """With ``policy_params`` the weights are an argument of the compiled rollout, not constants
    in it: the same program drives any weights (one trace, the same lowered text, so the
    persistent cache serves the next policy of that network), and the trajectory is bit for bit
    the one of the policy with its weights closed over."""
    env = jaxpark.make("perpendicular", lidar_noise=0.0, max_steps=30)
    cases = [casekit.load_one(tmp_path, casekit.case_dict(moving=[]))] * 2
    net = lambda w, obs: jnp.tanh(w["a"] @ obs[:4] + w["b"])           # noqa: E731
    weights = [{"a": jax.random.normal(jax.random.key(i), (2, 4)), "b": jnp.full((2,), 0.5)} for i in range(2)]
    keys = decisions.case_keys(0, 2)
    run = decisions.make_rollout(env.params, chex.assert_max_traces(net, n=1), action_repeat=2)
    mine = [jax.device_get(run(cases[0], keys[0], w)) for w in weights]    # one trace for both
    assert not np.array_equal(mine[0]["x"], mine[1]["x"])
    closed = decisions.make_rollout(env.params, lambda obs: net(weights[0], obs), action_repeat=2)(cases[0], keys[0])
    chex.assert_trees_all_equal(mine[0], jax.device_get(closed))
    texts = [decisions.make_rollout(env.params, net, action_repeat=2).lower(cases[0], keys[0], w).as_text()
             for w in weights]
    assert texts[0] == texts[1]
    one_by_one = [rows for _, _, rows in decisions.rollout_cases(env.params, net, cases, 2, seed=0, batch=1,
                                                                 policy_params=weights[0])]
    np.testing.assert_array_equal(one_by_one[0]["x"], mine[0]["x"])
    # a loaded policy is driven by its network and weights, anything else by its act
    assert decisions.policy_runner(types.SimpleNamespace(act=len, apply=net, params=weights[0])) == (net, weights[0])
    assert decisions.policy_runner(types.SimpleNamespace(act=len)) == (len, None)
