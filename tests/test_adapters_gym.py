"""jaxpark.adapters.gym: registered ids, check_env, make_vec, seeding, SameStep auto-reset."""

import warnings

import jax
import numpy as np
import pytest

import casekit


_need = casekit.need_extra

gymnasium = _need("gymnasium")
from gymnasium.utils.env_checker import check_env, data_equivalence  # noqa: E402
from gymnasium.vector import AutoresetMode, SyncVectorEnv  # noqa: E402

import jaxpark  # noqa: E402
from jaxpark.adapters import gym as adapter  # noqa: E402
from jaxpark.adapters.gym import ParkingEnv, ParkingVectorEnv  # noqa: E402

SMALL = dict(n_rays=16, grid_size=1)
OBS_DIM = 9 + 16 + 1


def policy_actions(rng, n):
    """Random steering; lot 0 stands (it runs out of time), the others reverse at full throttle
    (they crash within 10-60 steps)."""
    throttle = np.where(np.arange(n) == 0, 0.0, -1.0)
    return np.stack([rng.uniform(-1, 1, n), throttle], axis=1).astype(np.float32)


def test_registered_ids_and_check_env():
    assert set(adapter.IDS) <= set(gymnasium.registry)
    env = gymnasium.make("jaxpark/Perpendicular-v0", **SMALL)
    assert isinstance(env.unwrapped, ParkingEnv) and env.unwrapped.scenario == "perpendicular"
    assert gymnasium.make("jaxpark/Mixed-v0", **SMALL).unwrapped.scenario == "mixed"
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)
    # The observation box is unbounded on purpose (honest: positions scale with the lot); the
    # checker's only remarks are about that.
    remarks = [str(w.message) for w in caught if "infinity" not in str(w.message)]
    assert remarks == []
    obs_space, act_space = env.observation_space, env.action_space
    assert obs_space.shape == (OBS_DIM,) and obs_space.dtype == np.float32
    assert act_space.shape == (2,) and act_space.dtype == np.float32
    assert (act_space.low == -1).all() and (act_space.high == 1).all()
    obs, info = env.reset(seed=5)
    assert obs.dtype == np.float32 and obs.shape == (OBS_DIM,)
    np.testing.assert_array_equal(obs, jaxpark.reset_env(jax.random.PRNGKey(5), env.unwrapped.params).obs)
    assert info == {"success": False, "loose_success": False, "collision": False, "steps": 0}
    obs, reward, terminated, truncated, info = env.step(np.array([0.2, 0.5], np.float32))
    assert isinstance(reward, float) and isinstance(terminated, bool) and isinstance(truncated, bool)
    assert info["steps"] == 1


def test_make_vec_gives_the_jitted_vector_env():
    envs = gymnasium.make_vec("jaxpark/Perpendicular-v0", num_envs=3, action_repeat=2, **SMALL)
    assert isinstance(envs, ParkingVectorEnv) and envs.num_envs == 3 and envs.action_repeat == 2
    assert gymnasium.make_vec("jaxpark/Parallel-v0", num_envs=2, **SMALL).scenario == "parallel"
    assert envs.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
    assert envs.single_observation_space.shape == (OBS_DIM,) and envs.single_action_space.shape == (2,)
    assert envs.observation_space.shape == (3, OBS_DIM) and envs.action_space.shape == (3, 2)
    obs, info = envs.reset(seed=1)
    assert obs.shape == (3, OBS_DIM) and obs.dtype == np.float32
    assert info["steps"].tolist() == [0] * 3 and info["_steps"].all()
    obs, reward, terminated, truncated, info = envs.step(envs.action_space.sample())
    assert reward.shape == terminated.shape == truncated.shape == (3,)
    assert terminated.dtype == truncated.dtype == bool and reward.dtype == np.float64
    assert info["steps"].tolist() == [2] * 3      # one decision = action_repeat dt steps


def run(envs, seed, n_steps, rng_seed=0):
    rng = np.random.default_rng(rng_seed)
    out = [envs.reset(seed=seed)]
    for _ in range(n_steps):
        out.append(envs.step(policy_actions(rng, envs.num_envs)))
    return out


def test_seeding_gives_identical_episodes():
    a = ParkingVectorEnv("perpendicular", 3, max_steps=12, **SMALL)
    b = ParkingVectorEnv("perpendicular", 3, max_steps=12, **SMALL)
    ra, rb = run(a, 21, 30), run(b, 21, 30)
    assert data_equivalence(ra, rb, exact=True)          # across resets too
    rc = run(b, 22, 0)
    assert not np.array_equal(ra[0][0], rc[0][0])
    # Lot i of a vector env seeded s is the single env seeded s + i.
    single = ParkingEnv("perpendicular", max_steps=12, **SMALL)
    for i in range(3):
        np.testing.assert_array_equal(single.reset(seed=21 + i)[0], ra[0][0][i])
    # The constructor's seed seeds the first unseeded reset the same way.
    c = ParkingVectorEnv("perpendicular", 3, seed=21, max_steps=12, **SMALL)
    np.testing.assert_array_equal(c.reset()[0], ra[0][0])


def test_same_step_autoreset_matches_gymnasium_sync_vector_env():
    """The jitted vector env returns exactly what Gymnasium's own SyncVectorEnv in SameStep mode
    returns over single ParkingEnvs: fresh first observations where episodes ended, the ended
    episodes' last observations in info["final_obs"], their info in info["final_info"]."""
    n, max_steps = 3, 30
    ours = ParkingVectorEnv("perpendicular", n, max_steps=max_steps, **SMALL)
    sync = SyncVectorEnv([lambda: ParkingEnv("perpendicular", max_steps=max_steps, **SMALL) for _ in range(n)],
                         autoreset_mode=AutoresetMode.SAME_STEP)
    ro, rs = run(ours, 3, 70), run(sync, 3, 70)
    n_term = n_trunc = 0
    for k, (o, s) in enumerate(zip(ro, rs)):
        if k == 0:
            assert data_equivalence(o, s, exact=True)
            continue
        # Bit for bit but the reward: XLA sums it in another order for a batch of 1 than of 3.
        np.testing.assert_allclose(o[1], s[1], rtol=1e-6, atol=1e-6)
        assert data_equivalence(o[:1] + o[2:], s[:1] + s[2:], exact=True), f"step {k} differs"
        obs, reward, terminated, truncated, info = o
        done = terminated | truncated
        assert not (terminated & truncated).any()
        if done.any():
            np.testing.assert_array_equal(info["_final_obs"], done)
            fi = info["final_info"]
            for i in np.flatnonzero(done):
                assert not np.array_equal(info["final_obs"][i], obs[i])
                if truncated[i]:   # out of time: exactly max_steps dt steps, neither parked nor crashed
                    assert fi["steps"][i] == max_steps and not fi["collision"][i] and not fi["success"][i]
                else:              # terminated: parked or crashed
                    assert fi["collision"][i] or fi["success"][i]
                assert info["steps"][i] == 0            # the fresh lot's info at the top level
            assert all(x is None for x in info["final_obs"][~done])
        n_term, n_trunc = n_term + terminated.sum(), n_trunc + truncated.sum()
    assert n_term > 0 and n_trunc > 0
