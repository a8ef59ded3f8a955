"""A gymnax environment of jaxpark lots (``pip install -e ".[gym]"``), for PureJaxRL-style code.

>>> import jax
>>> from jaxpark.adapters.gymnax import ParkingGymnax
>>> env = ParkingGymnax("perpendicular", n_rays=32, grid_size=1)     # any EnvConfig field
>>> params = env.default_params
>>> obs, state = env.reset(jax.random.key(0), params)
>>> obs, state, reward, terminated, truncated, info = env.step(jax.random.key(1), state, action, params)

:class:`ParkingGymnax` subclasses ``gymnax.environments.environment.Environment`` and follows
gymnax 1.x: ``step_env(key, state, action, params)`` returns ``(obs, state, reward, terminated,
info)`` with ``terminated`` the natural end only (strictly parked or collided); the time limit
is :meth:`ParkingGymnax.is_truncated` (gymnax's convention: the limit reached, so on a last step
that also crashes both flags are true); gymnax's own ``step`` auto-resets (a fresh lot from
``reset_env`` where ``terminated | truncated``) and returns ``(obs, state, reward, terminated,
truncated, info)``, ``info`` holding this env's ``success``, ``loose_success``, ``collision``,
``steps`` and ``discount`` plus gymnax's ``terminated``, ``truncated`` and
``final_observation`` (the ended episode's last observation). gymnax's wrappers
(``LogWrapper``, ``FlattenObservationWrapper``, ...) apply unchanged.

State and params: :class:`ParkingState` (``time``, the decisions so far, and ``env``, the
jaxpark :class:`~jaxpark.State`) and :class:`ParkingParams` (``env``, the jaxpark
:class:`~jaxpark.EnvParams`, and ``max_steps_in_episode`` in decisions). ``reset_env`` is
``jaxpark.reset_env``; with ``action_repeat=1`` and no shield ``step_env`` is
``jaxpark.step_env`` (one dt, the observation noise from ``key``); in general it is one decision
of :func:`jaxpark.decisions.drive` (the safety shield with ``shield=True``, the action held
``action_repeat`` dt steps, ``reward`` their sum).

gymnax's ``step`` computes a reset every step (and selects it where an episode ended);
generating a lot costs about as much as a step, so ``lot_bank=N`` (``N`` pre-sampled lots the
resets draw from, :func:`jaxpark.env.refresh_bank`) makes training loops cheaper.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
from flax import struct
from gymnax.environments import environment, spaces

from jaxpark.adapters._lots import check_repeat, make_env, max_decisions
from jaxpark.decisions import drive
from jaxpark.env import EnvParams, State, observe_state, reset_env

#: The ``info`` entries of :meth:`ParkingGymnax.step_env` taken from ``state.info``.
INFO_KEYS = ("success", "loose_success", "collision", "steps")


@struct.dataclass
class ParkingState(environment.EnvState):
    """gymnax state: ``time`` (decisions since the reset) and ``env`` (the jaxpark state)."""

    env: State


@struct.dataclass
class ParkingParams(environment.EnvParams):
    """gymnax params: ``env`` (the jaxpark :class:`~jaxpark.EnvParams`) and
    ``max_steps_in_episode`` (decisions: ``ceil(env.max_steps / action_repeat)``)."""

    env: EnvParams | None = None
    max_steps_in_episode: int = 1000


class ParkingGymnax(environment.Environment[ParkingState, ParkingParams]):
    """jaxpark lots as a gymnax environment: ``ParkingGymnax(scenario, action_repeat=1, **env_config)``."""

    def __init__(self, scenario: str = "perpendicular", action_repeat: int = 1, **env_config):
        super().__init__()
        self.scenario = scenario
        self.action_repeat = check_repeat(action_repeat)
        self.env_config = dict(env_config)
        self._env_params = make_env(scenario, env_config).params
        self.obs_shape = (int(self._env_params.obs_dim),)

    @property
    def default_params(self) -> ParkingParams:
        return ParkingParams(env=self._env_params,
                             max_steps_in_episode=max_decisions(self._env_params, self.action_repeat))

    def reset_env(self, key: jax.Array, params: ParkingParams) -> tuple[jax.Array, ParkingState]:
        """A fresh random lot: ``jaxpark.reset_env(key, params.env)``."""
        inner = reset_env(key, params.env)
        return inner.obs, ParkingState(time=jnp.zeros((), jnp.int32), env=inner)

    def step_env(self, key: jax.Array, state: ParkingState, action, params: ParkingParams
                 ) -> tuple[jax.Array, ParkingState, jax.Array, jax.Array, dict[Any, Any]]:
        """One decision under ``action`` (``f32[2]``), observed with sensor noise from ``key``."""
        action = jnp.asarray(action, jnp.float32)
        inner = observe_state(params.env, drive(params.env, state.env, action, self.action_repeat), key)
        new = ParkingState(time=state.time + 1, env=inner)
        terminated = self.is_terminated(new, params)
        info = {k: inner.info[k] for k in INFO_KEYS}
        info["discount"] = self.discount(new, params)
        obs, new = self._apply_transition_gradient_policy(inner.obs, new)
        return obs, new, inner.reward, terminated, info

    def get_obs(self, state: ParkingState, params: ParkingParams | None = None, key=None) -> jax.Array:
        """The state's observation; with ``key`` (and ``params``) the sensors run again with that noise key."""
        if key is None:
            return state.env.obs
        params = self.default_params if params is None else params
        return observe_state(params.env, state.env, key).obs

    def is_terminated(self, state: ParkingState, params: ParkingParams) -> jax.Array:
        """Strictly parked or collided."""
        return state.env.info["terminated"]

    def is_terminal(self, state: ParkingState, params: ParkingParams) -> jax.Array:
        return self.is_terminated(state, params)

    def is_truncated(self, state: ParkingState, params: ParkingParams) -> jax.Array:
        """The time limit, as gymnax defines it (reached, whether or not the episode also
        terminated on that step: both flags may be true at once, and ``terminated`` is the one
        that stops bootstrapping): ``env.max_steps`` dt steps or ``max_steps_in_episode``
        decisions, whichever comes first. (jaxpark's own ``info["truncated"]`` excludes a
        terminated step; the gymnax flag does not.)"""
        return (state.time >= params.max_steps_in_episode) | (state.env.info["steps"] >= params.env.max_steps)

    @property
    def name(self) -> str:
        return f"jaxpark-{self.scenario}"

    @property
    def num_actions(self) -> int:
        return 2

    def action_space(self, params: ParkingParams | None = None) -> spaces.Box:
        """``(steer, throttle)`` in [-1, 1]."""
        return spaces.Box(low=-1.0, high=1.0, shape=(2,), dtype=jnp.float32)

    def observation_space(self, params: ParkingParams | None = None) -> spaces.Box:
        """``f32[obs_dim]`` (layout: :mod:`jaxpark.env`), unbounded."""
        params = self.default_params if params is None else params
        return spaces.Box(low=-jnp.inf, high=jnp.inf, shape=(int(params.env.obs_dim),), dtype=jnp.float32)


__all__ = ["ParkingGymnax", "ParkingState", "ParkingParams", "INFO_KEYS"]
