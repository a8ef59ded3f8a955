"""Soft Actor-Critic (Haarnoja et al. 2018) and the shared, fully-jitted off-policy trainer.

SAC, as in the paper (Table I): twin Q critics with Polyak-averaged targets (``tau``), a
tanh-squashed Gaussian policy, automatic entropy tuning of ``log alpha`` toward the target entropy
``-|A|``. One gradient step on a batch ``(s, a, r, s', terminated, valid)``::

    a' ~ pi(.|s'),  y = r + gamma * (1 - terminated) * (min_i Q'_i(s', a') - alpha * log pi(a'|s'))
    L_Q     = 1/2 * sum_i  mean_w (Q_i(s, a) - y)^2
    L_pi    = mean_w (alpha * log pi(a~|s) - min_i Q_i(s, a~)),      a~ ~ pi(.|s)
    L_alpha = - log_alpha * mean_w (log pi(a~|s) + target_entropy)
    theta'  <- (1 - tau) theta' + tau theta

With ``config.policy_avg = r > 0`` the agent also keeps a Polyak average of the actor,
``phi_avg <- (1 - r_n) phi_avg + r_n phi`` with ``r_n = max(r, 1 / n)`` after the n-th update (a
plain mean of the first ``1 / r`` actors, then an exponential one over the last ~``1 / r``). The
online actor explores and is trained; the averaged one is evaluated and exported: one snapshot
of a SAC actor swings between evaluations, and the average smooths that swing out.

``mean_w`` averages over the rows flagged ``valid``. With demonstrations (``config.demos``) the
batch carries ``demo`` flags and ``L_pi`` gains ``bc_weight * mean_demo |tanh(mu(s)) - a|^2``
(behaviour cloning of the demonstrated action). With ``config.n_step > 1`` the replay rows carry
m-step returns (``m <= n_step``, cut at episode ends) and ``gamma`` becomes ``gamma ** m``.
Termination (success or collision) stops the bootstrap; truncation at ``max_steps`` does not
(the env keeps ``terminated`` apart). The reset transition out of a done state is stored with
``valid = False`` and never learnt from.

The trainer (:func:`make_trainer`, :func:`make_train`) is algorithm-agnostic: an
:class:`Algorithm` bundles pure ``init / explore / update / policy / export`` functions, and one
*iteration* is one collection step on ``num_envs`` vmapped lots followed by ``updates_per_step``
gradient steps, all in ``jax.lax.scan``. ``train_chunk(state, n_iters)`` is jitted once per chunk
length, so a CLI can drive it piecewise (progress bar, evaluation, checkpoints), and
``jax.vmap(make_train(config))(keys)`` trains several seeds at once.

Reverse curriculum (``config.curriculum``): the training lots start either at the scenario's own
start or at :func:`walk_start`, a random collision-free drive *out of* the parked pose; the drive
length grows with a level that follows the success rate of such episodes. Because the kinematic
model is reversible, every such start has a feasible path to the spot.

Demonstrations (``config.demos``, :mod:`jaxpark.agents.demos`): Hybrid A* plans of training lots,
driven through the env, form a fixed buffer kept in the training state. The run starts with
``pretrain_steps`` updates on demonstration-only batches; afterwards every batch holds a share of
demonstration rows (flagged ``demo``, with the current ``bc_weight``), and the curriculum starts
episodes from demonstration states instead of random drives. This is what makes the agents park.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Any, Callable, NamedTuple

import jax
import jax.numpy as jnp
import optax
from flax import struct

from jaxpark import geometry
from jaxpark.agents import TrainConfig, check_train_config, get_algorithm, steps_per_iteration
from jaxpark.agents import replay as rb
from jaxpark.agents.networks import Actor, Critics, deterministic_action, squash_sample
from jaxpark.env import EnvParams, State, _first_state, _observed, advance_held, make_params, sample_lot

ACTION_DIM = 2


# ---------------------------------------------------------------------------------------------
# The algorithm interface.

class Algorithm(NamedTuple):
    """Pure functions that make an off-policy algorithm; ``config`` is a :class:`TrainConfig`.

    - ``init(config, key, obs_dim, action_dim) -> agent`` (dict: params, target_params, opt_states, log_alpha)
    - ``explore(config, agent, obs f32[N, D], key, uniform bool[]) -> (env_action f32[N, 2], stored_action)``
    - ``update(config, agent, batch, key) -> (agent, metrics dict of f32[])``
    - ``policy(config) -> fn(export_params, obs f32[..., D]) -> f32[..., 2]`` (deterministic)
    - ``export(agent) -> export_params`` (what a shipped policy keeps: the actor)
    - ``stored_action(action_dim) -> example`` (one stored action: f32[2] here, int32[] for DQN)
    - ``demo_actions(config) -> (quantize, store)`` or None: how a demonstration's continuous
      action is mapped onto the action set before it is applied, and what the buffer stores
      (None: applied and stored as they are)
    """

    name: str
    init: Callable
    explore: Callable
    update: Callable
    policy: Callable
    export: Callable
    stored_action: Callable
    demo_actions: Callable | None = None


def _nets(config: TrainConfig):
    return Actor(tuple(config.hidden), ACTION_DIM), Critics(tuple(config.hidden), 2)


def _optimizer(config: TrainConfig, lr: float):
    return optax.chain(optax.clip_by_global_norm(config.grad_clip), optax.adam(lr))


def target_entropy(config: TrainConfig) -> float:
    return -float(ACTION_DIM) if config.target_entropy is None else float(config.target_entropy)


def sac_init(config: TrainConfig, key, obs_dim: int, action_dim: int = ACTION_DIM):
    actor, critic = _nets(config)
    ka, kc = jax.random.split(key)
    obs = jnp.zeros((1, obs_dim), jnp.float32)
    params = {"actor": actor.init(ka, obs), "critic": critic.init(kc, obs, jnp.zeros((1, action_dim)))}
    opt_states = {"actor": _optimizer(config, config.actor_lr).init(params["actor"]),
                  "critic": _optimizer(config, config.critic_lr).init(params["critic"]),
                  "alpha": optax.adam(config.alpha_lr).init(jnp.zeros(()))}
    target = {"critic": params["critic"]}
    if config.policy_avg > 0.0:  # the averaged actor and how many actors it has seen
        target.update(actor_avg=params["actor"], actor_avg_n=jnp.zeros((), jnp.int32))
    return {"params": params, "target_params": target, "opt_states": opt_states,
            "log_alpha": jnp.log(jnp.asarray(config.init_alpha, jnp.float32))}


def average_actor(config: TrainConfig, target, actor):
    """``target`` with its averaged actor moved toward ``actor`` (see the module docstring)."""
    n = target["actor_avg_n"] + 1
    rate = jnp.maximum(config.policy_avg, 1.0 / n.astype(jnp.float32))
    return {**target, "actor_avg": optax.incremental_update(actor, target["actor_avg"], rate), "actor_avg_n": n}


def sac_explore(config: TrainConfig, agent, obs, key, uniform):
    actor, _ = _nets(config)
    k1, k2 = jax.random.split(key)
    mean, log_std = actor.apply(agent["params"]["actor"], obs)
    sampled, _ = squash_sample(mean, log_std, k1)
    random = jax.random.uniform(k2, sampled.shape, minval=-1.0, maxval=1.0)
    action = jnp.where(uniform, random, sampled)
    return action, action


def soft_target(reward, terminated, next_q, next_logp, alpha, gamma):
    """``y = r + gamma (1 - terminated) (min_i next_q_i - alpha next_logp)``; next_q is ``[2, B]``;
    ``gamma`` may be per row (``gamma ** m`` after an m-step return)."""
    return reward + gamma * (1.0 - terminated.astype(jnp.float32)) * (jnp.min(next_q, axis=0) - alpha * next_logp)


def _wmean(x, w):
    return jnp.sum(x * w) / jnp.maximum(jnp.sum(w), 1.0)


def sac_losses(config: TrainConfig, params, target_params, log_alpha, batch, key):
    """The three SAC losses on ``batch`` (see the module docstring) and their diagnostics."""
    actor, critic = _nets(config)
    k_next, k_pi = jax.random.split(key)
    alpha = jnp.exp(log_alpha)
    w = batch["valid"].astype(jnp.float32)
    mean_n, log_std_n = actor.apply(params["actor"], batch["next_obs"])
    a_next, logp_next = squash_sample(mean_n, log_std_n, k_next)
    next_q = critic.apply(target_params["critic"], batch["next_obs"], a_next)
    discount = batch.get("discount", config.gamma)  # gamma ** m for an m-step return
    y = jax.lax.stop_gradient(soft_target(batch["reward"], batch["terminated"], next_q, logp_next, alpha, discount))

    def critic_loss(critic_params):
        q = critic.apply(critic_params, batch["obs"], batch["action"])
        return 0.5 * jnp.sum(jax.vmap(lambda qi: _wmean((qi - y) ** 2, w))(q)), q

    def actor_loss(actor_params):
        mean, log_std = actor.apply(actor_params, batch["obs"])
        a, logp = squash_sample(mean, log_std, k_pi)
        q = critic.apply(jax.lax.stop_gradient(params["critic"]), batch["obs"], a)
        loss = _wmean(alpha * logp - jnp.min(q, axis=0), w)
        if "demo" in batch:  # behaviour cloning of the demonstration rows
            bc = jnp.sum((deterministic_action(mean) - batch["action"]) ** 2, axis=-1)
            loss = loss + batch["bc_weight"] * _wmean(bc, w * batch["demo"].astype(jnp.float32))
        return loss, logp

    def alpha_loss(la, logp):
        return -la * _wmean(jax.lax.stop_gradient(logp) + target_entropy(config), w)

    return critic_loss, actor_loss, alpha_loss, y


def sac_update(config: TrainConfig, agent, batch, key):
    params, target, opt, log_alpha = agent["params"], agent["target_params"], agent["opt_states"], agent["log_alpha"]
    critic_loss, actor_loss, alpha_loss, y = sac_losses(config, params, target, log_alpha, batch, key)
    (lq, q), gq = jax.value_and_grad(critic_loss, has_aux=True)(params["critic"])
    (lpi, logp), gpi = jax.value_and_grad(actor_loss, has_aux=True)(params["actor"])
    la, ga = jax.value_and_grad(alpha_loss)(log_alpha, logp)
    uq, opt_q = _optimizer(config, config.critic_lr).update(gq, opt["critic"], params["critic"])
    upi, opt_pi = _optimizer(config, config.actor_lr).update(gpi, opt["actor"], params["actor"])
    ua, opt_a = optax.adam(config.alpha_lr).update(ga, opt["alpha"], log_alpha)
    new_critic = optax.apply_updates(params["critic"], uq)
    new_params = {"actor": optax.apply_updates(params["actor"], upi), "critic": new_critic}
    new_target = {**target, "critic": optax.incremental_update(new_critic, target["critic"], config.tau)}
    if config.policy_avg > 0.0:
        new_target = average_actor(config, new_target, new_params["actor"])
    new_log_alpha = optax.apply_updates(log_alpha, ua)
    w = batch["valid"].astype(jnp.float32)
    metrics = {"critic_loss": lq, "actor_loss": lpi, "alpha_loss": la, "alpha": jnp.exp(new_log_alpha),
               "entropy": -_wmean(logp, w), "q": _wmean(jnp.mean(q, axis=0), w), "target": _wmean(y, w)}
    return {"params": new_params, "target_params": new_target,
            "opt_states": {"actor": opt_pi, "critic": opt_q, "alpha": opt_a}, "log_alpha": new_log_alpha}, metrics


def sac_policy(config: TrainConfig):
    actor, _ = _nets(config)

    def act(actor_params, obs):
        mean, _ = actor.apply(actor_params, obs)
        return deterministic_action(mean)

    return act


def sac_export(agent):
    """The actor a run evaluates and ships: the averaged one with ``policy_avg``, else the online one."""
    return agent["target_params"].get("actor_avg", agent["params"]["actor"])


def online_actor(agent):
    """The actor that explores and is trained (``sac_export`` differs from it with ``policy_avg``)."""
    return agent["params"]["actor"]


SAC = Algorithm(name="sac", init=sac_init, explore=sac_explore, update=sac_update, policy=sac_policy,
                export=sac_export,
                stored_action=lambda action_dim: jnp.zeros((action_dim,), jnp.float32))


# ---------------------------------------------------------------------------------------------
# Reverse-curriculum starts.

def walk_start(case, key, distance, n_segments: int = 4, n_sub: int = 6, n_candidates: int = 2, margin: float = 0.05):
    """A start pose at the end of a random drive of ``distance`` metres out of the parked pose.

    The drive is ``n_segments`` constant-curvature arcs (random steering, random gear, random
    share of the length; the first arc nearly straight, so the car leaves the spot along its
    axis) integrated in ``n_sub`` exact sub-steps each. A sub-step whose footprint (inflated by
    ``margin``) would leave the lot or touch a static box is skipped, so the pose is always free.
    Of ``n_candidates`` such drives the one ending farthest from the spot is kept.
    """
    car, spot = case.car, case.spot
    px, py = car.rear_axle_from_center(spot[0], spot[1], spot[2])
    parked = jnp.stack([px, py, spot[2]])

    def one(k):
        u = jax.random.uniform(k, (n_segments, 3))
        steer = (2.0 * u[:, 0] - 1.0).at[0].multiply(0.15)
        curv = jnp.tan(steer * car.max_steer) / car.wheelbase
        gear = jnp.where(u[:, 1] < 0.5, -1.0, 1.0)
        share = (0.25 + u[:, 2]) / jnp.sum(0.25 + u[:, 2])
        ds = jnp.repeat(gear * share * distance / n_sub, n_sub)
        ks = jnp.repeat(curv, n_sub)

        def body(pose, dk):
            d, kappa = dk
            x, y, yaw = pose
            mid = yaw + 0.5 * d * kappa
            new = jnp.stack([x + d * jnp.cos(mid), y + d * jnp.sin(mid), geometry.wrap_angle(yaw + d * kappa)])
            foot = car.footprint(new[0], new[1], new[2]).at[3:5].add(2.0 * margin)
            hit = geometry.box_outside_lot(foot, case.lot[0], case.lot[1])
            hit |= jnp.any(geometry.boxes_overlap(foot, case.obstacles) & case.obstacle_mask)
            return jnp.where(hit, pose, new), None

        pose, _ = jax.lax.scan(body, parked, (ds, ks))
        return pose

    poses = jax.vmap(one)(jax.random.split(key, n_candidates))
    feet = car.footprint(poses[:, 0], poses[:, 1], poses[:, 2])
    far = jnp.argmax(jnp.hypot(feet[:, 0] - spot[0], feet[:, 1] - spot[1]))
    return poses[far]


def curriculum_case(case, key, level, cur, demos=None):
    """``(case, used_walk, speed_steer)``: ``case`` with its start replaced (probability
    ``1 - p_generator(level)``) by a :func:`walk_start` or, given ``demos``, by a demonstration
    state ``U * level`` of the way back from its end (on that demonstration's lot; ``speed_steer``
    f32[2] is then its speed and steering, else zeros). Moving boxes near the new start are removed."""
    k_choice, k_dist, k_walk = jax.random.split(key, 3)
    p_gen = cur.p_generator_min + (cur.p_generator_max - cur.p_generator_min) * level
    use_walk = jax.random.uniform(k_choice) >= p_gen
    if demos is None:
        distance = cur.walk_min + jax.random.uniform(k_dist) * level * (cur.walk_max - cur.walk_min)
        start, speed_steer = walk_start(case, k_walk, distance), jnp.zeros((2,), jnp.float32)
    else:
        from jaxpark.agents.demos import demo_start
        demo_case, pose = demo_start(demos, k_walk, level)
        case = jax.tree_util.tree_map(lambda a, b: jnp.where(use_walk, a, b), demo_case, case)
        start, speed_steer = pose[:3], jnp.where(use_walk, pose[3:5], 0.0)
    start = jnp.where(use_walk, start, case.start)
    foot = case.car.footprint(start[0], start[1], start[2]).at[3:5].add(2.0)
    moving_hit = geometry.boxes_overlap(foot, case.moving[:, :5])
    moving_mask = jnp.where(use_walk, case.moving_mask & ~moving_hit, case.moving_mask)
    return case.replace(start=start, moving_mask=moving_mask), use_walk, speed_steer


def training_step(params: EnvParams, config: TrainConfig, state: State, action, level, demos=None):
    """``jaxpark.step`` with the curriculum's starts for the lots that reset; ``(state, used_walk)``.
    ``demos`` (a :class:`~jaxpark.agents.demos.Demos`) makes the starts demonstration states.
    A running lot holds ``action`` for ``config.action_repeat`` env steps (:func:`~jaxpark.env.advance_held`:
    the rewards summed, stopping at done)."""
    cur = config.curriculum
    capacity = state.case.capacity
    if cur.enabled:
        key, k_lot, k_obs, k_cur = jax.random.split(state.key, 4)
        use_demos = demos if config.demos.starts else None
        case, used_walk, speed_steer = curriculum_case(sample_lot(params, k_lot, capacity), k_cur, level, cur, use_demos)
    else:  # the key stream of jaxpark.step
        key, k_lot, k_obs = jax.random.split(state.key, 3)
        case, used_walk, speed_steer = sample_lot(params, k_lot, capacity), jnp.zeros((), bool), jnp.zeros((2,), jnp.float32)
    fresh = _first_state(params, case, key)
    fresh = fresh.replace(vehicle=fresh.vehicle.replace(v=speed_steer[0], steer=speed_steer[1]))
    running = advance_held(params, state, action, config.action_repeat).replace(key=key)
    chosen = jax.tree_util.tree_map(lambda a, b: jnp.where(state.done, a, b), fresh, running)
    return _observed(params, chosen, k_obs), used_walk & state.done


# ---------------------------------------------------------------------------------------------
# The trainer.

STAT_KEYS = ("episodes", "success", "loose", "collision", "return", "gen_episodes", "gen_success",
             "walk_episodes", "walk_success")


@struct.dataclass
class TrainingState:
    """Everything a run needs to continue: agent, lots, buffer, counters (one pytree)."""

    params: Any
    target_params: Any
    opt_states: Any
    log_alpha: jnp.ndarray
    env_states: State
    buffer: rb.ReplayBuffer
    step: jnp.ndarray            # env steps taken, all lots together
    key: jnp.ndarray             # raw uint32[2] PRNG key
    episode_return: jnp.ndarray  # f32[N]
    episode_walk: jnp.ndarray    # bool[N]: this episode started from a curriculum walk
    level: jnp.ndarray           # curriculum level in [0, 1]
    walk_ema: jnp.ndarray        # success EMA of walk-start episodes
    stats: dict                  # cumulative episode counters (STAT_KEYS)
    demos: Any = None            # jaxpark.agents.demos.Demos (fixed) or None

    @property
    def agent(self):
        return {"params": self.params, "target_params": self.target_params, "opt_states": self.opt_states,
                "log_alpha": self.log_alpha}


class Trainer(NamedTuple):
    config: TrainConfig
    algo: Algorithm
    params: EnvParams
    init: Callable           # key -> TrainingState
    train_chunk: Callable    # (TrainingState, n_iters static) -> (TrainingState, metrics)
    evaluate: Callable       # (export_params, key) -> dict of eval metrics
    iters_per_chunk: int
    demos: Callable = lambda progress=None: (None, {})   # a _DemoCache: -> (Demos or None, stats)
    pretrain: Callable | None = None       # (TrainingState, n_steps static) -> (TrainingState, metrics)


def _iteration(config: TrainConfig, algo: Algorithm, params: EnvParams, ts: TrainingState):
    """One collection step on all lots plus ``updates_per_step`` gradient steps."""
    key, k_act, k_upd = jax.random.split(ts.key, 3)
    states = ts.env_states
    uniform = ts.step < config.learning_starts
    env_action, stored_action = algo.explore(config, ts.agent, states.obs, k_act, uniform)
    nxt, used_walk = jax.vmap(training_step, in_axes=(None, None, 0, 0, None, None))(
        params, config, states, env_action, ts.level, ts.demos)
    valid = ~states.done
    buffer = rb.add(ts.buffer, {"obs": states.obs, "action": stored_action, "reward": nxt.reward,
                                "next_obs": nxt.obs, "terminated": nxt.info["terminated"], "valid": valid})
    # Episode bookkeeping.
    ep_return = jnp.where(states.done, 0.0, ts.episode_return + nxt.reward)
    ep_walk = jnp.where(states.done, used_walk, ts.episode_walk)
    ended = nxt.done & valid
    endf = ended.astype(jnp.float32)
    succ = endf * nxt.info["success"]
    walkf = endf * ep_walk
    stats = dict(ts.stats)
    for k, v in (("episodes", endf), ("success", succ), ("loose", endf * nxt.info["loose_success"]),
                 ("collision", endf * nxt.info["collision"]), ("return", endf * ep_return),
                 ("gen_episodes", endf - walkf), ("gen_success", succ * (1.0 - walkf)),
                 ("walk_episodes", walkf), ("walk_success", succ * walkf)):
        stats[k] = stats[k] + jnp.sum(v)
    cur = config.curriculum
    n_walk = jnp.sum(walkf)
    walk_ema = ts.walk_ema + cur.ema * (jnp.sum(succ * walkf) - ts.walk_ema * n_walk)
    walk_ema = jnp.clip(walk_ema, 0.0, 1.0)
    learning = ts.step >= config.learning_starts
    level = ts.level + cur.level_step * learning * ((walk_ema > cur.up_threshold).astype(jnp.float32)
                                                     - (walk_ema < cur.down_threshold).astype(jnp.float32))
    level = jnp.clip(level, 0.0, 1.0) if cur.enabled else ts.level

    # The batches are drawn here, outside the cond, so the (large) buffer is not a cond operand.
    k_sample, k_upd = jax.random.split(k_upd)
    batches = jax.vmap(lambda k: _mixed_batch(config, buffer, ts.demos, k, ts.step))(
        jax.random.split(k_sample, config.updates_per_step))

    def updates(agent, key, batches):
        def one(agent, kb):
            return algo.update(config, agent, kb[1], kb[0])
        agent, metrics = jax.lax.scan(one, agent, (jax.random.split(key, config.updates_per_step), batches))
        return agent, jax.tree_util.tree_map(jnp.mean, metrics)

    shapes = jax.eval_shape(updates, ts.agent, k_upd, batches)[1]
    skip = lambda agent, key, batches: (agent, jax.tree_util.tree_map(lambda s: jnp.zeros(s.shape, s.dtype), shapes))
    agent, metrics = jax.lax.cond(learning, updates, skip, ts.agent, k_upd, batches)
    metrics = {**metrics, "learning": learning.astype(jnp.float32)}
    ts = ts.replace(**agent, env_states=nxt, buffer=buffer, step=ts.step + steps_per_iteration(config), key=key,
                    episode_return=ep_return, episode_walk=ep_walk, level=level, walk_ema=walk_ema, stats=stats)
    return ts, metrics


def bc_weight(config: TrainConfig, step):
    """The behaviour-cloning weight after ``step`` env steps (linear from ``bc_weight`` to ``bc_weight_end``)."""
    d = config.demos
    frac = jnp.clip(step / max(d.bc_decay_steps, 1), 0.0, 1.0) if d.bc_decay_steps > 0 else 0.0
    return jnp.asarray(d.bc_weight + (d.bc_weight_end - d.bc_weight) * frac, jnp.float32)


def demo_rows(config: TrainConfig) -> int:
    """How many rows of a batch come from the demonstrations."""
    return int(round(config.batch_size * config.demos.batch_share)) if config.demos.enabled else 0


def _flag_demo_rows(config: TrainConfig, batch, demo, step):
    """``batch`` with its demonstration flags ``demo bool[B]`` and the BC weight at ``step``."""
    return {**batch, "demo": demo, "bc_weight": bc_weight(config, step)}


def _replay_batch(config: TrainConfig, buffer, key, batch_size: int):
    """``batch_size`` rows of the run's own replay: one-step, or ``config.n_step``-step returns
    (with their ``discount``) when ``n_step > 1``."""
    if config.n_step == 1:
        return rb.sample(buffer, key, batch_size)
    return rb.sample_n_step(buffer, key, batch_size, config.n_step, config.num_envs, config.gamma)


def _mixed_batch(config: TrainConfig, buffer, demos, key, step):
    """A batch of ``batch_size`` rows: :func:`demo_rows` from the demonstrations (flagged ``demo``),
    the rest from the replay buffer; without demonstrations, a plain replay batch."""
    if demos is None:
        return _replay_batch(config, buffer, key, config.batch_size)
    k_own, k_demo = jax.random.split(key)
    n_demo = demo_rows(config)
    own = _replay_batch(config, buffer, k_own, config.batch_size - n_demo)
    demo = rb.sample(demos.buffer, k_demo, n_demo)
    if "discount" in own:  # demonstration rows stay one-step
        demo = {**demo, "discount": jnp.full((n_demo,), config.gamma, jnp.float32)}
    batch = jax.tree_util.tree_map(lambda a, b: jnp.concatenate([a, b.astype(a.dtype)]), own, demo)
    flag = jnp.arange(config.batch_size) >= config.batch_size - n_demo
    return _flag_demo_rows(config, batch, flag, step)


def _pretrain(config: TrainConfig, algo: Algorithm, ts: TrainingState, n_steps: int):
    """``n_steps`` gradient steps on demonstration-only batches (before any collection)."""
    def body(agent, key):
        k_batch, k_upd = jax.random.split(key)
        batch = rb.sample(ts.demos.buffer, k_batch, config.batch_size)
        batch = _flag_demo_rows(config, batch, jnp.ones((config.batch_size,), bool), 0)
        return algo.update(config, agent, batch, k_upd)

    key, k_run = jax.random.split(ts.key)
    agent, metrics = jax.lax.scan(body, ts.agent, jax.random.split(k_run, n_steps))
    return ts.replace(**agent, key=key), jax.tree_util.tree_map(jnp.mean, metrics)


class _DemoCache:
    """``cache(progress=None) -> (Demos or None, stats)``: the run's demonstrations, planned on the
    first call (``progress(done, total)`` after each lot) and kept; ``cache.put(demos, stats)``
    installs saved ones instead (a resumed run)."""

    def __init__(self, config: TrainConfig, algo: Algorithm, params: EnvParams):
        self.config, self.algo, self.params, self.value = config, algo, params, None

    def put(self, demos, stats: dict) -> None:
        self.value = (demos, stats)

    def __call__(self, progress=None):
        if not self.config.demos.enabled:
            return None, {}
        if self.value is None:
            from jaxpark.agents.demos import build_demos
            quantize, store = self.algo.demo_actions(self.config) if self.algo.demo_actions else (None, None)
            self.value = build_demos(self.params, self.config.demos, store, quantize, self.config.obs_dtype, progress,
                                     self.config.action_repeat)
        return self.value


def _init_state(config: TrainConfig, algo: Algorithm, params: EnvParams, key, demos=None) -> TrainingState:
    k_agent, k_env, k_next = jax.random.split(key, 3)
    from jaxpark.env import reset
    agent = jax.jit(algo.init, static_argnums=(0, 2, 3))(config, k_agent, params.obs_dim, ACTION_DIM)
    states = jax.jit(jax.vmap(reset, in_axes=(None, 0)))(params, jax.random.split(k_env, config.num_envs))
    # Start every lot "done" so its first step draws a (curriculum) start; that step is not stored.
    states = states.replace(done=jnp.ones_like(states.done))
    example = {"obs": jnp.zeros((params.obs_dim,), jnp.float32), "action": algo.stored_action(ACTION_DIM),
               "reward": jnp.zeros(()), "next_obs": jnp.zeros((params.obs_dim,), jnp.float32),
               "terminated": jnp.zeros((), bool), "valid": jnp.zeros((), bool)}
    dtype = jnp.dtype(config.obs_dtype)
    buffer = rb.init(example, config.buffer_size, {"obs": dtype, "next_obs": dtype})
    n = config.num_envs
    return TrainingState(**agent, env_states=states, buffer=buffer, step=jnp.zeros((), jnp.int32), key=k_next,
                         episode_return=jnp.zeros((n,)), episode_walk=jnp.zeros((n,), bool),
                         level=jnp.asarray(config.curriculum.level_init, jnp.float32), walk_ema=jnp.zeros(()),
                         stats={k: jnp.zeros(()) for k in STAT_KEYS}, demos=demos)


def _run(config, algo, params, ts, n_iters: int):
    def body(ts, _):
        return _iteration(config, algo, params, ts)
    ts, metrics = jax.lax.scan(body, ts, None, length=n_iters)
    learning = metrics.pop("learning")
    denom = jnp.maximum(jnp.sum(learning), 1.0)
    return ts, {k: jnp.sum(v * learning) / denom for k, v in metrics.items()}


def make_eval(config: TrainConfig, algo: Algorithm, params: EnvParams, n_episodes: int):
    """``(export_params, key) -> metrics``: deterministic policy on ``n_episodes`` fresh random lots
    (the scenario's own starts, no curriculum), each run to its end."""
    policy = algo.policy(config)
    repeat = config.action_repeat
    from jaxpark.env import reset

    def evaluate(export_params, key):
        states = jax.vmap(reset, in_axes=(None, 0))(params, jax.random.split(key, n_episodes))

        def body(carry, _):
            st, ended, ret = carry
            action = policy(export_params, st.obs)
            nxt = jax.vmap(lambda s, a: _observed(params, advance_held(params, s, a, repeat),
                                                  jax.random.fold_in(s.key, s.info["steps"])))(st, action)
            nxt = jax.tree_util.tree_map(lambda a, b: jnp.where(ended.reshape((-1,) + (1,) * (a.ndim - 1)), a, b), st, nxt)
            ret = ret + jnp.where(ended, 0.0, nxt.reward)
            return (nxt, ended | nxt.done, ret), None

        init = (states, jnp.zeros((n_episodes,), bool), jnp.zeros((n_episodes,)))
        n_decisions = -(-int(params.max_steps) // repeat)
        (final, _, ret), _ = jax.lax.scan(body, init, None, length=n_decisions)
        info = final.info
        f = lambda x: jnp.mean(x.astype(jnp.float32))
        return {"strict_success": f(info["success"]), "loose_success": f(info["loose_success"]),
                "collision_rate": f(info["collision"]), "return": f(ret), "mean_steps": f(info["steps"])}

    return jax.jit(evaluate)


def make_trainer(config: TrainConfig, wrap: Callable | None = None, donate: bool = True) -> Trainer:
    """The jitted pieces of a run of ``config`` (its algorithm looked up by ``config.algo``).

    ``train_chunk(state, n_iters)`` runs ``n_iters`` iterations; it donates ``state`` (pass
    ``donate=False`` to keep using it). ``wrap`` is applied to the chunk function before
    ``jax.jit`` (tests pass ``chex.assert_max_traces``)."""
    check_train_config(config)
    algo = get_algorithm(config.algo)
    params = make_params(config.env)
    iters = max(1, config.log_every // steps_per_iteration(config))
    demos = _DemoCache(config, algo, params)

    def init(key):  # eager: a jitted init constant-folds the big zero buffer (minutes of XLA compile)
        return _init_state(config, algo, params, key, demos()[0])

    def run(ts, n_iters):
        return _run(config, algo, params, ts, n_iters)

    chunk = jax.jit(wrap(run) if wrap else run, static_argnums=1, donate_argnums=0 if donate else ())
    pretrain = jax.jit(functools.partial(_pretrain, config, algo), static_argnums=1) if config.demos.enabled else None
    return Trainer(config=config, algo=algo, params=params, init=init, train_chunk=chunk,
                   evaluate=make_eval(config, algo, params, config.eval_episodes), iters_per_chunk=iters,
                   demos=demos, pretrain=pretrain)


def make_train(config: TrainConfig) -> Callable:
    """``train(key) -> (TrainingState, metrics per chunk)``: the whole run as one pure function
    (``jax.jit(make_train(cfg))(key)``, or ``jax.vmap`` over keys for several seeds)."""
    check_train_config(config)
    algo = get_algorithm(config.algo)
    params = make_params(config.env)
    iters = max(1, config.log_every // steps_per_iteration(config))
    n_chunks = max(1, -(-config.total_steps // (iters * steps_per_iteration(config))))

    demos = _DemoCache(config, algo, params)()[0]  # host-side planning, before tracing

    def train(key):
        ts = _init_state(config, algo, params, key, demos)
        if demos is not None and config.demos.pretrain_steps > 0:
            ts, _ = _pretrain(config, algo, ts, config.demos.pretrain_steps)

        def chunk(ts, _):
            return _run(config, algo, params, ts, iters)

        return jax.lax.scan(chunk, ts, None, length=n_chunks)

    return train


__all__ = ["Algorithm", "SAC", "TrainingState", "Trainer", "make_trainer", "make_train", "soft_target",
           "sac_losses", "sac_update", "walk_start", "curriculum_case", "training_step", "make_eval",
           "target_entropy", "bc_weight", "demo_rows", "average_actor", "sac_export", "online_actor"]
