"""Learning agents: networks, the replay buffer, SAC (and, later, DQN) and their shared trainer.

- :class:`TrainConfig` is what ``configs/*.yaml`` hold (``jaxpark.config.load_config(TrainConfig, path)``):
  the algorithm keys plus nested ``env: jaxpark.env.EnvConfig``, ``curriculum: CurriculumConfig``,
  ``demos: DemoConfig`` (Hybrid A* demonstrations) and ``dqn: DQNConfig``.
- An *algorithm* (:class:`jaxpark.agents.sac.Algorithm`) is a bundle of pure functions (init,
  explore, update, act, export); :func:`get_algorithm` looks one up by ``config.algo``.
  The trainer (:func:`jaxpark.agents.sac.make_trainer`), the buffer, checkpoints and the CLI are
  shared: a new algorithm only registers itself with :func:`register_algorithm`.
"""

from __future__ import annotations

import dataclasses
import importlib
from typing import Callable

from jaxpark.env import EnvConfig


@dataclasses.dataclass(frozen=True)
class CurriculumConfig:
    """Reverse curriculum of start poses (see :func:`jaxpark.agents.sac.walk_start`).

    With probability ``p_generator`` (interpolated from ``p_generator_min`` at level 0 to
    ``p_generator_max`` at level 1) an episode starts at the scenario generator's start; otherwise
    at the end of a random collision-free drive *out of* the parked pose of ``walk_min`` +
    U(0, 1) * level * (``walk_max`` - ``walk_min``) metres. The level rises by ``level_step`` per
    collection step while the success EMA of such episodes is above ``up_threshold`` and falls
    below ``down_threshold``.
    """

    enabled: bool = True
    walk_min: float = 0.5
    walk_max: float = 14.0
    level_init: float = 0.0
    level_step: float = 0.0005
    up_threshold: float = 0.6
    down_threshold: float = 0.3
    ema: float = 0.02
    p_generator_min: float = 0.1
    p_generator_max: float = 0.5


@dataclasses.dataclass(frozen=True)
class DemoConfig:
    """Hybrid A* demonstrations (``config.demos``; see :mod:`jaxpark.agents.demos`).

    ``n_lots`` training lots (key ``seed``, never an evaluation key) are planned with Hybrid A*
    (within ``curvature_scale`` of the curvature limit) and driven through the env by a tracker;
    the transitions of the parked ones form a fixed demonstration buffer. Then:

    - ``pretrain_steps`` gradient steps on demonstration-only batches run before collection;
    - every batch holds ``batch_share`` demonstration rows;
    - the actor (SAC) or Q network (DQN) gets a behaviour-cloning term on those rows, of weight
      ``bc_weight`` falling linearly to ``bc_weight_end`` over ``bc_decay_steps`` env steps
      (SAC: squared error of the mean action, scaled by the batch's mean ``|Q|``; DQN: the DQfD
      large-margin loss with margin ``margin``);
    - with ``starts``, the curriculum starts episodes from demonstration states instead of random
      drives out of the spot: a state ``U * level`` of the way back from a demonstration's end.
    """

    enabled: bool = False
    n_lots: int = 1000
    seed: int = 1
    curvature_scale: float = 0.9
    max_plan_steps: int = 600
    pretrain_steps: int = 5000
    batch_share: float = 0.25
    bc_weight: float = 1.0
    bc_weight_end: float = 0.1
    bc_decay_steps: int = 500_000
    margin: float = 0.8
    starts: bool = True


