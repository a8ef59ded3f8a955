"""The training config: what ``configs/*.yaml`` hold (``load_config(TrainConfig, path)``).

:class:`TrainConfig` keeps what every algorithm shares (budget, batch, replay, decisions,
network size, logging) and nests the groups:

- ``env``: :class:`jaxpark.env.EnvConfig` (sensors, shield, reward, the scenario);
- ``demos``: :class:`DemoConfig` (Hybrid A* demonstrations);
- ``curriculum``: :class:`CurriculumConfig` (reverse curriculum of start poses);
- ``sac``: :class:`SACConfig`, only with ``algo: sac``;
- ``dqn``: :class:`DQNConfig`, only with ``algo: dqn`` or ``ddqn``.

An algorithm's group is filled with its defaults when the file has none; a group of another
algorithm is refused, so a DQN config carries no SAC keys. The comment on each field's line is
its documentation (``python -m jaxpark.train --help`` prints them all, see
:func:`jaxpark.config.describe`).
"""

from __future__ import annotations

import dataclasses

from jaxpark.config import ConfigError
from jaxpark.env import EnvConfig


@dataclasses.dataclass(frozen=True)
class SACConfig:
    """Soft Actor-Critic keys (``config.sac``; see :mod:`jaxpark.agents.sac`)."""

    actor_lr: float = 3e-4              # Adam learning rate of the actor
    critic_lr: float = 3e-4             # Adam learning rate of the twin critics
    alpha_lr: float = 3e-4              # Adam learning rate of log alpha, the entropy temperature
    init_alpha: float = 0.1             # entropy temperature alpha at the start
    target_entropy: float | None = None  # entropy alpha is tuned toward; null: -|A| = -2
    tau: float = 0.05                   # Polyak rate of the target critics per gradient step
    policy_avg: float = 0.0             # Polyak rate of the averaged actor that is evaluated and
                                        # shipped (a mean of the first 1/rate actors, then an EMA); 0: off


@dataclasses.dataclass(frozen=True)
class DQNConfig:
    """DQN / Double DQN keys (``config.dqn``; see :mod:`jaxpark.agents.dqn`). Index ``i`` of the
    action grid is steer ``steer_bins[i // len(throttle_bins)]``, throttle ``throttle_bins[i % len(throttle_bins)]``."""

    steer_bins: tuple[float, ...] = (-1.0, -0.5, 0.0, 0.5, 1.0)  # steering levels of the action grid, in [-1, 1]
    throttle_bins: tuple[float, ...] = (-1.0, 0.0, 1.0)        # throttle levels of the action grid, in [-1, 1]
    lr: float = 3e-4                    # Adam learning rate of the Q network
    eps_start: float = 1.0              # exploration epsilon when learning starts
    eps_end: float = 0.05               # epsilon after eps_decay_steps
    eps_decay_steps: int = 200_000      # env steps after learning_starts over which epsilon falls linearly
    target_period: int = 1_000          # gradient steps between copies of the Q network into its target
    huber_delta: float = 1.0            # Huber loss of the TD error: quadratic below, linear above this
    margin: float = 0.8                 # with demos: DQfD large margin of a demonstrated action's Q over the others


@dataclasses.dataclass(frozen=True)
class CurriculumConfig:
    """Reverse curriculum of start poses (:mod:`jaxpark.agents.curriculum`).

    With probability ``p_generator`` (from ``p_generator_min`` at level 0 to ``p_generator_max``
    at level 1) an episode starts at the scenario generator's start; otherwise at the end of a
    random collision-free drive *out of* the parked pose of ``walk_min + U * level * (walk_max -
    walk_min)`` metres (or, with ``demos.starts``, at a demonstration state ``U * level`` of the
    way back from its end). The level starts at 0 and moves by ``level_step`` per collection step
    while the success EMA of those episodes is above ``up_threshold`` (up) or below
    ``down_threshold`` (down).
    """

    enabled: bool = True                # start episodes from the curriculum (else the scenario's own starts)
    walk_min: float = 0.5               # m, drive out of the parked pose at level 0
    walk_max: float = 14.0              # m, longest drive, at level 1
    level_step: float = 0.0005          # level change per collection step
    up_threshold: float = 0.6           # the level rises while the curriculum starts' success EMA is above this
    down_threshold: float = 0.3         # ... and falls while it is below this
    ema: float = 0.02                   # rate of that success EMA per finished curriculum episode
    p_generator_min: float = 0.1        # share of episodes from the scenario's own start at level 0
    p_generator_max: float = 0.5        # ... at level 1


