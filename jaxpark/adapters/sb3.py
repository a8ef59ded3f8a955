"""Stable-Baselines3 / SBX on jaxpark lots (``pip install -e ".[peers]"``): a ``VecEnv`` and a
policy adapter back to jaxpark.

>>> import sbx
>>> from jaxpark.adapters.sb3 import ParkingVecEnv, export_policy
>>> env = ParkingVecEnv("perpendicular", num_envs=1, seed=0, action_repeat=2, n_rays=32, grid_size=1)
>>> model = sbx.SAC("MlpPolicy", env).learn(100_000)        # or stable_baselines3.SAC
>>> export_policy(model, "runs/sbx_sac/policy")              # a jaxpark policy directory
$ python -m jaxpark.evaluate --policy runs/sbx_sac/policy --scenario perpendicular --episodes 1000
$ python -m jaxpark.plan --method sac --policy runs/sbx_sac/policy --cases cases/X.json --out out/sbx

:class:`ParkingVecEnv` is an SB3 ``VecEnv`` (SB3 takes no Gymnasium ``VectorEnv``) over the
jitted, vmapped lots of :mod:`jaxpark.adapters._lots`: one ``step`` is one decision of every
lot (:func:`jaxpark.decisions.drive`: the shield with ``shield=True``, the action held
``action_repeat`` dt steps); an ended episode restarts in the same step, as SB3 expects, its last
observation in ``infos[i]["terminal_observation"]``, ``infos[i]["TimeLimit.truncated"]`` true
when it ran out of time (not parked, not collided), plus ``is_success`` (strictly parked; SB3
logs ``success_rate`` from it) and Monitor-style ``episode`` (``r``, ``l`` in decisions, ``t``).

Policy adapter: :func:`sac_actor` reads a trained SB3 (torch) or SBX (flax) SAC actor into jnp
arrays laid out as jaxpark's own SAC actor (:class:`jaxpark.agents.networks.Actor`: ReLU
layers, one output layer holding the mean and the log std), :func:`jax_policy` gives the
jittable deterministic ``act(obs) = tanh(mean)`` (what ``model.predict(obs,
deterministic=True)`` returns for the [-1, 1] action box), and :func:`export_policy` writes it as
an ordinary ``sac`` policy directory (``policy.json`` + ``params.msgpack``), which
``jaxpark.policies.load_policy`` and so ``evaluate``, ``plan`` and ``render`` load as they load a
policy of ``python -m jaxpark.train``. Only the deterministic action carries over (jaxpark's
actor soft-clamps the log std where SB3 clips it).
"""

from __future__ import annotations

import dataclasses
import os
import time
from typing import Any, Sequence

import jax
import jax.numpy as jnp
import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from jaxpark.adapters._lots import Lots
from jaxpark.env import EnvConfig


def observation_space(obs_dim: int) -> spaces.Box:
    return spaces.Box(-np.inf, np.inf, (obs_dim,), np.float32)


def action_space() -> spaces.Box:
    return spaces.Box(-1.0, 1.0, (2,), np.float32)


