"""The engine under the Gymnasium and Stable-Baselines3 adapters: N lots stepped by one jitted,
vmapped call, episodes restarted in the same step (no optional library imported here).

One decision of a lot (:func:`decide`)::

    state' = drive(params, state, action, repeat)          # shield, action held `repeat` dt
    state' = observe_state(params, state', fold_in(state.key, state.info["steps"]))

the very decision :func:`jaxpark.decisions.run_episode` takes, so an episode driven through an
adapter is the episode ``evaluate`` runs from the same first state. An episode that ends is
replaced, in the same step, by the first state of a fresh lot, ``reset_env(state.key, params)``:
the key chain of a lot runs on from episode to episode, and the ended episode's last
observation is handed back beside it (``final_obs``).

Seeds: lot ``i`` reset with seed ``s`` starts from ``jaxpark.reset_env(PRNGKey(s), params)``; a
reset without a seed continues the lot's key chain (a lot never reset draws its seed from the
caller's NumPy generator).
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

import jaxpark
from jaxpark.decisions import decision_key, drive
from jaxpark.env import EnvParams, State, observe_state, reset_env

#: The per-step ``info`` entries the adapters report (from ``state.info``).
INFO_KEYS = ("success", "loose_success", "collision", "steps")


def make_env(scenario: str, env_config: dict) -> jaxpark.Env:
    """``jaxpark.make(scenario, **env_config)``."""
    return jaxpark.make(scenario, **env_config)


def check_repeat(action_repeat) -> int:
    repeat = int(action_repeat)
    if repeat < 1 or repeat != action_repeat:
        raise ValueError(f"action_repeat must be an integer >= 1, got {action_repeat!r}")
    return repeat


def max_decisions(params: EnvParams, repeat: int) -> int:
    """Decisions in an episode that runs to ``max_steps``: ``ceil(max_steps / repeat)``."""
    return math.ceil(int(params.max_steps) / repeat)


def decide(params: EnvParams, state: State, action, repeat: int) -> State:
    """One decision of a running lot, observed with :func:`jaxpark.decisions.decision_key`."""
    action = jnp.asarray(action, jnp.float32)
    return observe_state(params, drive(params, state, action, repeat), decision_key(state))


def restart(params: EnvParams, state: State, done) -> State:
    """``state``, with the lots where ``done`` replaced by a fresh lot keyed by their own key."""
    fresh = reset_env(state.key, params)
    return jax.tree_util.tree_map(lambda a, b: jnp.where(done, a, b), fresh, state)


def seed_key(seed: int):
    return jax.random.PRNGKey(int(seed))


def _outputs(state: State) -> dict:
    info = state.info
    return {"obs": state.obs, "reward": state.reward, "terminated": info["terminated"],
            "truncated": info["truncated"], **{k: info[k] for k in INFO_KEYS}}


def _step_lots(params: EnvParams, states: State, actions, repeat: int):
    nxt = jax.vmap(lambda s, a: decide(params, s, a, repeat))(states, actions)
    return nxt, _outputs(nxt)


# Jitted once for the module (params are an argument), so every adapter instance of the same
# env shape shares their compiles.
_reset_lots = jax.jit(jax.vmap(reset_env, in_axes=(0, None)))
_step_lots_jit = jax.jit(_step_lots, static_argnums=3)
_restart_lots = jax.jit(jax.vmap(restart, in_axes=(None, 0, 0)))


class Lots:
    """``num_envs`` lots of ``jaxpark.make(scenario, **env_config)``, one decision per :meth:`step`.

    :meth:`step` returns NumPy arrays: ``obs`` (the fresh lot's first observation where an
    episode ended), ``reward``, ``terminated``, ``truncated``, ``final_obs`` (the ended
    episode's last observation; the stepped observation elsewhere), and the ``INFO_KEYS`` of the
    stepped (not the restarted) lots.
    """

    def __init__(self, scenario: str, num_envs: int, action_repeat: int = 1, **env_config):
        if int(num_envs) < 1:
            raise ValueError(f"num_envs must be >= 1, got {num_envs}")
        self.num_envs = int(num_envs)
        self.repeat = check_repeat(action_repeat)
        self.env = make_env(scenario, env_config)
        self.params = self.env.params
        self.scenario = scenario
        self.obs_dim = int(self.params.obs_dim)
        self.max_decisions = max_decisions(self.params, self.repeat)
        self.states: State | None = None

    def reset(self, seeds, rng: np.random.Generator | None = None) -> np.ndarray:
        """Resets every lot: ``seeds[i]`` an int (``reset_env(PRNGKey(seeds[i]))``) or None
        (lot ``i``'s key chain continues; a lot never reset draws a seed from ``rng``).
        Returns the observations ``f32[num_envs, obs_dim]``."""
        if len(seeds) != self.num_envs:
            raise ValueError(f"expected {self.num_envs} seeds, got {len(seeds)}")
        keys = []
        for i, seed in enumerate(seeds):
            if seed is not None:
                keys.append(seed_key(seed))
            elif self.states is not None:
                keys.append(self.states.key[i])
            else:
                rng = rng if rng is not None else np.random.default_rng()
                keys.append(seed_key(rng.integers(0, 2 ** 31 - 1)))
        self.states = _reset_lots(jnp.stack(keys), self.params)
        return np.asarray(self.states.obs)

    def step(self, actions, restart: bool = True) -> dict:
        """One decision of every lot under ``actions`` (``f32[num_envs, 2]``); with ``restart``
        the ended episodes are replaced by fresh lots in the same step."""
        if self.states is None:
            raise RuntimeError("reset the environment before stepping it")
        actions = np.asarray(actions, np.float32).reshape(self.num_envs, 2)
        nxt, out = _step_lots_jit(self.params, self.states, actions, self.repeat)
        out = jax.device_get(out)
        done = out["terminated"] | out["truncated"]
        out["final_obs"] = out["obs"]
        if restart and done.any():
            nxt = _restart_lots(self.params, nxt, jnp.asarray(done))
            out["obs"] = jax.device_get(nxt.obs)
        self.states = nxt
        out["done"] = done
        return out