@dataclasses.dataclass(frozen=True)
class DemoConfig:
    """Hybrid A* demonstrations (:mod:`jaxpark.agents.demos`).

    ``n_lots`` training lots (key ``seed``, never an evaluation key) are planned under a node
    budget (no clock, so the same plans on any machine) and driven through the env by a tracker;
    the transitions of the parked ones form a fixed demonstration buffer. Then ``pretrain_steps``
    gradient steps on demonstration-only batches; every batch holds ``batch_share`` of
    demonstration rows, with an imitation term of weight ``bc_weight`` falling linearly to
    ``bc_weight_end`` over ``bc_decay_steps`` env steps (SAC: squared error of the mean action;
    DQN: the large-margin loss, ``dqn.margin``).
    """

    enabled: bool = False               # plan demonstrations of training lots and learn from them
    n_lots: int = 1000                  # training lots planned with Hybrid A*
    seed: int = 1                       # key of the demonstration lots (the evaluation never draws it)
    curvature_scale: float = 0.9        # plan within this share of the curvature limit (tracking headroom)
    max_expansions: int = 20_000        # Hybrid A* node budget per lot (the only limit of the search)
    max_plan_steps: int = 600           # plans longer than this many dt samples are dropped
    pretrain_steps: int = 5000          # gradient steps on demonstration-only batches before collection
    batch_share: float = 0.25           # share of every batch drawn from the demonstrations
    bc_weight: float = 1.0              # weight of the imitation term at the start
    bc_weight_end: float = 0.1          # ... after bc_decay_steps env steps
    bc_decay_steps: int = 500_000       # env steps over which the imitation weight falls linearly
    starts: bool = True                 # curriculum starts along the demonstrations instead of random drives


#: The config group of each algorithm family (``TrainConfig.<group>``).
ALGO_GROUPS = {"sac": "sac", "dqn": "dqn", "ddqn": "dqn"}
_GROUP_TYPES = {"sac": SACConfig, "dqn": DQNConfig}


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """A training run: the algorithm, its budget and batches, logging, and the nested groups."""

    algo: str = "sac"                   # algorithm: sac, dqn or ddqn (its keys: the group sac or dqn)
    seed: int = 0                       # PRNG seed of the networks, the training lots and exploration
    total_steps: int = 1_000_000        # env steps (one dt each, all lots together) the run trains for
    num_envs: int = 64                  # lots collected from in parallel
    batch_size: int = 128               # rows per gradient step
    buffer_size: int = 200_000          # replay rows kept (one per lot per decision)
    obs_dtype: str = "float16"          # storage dtype of observations in the replay buffer
    learning_starts: int = 10_000       # env steps of uniform random actions before learning
    updates_per_step: int = 8           # gradient steps per collection step (num_envs decisions)
    action_repeat: int = 1              # env steps each action is held: one decision every action_repeat * dt
    n_step: int = 1                     # rewards summed per replay target (cut at episode ends)
    gamma: float = 0.99                 # discount per decision
    hidden: tuple[int, ...] = (256, 256, 256)  # hidden layer sizes of every network
    grad_clip: float = 10.0             # global-norm clip of every gradient
    log_every: int = 16_384             # env steps per jitted chunk (logging granularity)
    eval_every: int = 65_536            # env steps between evaluations on fresh lots
    eval_episodes: int = 64             # fresh lots per evaluation
    checkpoint_every: int = 131_072     # env steps between checkpoints
    keep_checkpoints: int = 2           # checkpoints kept (the newest)
    devices: int = 0                    # devices per process the lots and batches are split over
                                        # (0: all that divide num_envs, batch_size and eval_episodes)
    env: EnvConfig = EnvConfig()        # the environment (jaxpark.env.EnvConfig)
    deploy_env: tuple[str, ...] = ()    # env overrides (KEY=VALUE) the exported policy is deployed with:
                                        # evaluate, plan, render and Table II run it so; training and its
                                        # evaluations use env as it is
    demos: DemoConfig = DemoConfig()    # Hybrid A* demonstrations
    curriculum: CurriculumConfig = CurriculumConfig()  # reverse curriculum of start poses
    sac: SACConfig | None = None        # SAC keys (algo sac only)
    dqn: DQNConfig | None = None        # DQN / DDQN keys (algo dqn or ddqn only)

    def __post_init__(self):
        group = ALGO_GROUPS.get(self.algo)
        if group is None:
            from jaxpark.agents.core import algorithm_names

            if self.algo not in algorithm_names():
                raise ConfigError(f"algo: {self.algo!r} is not an algorithm (known: {', '.join(algorithm_names())})")
        for name, cls in _GROUP_TYPES.items():
            if name == group:
                if getattr(self, name) is None:
                    object.__setattr__(self, name, cls())
            elif getattr(self, name) is not None:
                hint = f"reads the {group} group" if group else "reads neither"
                raise ConfigError(f"{name}: a {name} group in a config of algo {self.algo!r}, which {hint} "
                                  f"(start from that algorithm's config, e.g. configs/{self.algo}.yaml)")