class ParkingVecEnv(VecEnv):
    """``num_envs`` lots of ``jaxpark.make(scenario, **env_config)`` as an SB3 ``VecEnv``.

    ``seed``: the first ``reset()`` starts lot ``i`` from ``jaxpark.reset_env(PRNGKey(seed +
    i))`` (``env.seed(s)``, as SB3 models call it, reseeds the next reset the same way; ``None``:
    random); later resets continue each lot's key chain.
    """

    render_mode = None

    def __init__(self, scenario: str = "perpendicular", num_envs: int = 1, seed: int | None = 0,
                 action_repeat: int = 1, **env_config):
        self.lots = Lots(scenario, num_envs, action_repeat, **env_config)
        self.scenario = scenario
        self.action_repeat = self.lots.repeat
        self.env_config: EnvConfig = self.lots.env.config
        self._seed = seed
        self._rng = np.random.default_rng(seed)
        self._actions: np.ndarray | None = None
        super().__init__(self.lots.num_envs, observation_space(self.lots.obs_dim), action_space())
        self._returns = np.zeros(self.num_envs, np.float64)
        self._lengths = np.zeros(self.num_envs, np.int64)
        self._t0 = time.time()
        self.env_steps = 0          # dt steps driven, all lots together (each decision is action_repeat)
        self.episodes = 0           # episodes ended, all lots together

    @property
    def params(self):
        return self.lots.params

    def reset(self) -> np.ndarray:
        seeds = list(self._seeds)
        if self.lots.states is None and all(s is None for s in seeds) and self._seed is not None:
            seeds = [self._seed + i for i in range(self.num_envs)]
        obs = self.lots.reset(seeds, rng=self._rng)
        self._reset_seeds()
        self._reset_options()
        self.reset_infos = [{} for _ in range(self.num_envs)]
        self._returns[:] = 0.0
        self._lengths[:] = 0
        return obs.copy()

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions, np.float32)

    def step_wait(self):
        before = np.asarray(self.lots.states.info["steps"])
        out = self.lots.step(self._actions)
        done = out["done"]
        self.env_steps += int(np.sum(out["steps"] - before))
        self.episodes += int(done.sum())
        rewards = out["reward"].astype(np.float32)
        self._returns += rewards
        self._lengths += 1
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        for i in np.flatnonzero(done):
            infos[i] = {"terminal_observation": out["final_obs"][i].copy(),
                        "TimeLimit.truncated": bool(out["truncated"][i] and not out["terminated"][i]),
                        "is_success": bool(out["success"][i]), "collision": bool(out["collision"][i]),
                        "episode": {"r": float(self._returns[i]), "l": int(self._lengths[i]),
                                    "t": round(time.time() - self._t0, 6)}}
            self._returns[i], self._lengths[i] = 0.0, 0
        return out["obs"].copy(), rewards, done.copy(), infos

    def close(self) -> None:
        pass

    def _indices(self, indices) -> list[int]:
        return list(self._get_indices(indices))

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        return [getattr(self, attr_name) for _ in self._indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        setattr(self, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list[Any]:
        return [getattr(self, method_name)(*method_args, **method_kwargs) for _ in self._indices(indices)]

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False for _ in self._indices(indices)]


# ---------------------------------------------------------------------------------------------
# The policy adapter.

def _library(model) -> str:
    module = type(model).__module__
    if module.startswith("sbx"):
        return "sbx"
    if module.startswith("stable_baselines3"):
        return "stable-baselines3"
    raise TypeError(f"expected a stable_baselines3 or sbx SAC model, got {type(model).__name__} from {module}")


def _check_box(model) -> None:
    box = model.action_space
    if not (isinstance(box, spaces.Box) and box.shape == (2,) and np.all(box.low == -1) and np.all(box.high == 1)):
        raise ValueError(f"the model's action space must be jaxpark's Box(-1, 1, (2,)), got {box}")


def _sb3_actor(model) -> tuple[list[int], list[tuple[np.ndarray, np.ndarray]]]:
    import torch

    actor = model.policy.actor
    if getattr(actor, "use_sde", False):
        raise ValueError("SB3 actors with gSDE (use_sde=True) are not supported")
    if type(actor.features_extractor).__name__ != "FlattenExtractor":
        raise ValueError(f"only the FlattenExtractor is supported, got {type(actor.features_extractor).__name__}")
    layers, hidden = [], []
    for module in actor.latent_pi:
        if isinstance(module, torch.nn.Linear):
            layers.append(module)
            hidden.append(module.out_features)
        elif not isinstance(module, torch.nn.ReLU):
            raise ValueError(f"only Linear + ReLU actors are supported (jaxpark's actor), got {module}")
    t = lambda x: x.detach().cpu().numpy().astype(np.float32)
    dense = [(t(m.weight).T, t(m.bias)) for m in layers]
    head = (np.concatenate([t(actor.mu.weight).T, t(actor.log_std.weight).T], axis=1),
            np.concatenate([t(actor.mu.bias), t(actor.log_std.bias)]))
    return hidden, dense + [head]


def _sbx_actor(model) -> tuple[list[int], list[tuple[np.ndarray, np.ndarray]]]:
    import flax.linen as nn

    actor = model.policy.actor
    if type(actor).__name__ != "SquashedGaussianActor":
        raise ValueError(f"only SBX's SquashedGaussianActor is supported, got {type(actor).__name__}")
    if actor.activation_fn is not nn.relu:
        raise ValueError(f"only ReLU actors are supported (jaxpark's actor), got {actor.activation_fn}")
    params = jax.device_get(model.policy.actor_state.params)["params"]
    n = len(actor.net_arch)
    names = [f"Dense_{i}" for i in range(n + 2)]
    if sorted(params) != sorted(names):
        raise ValueError(f"unexpected SBX actor layers {sorted(params)}")
    a = lambda x: np.asarray(x, np.float32)
    dense = [(a(params[f"Dense_{i}"]["kernel"]), a(params[f"Dense_{i}"]["bias"])) for i in range(n)]
    mean, log_std = params[f"Dense_{n}"], params[f"Dense_{n + 1}"]
    head = (np.concatenate([a(mean["kernel"]), a(log_std["kernel"])], axis=1),
            np.concatenate([a(mean["bias"]), a(log_std["bias"])]))
    return list(actor.net_arch), dense + [head]


def sac_actor(model) -> tuple[tuple[int, ...], dict]:
    """``(hidden, params)``: a trained SB3 or SBX SAC actor as the flax variables of jaxpark's
    SAC actor (``{"params": {"MLP_0": {"Dense_0": {"kernel", "bias"}, ...}}}``, the last layer
    ``[mean | log_std]``), in jnp arrays."""
    _check_box(model)
    hidden, layers = _sb3_actor(model) if _library(model) == "stable-baselines3" else _sbx_actor(model)
    mlp = {f"Dense_{i}": {"kernel": jnp.asarray(w), "bias": jnp.asarray(b)} for i, (w, b) in enumerate(layers)}
    return tuple(int(h) for h in hidden), {"params": {"MLP_0": mlp}}


def actor_act(params, obs):
    """The deterministic action of jaxpark's SAC actor: ReLU layers, then ``tanh`` of the mean
    (the first half of the last layer's outputs); ``obs f32[..., D] -> f32[..., 2]``."""
    mlp = params["params"]["MLP_0"]
    x = jnp.asarray(obs, jnp.float32)
    n = len(mlp)
    for i in range(n):
        layer = mlp[f"Dense_{i}"]
        x = x @ layer["kernel"] + layer["bias"]
        if i < n - 1:
            x = jax.nn.relu(x)
    return jnp.tanh(x[..., : x.shape[-1] // 2])


def jax_policy(model):
    """A jitted ``act(obs f32[..., D]) -> f32[..., 2]`` equal to ``model.predict(obs,
    deterministic=True)[0]`` of a trained SB3 or SBX SAC model."""
    _, params = sac_actor(model)
    return jax.jit(lambda obs: actor_act(params, obs))


def _env_of(model):
    env = model.get_env()
    env = getattr(env, "unwrapped", env)
    return env if isinstance(env, ParkingVecEnv) else None


def export_policy(model, directory: str | os.PathLike, env_config: EnvConfig | None = None,
                  action_repeat: int | None = None, extra: dict | None = None) -> str:
    """Writes ``model``'s SAC actor as a jaxpark ``sac`` policy directory (see the module
    docstring) and returns its path. ``env_config`` and ``action_repeat`` default to those of the
    :class:`ParkingVecEnv` the model trained on."""
    from jaxpark.checkpoint import export_policy as write_policy

    env = _env_of(model)
    if env_config is None or action_repeat is None:
        if env is None:
            raise ValueError("the model's env is not a ParkingVecEnv: pass env_config and action_repeat")
        env_config = env.env_config if env_config is None else env_config
        action_repeat = env.action_repeat if action_repeat is None else action_repeat
    hidden, params = sac_actor(model)
    from jaxpark.env import make_params

    obs_dim = make_params(env_config).obs_dim
    first = params["params"]["MLP_0"]["Dense_0"]["kernel"]
    if first.shape[0] != obs_dim:
        raise ValueError(f"the actor reads {first.shape[0]} numbers, the env config's observation has {obs_dim}")
    library = _library(model)
    version = __import__("sbx" if library == "sbx" else "stable_baselines3").__version__
    config = {"algo": "sac", "hidden": list(hidden), "action_repeat": int(action_repeat),
              "env": dataclasses.asdict(env_config)}
    meta = {"trained_by": {"library": library, "version": version, "algo": type(model).__name__,
                           "num_timesteps": int(model.num_timesteps)},
            "exported_by": "jaxpark.adapters.sb3.export_policy", **(extra or {})}
    return write_policy(directory, "sac", config, params, meta)


__all__ = ["ParkingVecEnv", "sac_actor", "actor_act", "jax_policy", "export_policy"]
