"""PureJaxRL-style PPO on jaxpark's gymnax environment: the whole training loop is one jitted function.

    python benchmarks/purejaxrl_ppo.py [--total-timesteps N] [--num-envs 64] [--seed 0] [--json OUT]

The structure of PureJaxRL's ``ppo_continuous_action.py`` (Lu et al. 2022), unchanged except for
gymnax 1.x's split of ``done`` into ``terminated`` and ``truncated``: ``make_train(config)``
returns ``train(key)``, a ``lax.scan`` over updates, each a ``lax.scan`` of ``NUM_STEPS`` vmapped
``env.step`` calls (gymnax's own auto-reset, ``LogWrapper`` for episode returns) followed by
``UPDATE_EPOCHS`` epochs of minibatch PPO updates. The advantage bootstraps from the value of
``info["final_observation"]`` where an episode was truncated and from 0 where it terminated.
Progress (mean return and strict success of the episodes finished in each update) is printed
from inside the scan with ``jax.debug.callback``.

The env is :class:`jaxpark.adapters.gymnax.ParkingGymnax` on the perpendicular scenario with
the sensors of ``configs/sac_perpendicular.yaml`` (32 rays, no occupancy grid, each action held
2 dt steps; no shield and no finish). It is a demonstration that gymnax-style code runs on jaxpark unchanged, not a
recipe that parks: jaxpark's SAC needs demonstrations and a curriculum to park at all
(docs/results.md), and plain PPO for a few minutes gets neither.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from typing import NamedTuple, Sequence

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
import optax
from flax.linen.initializers import constant, orthogonal
from flax.training.train_state import TrainState
from gymnax.wrappers.purerl import LogWrapper

from jaxpark.adapters.gymnax import ParkingGymnax

CONFIG = {
    "LR": 3e-4, "NUM_ENVS": 64, "NUM_STEPS": 64, "TOTAL_TIMESTEPS": 2_097_152, "UPDATE_EPOCHS": 4,
    "NUM_MINIBATCHES": 8, "GAMMA": 0.99, "GAE_LAMBDA": 0.95, "CLIP_EPS": 0.2, "ENT_COEF": 0.0, "VF_COEF": 0.5,
    "MAX_GRAD_NORM": 0.5, "ACTIVATION": "tanh", "ANNEAL_LR": False,
    "SCENARIO": "perpendicular", "ACTION_REPEAT": 2, "ENV_KWARGS": {"n_rays": 32, "grid_size": 1},
}


class ActorCritic(nn.Module):
    action_dim: Sequence[int]
    activation: str = "tanh"

    @nn.compact
    def __call__(self, x):
        act = nn.relu if self.activation == "relu" else nn.tanh
        a = act(nn.Dense(256, kernel_init=orthogonal(np.sqrt(2)), bias_init=constant(0.0))(x))
        a = act(nn.Dense(256, kernel_init=orthogonal(np.sqrt(2)), bias_init=constant(0.0))(a))
        mean = nn.Dense(self.action_dim, kernel_init=orthogonal(0.01), bias_init=constant(0.0))(a)
        log_std = self.param("log_std", nn.initializers.zeros, (self.action_dim,))
        c = act(nn.Dense(256, kernel_init=orthogonal(np.sqrt(2)), bias_init=constant(0.0))(x))
        c = act(nn.Dense(256, kernel_init=orthogonal(np.sqrt(2)), bias_init=constant(0.0))(c))
        value = nn.Dense(1, kernel_init=orthogonal(1.0), bias_init=constant(0.0))(c)
        return mean, log_std, jnp.squeeze(value, axis=-1)


def gaussian_log_prob(mean, log_std, x):
    return jnp.sum(-0.5 * ((x - mean) / jnp.exp(log_std)) ** 2 - log_std - 0.5 * jnp.log(2 * jnp.pi), axis=-1)


def gaussian_entropy(log_std):
    return jnp.sum(log_std + 0.5 * jnp.log(2 * jnp.pi * jnp.e), axis=-1)


class Transition(NamedTuple):
    terminated: jnp.ndarray
    done: jnp.ndarray
    action: jnp.ndarray
    value: jnp.ndarray
    next_value: jnp.ndarray   # value of the observation the step reached (final_observation)
    reward: jnp.ndarray
    log_prob: jnp.ndarray
    obs: jnp.ndarray
    info: dict


def make_train(config, progress=None):
    config = dict(config)
    config["NUM_UPDATES"] = config["TOTAL_TIMESTEPS"] // config["NUM_STEPS"] // config["NUM_ENVS"]
    config["MINIBATCH_SIZE"] = config["NUM_ENVS"] * config["NUM_STEPS"] // config["NUM_MINIBATCHES"]
    env = ParkingGymnax(config["SCENARIO"], action_repeat=config["ACTION_REPEAT"], **config["ENV_KWARGS"])
    env_params = env.default_params
    env = LogWrapper(env)
    action_dim = env.action_space(env_params).shape[0]

    def linear_schedule(count):
        frac = 1.0 - (count // (config["NUM_MINIBATCHES"] * config["UPDATE_EPOCHS"])) / config["NUM_UPDATES"]
        return config["LR"] * frac

    def train(rng):
        network = ActorCritic(action_dim, activation=config["ACTIVATION"])
        rng, _rng = jax.random.split(rng)
        network_params = network.init(_rng, jnp.zeros(env.observation_space(env_params).shape))
        lr = linear_schedule if config["ANNEAL_LR"] else config["LR"]
        tx = optax.chain(optax.clip_by_global_norm(config["MAX_GRAD_NORM"]), optax.adam(lr, eps=1e-5))
        train_state = TrainState.create(apply_fn=network.apply, params=network_params, tx=tx)

        rng, _rng = jax.random.split(rng)
        reset_rng = jax.random.split(_rng, config["NUM_ENVS"])
        obsv, env_state = jax.vmap(env.reset, in_axes=(0, None))(reset_rng, env_params)

        def _update_step(runner_state, unused):
            def _env_step(runner_state, unused):
                train_state, env_state, last_obs, rng = runner_state
                rng, _rng = jax.random.split(rng)
                mean, log_std, value = network.apply(train_state.params, last_obs)
                action = mean + jnp.exp(log_std) * jax.random.normal(_rng, mean.shape)
                log_prob = gaussian_log_prob(mean, log_std, action)
                rng, _rng = jax.random.split(rng)
                rng_step = jax.random.split(_rng, config["NUM_ENVS"])
                obsv, env_state, reward, terminated, truncated, info = jax.vmap(env.step, in_axes=(0, 0, 0, None))(
                    rng_step, env_state, jnp.clip(action, -1.0, 1.0), env_params)
                _, _, next_value = network.apply(train_state.params, info["final_observation"])
                done = terminated | truncated
                info = {k: info[k] for k in ("returned_episode", "returned_episode_returns",
                                             "returned_episode_lengths", "success")}
                transition = Transition(terminated, done, action, value, next_value, reward, log_prob, last_obs, info)
                return (train_state, env_state, obsv, rng), transition

            runner_state, traj_batch = jax.lax.scan(_env_step, runner_state, None, config["NUM_STEPS"])
            train_state, env_state, last_obs, rng = runner_state

            def _calculate_gae(traj_batch):
                def _get_advantages(gae, transition):
                    delta = (transition.reward + config["GAMMA"] * transition.next_value * (1 - transition.terminated)
                             - transition.value)
                    gae = delta + config["GAMMA"] * config["GAE_LAMBDA"] * (1 - transition.done) * gae
                    return gae, gae

                _, advantages = jax.lax.scan(_get_advantages, jnp.zeros_like(traj_batch.value[0]), traj_batch,
                                             reverse=True, unroll=16)
                return advantages, advantages + traj_batch.value

            advantages, targets = _calculate_gae(traj_batch)

            def _update_epoch(update_state, unused):
                def _update_minbatch(train_state, batch_info):
                    traj_batch, advantages, targets = batch_info

                    def _loss_fn(params, traj_batch, gae, targets):
                        mean, log_std, value = network.apply(params, traj_batch.obs)
                        log_prob = gaussian_log_prob(mean, log_std, traj_batch.action)
                        value_pred_clipped = traj_batch.value + (value - traj_batch.value).clip(
                            -config["CLIP_EPS"], config["CLIP_EPS"])
                        value_loss = 0.5 * jnp.maximum(jnp.square(value - targets),
                                                       jnp.square(value_pred_clipped - targets)).mean()
                        ratio = jnp.exp(log_prob - traj_batch.log_prob)
                        gae = (gae - gae.mean()) / (gae.std() + 1e-8)
                        loss_actor = -jnp.minimum(ratio * gae, jnp.clip(ratio, 1.0 - config["CLIP_EPS"],
                                                                       1.0 + config["CLIP_EPS"]) * gae).mean()
                        entropy = gaussian_entropy(log_std).mean()
                        total_loss = loss_actor + config["VF_COEF"] * value_loss - config["ENT_COEF"] * entropy
                        return total_loss, (value_loss, loss_actor, entropy)

                    grad_fn = jax.value_and_grad(_loss_fn, has_aux=True)
                    total_loss, grads = grad_fn(train_state.params, traj_batch, advantages, targets)
                    return train_state.apply_gradients(grads=grads), total_loss

                train_state, traj_batch, advantages, targets, rng = update_state
                rng, _rng = jax.random.split(rng)
                batch_size = config["MINIBATCH_SIZE"] * config["NUM_MINIBATCHES"]
                permutation = jax.random.permutation(_rng, batch_size)
                batch = jax.tree_util.tree_map(lambda x: x.reshape((batch_size,) + x.shape[2:]),
                                               (traj_batch, advantages, targets))
                shuffled = jax.tree_util.tree_map(lambda x: jnp.take(x, permutation, axis=0), batch)
                minibatches = jax.tree_util.tree_map(
                    lambda x: jnp.reshape(x, [config["NUM_MINIBATCHES"], -1] + list(x.shape[1:])), shuffled)
                train_state, total_loss = jax.lax.scan(_update_minbatch, train_state, minibatches)
                return (train_state, traj_batch, advantages, targets, rng), total_loss

            update_state = (train_state, traj_batch, advantages, targets, rng)
            update_state, loss_info = jax.lax.scan(_update_epoch, update_state, None, config["UPDATE_EPOCHS"])
            train_state, rng = update_state[0], update_state[-1]
            info = traj_batch.info
            ended = info["returned_episode"]
            n_ended = ended.sum()
            metric = {"episodes": n_ended,
                      "return": jnp.where(n_ended > 0, (info["returned_episode_returns"] * ended).sum()
                                          / jnp.maximum(n_ended, 1), jnp.nan),
                      "success": jnp.where(n_ended > 0, (info["success"] * ended).sum() / jnp.maximum(n_ended, 1),
                                           jnp.nan),
                      "length": jnp.where(n_ended > 0, (info["returned_episode_lengths"] * ended).sum()
                                          / jnp.maximum(n_ended, 1), jnp.nan),
                      "loss": loss_info[0].mean()}
            if progress is not None:
                jax.debug.callback(progress, metric)
            return (train_state, env_state, last_obs, rng), metric

        rng, _rng = jax.random.split(rng)
        runner_state = (train_state, env_state, obsv, _rng)
        runner_state, metric = jax.lax.scan(_update_step, runner_state, None, config["NUM_UPDATES"])
        return {"runner_state": runner_state, "metrics": metric}

    return train


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--total-timesteps", type=int, default=CONFIG["TOTAL_TIMESTEPS"],
                   help="decisions, all lots together (each is ACTION_REPEAT env steps)")
    p.add_argument("--num-envs", type=int, default=CONFIG["NUM_ENVS"])
    p.add_argument("--num-steps", type=int, default=CONFIG["NUM_STEPS"])
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", default=None, help="write the config, timings and per-update metrics here")
    args = p.parse_args(argv)
    config = {**CONFIG, "TOTAL_TIMESTEPS": args.total_timesteps, "NUM_ENVS": args.num_envs, "NUM_STEPS": args.num_steps}
    t0 = time.perf_counter()
    per_update = config["NUM_ENVS"] * config["NUM_STEPS"]
    count = [0]

    def progress(metric):
        count[0] += 1
        m = {k: float(v) for k, v in metric.items()}
        every = max(1, (config["TOTAL_TIMESTEPS"] // per_update) // 20)
        if count[0] % every == 0 or count[0] == 1:
            print(f"update {count[0]:4d}  decisions {count[0] * per_update:8d}  wall {time.perf_counter() - t0:6.1f}s  "
                  f"episodes {int(m['episodes']):4d}  return {m['return']:8.2f}  strict success {m['success']:.3f}  "
                  f"length {m['length']:6.1f}", flush=True)

    train = jax.jit(make_train(config, progress))
    out = jax.block_until_ready(train(jax.random.PRNGKey(args.seed)))
    wall = time.perf_counter() - t0
    metrics = {k: np.asarray(v) for k, v in out["metrics"].items()}
    decisions = (config["TOTAL_TIMESTEPS"] // per_update) * per_update
    last = slice(-max(1, len(metrics["return"]) // 10), None)
    summary = {"wall_s": round(wall, 1), "decisions": decisions, "env_steps": decisions * config["ACTION_REPEAT"],
               "env_steps_per_s": round(decisions * config["ACTION_REPEAT"] / wall, 1),
               "final_return": float(np.nanmean(metrics["return"][last])),
               "final_strict_success": float(np.nanmean(metrics["success"][last])),
               "episodes": int(metrics["episodes"].sum())}
    print(json.dumps(summary))
    if args.json:
        with open(args.json, "w", encoding="utf-8") as f:
            json.dump({"config": config, "summary": summary,
                       "metrics": {k: [None if not np.isfinite(x) else float(x) for x in v] for k, v in metrics.items()}},
                      f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
