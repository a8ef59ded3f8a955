"""Neural networks of the agents (flax.linen): MLPs, a tanh-squashed Gaussian policy, twin Q critics.

The paper's networks are multilayer perceptrons of 3 hidden layers of 256 ReLU units; ``hidden``
sets the sizes. The policy outputs the mean and log standard deviation of a Gaussian over the
pre-squash action ``u``; the action is ``tanh(u)`` in [-1, 1]^A, and its log-density carries the
tanh change-of-variables correction ``- sum log(1 - tanh(u)^2)``. The deterministic (evaluation)
action is ``tanh(mean)``.
"""

from __future__ import annotations

from typing import Sequence

import flax.linen as nn
import jax
import jax.numpy as jnp

LOG_STD_MIN, LOG_STD_MAX = -5.0, 2.0


class MLP(nn.Module):
    """Dense layers of ``hidden`` units with ReLU, then a linear layer of ``out`` units."""

    hidden: Sequence[int]
    out: int
    final_scale: float = 1.0

    @nn.compact
    def __call__(self, x):
        for h in self.hidden:
            x = nn.relu(nn.Dense(h)(x))
        init = nn.initializers.variance_scaling(self.final_scale, "fan_in", "uniform")
        return nn.Dense(self.out, kernel_init=init)(x)


class Actor(nn.Module):
    """Gaussian policy head: ``obs -> (mean, log_std)`` of the pre-tanh action."""

    hidden: Sequence[int]
    action_dim: int

    @nn.compact
    def __call__(self, obs):
        out = MLP(self.hidden, 2 * self.action_dim, final_scale=0.01)(obs.astype(jnp.float32))
        mean, log_std = jnp.split(out, 2, axis=-1)
        # Soft clamp of log_std into [LOG_STD_MIN, LOG_STD_MAX] (keeps gradients alive).
        log_std = LOG_STD_MIN + 0.5 * (LOG_STD_MAX - LOG_STD_MIN) * (jnp.tanh(log_std) + 1.0)
        return mean, log_std


class Critics(nn.Module):
    """``n`` independent Q networks ``(obs, action) -> f32[n, ...]`` (twin critics: ``n = 2``)."""

    hidden: Sequence[int]
    n: int = 2

    @nn.compact
    def __call__(self, obs, action):
        x = jnp.concatenate([obs.astype(jnp.float32), action.astype(jnp.float32)], axis=-1)
        ensemble = nn.vmap(MLP, variable_axes={"params": 0}, split_rngs={"params": True},
                           in_axes=None, out_axes=0, axis_size=self.n)
        return ensemble(self.hidden, 1)(x)[..., 0]


def squash_sample(mean, log_std, key):
    """A reparameterised sample ``tanh(mean + std * eps)`` and its log-density (sum over A)."""
    std = jnp.exp(log_std)
    eps = jax.random.normal(key, mean.shape)
    u = mean + std * eps
    action = jnp.tanh(u)
    gauss = -0.5 * (eps ** 2 + jnp.log(2.0 * jnp.pi)) - log_std
    # log(1 - tanh(u)^2) computed stably: 2 * (log 2 - u - softplus(-2u)).
    correction = 2.0 * (jnp.log(2.0) - u - jax.nn.softplus(-2.0 * u))
    return action, jnp.sum(gauss - correction, axis=-1)


def deterministic_action(mean):
    """The evaluation action ``tanh(mean)``."""
    return jnp.tanh(mean)
