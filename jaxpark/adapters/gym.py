"""Gymnasium adapters: a single-lot ``gymnasium.Env`` and a jitted, vmapped ``VectorEnv``.

Importing this module registers three ids (``pip install -e ".[gym]"``)::

    import gymnasium, jaxpark.adapters.gym
    env = gymnasium.make("jaxpark/Perpendicular-v0", lidar_noise=0.0)          # ParkingEnv
    envs = gymnasium.make_vec("jaxpark/Perpendicular-v0", num_envs=64)         # ParkingVectorEnv
    # also "jaxpark/Parallel-v0" and "jaxpark/Mixed-v0"; any EnvConfig field and action_repeat
    # pass through as keyword arguments

Spaces: the observation is ``Box(-inf, inf, (obs_dim,), float32)`` (its layout:
:mod:`jaxpark.env`), the action ``Box(-1, 1, (2,), float32)``: ``(steer, throttle)``. One
``step`` is one decision: the safety shield (with ``shield=True``), then the action held
``action_repeat`` dt steps (:func:`jaxpark.decisions.drive`); ``reward`` is their sum.
``terminated``: strictly parked or collided; ``truncated``: ``max_steps`` dt steps passed.
``info``: ``success`` (strict), ``loose_success``, ``collision``, ``steps`` (dt steps so far).

Seeding: ``reset(seed=s)`` starts from ``jaxpark.reset_env(PRNGKey(s), params)``, so an episode
is a function of its seed; ``reset()`` afterwards continues the lot's key chain. The vector env
seeds lot ``i`` with ``s + i`` (as ``SyncVectorEnv`` does), so its lot ``i`` runs exactly the
episodes of ``ParkingEnv`` reset with seed ``s + i`` (``SyncVectorEnv`` over ``ParkingEnv`` in
``SameStep`` mode returns the same arrays; ``tests/test_adapters_gym.py`` checks it).

:class:`ParkingVectorEnv` auto-resets in Gymnasium's ``SameStep`` mode
(``metadata["autoreset_mode"] = AutoresetMode.SAME_STEP``): where an episode ended, ``step``
returns the first observation of a fresh lot, and ``info["final_obs"]`` (an object array, None
where no episode ended; mask ``info["_final_obs"]``) and ``info["final_info"]`` (mask
``info["_final_info"]``) hold the ended episode's last observation and info.
"""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from jaxpark.adapters._lots import INFO_KEYS, Lots

#: The registered ids and their scenarios.
IDS = {"jaxpark/Perpendicular-v0": "perpendicular", "jaxpark/Parallel-v0": "parallel", "jaxpark/Mixed-v0": "mixed"}


def observation_space(obs_dim: int) -> spaces.Box:
    return spaces.Box(-np.inf, np.inf, (obs_dim,), np.float32)


def action_space() -> spaces.Box:
    return spaces.Box(-1.0, 1.0, (2,), np.float32)


def _info_value(key: str, value):
    return int(value) if key == "steps" else bool(value)


class ParkingEnv(gymnasium.Env):
    """One lot of ``jaxpark.make(scenario, **env_config)`` as a ``gymnasium.Env`` (no auto-reset)."""

    metadata = {"render_modes": []}

    def __init__(self, scenario: str = "perpendicular", action_repeat: int = 1, render_mode: str | None = None,
                 **env_config):
        if render_mode is not None:
            raise ValueError(f"jaxpark's Gymnasium env does not render (render_mode={render_mode!r}); "
                             f"use python -m jaxpark.render")
        self._lots = Lots(scenario, 1, action_repeat, **env_config)
        self.scenario = scenario
        self.action_repeat = self._lots.repeat
        self.params = self._lots.params
        self.observation_space = observation_space(self._lots.obs_dim)
        self.action_space = action_space()
        self.render_mode = None

    def _info(self, out: dict | None = None) -> dict[str, Any]:
        if out is None:
            info = self._lots.states.info
            return {k: _info_value(k, np.asarray(info[k])[0]) for k in INFO_KEYS}
        return {k: _info_value(k, out[k][0]) for k in INFO_KEYS}

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        obs = self._lots.reset([seed], rng=self.np_random)
        return obs[0].copy(), self._info()

    def step(self, action):
        out = self._lots.step(np.asarray(action, np.float32)[None], restart=False)
        return (out["obs"][0].copy(), float(out["reward"][0]), bool(out["terminated"][0]), bool(out["truncated"][0]),
                self._info(out))

    @property
    def state(self):
        """The jaxpark :class:`~jaxpark.State` of the lot (batch axis of size 1)."""
        return self._lots.states