def steps_per_iteration(config: TrainConfig) -> int:
    """Env steps (``dt`` each, all lots together) of one collection step: ``num_envs * action_repeat``."""
    return config.num_envs * config.action_repeat


OBS_DTYPES = ("float16", "bfloat16", "float32")


def train_config_problems(config: TrainConfig) -> list[str]:
    """Every impossible value of ``config``, one sentence each naming its dotted key (empty when
    the config can be trained). Read before any work: a run refuses these up front."""
    from jaxpark.agents.core import algorithm_names

    bad: list[str] = []

    def need(ok: bool, key: str, rule: str, value) -> None:
        if not ok:
            bad.append(f"{key} must be {rule}, got {value!r}")

    if config.algo not in algorithm_names():
        bad.append(f"algo {config.algo!r} is not an algorithm (known: {', '.join(algorithm_names())})")
    for key in ("total_steps", "num_envs", "batch_size", "buffer_size", "action_repeat", "log_every", "eval_every",
                "eval_episodes", "checkpoint_every", "keep_checkpoints", "n_step"):
        value = getattr(config, key)
        need(value >= 1, key, ">= 1", value)
    for key in ("learning_starts", "updates_per_step"):
        need(getattr(config, key) >= 0, key, ">= 0", getattr(config, key))
    need(0.0 < config.gamma <= 1.0, "gamma", "in (0, 1]", config.gamma)
    need(config.grad_clip > 0, "grad_clip", "> 0", config.grad_clip)
    need(len(config.hidden) >= 1 and all(h >= 1 for h in config.hidden), "hidden",
         "a non-empty list of layer sizes >= 1", list(config.hidden))
    need(config.devices >= 0, "devices", ">= 0 (0: all local devices)", config.devices)
    need(config.obs_dtype in OBS_DTYPES, "obs_dtype", f"one of {', '.join(OBS_DTYPES)}", config.obs_dtype)
    if config.n_step > 1 and config.num_envs >= 1 and config.buffer_size % config.num_envs:
        bad.append(f"buffer_size ({config.buffer_size}) must be a multiple of num_envs ({config.num_envs}) "
                   f"for n_step > 1: a lot's transitions sit num_envs rows apart")
    if config.env.guide:  # every auto-reset would compute a lattice for every lot (jaxpark.guide)
        bad.append(f"env.guide must be 0 in training (a deployment option: put guide={config.env.guide} in "
                   f"deploy_env), got {config.env.guide!r}")
    try:
        deployed_env(config)
    except ValueError as e:
        bad.append(str(e))
    d = config.demos
    if d.enabled:
        for key in ("n_lots", "max_expansions", "max_plan_steps"):
            need(getattr(d, key) >= 1, f"demos.{key}", ">= 1", getattr(d, key))
        for key in ("pretrain_steps", "bc_decay_steps"):
            need(getattr(d, key) >= 0, f"demos.{key}", ">= 0", getattr(d, key))
        need(0.0 < d.curvature_scale <= 1.0, "demos.curvature_scale", "in (0, 1]", d.curvature_scale)
        need(0.0 <= d.batch_share < 1.0, "demos.batch_share", "in [0, 1)", d.batch_share)
        n_demo = int(round(config.batch_size * d.batch_share))
        if config.batch_size >= 1 and 0.0 <= d.batch_share < 1.0 and n_demo >= config.batch_size:
            bad.append(f"demos.batch_share ({d.batch_share}) leaves no replay rows in a batch of {config.batch_size}")
    c = config.curriculum
    need(c.walk_min >= 0, "curriculum.walk_min", ">= 0", c.walk_min)
    need(c.walk_max >= c.walk_min, "curriculum.walk_max", f">= curriculum.walk_min ({c.walk_min})", c.walk_max)
    need(c.level_step >= 0, "curriculum.level_step", ">= 0", c.level_step)
    need(0.0 < c.ema <= 1.0, "curriculum.ema", "in (0, 1]", c.ema)
    for key in ("p_generator_min", "p_generator_max", "up_threshold", "down_threshold"):
        need(0.0 <= getattr(c, key) <= 1.0, f"curriculum.{key}", "in [0, 1]", getattr(c, key))
    if config.sac is not None:
        s = config.sac
        for key in ("actor_lr", "critic_lr", "alpha_lr", "init_alpha"):
            need(getattr(s, key) > 0, f"sac.{key}", "> 0", getattr(s, key))
        need(0.0 < s.tau <= 1.0, "sac.tau", "in (0, 1]", s.tau)
        need(0.0 <= s.policy_avg <= 1.0, "sac.policy_avg", "in [0, 1]", s.policy_avg)
    if config.dqn is not None:
        q = config.dqn
        for key in ("steer_bins", "throttle_bins"):
            bins = getattr(q, key)
            need(len(bins) >= 1 and all(-1.0 <= b <= 1.0 for b in bins), f"dqn.{key}",
                 "a non-empty list of levels in [-1, 1]", list(bins))
        need(q.lr > 0, "dqn.lr", "> 0", q.lr)
        need(q.huber_delta > 0, "dqn.huber_delta", "> 0", q.huber_delta)
        for key in ("eps_start", "eps_end"):
            need(0.0 <= getattr(q, key) <= 1.0, f"dqn.{key}", "in [0, 1]", getattr(q, key))
        need(q.eps_decay_steps >= 0, "dqn.eps_decay_steps", ">= 0", q.eps_decay_steps)
        need(q.target_period >= 1, "dqn.target_period", ">= 1", q.target_period)
    return bad


