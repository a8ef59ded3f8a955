"""Load a shipped policy as a deterministic, jittable ``obs -> action`` function.

>>> policy = load_policy("policies/sac_perpendicular")
>>> env = jaxpark.make(policy.env_config.scenario, config=policy.env_config)
>>> action = policy.act(state.obs)          # f32[..., 2], the mean action (no exploration)
>>> policy.action_repeat                    # hold each action this many env steps (1: every step)

A policy directory is written by ``python -m jaxpark.train`` (``OUT/policy``, see
:func:`jaxpark.checkpoint.export_policy`): ``policy.json`` holds the training config (the nested
:class:`~jaxpark.agents.config.TrainConfig`), from which the algorithm's registry entry
(:func:`jaxpark.agents.core.make_algorithm`) rebuilds the network that ``params.msgpack`` fills.
"""

from __future__ import annotations

import dataclasses
import os
from typing import Any, Callable

import jax
import jax.numpy as jnp
from flax import serialization

from jaxpark.checkpoint import read_policy
from jaxpark.config import ConfigError, apply_overrides, from_dict
from jaxpark.env import EnvConfig, make_params


@dataclasses.dataclass
class LoadedPolicy:
    """A trained policy: ``act(obs f32[..., D]) -> f32[..., 2]`` is deterministic and jittable."""

    method: str
    env_config: EnvConfig
    train_config: Any
    params: Any
    path: str
    _act: Callable

    def act(self, obs):
        obs = jnp.asarray(obs, jnp.float32)
        if obs.shape[-1] != self.obs_dim:
            raise ValueError(f"policy {self.path} expects observations of {self.obs_dim} numbers "
                             f"(env n_rays={self.env_config.n_rays}, grid_size={self.env_config.grid_size}), got {obs.shape[-1]}")
        return self._act(self.params, obs)

    __call__ = act

    @property
    def action_repeat(self) -> int:
        """The policy's decision interval in env steps: hold each action this many ``dt`` steps
        (``TrainConfig.action_repeat``; pass it to :func:`jaxpark.make_rollout`)."""
        return int(self.train_config.action_repeat)

    @property
    def obs_dim(self) -> int:
        return make_params(self.env_config).obs_dim

    def env_params(self):
        return make_params(self.env_config)

    def with_env(self, overrides) -> "LoadedPolicy":
        """This policy deployed in a changed env: ``overrides`` are ``key=value`` strings on its
        :class:`EnvConfig` (``shield=true``, ``shield_rays=128``, ``lidar_noise=0``). The network
        is unchanged, so an override that changes the observation's size is refused."""
        overrides = list(overrides)
        if not overrides:
            return self
        try:
            env_config = apply_overrides(self.env_config, overrides, "env override")
        except ConfigError as e:
            raise ValueError(str(e)) from None
        changed = dataclasses.replace(self, env_config=env_config)
        if changed.obs_dim != self.obs_dim:
            raise ValueError(f"env override {' '.join(overrides)} changes the observation of {self.path} from "
                             f"{self.obs_dim} to {changed.obs_dim} numbers; the policy cannot read it")
        return changed


def load_policy(directory: str | os.PathLike) -> LoadedPolicy:
    """Loads ``directory`` (``policy.json`` + ``params.msgpack``); a clear ``ValueError`` if it is not a policy."""
    from jaxpark.agents import TrainConfig, make_algorithm

    directory = os.fspath(directory)
    meta, blob = read_policy(directory)
    try:
        config = from_dict(TrainConfig, meta["config"], f"{directory}/policy.json config")
        algo = make_algorithm(config)
    except (ConfigError, KeyError, TypeError, ValueError) as e:
        raise ValueError(f"{directory}: policy config unreadable: {e}") from None
    method = meta.get("method", config.algo)
    template = jax.eval_shape(lambda: algo.export(algo.init(jax.random.PRNGKey(0), make_params(config.env).obs_dim)))
    try:
        params = serialization.from_bytes(template, blob)
    except Exception as e:  # noqa: BLE001 - msgpack/flax raise various types
        raise ValueError(f"{directory}/params.msgpack does not match the network in policy.json: {e}") from None
    params = jax.tree_util.tree_map(jnp.asarray, params)
    return LoadedPolicy(method=method, env_config=config.env, train_config=config, params=params, path=directory,
                        _act=algo.policy)