class ParkingVectorEnv(VectorEnv):
    """``num_envs`` lots of ``jaxpark.make(scenario, **env_config)`` stepped by one jitted, vmapped
    call, auto-resetting in the same step (``AutoresetMode.SAME_STEP``; see the module docstring).

    ``seed`` seeds the first ``reset()`` that is given none (lot ``i`` with ``seed + i``) and the
    env's NumPy generator; ``reset(seed=s)`` (an int, or one seed or None per lot) reseeds.
    """

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": []}

    def __init__(self, scenario: str = "perpendicular", num_envs: int = 1, seed: int | None = None,
                 action_repeat: int = 1, render_mode: str | None = None, **env_config):
        if render_mode is not None:
            raise ValueError(f"jaxpark's Gymnasium env does not render (render_mode={render_mode!r})")
        self._lots = Lots(scenario, num_envs, action_repeat, **env_config)
        self.scenario = scenario
        self.action_repeat = self._lots.repeat
        self.params = self._lots.params
        self.num_envs = self._lots.num_envs
        self.single_observation_space = observation_space(self._lots.obs_dim)
        self.single_action_space = action_space()
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.render_mode = None
        self._seed = seed
        if seed is not None:
            self._np_random, self._np_random_seed = gymnasium.utils.seeding.np_random(seed)

    def _seeds(self, seed) -> list:
        n = self.num_envs
        if seed is None:
            if self._lots.states is None and self._seed is not None:
                return [self._seed + i for i in range(n)]
            return [None] * n
        if isinstance(seed, (int, np.integer)):
            return [int(seed) + i for i in range(n)]
        seeds = list(seed)
        if len(seeds) != n:
            raise ValueError(f"reset(seed=...) got {len(seeds)} seeds for {n} lots")
        return seeds

    def _info(self) -> dict[str, Any]:
        info = self._lots.states.info
        out: dict[str, Any] = {}
        for k in INFO_KEYS:
            out[k] = np.asarray(info[k]).astype(np.int64 if k == "steps" else bool)
            out["_" + k] = np.ones(self.num_envs, bool)
        return out

    def reset(self, *, seed: int | list | None = None, options: dict | None = None):
        seeds = self._seeds(seed)
        super().reset(seed=int(seed) if isinstance(seed, (int, np.integer)) else None)
        obs = self._lots.reset(seeds, rng=self.np_random)
        return obs.copy(), self._info()

    def step(self, actions):
        out = self._lots.step(actions)
        info = self._info()
        done = out["done"]
        if done.any():
            final_obs = np.full(self.num_envs, None, dtype=object)
            final_info: dict[str, Any] = {}
            for i in np.flatnonzero(done):
                final_obs[i] = out["final_obs"][i].copy()
            for k in INFO_KEYS:
                values = np.zeros(self.num_envs, np.int64 if k == "steps" else bool)
                values[done] = out[k][done]
                final_info[k], final_info["_" + k] = values, done.copy()
            info.update(final_obs=final_obs, _final_obs=done.copy(), final_info=final_info, _final_info=done.copy())
        return (out["obs"].copy(), out["reward"].astype(np.float64), out["terminated"].astype(bool),
                out["truncated"].astype(bool), info)

    @property
    def state(self):
        """The batched jaxpark :class:`~jaxpark.State` of the lots."""
        return self._lots.states


def register() -> None:
    """Registers the ids of :data:`IDS` (importing this module does it; repeated calls are no-ops)."""
    for env_id, scenario in IDS.items():
        if env_id not in gymnasium.registry:
            gymnasium.register(id=env_id, entry_point="jaxpark.adapters.gym:ParkingEnv",
                               vector_entry_point="jaxpark.adapters.gym:ParkingVectorEnv",
                               kwargs={"scenario": scenario})


register()

__all__ = ["IDS", "ParkingEnv", "ParkingVectorEnv", "register", "observation_space", "action_space"]
