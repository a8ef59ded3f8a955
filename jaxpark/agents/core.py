"""The algorithm protocol: what the trainer, checkpoints, ``train`` and ``load_policy`` need of an agent.

An off-policy algorithm is an :class:`Algorithm`, a bundle of pure functions that its factory
builds once per :class:`~jaxpark.agents.config.TrainConfig` (networks and optimisers included, so
nothing is rebuilt inside an update). The agent's state is the algorithm's own typed pytree
(a ``flax.struct`` dataclass: :class:`jaxpark.agents.sac.SACState`,
:class:`jaxpark.agents.dqn.DQNState`); the trainer only carries it.

A new algorithm registers its factory with :func:`register_algorithm` and is then trained,
checkpointed, evaluated and shipped like the others (``algo: NAME`` in a config).
"""

from __future__ import annotations

import functools
import importlib
from typing import Any, Callable, NamedTuple

ACTION_DIM = 2  #: the env's action: (steer, throttle) in [-1, 1]^2


class Algorithm(NamedTuple):
    """An off-policy algorithm as pure functions (all jittable; ``agent`` is its typed state).

    - ``init(key, obs_dim) -> agent``
    - ``explore(agent, obs f32[N, D], key, uniform bool[]) -> (env_action f32[N, 2], stored_action)``:
      the actions to drive (uniform random ones while ``uniform``) and what the replay stores
    - ``update(agent, batch, key) -> (agent, metrics dict of f32[])``: one gradient step; the batch
      holds ``obs, action, reward, next_obs, terminated, valid`` and, when present, ``discount``
      (``gamma ** m`` of an m-step return), ``demo`` flags and ``bc_weight``
    - ``policy(export_params, obs f32[..., D]) -> f32[..., 2]``: the deterministic policy
    - ``export(agent) -> export_params``: what a shipped policy keeps (and ``policy`` reads)
    - ``stored_action``: an example of one stored action (f32[2] for SAC, int32[] for DQN)
    - ``demo_actions``: None, or ``(quantize, store)``: how a demonstration's continuous action
      is mapped onto the action set before it is applied, and what the buffer stores of it
    - ``variants(agent) -> {name: export_params}``: further policies a run evaluates and exports
      beside the main one (SAC with ``policy_avg``: its online actor)
    """

    name: str
    init: Callable
    explore: Callable
    update: Callable
    policy: Callable
    export: Callable
    stored_action: Any
    demo_actions: tuple[Callable, Callable] | None = None
    variants: Callable = lambda agent: {}


def adam(lr: float, grad_clip: float | None = None):
    """Adam, after a global-norm clip of the gradient when ``grad_clip`` is given."""
    import optax

    if grad_clip is None:
        return optax.adam(lr)
    return optax.chain(optax.clip_by_global_norm(grad_clip), optax.adam(lr))


def wmean(x, w):
    """The mean of ``x`` weighted by ``w`` (0 where ``w`` sums to 0)."""
    import jax.numpy as jnp

    return jnp.sum(x * w) / jnp.maximum(jnp.sum(w), 1.0)


_REGISTRY: dict[str, str | Callable] = {"sac": "jaxpark.agents.sac:make_sac", "dqn": "jaxpark.agents.dqn:make_dqn",
                                       "ddqn": "jaxpark.agents.dqn:make_dqn"}


def register_algorithm(name: str, factory) -> None:
    """Registers ``factory(config) -> Algorithm`` (or a ``"module:attr"`` path to it) as ``algo: name``."""
    _REGISTRY[name] = factory
    make_algorithm.cache_clear()


def algorithm_names() -> list[str]:
    return sorted(_REGISTRY)


@functools.lru_cache(maxsize=64)
def make_algorithm(config) -> Algorithm:
    """The :class:`Algorithm` of ``config.algo`` built for ``config`` (cached: one per config)."""
    name = config.algo
    if name not in _REGISTRY:
        raise ValueError(f"unknown algo {name!r}; registered: {algorithm_names()}")
    factory = _REGISTRY[name]
    if isinstance(factory, str):
        module, attr = factory.split(":")
        factory = getattr(importlib.import_module(module), attr)
        _REGISTRY[name] = factory
    return factory(config)


__all__ = ["ACTION_DIM", "Algorithm", "adam", "wmean", "register_algorithm", "algorithm_names", "make_algorithm"]