def env_with_overrides(env: EnvConfig, overrides, where: str) -> EnvConfig:
    """``env`` with ``key=value`` ``overrides`` applied, for a policy trained on ``env``: a
    ``ValueError`` starting with ``where`` when an override is not ``KEY=VALUE`` on an
    :class:`EnvConfig` key, makes an impossible env, or changes the observation the network reads."""
    from jaxpark.config import apply_overrides
    from jaxpark.env import make_params

    overrides = list(overrides)
    if not overrides:
        return env
    try:
        changed = apply_overrides(env, overrides, where)
    except ConfigError as e:
        raise ValueError(str(e)) from None
    try:
        after = make_params(changed).obs_dim
    except ValueError as e:
        raise ValueError(f"{where} {' '.join(overrides)}: {e}") from None
    before = make_params(env).obs_dim
    if after != before:
        raise ValueError(f"{where} {' '.join(overrides)} changes the observation from {before} to {after} numbers; "
                         f"the policy cannot read it")
    return changed


def deployed_env(config: TrainConfig) -> EnvConfig:
    """The env a policy trained with ``config`` is deployed in: ``config.env`` with the
    ``config.deploy_env`` overrides applied (:func:`env_with_overrides`, errors naming ``deploy_env``)."""
    return env_with_overrides(config.env, config.deploy_env, "deploy_env")


def check_train_config(config: TrainConfig) -> None:
    """Raises ``ValueError`` naming the key of the first impossible :class:`TrainConfig` value
    (all of them: :func:`train_config_problems`)."""
    bad = train_config_problems(config)
    if bad:
        raise ValueError(bad[0] if len(bad) == 1 else f"{bad[0]} (and {len(bad) - 1} more: {'; '.join(bad[1:])})")


__all__ = ["TrainConfig", "SACConfig", "DQNConfig", "CurriculumConfig", "DemoConfig", "ALGO_GROUPS",
           "steps_per_iteration", "check_train_config", "deployed_env", "env_with_overrides",
           "train_config_problems", "OBS_DTYPES"]
