"""Soft Actor-Critic (Haarnoja et al. 2018), keys in ``config.sac`` (:class:`~jaxpark.agents.config.SACConfig`).

As in the paper (Table I): twin Q critics with Polyak-averaged targets (``tau``), a
tanh-squashed Gaussian policy, automatic entropy tuning of ``log alpha`` toward the target entropy
``-|A|``. One gradient step on a batch ``(s, a, r, s', terminated, valid)``::

    a' ~ pi(.|s'),  y = r + gamma * (1 - terminated) * (min_i Q'_i(s', a') - alpha * log pi(a'|s'))
    L_Q     = 1/2 * sum_i  mean_w (Q_i(s, a) - y)^2
    L_pi    = mean_w (alpha * log pi(a~|s) - min_i Q_i(s, a~)),      a~ ~ pi(.|s)
    L_alpha = - log_alpha * mean_w (log pi(a~|s) + target_entropy)
    theta'  <- (1 - tau) theta' + tau theta

``mean_w`` averages over the rows flagged ``valid`` (the reset transitions are not). With
demonstrations the batch carries ``demo`` flags and ``L_pi`` gains ``bc_weight * mean_demo
|tanh(mu(s)) - a|^2`` (behaviour cloning of the demonstrated action). With m-step rows the batch
carries ``discount = gamma ** m``, used in place of ``gamma``. Termination (success or collision)
stops the bootstrap; truncation at ``max_steps`` does not (the env keeps ``terminated`` apart).

With ``sac.policy_avg = r > 0`` the agent also keeps a Polyak average of the actor,
``phi_avg <- (1 - r_n) phi_avg + r_n phi`` with ``r_n = max(r, 1 / n)`` after the n-th update (a
plain mean of the first ``1 / r`` actors, then an exponential one over the last ~``1 / r``). The
online actor explores and is trained; the averaged one is evaluated and exported (one snapshot
of a SAC actor swings between evaluations; the average smooths that swing out), and the online
one is a :attr:`~jaxpark.agents.core.Algorithm.variants` entry, ``"online"``.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import optax
from flax import struct

from jaxpark.agents.config import TrainConfig
from jaxpark.agents.core import ACTION_DIM, Algorithm, adam, wmean
from jaxpark.agents.networks import Actor, Critics, deterministic_action, squash_sample


@struct.dataclass
class SACState:
    """A SAC agent: networks, target critics, optimiser states, temperature, averaged actor."""

    actor: Any
    critic: Any
    target_critic: Any
    actor_opt: Any
    critic_opt: Any
    alpha_opt: Any
    log_alpha: jnp.ndarray
    actor_avg: Any = None        # the averaged actor (sac.policy_avg > 0), else None
    avg_count: Any = None        # int32[]: actors it has averaged (sac.policy_avg > 0), else None


def networks(config: TrainConfig):
    """``(actor, critics)`` flax modules of ``config`` (``hidden`` layers, twin critics)."""
    return Actor(tuple(config.hidden), ACTION_DIM), Critics(tuple(config.hidden), 2)


def target_entropy(config: TrainConfig) -> float:
    return -float(ACTION_DIM) if config.sac.target_entropy is None else float(config.sac.target_entropy)


def soft_target(reward, terminated, next_q, next_logp, alpha, gamma):
    """``y = r + gamma (1 - terminated) (min_i next_q_i - alpha next_logp)``; next_q is ``[2, B]``;
    ``gamma`` may be per row (``gamma ** m`` after an m-step return)."""
    return reward + gamma * (1.0 - terminated.astype(jnp.float32)) * (jnp.min(next_q, axis=0) - alpha * next_logp)


def losses(config: TrainConfig, agent: SACState, batch, key):
    """``(critic_loss(critic), actor_loss(actor), alpha_loss(log_alpha, logp), y)``: the three SAC
    losses on ``batch`` (see the module docstring) as functions of what each one trains."""
    actor, critic = networks(config)
    k_next, k_pi = jax.random.split(key)
    alpha = jnp.exp(agent.log_alpha)
    w = batch["valid"].astype(jnp.float32)
    mean_n, log_std_n = actor.apply(agent.actor, batch["next_obs"])
    a_next, logp_next = squash_sample(mean_n, log_std_n, k_next)
    next_q = critic.apply(agent.target_critic, batch["next_obs"], a_next)
    discount = batch.get("discount", config.gamma)
    y = jax.lax.stop_gradient(soft_target(batch["reward"], batch["terminated"], next_q, logp_next, alpha, discount))

    def critic_loss(critic_params):
        q = critic.apply(critic_params, batch["obs"], batch["action"])
        return 0.5 * jnp.sum(jax.vmap(lambda qi: wmean((qi - y) ** 2, w))(q)), q

    def actor_loss(actor_params):
        mean, log_std = actor.apply(actor_params, batch["obs"])
        a, logp = squash_sample(mean, log_std, k_pi)
        q = critic.apply(jax.lax.stop_gradient(agent.critic), batch["obs"], a)
        loss = wmean(alpha * logp - jnp.min(q, axis=0), w)
        if "demo" in batch:  # behaviour cloning of the demonstration rows
            bc = jnp.sum((deterministic_action(mean) - batch["action"]) ** 2, axis=-1)
            loss = loss + batch["bc_weight"] * wmean(bc, w * batch["demo"].astype(jnp.float32))
        return loss, logp

    def alpha_loss(log_alpha, logp):
        return -log_alpha * wmean(jax.lax.stop_gradient(logp) + target_entropy(config), w)

    return critic_loss, actor_loss, alpha_loss, y


def average_actor(rate: float, agent: SACState, actor) -> SACState:
    """``agent`` with its averaged actor moved toward ``actor`` (see the module docstring)."""
    n = agent.avg_count + 1
    r = jnp.maximum(rate, 1.0 / n.astype(jnp.float32))
    return agent.replace(actor_avg=optax.incremental_update(actor, agent.actor_avg, r), avg_count=n)


def make_sac(config: TrainConfig) -> Algorithm:
    """The SAC :class:`~jaxpark.agents.core.Algorithm` of ``config`` (networks and optimisers built here, once)."""
    check_config(config)
    s = config.sac
    actor, critic = networks(config)
    actor_tx, critic_tx, alpha_tx = adam(s.actor_lr, config.grad_clip), adam(s.critic_lr, config.grad_clip), adam(s.alpha_lr)

    def init(key, obs_dim: int) -> SACState:
        ka, kc = jax.random.split(key)
        obs = jnp.zeros((1, obs_dim), jnp.float32)
        actor_params = actor.init(ka, obs)
        critic_params = critic.init(kc, obs, jnp.zeros((1, ACTION_DIM)))
        log_alpha = jnp.log(jnp.asarray(s.init_alpha, jnp.float32))
        averaged = s.policy_avg > 0.0
        return SACState(actor=actor_params, critic=critic_params, target_critic=critic_params,
                        actor_opt=actor_tx.init(actor_params), critic_opt=critic_tx.init(critic_params),
                        alpha_opt=alpha_tx.init(log_alpha), log_alpha=log_alpha,
                        actor_avg=actor_params if averaged else None,
                        avg_count=jnp.zeros((), jnp.int32) if averaged else None)

    def explore(agent: SACState, obs, key, uniform):
        k1, k2 = jax.random.split(key)
        mean, log_std = actor.apply(agent.actor, obs)
        sampled, _ = squash_sample(mean, log_std, k1)
        random = jax.random.uniform(k2, sampled.shape, minval=-1.0, maxval=1.0)
        action = jnp.where(uniform, random, sampled)
        return action, action

    def update(agent: SACState, batch, key):
        critic_loss, actor_loss, alpha_loss, y = losses(config, agent, batch, key)
        (lq, q), gq = jax.value_and_grad(critic_loss, has_aux=True)(agent.critic)
        (lpi, logp), gpi = jax.value_and_grad(actor_loss, has_aux=True)(agent.actor)
        la, ga = jax.value_and_grad(alpha_loss)(agent.log_alpha, logp)
        uq, critic_opt = critic_tx.update(gq, agent.critic_opt, agent.critic)
        upi, actor_opt = actor_tx.update(gpi, agent.actor_opt, agent.actor)
        ua, alpha_opt = alpha_tx.update(ga, agent.alpha_opt, agent.log_alpha)
        new_critic = optax.apply_updates(agent.critic, uq)
        new = agent.replace(actor=optax.apply_updates(agent.actor, upi), critic=new_critic,
                            target_critic=optax.incremental_update(new_critic, agent.target_critic, s.tau),
                            actor_opt=actor_opt, critic_opt=critic_opt, alpha_opt=alpha_opt,
                            log_alpha=optax.apply_updates(agent.log_alpha, ua))
        if s.policy_avg > 0.0:
            new = average_actor(s.policy_avg, new, new.actor)
        w = batch["valid"].astype(jnp.float32)
        metrics = {"critic_loss": lq, "actor_loss": lpi, "alpha_loss": la, "alpha": jnp.exp(new.log_alpha),
                   "entropy": -wmean(logp, w), "q": wmean(jnp.mean(q, axis=0), w), "target": wmean(y, w)}
        return new, metrics

    def policy(actor_params, obs):
        mean, _ = actor.apply(actor_params, jnp.asarray(obs, jnp.float32))
        return deterministic_action(mean)

    def export(agent: SACState):
        """The actor a run evaluates and ships: the averaged one with ``policy_avg``, else the online one."""
        return agent.actor if agent.actor_avg is None else agent.actor_avg

    def variants(agent: SACState):
        return {} if agent.actor_avg is None else {"online": agent.actor}

    return Algorithm(name=config.algo, init=init, explore=explore, update=update, policy=policy, export=export,
                     stored_action=jnp.zeros((ACTION_DIM,), jnp.float32), variants=variants)


def check_config(config: TrainConfig) -> None:
    """Raises ``ValueError`` on an unusable ``config.sac``."""
    if not 0.0 <= config.sac.policy_avg < 1.0:
        raise ValueError(f"sac.policy_avg must be in [0, 1), got {config.sac.policy_avg}")
    if not 0.0 < config.sac.tau <= 1.0:
        raise ValueError(f"sac.tau must be in (0, 1], got {config.sac.tau}")


__all__ = ["SACState", "make_sac", "networks", "losses", "soft_target", "target_entropy", "average_actor",
           "check_config"]
