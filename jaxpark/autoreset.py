"""The auto-reset layer: episodes that restart by themselves, from a pluggable reset distribution.

Below it, :func:`jaxpark.env.reset_env` / :func:`jaxpark.env.step_env` never reset; above it,
``jaxpark.step``, ``env.step`` and the trainer's collection step run forever over a batch of
lots. A *reset distribution* is a pure function ``reset_fn(key, params, capacity) -> ResetDraw``:
the lot an episode restarts on (padded to ``capacity``, the obstacle slots of the batch) and the
car's initial speed and steering. :func:`fresh_lots` (a freshly generated lot, or one of the
env's lot bank) is the default; the trainer plugs in its curriculum and demonstration starts
(:mod:`jaxpark.agents.curriculum`).

A step from a done state ignores the action and returns the first state of a new draw (reward
0, not done): transitions out of a done state are resets, not experience. Both branches are
cheap to simulate and are selected with ``jnp.where``; the expensive sensors then run once, on
the branch that was selected.
"""

from __future__ import annotations

import dataclasses
from typing import Callable

import jax
import jax.numpy as jnp
from flax import struct

from jaxpark.cases import Case
from jaxpark.env import EnvConfig, EnvParams, State, first_state, make_params, observe_state, reset, reset_to, sample_lot
from jaxpark.decisions import drive


@struct.dataclass
class ResetDraw:
    """Where an episode restarts: ``case`` (its ``start`` is the car's rear-axle pose), the
    initial signed ``speed`` (m/s) and ``steer`` (rad), and a ``tag`` the distribution may set
    (the trainer marks curriculum starts with it)."""

    case: Case
    speed: jnp.ndarray
    steer: jnp.ndarray
    tag: jnp.ndarray


ResetFn = Callable[..., ResetDraw]


def fresh_lots(key, params: EnvParams, capacity: tuple[int, int] | None = None) -> ResetDraw:
    """The default reset distribution: a fresh random lot of ``params.scenario`` (from
    ``params.bank`` when the env has a lot bank), the car at rest."""
    zero = jnp.zeros((), jnp.float32)
    return ResetDraw(case=sample_lot(params, key, capacity), speed=zero, steer=zero, tag=jnp.zeros((), bool))


def autoreset_step(params: EnvParams, state: State, action, repeat: int = 1, reset_fn: ResetFn = fresh_lots):
    """``(state, tag)``: one decision (:func:`jaxpark.decisions.drive`, ``action`` held ``repeat``
    static steps) of a running state, or a restart from ``reset_fn`` of a done one; ``tag`` is
    the draw's tag where a restart happened, else False. The key stream: ``state.key`` splits
    into the next state's key, the draw's key and the observation's key."""
    key, k_lot, k_obs = jax.random.split(state.key, 3)
    draw = reset_fn(k_lot, params, state.case.capacity)
    fresh = first_state(params, draw.case, key, draw.speed, draw.steer)
    running = drive(params, state, action, repeat).replace(key=key)
    chosen = jax.tree_util.tree_map(lambda a, b: jnp.where(state.done, a, b), fresh, running)
    return observe_state(params, chosen, k_obs), draw.tag & state.done


def step(params: EnvParams, state: State, action) -> State:
    """Advances a state by one ``dt`` under ``action`` (``f32[2]``, through the safety shield
    when ``params.shield``); a done state restarts on a fresh lot (same obstacle capacity)."""
    return autoreset_step(params, state, action)[0]


class Env:
    """A parking environment: ``params`` plus jitted ``reset`` / ``step`` / ``reset_to`` bound to it.

    The methods are thin jitted closures over the pure functions, so they can be called
    directly, vmapped (``jax.vmap(env.step)(states, actions)``) or used inside other jitted
    code. ``env.params`` can be replaced or vmapped over with the pure functions
    (``jax.vmap(jaxpark.step, in_axes=(0, 0, 0))``).
    """

    action_dim = 2

    def __init__(self, params: EnvParams, config: EnvConfig | None = None):
        self.params = params
        self.config = config

    @property
    def obs_dim(self) -> int:
        return self.params.obs_dim

    def reset(self, key) -> State:
        return reset_jit(self.params, key)

    def step(self, state: State, action) -> State:
        return step_jit(self.params, state, action)

    def reset_to(self, case: Case, key) -> State:
        return reset_to_jit(self.params, case.strip(), key)

    def sample_lot(self, key) -> Case:
        return sample_lot_jit(self.params, key)

    def __repr__(self) -> str:
        return (f"Env(scenario={self.params.scenario!r}, obs_dim={self.obs_dim}, n_rays={self.params.n_rays}, "
                f"grid={self.params.grid_size})")


# The pure functions, jitted once: still pure (params are an argument, so nothing recompiles per
# env) and vmappable, and fast when called from Python. Env's methods and jaxpark.reset / step /
# reset_to are these very functions, so they share one compile cache.
reset_jit = jax.jit(reset)
step_jit = jax.jit(step)
reset_to_jit = jax.jit(reset_to)
sample_lot_jit = jax.jit(sample_lot, static_argnums=2)


def make(scenario: str = "perpendicular", config: EnvConfig | None = None, **overrides) -> Env:
    """An :class:`Env` for ``scenario`` ("parallel", "perpendicular" or "mixed").

    Keyword overrides set :class:`~jaxpark.env.EnvConfig` fields (``lidar_noise=0.0``,
    ``n_rays=32``, ``car="tpcap"``, ``max_steps=500``, ...); ``reward`` may be a dict of reward
    weights.
    """
    config = config or EnvConfig()
    valid = {f.name for f in dataclasses.fields(EnvConfig)}
    unknown = set(overrides) - valid
    if unknown:
        raise TypeError(f"jaxpark.make got unknown option(s) {sorted(unknown)}; valid options: {sorted(valid)}")
    if isinstance(overrides.get("reward"), dict):
        overrides["reward"] = dataclasses.replace(config.reward, **overrides["reward"])
    config = dataclasses.replace(config, scenario=scenario, **overrides)
    return Env(make_params(config), config)


__all__ = ["ResetDraw", "ResetFn", "fresh_lots", "autoreset_step", "step", "Env", "make"]