@dataclasses.dataclass(frozen=True)
class DQNConfig:
    """DQN / Double DQN keys (``config.dqn``; used only when ``algo`` is "dqn" or "ddqn").

    The action set is the grid ``steer_bins x throttle_bins`` (index ``i`` -> steer
    ``steer_bins[i // len(throttle_bins)]``, throttle ``throttle_bins[i % len(throttle_bins)]``).
    epsilon falls from ``eps_start`` to ``eps_end`` over ``eps_decay_steps`` env steps after
    ``learning_starts`` ("linear", or "exponential": ``eps_end + (eps_start - eps_end) * 0.01 ** frac``).
    The target net is copied every ``target_period`` gradient steps ("hard") or Polyak-averaged
    with ``TrainConfig.tau`` ("polyak"). See :mod:`jaxpark.agents.dqn`.
    """

    double: bool = False                # Double DQN target (online argmax, target evaluation)
    steer_bins: tuple[float, ...] = (-1.0, -0.5, 0.0, 0.5, 1.0)
    throttle_bins: tuple[float, ...] = (-1.0, 0.0, 1.0)
    lr: float = 3e-4
    eps_start: float = 1.0
    eps_end: float = 0.05
    eps_decay_steps: int = 200_000
    eps_schedule: str = "linear"        # "linear" | "exponential"
    target_update: str = "hard"         # "hard" | "polyak"
    target_period: int = 1_000          # gradient steps between hard target copies
    loss: str = "huber"                 # "huber" | "mse"
    huber_delta: float = 1.0


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """A training run: algorithm, budget, logging and the environment."""

    algo: str = "sac"
    seed: int = 0
    total_steps: int = 1_000_000        # env steps, all lots together
    num_envs: int = 64                  # lots collected from in parallel
    hidden: tuple[int, ...] = (256, 256, 256)
    actor_lr: float = 3e-4
    critic_lr: float = 3e-4
    alpha_lr: float = 3e-4
    init_alpha: float = 0.1
    target_entropy: float | None = None  # None: -|A|
    gamma: float = 0.99
    tau: float = 0.05
    policy_avg: float = 0.0             # SAC: Polyak rate of the averaged actor that is evaluated and shipped; 0: off
    batch_size: int = 128
    buffer_size: int = 200_000
    obs_dtype: str = "float16"          # storage dtype of observations in the buffer
    learning_starts: int = 10_000       # env steps of uniform random actions before learning
    updates_per_step: int = 8           # gradient steps per collection step (of num_envs decisions)
    action_repeat: int = 1              # env steps each action is held: one decision every k * dt
    n_step: int = 1                     # rewards summed per replay target (cut at episode ends)
    grad_clip: float = 10.0
    log_every: int = 16_384             # env steps per jitted chunk (progress bar granularity)
    eval_every: int = 65_536
    eval_episodes: int = 64
    checkpoint_every: int = 131_072
    keep_checkpoints: int = 2
    time_limit_s: float = 0.0           # stop (saving and exporting) after this much wall time; 0: none
    env: EnvConfig = EnvConfig()
    curriculum: CurriculumConfig = CurriculumConfig()
    dqn: DQNConfig = DQNConfig()       # only read by algo dqn / ddqn
    demos: DemoConfig = DemoConfig()


def steps_per_iteration(config: TrainConfig) -> int:
    """Env steps (``dt`` each, all lots together) of one collection step: ``num_envs * action_repeat``."""
    return config.num_envs * config.action_repeat


def check_train_config(config: TrainConfig) -> None:
    """Raises ``ValueError`` naming the key of an impossible :class:`TrainConfig` value."""
    for key in ("num_envs", "batch_size", "buffer_size", "action_repeat", "log_every", "eval_every", "checkpoint_every"):
        if getattr(config, key) < 1:
            raise ValueError(f"{key} must be >= 1, got {getattr(config, key)}")
    if config.updates_per_step < 0:
        raise ValueError(f"updates_per_step must be >= 0, got {config.updates_per_step}")
    if config.n_step < 1:
        raise ValueError(f"n_step must be >= 1, got {config.n_step}")
    if config.n_step > 1 and config.buffer_size % config.num_envs:
        raise ValueError(f"buffer_size ({config.buffer_size}) must be a multiple of num_envs ({config.num_envs}) "
                         f"for n_step > 1: a lot's transitions sit num_envs rows apart")
    if not 0.0 <= config.policy_avg < 1.0:
        raise ValueError(f"policy_avg must be in [0, 1), got {config.policy_avg}")
    if config.policy_avg > 0.0 and config.algo != "sac":
        raise ValueError(f"policy_avg (an averaged actor) is a SAC key; algo {config.algo!r} does not use it, set it to 0")
    if not 0.0 < config.gamma <= 1.0:
        raise ValueError(f"gamma must be in (0, 1], got {config.gamma}")


_REGISTRY: dict[str, str | Callable] = {"sac": "jaxpark.agents.sac:SAC", "dqn": "jaxpark.agents.dqn:DQN",
                                       "ddqn": "jaxpark.agents.dqn:DDQN"}


def register_algorithm(name: str, target) -> None:
    """Registers an algorithm object (or ``"module:attr"`` path) under ``name`` (``config.algo``)."""
    _REGISTRY[name] = target


def get_algorithm(name: str):
    """The :class:`~jaxpark.agents.sac.Algorithm` registered as ``name``."""
    if name not in _REGISTRY:
        raise ValueError(f"unknown algo {name!r}; registered: {sorted(_REGISTRY)}")
    target = _REGISTRY[name]
    if isinstance(target, str):
        module, attr = target.split(":")
        target = getattr(importlib.import_module(module), attr)
        _REGISTRY[name] = target
    return target


__all__ = ["steps_per_iteration", "check_train_config", "TrainConfig", "CurriculumConfig", "DemoConfig", "DQNConfig", "register_algorithm", "get_algorithm"]
