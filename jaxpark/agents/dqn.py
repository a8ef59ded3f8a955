"""DQN (Mnih et al. 2015) and Double DQN (van Hasselt et al. 2016) on a discretised action grid.

The paper compares SAC with DQN and DDQN; both value-based agents are
:class:`~jaxpark.agents.core.Algorithm` s (``algo: dqn`` / ``algo: ddqn``) trained by the shared
trainer (:mod:`jaxpark.agents.trainer`). Their keys live in ``config.dqn``
(:class:`~jaxpark.agents.config.DQNConfig`).

Action set. The env's continuous ``(steer, throttle)`` in [-1, 1]^2 is replaced by the grid
``steer_bins x throttle_bins``, index ``i -> (steer_bins[i // T], throttle_bins[i % T])``
(:func:`action_grid`, :func:`index_to_action`, :func:`action_to_index`). The default is 5 steer
levels ``(-1, -0.5, 0, 0.5, 1)`` x 3 throttle levels ``(-1, 0, 1)`` = 15 actions. Why: throttle is
an *acceleration* (``a[1] * max_accel``), so ``-1`` brakes and then reverses, ``0`` holds the speed
and ``+1`` accelerates forward; with ``max_accel * dt = 0.2 m/s`` per step the speed stays on a
0.2 m/s lattice from a standstill, so "stop" (|v| <= 0.2 m/s, the strict-success speed) is reachable
exactly and full reverse is in the set. Full lock (+-30 deg) is needed for the tightest manoeuvres
(minimum turning radius ~4 m), the half-lock and straight levels for alignment; more levels
multiply the output layer and the exploration problem.

Exploration. epsilon-greedy: with probability ``eps`` a uniform random index, otherwise
``argmax_a Q(s, a)``; ``eps`` falls linearly from ``eps_start`` to ``eps_end`` over
``eps_decay_steps`` env steps *after* ``learning_starts`` (before that the trainer asks for uniform
actions). ``explore`` sees only the agent, so the agent keeps a gradient-step counter
(``DQNState.grad_steps``, checkpointed with the rest); every collection step after
``learning_starts`` makes exactly ``updates_per_step`` gradient steps on ``num_envs *
action_repeat`` env steps, so the env steps since learning began follow from it exactly.

Learning. One gradient step on a batch ``(s, a, r, s', terminated, valid)``::

    DQN:   y = r + gamma * (1 - terminated) * max_a' Q_target(s', a')
    DDQN:  y = r + gamma * (1 - terminated) * Q_target(s', argmax_a' Q_online(s', a'))
    L = mean_w Huber_delta(Q_online(s, a) - y)

With m-step rows ``gamma`` becomes their ``discount = gamma ** m``. Termination (success or
collision) stops the bootstrap, truncation at ``max_steps`` does not; rows flagged ``valid =
False`` (the reset transitions) are weighed out. The target net is copied every
``target_period`` gradient steps. With demonstrations the loss gains DQfD's large-margin term
on the demonstration rows (:func:`margin_loss`, ``dqn.margin``, weight ``bc_weight``). The Q
network is the shared MLP (``hidden``) with ``|A|`` outputs; Adam with global-norm clipping.

A shipped policy keeps the online Q network's params; ``policy`` maps ``obs -> grid[argmax Q]``.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import optax
from flax import struct

from jaxpark.agents.config import DQNConfig, TrainConfig, steps_per_iteration
from jaxpark.agents.core import Algorithm, adam, wmean
from jaxpark.agents.networks import MLP


@struct.dataclass
class DQNState:
    """A DQN agent: the online and target Q networks, the optimiser state, the gradient-step counter."""

    q: Any
    target_q: Any
    opt: Any
    grad_steps: jnp.ndarray      # int32[]: gradient steps taken (epsilon and target copies follow it)


# ---------------------------------------------------------------------------------------------
# The action grid.

def action_grid(dqn: DQNConfig) -> jnp.ndarray:
    """``f32[n_actions, 2]``: row ``i`` is ``(steer_bins[i // T], throttle_bins[i % T])``."""
    steer = jnp.asarray(dqn.steer_bins, jnp.float32)
    throttle = jnp.asarray(dqn.throttle_bins, jnp.float32)
    s, t = jnp.meshgrid(steer, throttle, indexing="ij")
    return jnp.stack([s.reshape(-1), t.reshape(-1)], axis=-1)


def n_actions(dqn: DQNConfig) -> int:
    return len(dqn.steer_bins) * len(dqn.throttle_bins)


def index_to_action(dqn: DQNConfig, index) -> jnp.ndarray:
    """Env actions ``f32[..., 2]`` of grid indices ``int[...]``."""
    return action_grid(dqn)[index]


def action_to_index(dqn: DQNConfig, action) -> jnp.ndarray:
    """The grid index ``int32[...]`` of the nearest steer and nearest throttle level of ``action``."""
    action = jnp.asarray(action, jnp.float32)
    steer = jnp.asarray(dqn.steer_bins, jnp.float32)
    throttle = jnp.asarray(dqn.throttle_bins, jnp.float32)
    si = jnp.argmin(jnp.abs(action[..., 0:1] - steer), axis=-1)
    ti = jnp.argmin(jnp.abs(action[..., 1:2] - throttle), axis=-1)
    return (si * len(dqn.throttle_bins) + ti).astype(jnp.int32)


def check_config(dqn: DQNConfig) -> None:
    """Raises ``ValueError`` on an unusable :class:`DQNConfig`."""
    bins = tuple(dqn.steer_bins) + tuple(dqn.throttle_bins)
    if not dqn.steer_bins or not dqn.throttle_bins:
        raise ValueError("dqn.steer_bins and dqn.throttle_bins must not be empty")
    if any(not -1.0 <= b <= 1.0 for b in bins):
        raise ValueError(f"dqn action bins must lie in [-1, 1], got {bins}")
    if dqn.target_period < 1:
        raise ValueError(f"dqn.target_period must be >= 1, got {dqn.target_period}")


# ---------------------------------------------------------------------------------------------
# Exploration schedule.

def epsilon(dqn: DQNConfig, steps):
    """epsilon after ``steps`` env steps of learning (``f32[]``; ``steps`` may be traced)."""
    frac = jnp.clip(jnp.asarray(steps, jnp.float32) / max(dqn.eps_decay_steps, 1), 0.0, 1.0)
    return dqn.eps_start + (dqn.eps_end - dqn.eps_start) * frac


def learning_env_steps(config: TrainConfig, grad_steps):
    """Env steps since learning began, from the gradient-step counter (see the module docstring)."""
    return (grad_steps // max(config.updates_per_step, 1)) * steps_per_iteration(config)


# ---------------------------------------------------------------------------------------------
# Targets and losses.

def q_target(reward, terminated, next_q_target, next_q_online, gamma, double: bool):
    """``y`` of a batch: next Q values are ``[B, |A|]``; ``double`` picks the action online."""
    if double:
        a_star = jnp.argmax(next_q_online, axis=-1)
        boot = jnp.take_along_axis(next_q_target, a_star[..., None], axis=-1)[..., 0]
    else:
        boot = jnp.max(next_q_target, axis=-1)
    return reward + gamma * (1.0 - terminated.astype(jnp.float32)) * boot


def margin_loss(q_all, action, margin: float):
    """DQfD's large-margin loss ``max_a (Q(s, a) + margin [a != a_E]) - Q(s, a_E)`` per row
    (``q_all f32[B, K]``, demonstrated ``action int32[B]``): zero once ``a_E`` leads by ``margin``."""
    k = q_all.shape[-1]
    bonus = margin * (1.0 - jax.nn.one_hot(action, k))
    q_e = jnp.take_along_axis(q_all, action[:, None], axis=-1)[:, 0]
    return jnp.max(q_all + bonus, axis=-1) - q_e


def demo_actions(dqn: DQNConfig):
    """Demonstrations for DQN: ``(quantize, store)``, the tracker's action snapped to the nearest
    grid action (so the applied action is one the agent can take), stored as its grid index."""
    return (lambda a: index_to_action(dqn, action_to_index(dqn, a))), (lambda a: action_to_index(dqn, a))


def network(config: TrainConfig) -> MLP:
    return MLP(tuple(config.hidden), n_actions(config.dqn))


# ---------------------------------------------------------------------------------------------
# The algorithm.

def make_dqn(config: TrainConfig) -> Algorithm:
    """The DQN (``algo: dqn``) or Double DQN (``algo: ddqn``) :class:`~jaxpark.agents.core.Algorithm`
    of ``config``; the network and the optimiser are built here, once."""
    dqn = config.dqn
    check_config(dqn)
    double = config.algo == "ddqn"
    net = network(config)
    tx = adam(dqn.lr, config.grad_clip)
    grid = action_grid(dqn)
    n = n_actions(dqn)

    def init(key, obs_dim: int) -> DQNState:
        q = net.init(key, jnp.zeros((1, obs_dim), jnp.float32))
        return DQNState(q=q, target_q=q, opt=tx.init(q), grad_steps=jnp.zeros((), jnp.int32))

    def explore(agent: DQNState, obs, key, uniform):
        """epsilon-greedy grid indices (uniform ones while ``uniform``) and their env actions."""
        k_coin, k_rand = jax.random.split(key)
        greedy = jnp.argmax(net.apply(agent.q, obs), axis=-1).astype(jnp.int32)
        random = jax.random.randint(k_rand, greedy.shape, 0, n, jnp.int32)
        eps = epsilon(dqn, learning_env_steps(config, agent.grad_steps))
        index = jnp.where(uniform | (jax.random.uniform(k_coin, greedy.shape) < eps), random, greedy)
        return grid[index], index

    def update(agent: DQNState, batch, key):
        del key
        w = batch["valid"].astype(jnp.float32)
        next_t = net.apply(agent.target_q, batch["next_obs"])
        next_o = net.apply(agent.q, batch["next_obs"]) if double else next_t
        y = jax.lax.stop_gradient(q_target(batch["reward"], batch["terminated"], next_t, next_o,
                                           batch.get("discount", config.gamma), double))
        action = batch["action"].astype(jnp.int32)

        def loss_fn(q_params):
            q_all = net.apply(q_params, batch["obs"])
            q = jnp.take_along_axis(q_all, action[:, None], axis=-1)[:, 0]
            loss = wmean(optax.huber_loss(q - y, delta=dqn.huber_delta), w)
            if "demo" in batch:  # DQfD large-margin loss on the demonstration rows
                loss = loss + batch["bc_weight"] * wmean(margin_loss(q_all, action, dqn.margin),
                                                         w * batch["demo"].astype(jnp.float32))
            return loss, (q, q_all)

        (loss, (q, q_all)), grads = jax.value_and_grad(loss_fn, has_aux=True)(agent.q)
        updates, opt = tx.update(grads, agent.opt, agent.q)
        new_q = optax.apply_updates(agent.q, updates)
        steps = agent.grad_steps + 1
        copy = (steps % dqn.target_period) == 0
        target = jax.tree_util.tree_map(lambda a, b: jnp.where(copy, a, b), new_q, agent.target_q)
        metrics = {"q_loss": loss, "q": wmean(q, w), "target": wmean(y, w),
                   "q_max": wmean(jnp.max(q_all, axis=-1), w),
                   "epsilon": epsilon(dqn, learning_env_steps(config, steps))}
        return DQNState(q=new_q, target_q=target, opt=opt, grad_steps=steps), metrics

    def policy(q_params, obs):
        """``f32[..., 2]``: the grid action of ``argmax Q`` (any leading batch shape)."""
        return grid[jnp.argmax(net.apply(q_params, jnp.asarray(obs, jnp.float32)), axis=-1)]

    return Algorithm(name=config.algo, init=init, explore=explore, update=update, policy=policy,
                     export=lambda agent: agent.q, stored_action=jnp.zeros((), jnp.int32),
                     demo_actions=demo_actions(dqn))


__all__ = ["DQNState", "make_dqn", "action_grid", "n_actions", "index_to_action", "action_to_index", "epsilon",
           "learning_env_steps", "q_target", "margin_loss", "check_config", "demo_actions", "network"]
