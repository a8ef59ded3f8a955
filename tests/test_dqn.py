"""DQN / Double DQN: action grid, epsilon schedule, targets against hand computations, the
termination/truncation split, a tiny run of the shared trainer that compiles once and exports,
and a short run that must learn."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxpark.agents import CurriculumConfig, DQNConfig, TrainConfig, make_algorithm
from jaxpark.agents import dqn as D
from jaxpark.agents import trainer as tr
from jaxpark.env import EnvConfig

GRID = DQNConfig()


# --- action grid ---------------------------------------------------------------------------------

def test_default_grid_is_5_steer_by_3_throttle():
    grid = np.asarray(D.action_grid(GRID))
    assert grid.shape == (15, 2) and D.n_actions(GRID) == 15
    assert np.all(grid >= -1.0) and np.all(grid <= 1.0)
    assert sorted(set(grid[:, 0])) == [-1.0, -0.5, 0.0, 0.5, 1.0]
    assert sorted(set(grid[:, 1])) == [-1.0, 0.0, 1.0]
    # index i -> (steer_bins[i // 3], throttle_bins[i % 3])
    np.testing.assert_array_equal(grid[0], [-1.0, -1.0])
    np.testing.assert_array_equal(grid[7], [0.0, 0.0])      # straight, hold speed
    np.testing.assert_array_equal(grid[6], [0.0, -1.0])     # straight, brake / full reverse
    np.testing.assert_array_equal(grid[14], [1.0, 1.0])
    assert len({tuple(r) for r in grid}) == 15


def test_index_action_round_trip_and_nearest():
    idx = jnp.arange(15)
    np.testing.assert_array_equal(D.action_to_index(GRID, D.index_to_action(GRID, idx)), idx)
    # nearest level per component, batched
    a = jnp.array([[0.3, 0.6], [-0.8, -0.4], [2.0, -3.0]])
    np.testing.assert_array_equal(D.action_to_index(GRID, a), [3 * 3 + 2, 0 * 3 + 1, 4 * 3 + 0])


def test_custom_grid_and_bad_configs():
    cfg = DQNConfig(steer_bins=(-1.0, 1.0), throttle_bins=(-1.0, 0.0, 0.5, 1.0))
    grid = np.asarray(D.action_grid(cfg))
    assert grid.shape == (8, 2)
    np.testing.assert_array_equal(grid[6], [1.0, 0.5])
    for bad in (DQNConfig(steer_bins=(-2.0, 0.0)), DQNConfig(steer_bins=()), DQNConfig(target_period=0)):
        with pytest.raises(ValueError):
            D.check_config(bad)


# --- epsilon -------------------------------------------------------------------------------------

def test_linear_epsilon():
    cfg = DQNConfig(eps_start=1.0, eps_end=0.1, eps_decay_steps=1000)
    for steps, want in ((0, 1.0), (250, 0.775), (500, 0.55), (1000, 0.1), (5000, 0.1)):
        assert float(D.epsilon(cfg, steps)) == pytest.approx(want, abs=1e-6)


def test_env_steps_from_gradient_counter():
    cfg = TrainConfig(algo="dqn", num_envs=32, updates_per_step=4)
    # 4 gradient steps per collection step of 32 env steps
    assert int(D.learning_env_steps(cfg, jnp.int32(0))) == 0
    assert int(D.learning_env_steps(cfg, jnp.int32(3))) == 0
    assert int(D.learning_env_steps(cfg, jnp.int32(4))) == 32
    assert int(D.learning_env_steps(cfg, jnp.int32(400))) == 3200


# --- targets -------------------------------------------------------------------------------------

R = jnp.array([1.0, 0.5, -2.0])
TERM = jnp.array([False, True, False])
NQ_TARGET = jnp.array([[1.0, 3.0, 2.0], [5.0, 0.0, 1.0], [0.0, -1.0, 4.0]])
NQ_ONLINE = jnp.array([[4.0, 0.0, 1.0], [0.0, 0.0, 9.0], [0.0, 7.0, 0.0]])


def test_dqn_max_target_by_hand():
    y = D.q_target(R, TERM, NQ_TARGET, NQ_ONLINE, 0.9, double=False)
    # max_a Q_target(s'): 3, (terminated), 4
    np.testing.assert_allclose(y, [1.0 + 0.9 * 3.0, 0.5, -2.0 + 0.9 * 4.0], rtol=1e-6)


def test_double_dqn_target_by_hand():
    y = D.q_target(R, TERM, NQ_TARGET, NQ_ONLINE, 0.9, double=True)
    # online argmax: 0, 2, 1 -> target values 1, (terminated), -1
    np.testing.assert_allclose(y, [1.0 + 0.9 * 1.0, 0.5, -2.0 + 0.9 * -1.0], rtol=1e-6)


def test_truncation_bootstraps_termination_does_not():
    # A truncated (time-limit) row is stored with terminated=False: it bootstraps.
    nq = jnp.array([[2.0, 1.0]])
    trunc = D.q_target(jnp.array([0.0]), jnp.array([False]), nq, nq, 0.5, double=True)
    term = D.q_target(jnp.array([0.0]), jnp.array([True]), nq, nq, 0.5, double=True)
    assert float(trunc[0]) == pytest.approx(1.0) and float(term[0]) == 0.0


def _tiny_config(algo="dqn", **dqn):
    return TrainConfig(algo=algo, hidden=(8,), gamma=0.9, batch_size=3, num_envs=4, updates_per_step=2,
                       dqn=dataclasses.replace(DQNConfig(), **dqn))


def _batch(obs_dim, key, valid=(True, True, True)):
    k1, k2 = jax.random.split(key)
    return {"obs": jax.random.normal(k1, (3, obs_dim)), "next_obs": jax.random.normal(k2, (3, obs_dim)),
            "action": jnp.array([0, 4, 14], jnp.int32), "reward": R, "terminated": TERM,
            "valid": jnp.array(valid)}


@pytest.mark.parametrize("algo", ["dqn", "ddqn"])
def test_update_uses_the_right_target(algo):
    cfg = _tiny_config(algo)
    algorithm = make_algorithm(cfg)
    agent = algorithm.init(jax.random.PRNGKey(0), 6)
    # Make the target net differ from the online one, so the two targets differ.
    agent = agent.replace(target_q=algorithm.init(jax.random.PRNGKey(1), 6).q)
    batch = _batch(6, jax.random.PRNGKey(2))
    net = D.network(cfg)
    qt = np.asarray(net.apply(agent.target_q, batch["next_obs"]))
    qo = np.asarray(net.apply(agent.q, batch["next_obs"]))
    boot = qt[np.arange(3), qo.argmax(-1)] if algo == "ddqn" else qt.max(-1)
    assert not np.allclose(qt[np.arange(3), qo.argmax(-1)], qt.max(-1))   # the two targets differ here
    want = np.asarray(R) + 0.9 * (1.0 - np.asarray(TERM)) * boot
    q = np.asarray(net.apply(agent.q, batch["obs"]))[np.arange(3), [0, 4, 14]]
    update = jax.jit(algorithm.update)
    new, metrics = update(agent, batch, jax.random.PRNGKey(3))
    assert float(metrics["target"]) == pytest.approx(want.mean(), rel=1e-5)
    td = q - want
    huber = np.where(np.abs(td) <= 1.0, 0.5 * td ** 2, np.abs(td) - 0.5)
    assert float(metrics["q_loss"]) == pytest.approx(huber.mean(), rel=1e-5)
    assert int(new.grad_steps) == 1
    # An invalid row (a reset transition) is weighed out of target and loss.
    b2 = _batch(6, jax.random.PRNGKey(2), valid=(True, False, True))
    _, m2 = update(agent, b2, jax.random.PRNGKey(3))
    assert float(m2["target"]) == pytest.approx(want[[0, 2]].mean(), rel=1e-5)
    # n-step rows bootstrap with their own discount (gamma ** m), not gamma.
    discount = jnp.array([0.9, 0.81, 0.729])
    _, m3 = update(agent, {**batch, "discount": discount}, jax.random.PRNGKey(3))
    want3 = np.asarray(R) + np.asarray(discount) * (1.0 - np.asarray(TERM)) * boot
    assert float(m3["target"]) == pytest.approx(want3.mean(), rel=1e-5)


def test_hard_target_updates():
    cfg = _tiny_config("dqn", target_period=2)
    algorithm = make_algorithm(cfg)
    agent = algorithm.init(jax.random.PRNGKey(0), 6)
    batch = _batch(6, jax.random.PRNGKey(2))
    upd = jax.jit(algorithm.update)
    a1, _ = upd(agent, batch, None)      # step 1: target untouched
    leaf = lambda t: np.asarray(jax.tree_util.tree_leaves(t)[0])
    np.testing.assert_array_equal(leaf(a1.target_q), leaf(agent.target_q))
    assert not np.array_equal(leaf(a1.q), leaf(agent.q))
    a2, _ = upd(a1, batch, None)         # step 2: hard copy
    np.testing.assert_array_equal(leaf(a2.target_q), leaf(a2.q))


def test_explore_uniform_greedy_and_policy():
    cfg = _tiny_config("dqn", eps_start=0.0, eps_end=0.0)
    algorithm = make_algorithm(cfg)
    agent = algorithm.init(jax.random.PRNGKey(0), 6)
    obs = jax.random.normal(jax.random.PRNGKey(5), (64, 6))
    explore = jax.jit(algorithm.explore)
    action, index = explore(agent, obs, jax.random.PRNGKey(6), jnp.bool_(False))
    assert index.dtype == jnp.int32 and action.shape == (64, 2)
    greedy = jnp.argmax(D.network(cfg).apply(agent.q, obs), -1)
    np.testing.assert_array_equal(index, greedy)                      # eps = 0: greedy
    np.testing.assert_array_equal(action, D.index_to_action(cfg.dqn, index))
    np.testing.assert_array_equal(algorithm.policy(algorithm.export(agent), obs), action)
    _, rand = explore(agent, obs, jax.random.PRNGKey(6), jnp.bool_(True))
    assert len(set(np.asarray(rand).tolist())) > 5                      # uniform phase: random indices


# --- the shared trainer --------------------------------------------------------------------------

def test_tiny_train_run_compiles_once_and_exports(tmp_path):
    from jaxpark.checkpoint import export_policy
    from jaxpark.config import to_dict
    from jaxpark.policies import load_policy

    cfg = TrainConfig(algo="ddqn", num_envs=4, hidden=(8,), batch_size=8, buffer_size=256, learning_starts=8,
                      updates_per_step=2, log_every=16, eval_episodes=2,
                      env=EnvConfig(scenario="parallel", n_rays=4, grid_size=1, max_steps=12, shield=True),
                      curriculum=CurriculumConfig(enabled=False),   # the curriculum path is SAC's test; compile less
                      dqn=DQNConfig(eps_decay_steps=64))
    trainer = tr.make_trainer(cfg)
    ts = trainer.init(jax.random.PRNGKey(0))
    ts, m1 = trainer.train_chunk(ts, trainer.iters_per_chunk)
    ts, m2 = trainer.train_chunk(ts, trainer.iters_per_chunk)
    assert trainer.train_chunk.jitted._cache_size() == 1
    assert int(ts.step) == 32
    # learning from env step 8: iterations at steps 8, 12, ..., 28 -> 6 x 2 gradient steps
    assert int(ts.agent.grad_steps) == 12
    assert ts.buffer.data["action"].dtype == jnp.int32
    assert all(np.isfinite(float(v)) for v in m2.values())
    # epsilon after 6 collection steps of 4 env steps each of learning, on its linear schedule
    eps = float(D.epsilon(cfg.dqn, D.learning_env_steps(cfg, ts.agent.grad_steps)))
    assert eps == pytest.approx(1.0 - 0.95 * 24 / 64, abs=1e-6) and eps < float(m2["epsilon"]) < float(m1["epsilon"])
    # Export and reload as a shipped policy: the config has a dqn group and no sac group.
    assert "sac" not in to_dict(cfg) and to_dict(cfg)["dqn"]["target_period"] == 1000
    path = export_policy(str(tmp_path / "policy"), cfg.algo, to_dict(cfg), trainer.algo.export(ts.agent))
    policy = load_policy(path)
    assert policy.train_config == cfg
    assert policy.env_config.shield and policy.env_params().shield      # the shield travels with the policy
    obs = jax.random.normal(jax.random.PRNGKey(3), (5, policy.obs_dim))
    np.testing.assert_array_equal(policy.act(obs), trainer.algo.policy(trainer.algo.export(ts.agent), obs))
    grid = {tuple(r) for r in np.asarray(D.action_grid(cfg.dqn)).tolist()}
    assert all(tuple(r) in grid for r in np.asarray(policy.act(obs)).tolist())


def test_short_run_learns_to_drive_toward_the_spot():
    """DQN learns the trivial task of test_sac (reward: progress toward the spot): the greedy
    policy's progress over 30 steps rises from below 0 m to over 1.5 m.

    Measured 2026-12-16: -1.25 m before, 2.73 m after 9 600 env steps (2 400 gradient steps, seeded)."""
    from test_sac import LEARN, returns_before_and_after_a_chunk

    cfg = dataclasses.replace(LEARN, algo="dqn", sac=None, dqn=DQNConfig(lr=1e-3, eps_decay_steps=2000, target_period=100))
    before, after = returns_before_and_after_a_chunk(cfg)
    assert before < 0.5 and after > 1.5, (before, after)
