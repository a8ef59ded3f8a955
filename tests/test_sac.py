"""SAC and the shared trainer: losses and targets by hand, entropy tuning, termination vs
truncation, the replay buffer, the curriculum, checkpoints and resume, one compile per chunk,
and a short run that must learn (tiny networks, a trivial reward)."""

import dataclasses

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxpark
from jaxpark.agents import CurriculumConfig, SACConfig, TrainConfig
from jaxpark.agents import curriculum
from jaxpark.agents import replay as rb
from jaxpark.agents import sac
from jaxpark.agents import trainer as tr
from jaxpark.agents.networks import squash_sample
from jaxpark.config import ConfigError
from jaxpark.env import EnvConfig, RewardConfig

TINY = TrainConfig(hidden=(16, 16), num_envs=4, batch_size=16, buffer_size=256, learning_starts=32, updates_per_step=1,
                   log_every=64, eval_every=64, eval_episodes=4, checkpoint_every=64, total_steps=128,
                   env=EnvConfig(n_rays=8, grid_size=1, max_steps=30, lidar_noise=0.0),
                   curriculum=CurriculumConfig(walk_min=1.0, walk_max=1.0, p_generator_min=0.0, p_generator_max=0.0))
D = jaxpark.make_params(TINY.env).obs_dim


def _with(cfg, **sac_keys):
    return dataclasses.replace(cfg, sac=dataclasses.replace(cfg.sac, **sac_keys))


def _batch(b=3, key=0):
    k = jax.random.split(jax.random.PRNGKey(key), 4)
    return {"obs": jax.random.normal(k[0], (b, D)), "action": jax.random.uniform(k[1], (b, 2), minval=-1, maxval=1),
            "reward": jnp.array([1.0, -0.5, 2.0])[:b], "next_obs": jax.random.normal(k[2], (b, D)),
            "terminated": jnp.array([False, True, False])[:b], "valid": jnp.array([True, True, True])[:b]}


def test_soft_target_by_hand():
    y = sac.soft_target(jnp.array([1.0, 2.0]), jnp.array([False, True]), jnp.array([[1.0, 3.0], [2.0, 0.0]]),
                        jnp.array([0.5, 0.2]), 0.1, 0.9)
    # row 0: 1 + 0.9 * (min(1, 2) - 0.1 * 0.5) = 1.855; row 1 terminated: just r = 2
    np.testing.assert_allclose(y, [1.855, 2.0], rtol=1e-6)


def test_truncation_bootstraps_termination_does_not():
    nq, lp = jnp.array([[5.0], [5.0]]), jnp.array([0.0])
    assert float(sac.soft_target(jnp.array([1.0]), jnp.array([True]), nq, lp, 0.1, 0.99)[0]) == pytest.approx(1.0)
    assert float(sac.soft_target(jnp.array([1.0]), jnp.array([False]), nq, lp, 0.1, 0.99)[0]) == pytest.approx(1.0 + 0.99 * 5.0)
    # The env keeps them apart: reaching max_steps is truncated, not terminated.
    env = jaxpark.make("perpendicular", max_steps=2, lidar_noise=0.0)
    s = env.step(env.step(env.reset(jax.random.key(0)), jnp.zeros(2)), jnp.zeros(2))
    assert bool(s.done) and bool(s.info["truncated"]) and not bool(s.info["terminated"])


