"""Load a shipped policy as a deterministic, jittable ``obs -> action`` function.

>>> policy = load_policy("policies/sac_perpendicular")
>>> env = jaxpark.make(policy.env_config.scenario, config=policy.env_config)
>>> action = policy.act(state.obs)          # f32[..., 2], the mean action (no exploration)
>>> policy.action_repeat                    # hold each action this many env steps (1: every step)

A policy directory is written by ``python -m jaxpark.train`` (``OUT/policy``, see
:func:`jaxpark.checkpoint.export_policy`): ``policy.json`` holds the training config (the nested
:class:`~jaxpark.agents.config.TrainConfig`), from which the algorithm's registry entry
(:func:`jaxpark.agents.core.make_algorithm`) rebuilds the network that ``params.msgpack`` fills.
The policy runs in the env it was trained in, with the config's ``deploy_env`` overrides (the
shipped SAC policies: ``shield_map=true``, the shield also reads the lot's map and predicts its
pedestrians, and ``finish_detour=1.0``, a blocked finish may first drive 1 m; ``sac_mixed``
also ``shield_recover=4``, a car the shield holds for 4 decisions backs off, and ``guide=2``, from
its second back-off on the lattice guide drives for a while, :mod:`jaxpark.guide`);
:meth:`LoadedPolicy.with_env` changes it further.
"""

from __future__ import annotations

import dataclasses
import os
from typing import Any, Callable

import jax
import jax.numpy as jnp
import numpy as np
from flax import serialization

from jaxpark.checkpoint import read_policy
from jaxpark.config import ConfigError, from_dict
from jaxpark.env import EnvConfig, make_params


@dataclasses.dataclass
class LoadedPolicy:
    """A trained policy: ``act(obs f32[..., D]) -> f32[..., 2]`` is deterministic and jittable.
    ``env_config`` is the env it is deployed in: the one it was trained in
    (``train_config.env``) with the config's ``deploy_env`` overrides applied."""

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

    def apply(self, params, obs):
        """:meth:`act` with the weights passed in (``params``: a pytree like ``self.params``):
        how the rollouts of :mod:`jaxpark.decisions` call a policy, so its weights are an argument
        of the compiled program (:func:`jaxpark.decisions.policy_runner`)."""
        return self._act(params, jnp.asarray(obs, jnp.float32))

    @property
    def action_repeat(self) -> int:
        """The policy's decision interval in env steps: hold each action this many ``dt`` steps
        (``TrainConfig.action_repeat``; pass it to :func:`jaxpark.make_rollout`)."""
        return int(self.train_config.action_repeat)

    @property
    def deploy_env(self) -> tuple[str, ...]:
        """The env overrides (``KEY=VALUE``) the policy's config deploys it with, already in
        ``env_config`` (``TrainConfig.deploy_env``; empty: as trained)."""
        return tuple(self.train_config.deploy_env)

    @property
    def obs_dim(self) -> int:
        return make_params(self.env_config).obs_dim

    def env_params(self):
        return make_params(self.env_config)

    def with_env(self, overrides) -> "LoadedPolicy":
        """This policy deployed in a changed env: ``overrides`` are ``key=value`` strings on its
        :class:`EnvConfig` (``shield=true``, ``shield_rays=128``, ``lidar_noise=0``). The network
        is unchanged, so an override that changes the observation's size is refused."""
        from jaxpark.agents.config import env_with_overrides

        try:
            env_config = env_with_overrides(self.env_config, overrides, "env override")
        except ValueError as e:
            raise ValueError(f"{self.path}: {e}") from None
        return self if env_config is self.env_config else dataclasses.replace(self, env_config=env_config)


def load_policy(directory: str | os.PathLike) -> LoadedPolicy:
    """Loads ``directory`` (``policy.json`` + ``params.msgpack``); a ``ValueError`` whose one line
    names the path and says what is wrong when it is not a policy."""
    from jaxpark.agents import TrainConfig, make_algorithm
    from jaxpark.agents.config import deployed_env
    from jaxpark.agents.core import algorithm_names

    directory = os.fspath(directory)
    meta_path = os.path.join(directory, "policy.json")
    meta, blob = read_policy(directory)
    if "config" not in meta:
        raise ValueError(f"{meta_path} has no 'config' (the training config the policy was trained with)")
    if not isinstance(meta["config"], dict):
        raise ValueError(f"{meta_path}: 'config' must be a mapping of training config keys, "
                         f"got a {type(meta['config']).__name__}")
    try:
        config = from_dict(TrainConfig, meta["config"], f"{meta_path} config")
    except ConfigError as e:
        raise ValueError(str(e)) from None
    except (TypeError, ValueError) as e:
        raise ValueError(f"{meta_path}: config unreadable ({e})") from None
    try:
        algo = make_algorithm(config)
    except (TypeError, ValueError) as e:
        if config.algo not in algorithm_names():
            raise ValueError(f"{meta_path}: config algo {config.algo!r} is not an algorithm "
                             f"(known: {', '.join(algorithm_names())})") from None
        raise ValueError(f"{meta_path}: config cannot build its network ({e})") from None
    method = meta.get("method", config.algo)
    if not isinstance(method, str):
        raise ValueError(f"{meta_path}: 'method' must be a string, got {method!r}")
    template = jax.eval_shape(lambda: algo.export(algo.init(jax.random.PRNGKey(0), make_params(config.env).obs_dim)))
    params_path = os.path.join(directory, "params.msgpack")
    try:
        state = serialization.msgpack_restore(blob)
    except Exception as e:  # noqa: BLE001 - msgpack raises various types
        raise ValueError(f"{params_path}: not a msgpack file (truncated or corrupt: {e})") from None
    try:
        params = serialization.from_state_dict(template, state)
    except Exception as e:  # noqa: BLE001 - flax raises various types
        raise ValueError(f"{params_path} does not match the network in policy.json: {e}") from None
    bad = [(getattr(t, "shape", None), np.shape(p)) for t, p in zip(jax.tree_util.tree_leaves(template),
                                                                      jax.tree_util.tree_leaves(params))
           if tuple(getattr(t, "shape", ())) != tuple(np.shape(p))]
    if bad or jax.tree_util.tree_structure(template) != jax.tree_util.tree_structure(params):
        detail = f" (an array of shape {bad[0][1]} where the network has {bad[0][0]})" if bad else ""
        raise ValueError(f"{params_path} does not match the network in policy.json{detail}")
    params = jax.tree_util.tree_map(jnp.asarray, params)
    try:
        env_config = deployed_env(config)
    except ValueError as e:
        raise ValueError(f"{meta_path} config: {e}") from None
    return LoadedPolicy(method=method, env_config=env_config, train_config=config, params=params, path=directory,
                        _act=algo.policy)
