"""jaxpark.adapters.gymnax: a real gymnax environment, gymnax 1.x conventions, equal to the core."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import casekit


_need = casekit.need_extra

gymnax = _need("gymnax")
from gymnax.environments import environment, spaces  # noqa: E402
from gymnax.wrappers.purerl import LogWrapper  # noqa: E402

import jaxpark  # noqa: E402
from jaxpark.adapters.gymnax import ParkingGymnax, ParkingParams, ParkingState  # noqa: E402

MAX_STEPS = 40
ENV = ParkingGymnax("perpendicular", n_rays=16, grid_size=1, max_steps=MAX_STEPS)
PARAMS = ENV.default_params
# Jitted once for the module (jaxpark.reset_env / step_env are jitted too: compare like with like).
RESET_ENV, STEP_ENV, GET_OBS = jax.jit(ENV.reset_env), jax.jit(ENV.step_env), jax.jit(ENV.get_obs)


def _plain(x):
    x = jnp.asarray(x)
    return np.asarray(jax.random.key_data(x) if jnp.issubdtype(x.dtype, jax.dtypes.prng_key) else x)


def trees_equal(a, b):
    la, ta = jax.tree_util.tree_flatten(a)
    lb, tb = jax.tree_util.tree_flatten(b)
    return ta == tb and all(np.array_equal(_plain(x), _plain(y)) for x, y in zip(la, lb))


def test_is_a_gymnax_environment_with_gymnax_spaces():
    assert isinstance(ENV, environment.Environment)
    assert isinstance(PARAMS, ParkingParams) and isinstance(PARAMS, environment.EnvParams)
    assert PARAMS.max_steps_in_episode == MAX_STEPS
    assert ParkingGymnax("parallel", action_repeat=3, max_steps=40).default_params.max_steps_in_episode == 14
    obs_space, act_space = ENV.observation_space(PARAMS), ENV.action_space(PARAMS)
    assert isinstance(obs_space, spaces.Box) and isinstance(act_space, spaces.Box)
    assert obs_space.shape == (9 + 16 + 1,) and obs_space.dtype == jnp.float32
    assert act_space.shape == (2,) and act_space.low == -1.0 and act_space.high == 1.0
    assert ENV.num_actions == 2
    a = act_space.sample(jax.random.key(0))
    assert a.shape == (2,) and a.dtype == jnp.float32 and bool(act_space.contains(a))
    with pytest.raises(ValueError, match="action_repeat"):
        ParkingGymnax("perpendicular", action_repeat=0)
    with pytest.raises(TypeError, match="unknown option"):
        ParkingGymnax("perpendicular", n_rayz=3)


def test_reset_env_and_step_env_are_the_core():
    key = jax.random.key(3)
    obs, state = RESET_ENV(key, PARAMS)
    assert isinstance(state, ParkingState) and int(state.time) == 0
    assert trees_equal(state.env, jaxpark.reset_env(key, PARAMS.env))
    assert obs.shape == (ENV.obs_shape[0],) and obs.dtype == jnp.float32
    action = jnp.array([0.4, -0.7], jnp.float32)
    k = jax.random.key(4)
    obs2, state2, reward, terminated, info = STEP_ENV(k, state, action, PARAMS)
    core = jaxpark.step_env(k, state.env, action, PARAMS.env)
    assert trees_equal(state2.env, core)
    np.testing.assert_array_equal(obs2, core.obs)
    assert reward.shape == () and reward.dtype == jnp.float32 and float(reward) == float(core.reward)
    assert terminated.dtype == jnp.bool_ and not bool(terminated)
    assert set(info) == {"success", "loose_success", "collision", "steps", "discount"} and int(info["steps"]) == 1
    assert int(state2.time) == 1
    # The time limit as gymnax defines it: reached, even on a step that also terminates.
    info = state2.env.info
    last = state2.replace(env=state2.env.replace(info={**info, "steps": jnp.int32(MAX_STEPS), "terminated": jnp.array(True)}))
    assert bool(ENV.is_truncated(last, PARAMS)) and bool(ENV.is_terminated(last, PARAMS))
    assert not bool(ENV.is_truncated(state2, PARAMS))
    # get_obs: the stored observation, or the sensors again with a key.
    np.testing.assert_array_equal(ENV.get_obs(state2), obs2)
    np.testing.assert_array_equal(GET_OBS(state2, PARAMS, k), obs2)


def test_gymnax_loop_over_4096_lots_auto_resets_with_terminated_and_truncated_apart():
    """A PureJaxRL-style loop, gymnax's own step under jit(vmap) over 4096 lots in LogWrapper:
    the lots standing still run out of time at step MAX_STEPS (truncated, not terminated), lots
    at full throttle crash (terminated, collision, discount 0, not truncated); where an episode
    ended the returned observation is a fresh lot's (``reset_env`` of gymnax's reset key) and
    ``info["final_observation"]`` the ended episode's last one (``step_env`` of its step key)."""
    env = LogWrapper(ENV)
    n = 4096
    obs, state = jax.jit(jax.vmap(env.reset, in_axes=(0, None)))(jax.random.split(jax.random.key(0), n), PARAMS)
    actions = jnp.where(jnp.arange(n)[:, None] % 2 == 0, jnp.zeros(2), jnp.array([0.0, 1.0]))
    step = jax.jit(jax.vmap(env.step, in_axes=(0, 0, 0, None)))
    keep = ("collision", "discount", "terminated", "truncated", "returned_episode", "returned_episode_lengths")
    rows, states, step_keys = [], [state], []
    for key in jax.random.split(jax.random.key(1), MAX_STEPS + 5):
        ks = jax.random.split(key, n)
        obs, state, reward, term, trunc, info = step(ks, state, actions, PARAMS)
        rows.append({"obs": obs, "term": term, "trunc": trunc, "final": info["final_observation"], "reward": reward,
                     "time": state.env_state.time, **{k: info[k] for k in keep}})
        states.append(state)
        step_keys.append(ks)
    rows = jax.device_get(jax.tree_util.tree_map(lambda *x: jnp.stack(x), *rows))
    assert rows["obs"].shape == (MAX_STEPS + 5, n, ENV.obs_shape[0]) and rows["obs"].dtype == np.float32
    assert rows["reward"].dtype == np.float32 and np.isfinite(rows["obs"]).all()
    np.testing.assert_array_equal(rows["term"], rows["terminated"])
    np.testing.assert_array_equal(rows["trunc"], rows["truncated"])
    done = rows["term"] | rows["trunc"]
    np.testing.assert_array_equal(rows["returned_episode"], done)
    # gymnax's truncated is the time limit reached (a crash on the last step would set both).
    assert (rows["returned_episode_lengths"][rows["trunc"]] == MAX_STEPS).all()
    np.testing.assert_array_equal(rows["final"][~done], rows["obs"][~done])   # no episode ended: the same
    # Standing still: truncated exactly at MAX_STEPS decisions, never terminated.
    still = np.arange(n) % 2 == 0
    assert not rows["term"][:, still].any()
    assert (rows["trunc"][:, still].sum(axis=0) == 1).all() and rows["trunc"][MAX_STEPS - 1, still].all()
    assert (rows["returned_episode_lengths"][MAX_STEPS - 1, still] == MAX_STEPS).all()
    # Full throttle: most crash (terminated: a collision, discount 0).
    assert rows["term"][:, ~still].any(axis=0).mean() > 0.5
    assert rows["collision"][rows["term"]].all() and (rows["discount"][rows["term"]] == 0).all()
    t_done, i_done = np.nonzero(done)
    assert (rows["time"][t_done, i_done] == 0).all()
    # The obs / final_observation of some ended episodes against the unbatched core.
    for t, i in list(zip(t_done, i_done))[:: max(1, len(t_done) // 6)]:
        k_step, k_reset = jax.random.split(step_keys[t][i])
        before = jax.tree_util.tree_map(lambda x: x[i], states[t].env_state)
        final = STEP_ENV(k_step, before, actions[i], PARAMS)[0]
        np.testing.assert_allclose(rows["final"][t, i], final, atol=1e-5)
        np.testing.assert_allclose(rows["obs"][t, i], RESET_ENV(k_reset, PARAMS)[0], atol=1e-5)
        assert not np.allclose(rows["obs"][t, i], rows["final"][t, i])
