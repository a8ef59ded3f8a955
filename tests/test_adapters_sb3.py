"""jaxpark.adapters.sb3: the SB3 VecEnv, short SB3 / SBX SAC runs on it, and their policies
exported to jaxpark policy directories that load_policy and evaluate take."""


import numpy as np
import pytest

import casekit


_need = casekit.need_extra


_need("gymnasium")
torch = _need("torch")
sb3 = _need("stable_baselines3")
sbx = _need("sbx")

from jaxpark.adapters.gym import ParkingVectorEnv  # noqa: E402
from jaxpark.adapters.sb3 import ParkingVecEnv, export_policy, jax_policy  # noqa: E402

SMALL = dict(n_rays=16, grid_size=1)


def actions(rng, n):
    """Random steering; lot 0 stands (runs out of time), the others reverse at full throttle (crash)."""
    throttle = np.where(np.arange(n) == 0, 0.0, -1.0)
    return np.stack([rng.uniform(-1, 1, n), throttle], axis=1).astype(np.float32)


def test_vec_env_terminal_observation_and_time_limit():
    n, max_steps = 3, 30
    env = ParkingVecEnv("perpendicular", n, seed=3, max_steps=max_steps, **SMALL)
    gym_env = ParkingVectorEnv("perpendicular", n, max_steps=max_steps, **SMALL)
    assert env.num_envs == n and env.observation_space.shape == (9 + 16 + 1,) and env.action_space.shape == (2,)
    obs = env.reset()
    np.testing.assert_array_equal(obs, gym_env.reset(seed=3)[0])     # the same engine, the same seeds
    assert obs.dtype == np.float32 and obs.shape == (n, 26)
    assert env.get_attr("render_mode") == [None] * n and env.env_is_wrapped(object) == [False] * n
    rng = np.random.default_rng(0)
    seen = {"truncated": 0, "terminated": 0}
    lengths = np.zeros(n, int)
    for _ in range(70):
        a = actions(rng, n)
        obs, rewards, dones, infos = env.step(a)
        g_obs, g_rew, g_term, g_trunc, g_info = gym_env.step(a)
        np.testing.assert_array_equal(obs, g_obs)
        np.testing.assert_array_equal(dones, g_term | g_trunc)
        assert rewards.dtype == np.float32 and dones.dtype == bool
        lengths += 1
        for i in np.flatnonzero(dones):
            info = infos[i]
            np.testing.assert_array_equal(info["terminal_observation"], g_info["final_obs"][i])
            assert not np.array_equal(info["terminal_observation"], obs[i])     # obs is the fresh lot's
            assert info["TimeLimit.truncated"] == bool(g_trunc[i])
            assert info["episode"]["l"] == lengths[i]
            if info["TimeLimit.truncated"]:
                assert lengths[i] == max_steps and not info["collision"] and not info["is_success"]
            else:
                assert info["collision"] or info["is_success"]
            seen["truncated" if info["TimeLimit.truncated"] else "terminated"] += 1
            lengths[i] = 0
        assert all(infos[i] == {} for i in np.flatnonzero(~dones))
    assert seen["truncated"] > 0 and seen["terminated"] > 0
    assert env.env_steps == 70 * n


@pytest.fixture
def one_torch_thread():
    before = torch.get_num_threads()
    torch.set_num_threads(1)      # torch's OpenMP threads and XLA's fight over 2 cores otherwise
    yield
    torch.set_num_threads(before)


@pytest.mark.parametrize("library", ["sbx", "stable_baselines3"])
def test_peer_sac_trains_and_its_policy_is_a_jaxpark_policy(library, tmp_path, one_torch_thread):
    from jaxpark.evaluate import evaluate
    from jaxpark.policies import load_policy
    from jaxpark.scenarios import sample_cases

    lib = sbx if library == "sbx" else sb3
    # 3 lots, action_repeat 2: the shapes of tests/test_adapters_gym.py, so the env compiles once.
    env = ParkingVecEnv("perpendicular", 3, seed=0, action_repeat=2, max_steps=40, **SMALL)
    model = lib.SAC("MlpPolicy", env, learning_starts=100, batch_size=32, policy_kwargs={"net_arch": [32, 32]},
                    seed=0, verbose=0)
    model.learn(300)
    assert model.num_timesteps == 300 and len(model.ep_info_buffer) > 0
    obs = np.random.default_rng(1).normal(0.0, 1.0, (256, 26)).astype(np.float32)
    want, _ = model.predict(obs, deterministic=True)
    np.testing.assert_allclose(np.asarray(jax_policy(model)(obs)), want, atol=1e-5, rtol=0)

    directory = export_policy(model, tmp_path / "policy")
    policy = load_policy(directory)                   # the same loader evaluate and plan use
    assert policy.method == "sac" and policy.action_repeat == 2 and policy.env_config.n_rays == 16
    np.testing.assert_allclose(np.asarray(policy.act(obs)), want, atol=1e-5, rtol=0)
    if library == "stable_baselines3":   # evaluate's own path takes it (once: it compiles a rollout)
        result = evaluate(policy, sample_cases("perpendicular", 2, seed=5), seed=0, check=False)
        assert result["n"] == 2 and result["method"] == "sac" and 0.0 <= result["strict_success"] <= 1.0