def test_losses_by_hand():
    agent = sac.make_sac(TINY).init(jax.random.PRNGKey(1), D).replace(log_alpha=jnp.log(0.2))
    batch, key = _batch(), jax.random.PRNGKey(7)

    @jax.jit
    def values(agent, batch, key, lp):
        critic_loss, actor_loss, alpha_loss, y = sac.losses(TINY, agent, batch, key)
        return y, critic_loss(agent.critic)[0], actor_loss(agent.actor)[0], alpha_loss(agent.log_alpha, lp)

    actor, critic = sac.networks(TINY)
    k_next, k_pi = jax.random.split(key)
    m, ls = actor.apply(agent.actor, batch["next_obs"])
    a2, lp2 = squash_sample(m, ls, k_next)
    nq = np.asarray(critic.apply(agent.target_critic, batch["next_obs"], a2))
    y_hand = np.asarray(batch["reward"]) + 0.99 * (1 - np.asarray(batch["terminated"], float)) * (nq.min(0) - 0.2 * np.asarray(lp2))
    m, ls = actor.apply(agent.actor, batch["obs"])
    a, lp = squash_sample(m, ls, k_pi)
    y, lq, lpi, la = values(agent, batch, key, lp)
    np.testing.assert_allclose(y, y_hand, rtol=1e-5, atol=1e-6)
    q = np.asarray(critic.apply(agent.critic, batch["obs"], batch["action"]))
    np.testing.assert_allclose(lq, 0.5 * ((q - y_hand) ** 2).mean(1).sum(), rtol=1e-5)
    qpi = np.asarray(critic.apply(agent.critic, batch["obs"], a)).min(0)
    np.testing.assert_allclose(lpi, np.mean(0.2 * np.asarray(lp) - qpi), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(la, -np.log(0.2) * np.mean(np.asarray(lp) - 2.0), rtol=1e-5)
    # Invalid rows (resets) do not count.
    b2 = {**batch, "valid": jnp.array([True, False, True]), "reward": batch["reward"].at[1].set(1e6)}
    lq2 = values(agent, b2, key, lp)[1]
    keep = [0, 2]
    np.testing.assert_allclose(lq2, 0.5 * ((q[:, keep] - y_hand[keep]) ** 2).mean(1).sum(), rtol=1e-5)


def test_squash_log_prob_matches_density():
    mean, log_std = jnp.array([[0.3, -0.2]]), jnp.array([[-0.5, 0.1]])
    a, lp = squash_sample(mean, log_std, jax.random.PRNGKey(3))
    u = np.arctanh(np.asarray(a, np.float64))
    std = np.exp(np.asarray(log_std, np.float64))
    ref = (-0.5 * ((u - np.asarray(mean)) / std) ** 2 - np.log(std) - 0.5 * np.log(2 * np.pi) - np.log(1 - np.tanh(u) ** 2)).sum()
    np.testing.assert_allclose(lp, ref, rtol=1e-4)
    assert np.all(np.abs(np.asarray(a)) < 1)


@pytest.mark.parametrize("target,direction", [(-2.0, -1), (5.0, +1)])
def test_entropy_tuning_moves_alpha(target, direction):
    algo = sac.make_sac(_with(TINY, target_entropy=target, alpha_lr=1e-2))
    agent = algo.init(jax.random.PRNGKey(2), D)
    upd = jax.jit(lambda a, k: algo.update(a, _batch(), k))
    before = float(agent.log_alpha)
    for i in range(5):
        agent, metrics = upd(agent, jax.random.PRNGKey(i))
    # Initial policy entropy is about -0.2 nats: above -2 (alpha must fall), below 5 (alpha must rise).
    assert np.sign(float(agent.log_alpha) - before) == direction


def test_polyak_target():
    algo = sac.make_sac(TINY)
    agent = algo.init(jax.random.PRNGKey(2), D)
    new, _ = jax.jit(algo.update)(agent, _batch(), jax.random.PRNGKey(0))
    leaf = lambda t: jax.tree_util.tree_leaves(t)[0]
    expect = (1 - TINY.sac.tau) * leaf(agent.target_critic) + TINY.sac.tau * leaf(new.critic)
    np.testing.assert_allclose(leaf(new.target_critic), expect, rtol=1e-6, atol=1e-7)


def test_averaged_actor_is_a_mean_then_an_ema_and_is_what_ships():
    avg, plain = sac.make_sac(_with(TINY, policy_avg=0.25)), sac.make_sac(TINY)
    agent = avg.init(jax.random.PRNGKey(2), D)
    upd = jax.jit(lambda a, k: avg.update(a, _batch(), k))
    leaf = lambda t: np.asarray(jax.tree_util.tree_leaves(t)[0], np.float64)
    actors = []
    for i in range(6):
        agent, _ = upd(agent, jax.random.PRNGKey(i))
        actors.append(leaf(agent.actor))
    # rates 1, 1/2, 1/3, 1/4 (a plain mean of the first four actors), then 0.25 (an EMA)
    expect = np.mean(actors[:4], axis=0)
    for a in actors[4:]:
        expect = 0.75 * expect + 0.25 * a
    np.testing.assert_allclose(leaf(agent.actor_avg), expect, rtol=1e-5, atol=1e-6)
    assert int(agent.avg_count) == 6
    assert avg.export(agent) is agent.actor_avg and avg.variants(agent)["online"] is agent.actor
    # The average never feeds back: the online update is the one without it.
    new_plain, _ = jax.jit(plain.update)(plain.init(jax.random.PRNGKey(2), D), _batch(), jax.random.PRNGKey(0))
    new_avg, _ = upd(avg.init(jax.random.PRNGKey(2), D), jax.random.PRNGKey(0))
    np.testing.assert_array_equal(leaf(new_plain.actor), leaf(new_avg.actor))
    assert new_plain.actor_avg is None and plain.export(new_plain) is new_plain.actor and plain.variants(new_plain) == {}
    with pytest.raises(ValueError, match="policy_avg must be in"):
        tr.make_trainer(_with(TINY, policy_avg=1.0))
    with pytest.raises(ConfigError, match="sac group in a config of algo 'dqn'"):
        TrainConfig(algo="dqn", sac=SACConfig(policy_avg=0.01))     # SAC keys have no place in a DQN config


def test_replay_wraps_around_and_samples_filled_rows():
    buf = rb.init({"x": jnp.zeros(()), "a": jnp.zeros((), jnp.int32)}, 5)
    buf = rb.add(buf, {"x": jnp.array([1.0, 2.0, 3.0]), "a": jnp.array([1, 2, 3])})
    assert int(buf.pos) == 3 and int(buf.size) == 3
    s = rb.sample(buf, jax.random.PRNGKey(0), 200)
    assert set(np.asarray(s["x"]).tolist()) <= {1.0, 2.0, 3.0} and s["a"].dtype == jnp.int32
    buf = rb.add(buf, {"x": jnp.array([4.0, 5.0, 6.0, 7.0]), "a": jnp.array([4, 5, 6, 7])})
    assert int(buf.pos) == 2 and int(buf.size) == 5
    np.testing.assert_array_equal(buf.data["x"], [6.0, 7.0, 3.0, 4.0, 5.0])
    s = rb.sample(buf, jax.random.PRNGKey(1), 500)
    assert set(np.asarray(s["x"]).tolist()) == {3.0, 4.0, 5.0, 6.0, 7.0}
    half = rb.init({"o": jnp.zeros((3,))}, 4, {"o": jnp.float16})
    assert half.data["o"].dtype == jnp.float16
    assert rb.sample(rb.add(half, {"o": jnp.ones((2, 3))}), jax.random.PRNGKey(0), 2)["o"].dtype == jnp.float32


def test_n_step_returns_against_episodes():
    """Two lots, eight collection steps into a 12-row buffer (the first two steps overwritten).
    Lot 0: an episode terminated at t=2, a reset row at t=3, an episode running from t=4. Lot 1:
    an episode truncated at t=3, a reset row at t=4, an episode running from t=5. Every sampled
    row must hold the discounted sum over the rest of its own episode, at most n rewards and none
    beyond the newest step written."""
    n, gamma, stride, steps = 3, 0.5, 2, 8
    episodes = {0: [[0, 1, 2], [4, 5, 6, 7]], 1: [[0, 1, 2, 3], [5, 6, 7]]}
    terminated_at = {(0, 2)}
    reward = lambda lot, t: 1.0 + t + 10.0 * lot
    episode_of = {(lot, t): ep for lot, eps in episodes.items() for ep in eps for t in ep}
    buf = rb.init({"obs": jnp.zeros((1,)), "reward": jnp.zeros(()), "next_obs": jnp.zeros((1,)),
                   "terminated": jnp.zeros((), bool), "valid": jnp.zeros((), bool)}, 12)
    for t in range(steps):
        ids = jnp.array([[100.0 * lot + t] for lot in range(stride)])
        buf = rb.add(buf, {"obs": ids, "next_obs": ids + 0.5,
                           "reward": jnp.array([reward(lot, t) for lot in range(stride)]),
                           "terminated": jnp.array([(lot, t) in terminated_at for lot in range(stride)]),
                           "valid": jnp.array([(lot, t) in episode_of for lot in range(stride)])})
    batch = jax.jit(rb.sample_n_step, static_argnums=(2, 3, 4, 5))(buf, jax.random.PRNGKey(0), 400, n, stride, gamma)
    seen = set()
    for i in range(400):
        lot, t = divmod(int(batch["obs"][i, 0]), 100)
        seen.add((lot, t))
        if (lot, t) not in episode_of:  # a reset row: weighted out by valid, nothing to check
            assert not bool(batch["valid"][i])
            continue
        ep = episode_of[(lot, t)]
        rest = [u for u in ep if u >= t][:n]
        want = sum(gamma ** k * reward(lot, u) for k, u in enumerate(rest))
        assert float(batch["reward"][i]) == pytest.approx(want), (lot, t)
        assert float(batch["discount"][i]) == pytest.approx(gamma ** len(rest)), (lot, t)
        assert float(batch["next_obs"][i, 0]) == 100.0 * lot + rest[-1] + 0.5, (lot, t)
        assert bool(batch["terminated"][i]) == ((lot, rest[-1]) in terminated_at), (lot, t)
    assert seen == {(lot, t) for lot in range(stride) for t in range(2, steps)}  # t = 0, 1 overwritten
    with pytest.raises(ValueError, match="multiple of the stride"):
        rb.sample_n_step(buf, jax.random.PRNGKey(0), 4, n, 5, gamma)


def test_n_step_targets_over_repeated_actions_train_and_bad_values_raise():
    """3-step returns over decisions of ``action_repeat = 2`` env steps (one run checks both, one
    compilation): a collection step is ``num_envs`` decisions of two env steps each, so the step
    counter and the chunk length count env steps and episodes end in half the decisions; a
    replay row sums up to 3 decisions' rewards, discounted ``gamma ** m`` per decision."""
    cfg = dataclasses.replace(TINY, n_step=3, action_repeat=2)
    trainer = tr.make_trainer(cfg)
    assert trainer.iters_per_chunk == 64 // (4 * 2)
    ts = trainer.init(jax.random.PRNGKey(0))
    ts, _ = trainer.train_chunk(ts, trainer.iters_per_chunk)
    assert int(ts.step) == 64 and int(ts.buffer.size) == 32
    steps = np.asarray(ts.env_states.info["steps"])
    assert np.all((steps % 2 == 0) | np.asarray(ts.env_states.done)) and steps.max() > 0
    ts, metrics = trainer.train_chunk(ts, trainer.iters_per_chunk)
    assert np.isfinite(float(metrics["critic_loss"])) and float(metrics["critic_loss"]) > 0.0
    batch = tr.mixed_batch(cfg, ts.buffer, None, jax.random.PRNGKey(1), ts.step)
    m = np.log(np.asarray(batch["discount"])) / np.log(0.99)  # rewards summed per row
    np.testing.assert_allclose(m, np.round(m), atol=1e-3)
    assert set(np.round(m).astype(int).tolist()) <= {1, 2, 3} and 3 in np.round(m)
    with pytest.raises(ValueError, match="n_step"):
        tr.make_trainer(dataclasses.replace(TINY, n_step=0))
    with pytest.raises(ValueError, match="multiple of num_envs"):
        tr.make_trainer(dataclasses.replace(TINY, n_step=2, buffer_size=250))
    for key, value in (("action_repeat", 0), ("num_envs", 0), ("gamma", 1.5)):
        with pytest.raises(ValueError, match=key):
            tr.make_trainer(dataclasses.replace(TINY, **{key: value}))


def test_walk_start_is_free_and_near_the_spot():
    env = jaxpark.make("perpendicular", lidar_noise=0.0)
    case = env.sample_lot(jax.random.key(3))
    for d in (0.5, 3.0, 8.0):
        start = curriculum.walk_start(case, jax.random.PRNGKey(1), d)
        foot = case.car.footprint(*start)
        assert not bool(jaxpark.env.in_collision(case.car, jaxpark.VehicleState(*start, 0.0, 0.0), case, case.moving))
        spot_dist = float(jnp.hypot(foot[0] - case.spot[0], foot[1] - case.spot[1]))
        assert spot_dist <= d + 1e-3
        assert spot_dist >= 0.2 * d      # it did drive out (the first arc leaves along the spot's axis)


def test_curriculum_reset_distribution_and_level():
    """The curriculum as a reset distribution: at p_generator 0 every draw is a tagged walk start
    near the spot, at p_generator 1 none is (the generator's own start); the level follows the
    success EMA of the tagged episodes and stays put while the curriculum is off."""
    params = jaxpark.make_params(TINY.env)
    keys = jax.random.split(jax.random.PRNGKey(0), 8)
    draws = lambda cur: jax.jit(jax.vmap(lambda k: curriculum.reset_fn(cur, jnp.float32(0.0))(k, params)))(keys)
    walk = draws(TINY.curriculum)
    assert bool(jnp.all(walk.tag))
    gen_cur = dataclasses.replace(TINY.curriculum, p_generator_min=1.0, p_generator_max=1.0)
    gen = draws(gen_cur)
    fresh = jax.jit(jax.vmap(lambda k: jaxpark.env.sample_lot(params, jax.random.split(k)[0])))(keys)
    assert not bool(jnp.any(gen.tag))
    np.testing.assert_array_equal(gen.case.start, fresh.start)              # the same lot, its own start
    np.testing.assert_array_equal(walk.case.spot, fresh.spot)
    assert not np.allclose(walk.case.start, fresh.start)
    cur = dataclasses.replace(TINY.curriculum, level_step=0.1, ema=0.5)
    level, ema = curriculum.update_level(cur, 0.5, 0.5, 2.0, 2.0, True)      # two walk episodes, both parked
    assert float(ema) == pytest.approx(1.0) and float(level) == pytest.approx(0.6)
    level, ema = curriculum.update_level(cur, 0.5, 0.2, 1.0, 0.0, True)      # EMA below down_threshold
    assert float(ema) == pytest.approx(0.1) and float(level) == pytest.approx(0.4)
    assert float(curriculum.update_level(cur, 0.5, 0.9, 0.0, 0.0, False)[0]) == pytest.approx(0.5)  # not learning yet
    off = dataclasses.replace(cur, enabled=False)
    assert float(curriculum.update_level(off, 0.5, 0.9, 1.0, 1.0, True)[0]) == 0.5


@pytest.fixture(scope="module")
def trainer():
    return tr.make_trainer(TINY, wrap=lambda f: chex.assert_max_traces(f, n=1), donate=False)


def test_chunk_compiles_once_and_checkpoint_resume(trainer, tmp_path):
    from jaxpark.checkpoint import Checkpointer

    ts = trainer.init(jax.random.PRNGKey(0))
    for _ in range(2):
        ts, m = trainer.train_chunk(ts, trainer.iters_per_chunk)
    assert int(ts.step) == 2 * 64 and int(ts.buffer.size) == 128
    # Every lot starts at a curriculum start (p_generator 0): every episode that ended is tagged.
    assert float(ts.stats["episodes"]) > 0 and float(ts.stats["walk_episodes"]) == float(ts.stats["episodes"])
    ck = Checkpointer(tmp_path / "ck", keep=1)
    ck.save(int(ts.step), ts)
    back = ck.restore(jax.eval_shape(trainer.init, jax.random.PRNGKey(0)))
    chex.assert_trees_all_equal(jax.device_get(back), jax.device_get(ts))
    a, ma = trainer.train_chunk(ts, trainer.iters_per_chunk)      # same chunk length: no retrace
    b, mb = trainer.train_chunk(back, trainer.iters_per_chunk)
    chex.assert_trees_all_close(jax.device_get(a.agent), jax.device_get(b.agent))
    assert int(a.step) == int(b.step) == 3 * 64
    ck.save(int(a.step), a)
    assert ck.all_steps() == [192]
    ck.close()


def test_vmap_over_seeds():
    cfg = dataclasses.replace(TINY, total_steps=64 * 6, learning_starts=64, updates_per_step=2)
    train = jax.jit(jax.vmap(tr.make_train(cfg)))
    ts, metrics = train(jax.random.split(jax.random.PRNGKey(0), 2))
    assert ts.step.shape == (2,) and metrics["critic_loss"].shape == (2, 6)
    assert np.all(np.asarray(ts.step) == 64 * 6)
    assert np.all(np.isfinite(np.asarray(metrics["critic_loss"])))
    leaf = np.asarray(jax.tree_util.tree_leaves(ts.agent.actor)[0])
    assert not np.allclose(leaf[0], leaf[1])          # two seeds, two different agents


#: A trivial setting for the learning tests: the reward is only the progress toward the spot
#: (metres per episode), no obstacles in the way of short episodes. Standing still earns 0.
PROGRESS = RewardConfig(distance=0.0, heading=0.0, collision=0.0, time=0.0, progress=1.0, heading_progress=0.0,
                        success=0.0)
LEARN = TrainConfig(hidden=(32, 32), num_envs=16, batch_size=64, buffer_size=4096, learning_starts=256,
                    updates_per_step=4, log_every=16 * 600, eval_episodes=32, gamma=0.9,
                    env=EnvConfig(n_rays=4, grid_size=1, max_steps=30, lidar_noise=0.0, reward=PROGRESS),
                    curriculum=CurriculumConfig(enabled=False), sac=SACConfig(actor_lr=1e-3, critic_lr=1e-3))


def test_short_run_learns_to_drive_toward_the_spot():
    """SAC learns the trivial task: the deterministic policy's progress toward the spot over 30
    steps rises from ~0 m (an untrained actor barely moves) to over a metre.

    Measured 2026-12-16: -0.03 m before, 1.61 m after 9 600 env steps (2 400 gradient steps, seeded)."""
    before, after = returns_before_and_after_a_chunk(LEARN)
    assert abs(before) < 0.2 and after > 1.0, (before, after)


def returns_before_and_after_a_chunk(config):
    """The deterministic policy's evaluation return before and after one training chunk of
    ``config`` (seeded: the same numbers every run)."""
    trainer = tr.make_trainer(config)
    ts = trainer.init(jax.random.PRNGKey(0))
    key = jax.random.PRNGKey(99)
    before = float(trainer.evaluate(trainer.algo.export(ts.agent), key)["return"])
    ts, _ = trainer.train_chunk(ts, trainer.iters_per_chunk)
    return before, float(trainer.evaluate(trainer.algo.export(ts.agent), key)["return"])
