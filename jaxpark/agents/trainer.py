"""The off-policy trainer every algorithm shares: collection and updates in one scanned loop.

One *iteration* is one collection step on ``num_envs`` vmapped lots followed by
``updates_per_step`` gradient steps, all inside ``jax.lax.scan``:

1. ``algo.explore`` picks each lot's action (uniform random ones before ``learning_starts``);
2. :func:`jaxpark.autoreset.autoreset_step` holds it for ``action_repeat`` env steps through the
   decision loop (:func:`jaxpark.decisions.drive`: the shield, then the held action), or restarts a
   lot that was done from the curriculum's reset distribution (:func:`jaxpark.agents.curriculum.reset_fn`,
   fresh lots when the curriculum is off);
3. the transition goes into the replay buffer (a restart is stored with ``valid = False`` and
   never learnt from; where the Reeds-Shepp finish drove, ``env.finish``, with the action it
   drove, :func:`executed_actions`, so training with the finish in the loop learns from it); the episode counters and the curriculum level are updated;
4. ``updates_per_step`` batches (:func:`mixed_batch`: replay rows, m-step ones with ``n_step >
   1``, and a share of demonstration rows) each make one ``algo.update``.

:class:`TrainingState` is the whole run as one pytree (agent, lots, buffer, counters, PRNG key,
the fixed demonstrations), so a checkpoint is the run. :func:`make_trainer` gives the jitted
pieces a command line drives chunk by chunk (progress, evaluation, checkpoints);
:func:`make_train` gives the whole run as one pure function (``jax.vmap`` over keys trains
several seeds at once). Evaluation is :func:`jaxpark.decisions.evaluate_fresh`: the exported
deterministic policy on fresh lots, through the same decision loop.

Devices: a trainer runs on the mesh of :func:`training_mesh` (``config.devices`` per process,
:mod:`jaxpark.sharding`). The lots and their episode counters are split over the devices, each
batch of gradient steps is split along its rows, everything else (agent, buffer, demonstrations)
is replicated; ``jax.jit`` partitions the one program, so the gradients are averaged across
devices and a run is the same run, up to float summation order, on any number of them.
"""

from __future__ import annotations

from typing import Any, Callable, NamedTuple

import jax
import jax.numpy as jnp
from flax import struct

from jaxpark import sharding
from jaxpark.agents import curriculum
from jaxpark.agents import replay as rb
from jaxpark.agents.config import TrainConfig, check_train_config, steps_per_iteration
from jaxpark.agents.core import Algorithm, make_algorithm
from jaxpark.autoreset import autoreset_step, fresh_lots
from jaxpark.env import EnvParams, State, make_params, reset_env
from jaxpark.decisions import evaluate_fresh

#: Cumulative episode counters of :class:`TrainingState` (``gen_``: the scenario's own starts;
#: ``walk_``: curriculum starts).
STAT_KEYS = ("episodes", "success", "loose", "collision", "return", "gen_episodes", "gen_success",
             "walk_episodes", "walk_success")


@struct.dataclass
class TrainingState:
    """Everything a run needs to continue: agent, lots, buffer, counters (one pytree)."""

    agent: Any                   # the algorithm's typed state (SACState, DQNState)
    env_states: State            # [num_envs] the lots being collected from
    buffer: rb.ReplayBuffer
    step: jnp.ndarray            # env steps taken, all lots together
    key: jnp.ndarray             # raw uint32[2] PRNG key
    episode_return: jnp.ndarray  # f32[N]
    episode_tag: jnp.ndarray     # bool[N]: this episode began at a curriculum start
    level: jnp.ndarray           # curriculum level in [0, 1]
    walk_ema: jnp.ndarray        # success EMA of curriculum-start episodes
    stats: dict                  # cumulative episode counters (STAT_KEYS)
    demos: Any = None            # jaxpark.agents.demos.Demos (fixed) or None


class Trainer(NamedTuple):
    config: TrainConfig
    algo: Algorithm
    params: EnvParams
    init: Callable           # (key, demos=None) -> TrainingState, placed on the mesh
    train_chunk: Callable    # (TrainingState, n_iters static) -> (TrainingState, metrics)
    evaluate: Callable       # (export_params, key) -> dict of eval metrics
    pretrain: Callable       # (TrainingState, n_steps static) -> (TrainingState, metrics)
    iters_per_chunk: int
    mesh: Any = None         # the jax.sharding.Mesh the run is split over
    place: Callable = lambda ts: ts    # a TrainingState (a restored checkpoint's) -> placed on the mesh


# ---------------------------------------------------------------------------------------------
# Devices.

def training_mesh(config: TrainConfig):
    """The mesh a run of ``config`` is split over: ``config.devices`` devices per process, or with
    0 the most local devices (at most all) whose total over the processes divides ``num_envs``,
    ``batch_size`` and ``eval_episodes``. ``ValueError`` names the key a count does not divide."""
    import jax

    procs = jax.process_count()
    split = {"num_envs": config.num_envs, "batch_size": config.batch_size, "eval_episodes": config.eval_episodes}
    if config.devices:
        mesh = sharding.make_mesh(config.devices)
        bad = [f"{k} ({v})" for k, v in split.items() if not sharding.divides(v, mesh)]
        if bad:
            raise ValueError(f"devices: {', '.join(bad)} must be a multiple of the {sharding.mesh_size(mesh)} "
                             f"devices the lots are split over")
        return mesh
    fits = [n for n in range(1, jax.local_device_count() + 1) if all(v % (n * procs) == 0 for v in split.values())]
    if not fits:
        raise ValueError(f"num_envs, batch_size and eval_episodes ({', '.join(map(str, split.values()))}) must be "
                         f"multiples of the {procs} processes")
    return sharding.make_mesh(fits[-1])


def state_shardings(ts: TrainingState, mesh):
    """The placement of a :class:`TrainingState` (a pytree of shardings): the lots and their
    episode counters split over ``mesh``, the rest replicated."""
    return sharding.replicated_shardings(ts, mesh).replace(
        env_states=sharding.lots_shardings(ts.env_states, mesh),
        episode_return=sharding.lots_shardings(ts.episode_return, mesh),
        episode_tag=sharding.lots_shardings(ts.episode_tag, mesh))


def constrain_state(ts: TrainingState, mesh) -> TrainingState:
    """Inside ``jax.jit``: keeps ``ts`` in its :func:`state_shardings` (a no-op without a mesh)."""
    return ts if mesh is None else jax.lax.with_sharding_constraint(ts, state_shardings(ts, mesh))


# ---------------------------------------------------------------------------------------------
# Batches: replay rows, m-step rows, demonstration rows.

def bc_weight(config: TrainConfig, step):
    """The imitation weight after ``step`` env steps (linear from ``bc_weight`` to ``bc_weight_end``)."""
    d = config.demos
    frac = jnp.clip(step / max(d.bc_decay_steps, 1), 0.0, 1.0) if d.bc_decay_steps > 0 else 0.0
    return jnp.asarray(d.bc_weight + (d.bc_weight_end - d.bc_weight) * frac, jnp.float32)


def demo_rows(config: TrainConfig) -> int:
    """How many rows of a batch come from the demonstrations."""
    return int(round(config.batch_size * config.demos.batch_share)) if config.demos.enabled else 0


def replay_batch(config: TrainConfig, buffer, key, batch_size: int):
    """``batch_size`` rows of the run's own replay: one-step, or ``n_step``-step returns (with
    their ``discount``) when ``n_step > 1``."""
    if config.n_step == 1:
        return rb.sample(buffer, key, batch_size)
    return rb.sample_n_step(buffer, key, batch_size, config.n_step, config.num_envs, config.gamma)


def mixed_batch(config: TrainConfig, buffer, demos, key, step):
    """A batch of ``batch_size`` rows: :func:`demo_rows` from the demonstrations (flagged ``demo``,
    with the :func:`bc_weight` at ``step``; one-step rows), the rest from the replay buffer;
    without demonstrations, a plain replay batch."""
    if demos is None:
        return replay_batch(config, buffer, key, config.batch_size)
    k_own, k_demo = jax.random.split(key)
    n_demo = demo_rows(config)
    own = replay_batch(config, buffer, k_own, config.batch_size - n_demo)
    demo = rb.sample(demos.buffer, k_demo, n_demo)
    if "discount" in own:
        demo = {**demo, "discount": jnp.full((n_demo,), config.gamma, jnp.float32)}
    batch = jax.tree_util.tree_map(lambda a, b: jnp.concatenate([a, b.astype(a.dtype)]), own, demo)
    flag = jnp.arange(config.batch_size) >= config.batch_size - n_demo
    return {**batch, "demo": flag, "bc_weight": bc_weight(config, step)}


# ---------------------------------------------------------------------------------------------
# The loop.

def collect(config: TrainConfig, algo: Algorithm, params: EnvParams, ts: TrainingState, key, mesh=None):
    """One collection step on every lot: ``(ts, transitions)`` with the lots, the episode
    counters and the curriculum advanced (not yet the buffer, the key or the step count). With a
    ``mesh``, each device steps its own lots (:func:`jaxpark.sharding.over_lots`)."""
    states = ts.env_states
    uniform = ts.step < config.learning_starts
    env_action, stored_action = algo.explore(ts.agent, states.obs, key, uniform)
    cur = config.curriculum

    def step_lots(states, actions, level, demos):
        reset = curriculum.reset_fn(cur, level, demos) if cur.enabled else fresh_lots
        return jax.vmap(lambda s, a: autoreset_step(params, s, a, config.action_repeat, reset))(states, actions)

    demos = ts.demos if cur.enabled and config.demos.starts else None
    nxt, tag = sharding.over_lots(step_lots, mesh, replicated=(2, 3))(states, env_action, ts.level, demos)
    if params.finish or params.shield_recover:
        # where the Reeds-Shepp finish drove or the car backed off, the replay learns what it drove
        stored_action = executed_actions(algo, nxt.info["finishing"] | nxt.info["backed_off"], nxt.info["action"],
                                         stored_action)
    valid = ~states.done
    rows = {"obs": states.obs, "action": stored_action, "reward": nxt.reward, "next_obs": nxt.obs,
            "terminated": nxt.info["terminated"], "valid": valid}
    # Episode bookkeeping: a restart (states.done) begins a new episode, tagged by its draw.
    ep_return = jnp.where(states.done, 0.0, ts.episode_return + nxt.reward)
    ep_tag = jnp.where(states.done, tag, ts.episode_tag)
    endf = (nxt.done & valid).astype(jnp.float32)
    succ = endf * nxt.info["success"]
    walkf = endf * ep_tag
    stats = dict(ts.stats)
    for k, v in (("episodes", endf), ("success", succ), ("loose", endf * nxt.info["loose_success"]),
                 ("collision", endf * nxt.info["collision"]), ("return", endf * ep_return),
                 ("gen_episodes", endf - walkf), ("gen_success", succ * (1.0 - walkf)),
                 ("walk_episodes", walkf), ("walk_success", succ * walkf)):
        stats[k] = stats[k] + jnp.sum(v)
    learning = ts.step >= config.learning_starts
    level, walk_ema = curriculum.update_level(cur, ts.level, ts.walk_ema, jnp.sum(walkf), jnp.sum(succ * walkf),
                                              learning)
    ts = ts.replace(env_states=nxt, episode_return=ep_return, episode_tag=ep_tag, level=level, walk_ema=walk_ema,
                    stats=stats)
    return ts, rows


def executed_actions(algo: Algorithm, finishing, executed, stored):
    """The actions the replay stores: ``executed`` (``f32[N, 2]``, the first step a decision
    drove; mapped onto the algorithm's action set as its demonstrations are, DQN: the nearest grid
    index) where ``finishing`` (``bool[N]``: the finish drove, or the car backed off), else the
    algorithm's own ``stored`` ones."""
    store = algo.demo_actions[1] if algo.demo_actions is not None else (lambda a: a)
    mine = store(executed).astype(stored.dtype)
    return jnp.where(finishing.reshape(finishing.shape + (1,) * (stored.ndim - 1)), mine, stored)


def _updates(config: TrainConfig, algo: Algorithm, agent, batches, key):
    """``updates_per_step`` gradient steps, one per batch; metrics averaged over them."""
    def one(agent, kb):
        return algo.update(agent, kb[1], kb[0])
    agent, metrics = jax.lax.scan(one, agent, (jax.random.split(key, config.updates_per_step), batches))
    return agent, jax.tree_util.tree_map(jnp.mean, metrics)


def iteration(config: TrainConfig, algo: Algorithm, params: EnvParams, ts: TrainingState, mesh=None):
    """One collection step on all lots plus ``updates_per_step`` gradient steps (from
    ``learning_starts`` on); with a ``mesh``, each batch is split along its rows."""
    key, k_act, k_sample, k_upd = jax.random.split(ts.key, 4)
    learning = ts.step >= config.learning_starts
    ts, rows = collect(config, algo, params, ts, k_act, mesh)
    buffer = rb.add(ts.buffer, rows)
    # The batches are drawn here, outside the cond, so the (large) buffer is not a cond operand.
    batches = jax.vmap(lambda k: mixed_batch(config, buffer, ts.demos, k, ts.step))(
        jax.random.split(k_sample, config.updates_per_step))
    batches = sharding.constrain_lots(batches, mesh, axis=1)
    run = lambda agent, k, b: _updates(config, algo, agent, b, k)
    shapes = jax.eval_shape(run, ts.agent, k_upd, batches)[1]
    skip = lambda agent, k, b: (agent, jax.tree_util.tree_map(lambda s: jnp.zeros(s.shape, s.dtype), shapes))
    agent, metrics = jax.lax.cond(learning, run, skip, ts.agent, k_upd, batches)
    ts = ts.replace(agent=agent, buffer=buffer, step=ts.step + steps_per_iteration(config), key=key)
    return ts, {**metrics, "learning": learning.astype(jnp.float32)}


def run_iterations(config: TrainConfig, algo: Algorithm, params: EnvParams, ts: TrainingState, n_iters: int,
                   mesh=None):
    """``n_iters`` iterations in one scan: ``(ts, metrics)``, the metrics averaged over the
    iterations that learnt."""
    step = lambda t, _: iteration(config, algo, params, constrain_state(t, mesh), mesh)
    ts, metrics = jax.lax.scan(step, ts, None, length=n_iters)
    ts = constrain_state(ts, mesh)
    learning = metrics.pop("learning")
    denom = jnp.maximum(jnp.sum(learning), 1.0)
    return ts, {k: jnp.sum(v * learning) / denom for k, v in metrics.items()}


def pretrain(config: TrainConfig, algo: Algorithm, ts: TrainingState, n_steps: int, mesh=None):
    """``n_steps`` gradient steps on demonstration-only batches (before any collection)."""
    def body(agent, key):
        k_batch, k_upd = jax.random.split(key)
        batch = sharding.constrain_lots(rb.sample(ts.demos.buffer, k_batch, config.batch_size), mesh)
        batch = {**batch, "demo": jnp.ones((config.batch_size,), bool), "bc_weight": bc_weight(config, 0)}
        return algo.update(agent, batch, k_upd)

    key, k_run = jax.random.split(ts.key)
    agent, metrics = jax.lax.scan(body, ts.agent, jax.random.split(k_run, n_steps))
    return constrain_state(ts.replace(agent=agent, key=key), mesh), jax.tree_util.tree_map(jnp.mean, metrics)


def init_state(config: TrainConfig, algo: Algorithm, params: EnvParams, key, demos=None, mesh=None) -> TrainingState:
    """A fresh run of ``config``: the agent, ``num_envs`` lots (all done, so their first step draws
    a start from the reset distribution; that step is not stored), an empty buffer, ``demos``;
    placed on ``mesh`` when one is given."""
    if config.demos.enabled and demos is None:
        raise ValueError("config.demos.enabled: pass the demonstrations (jaxpark.agents.demos.plan_demos(config))")
    k_agent, k_env, k_next = jax.random.split(key, 3)
    agent = jax.jit(algo.init, static_argnums=1)(k_agent, params.obs_dim)
    states = jax.jit(jax.vmap(reset_env, in_axes=(0, None)))(jax.random.split(k_env, config.num_envs), params)
    states = states.replace(done=jnp.ones_like(states.done))
    zeros = jnp.zeros((params.obs_dim,), jnp.float32)
    example = {"obs": zeros, "action": algo.stored_action, "reward": jnp.zeros(()), "next_obs": zeros,
               "terminated": jnp.zeros((), bool), "valid": jnp.zeros((), bool)}
    dtype = jnp.dtype(config.obs_dtype)
    buffer = rb.init(example, config.buffer_size, {"obs": dtype, "next_obs": dtype})
    n = config.num_envs
    ts = TrainingState(agent=agent, env_states=states, buffer=buffer, step=jnp.zeros((), jnp.int32), key=k_next,
                       episode_return=jnp.zeros((n,)), episode_tag=jnp.zeros((n,), bool),
                       level=jnp.zeros((), jnp.float32), walk_ema=jnp.zeros(()),
                       stats={k: jnp.zeros(()) for k in STAT_KEYS}, demos=demos if config.demos.enabled else None)
    return ts if mesh is None else jax.device_put(ts, state_shardings(ts, mesh))


def iterations_per_chunk(config: TrainConfig) -> int:
    return max(1, config.log_every // steps_per_iteration(config))


def _placing(jitted: Callable, place: Callable) -> Callable:
    """``(ts, n) -> jitted(place(ts), n)``; the jitted function stays reachable as ``.jitted``."""
    def call(ts, n):
        return jitted(place(ts), n)

    call.jitted = jitted
    return call


def make_trainer(config: TrainConfig, wrap: Callable | None = None, donate: bool = True, mesh=None) -> Trainer:
    """The jitted pieces of a run of ``config`` (its algorithm from :func:`~jaxpark.agents.core.make_algorithm`)
    on ``mesh`` (default :func:`training_mesh`).

    ``init(key, demos=None)`` is eager (a jitted init would constant-fold the big zero buffer);
    with ``config.demos.enabled`` it needs the demonstrations
    (:func:`jaxpark.agents.demos.plan_demos`). ``train_chunk(state, n_iters)`` runs ``n_iters``
    iterations and donates ``state`` (pass ``donate=False`` to keep using it); ``wrap`` is applied
    to the chunk function before ``jax.jit`` (tests pass ``chex.assert_max_traces``). Both take
    a state from anywhere (a checkpoint's NumPy arrays) and ``place`` it on the mesh first."""
    check_train_config(config)
    algo = make_algorithm(config)
    params = make_params(config.env)
    mesh = training_mesh(config) if mesh is None else mesh

    def run(ts, n_iters):
        return run_iterations(config, algo, params, ts, n_iters, mesh)

    place = lambda ts: jax.device_put(ts, state_shardings(ts, mesh))     # a no-op on a placed state
    chunk = jax.jit(wrap(run) if wrap else run, static_argnums=1, donate_argnums=0 if donate else ())
    pre = jax.jit(lambda ts, n: pretrain(config, algo, ts, n, mesh), static_argnums=1)
    return Trainer(config=config, algo=algo, params=params,
                   init=lambda key, demos=None: init_state(config, algo, params, key, demos, mesh),
                   train_chunk=_placing(chunk, place),
                   evaluate=evaluate_fresh(params, algo.policy, config.action_repeat, config.eval_episodes, mesh),
                   pretrain=_placing(pre, place),
                   iters_per_chunk=iterations_per_chunk(config), mesh=mesh, place=place)


def make_train(config: TrainConfig, demos=None) -> Callable:
    """``train(key) -> (TrainingState, metrics per chunk)``: the whole run (pretraining on
    ``demos`` included) as one pure function (``jax.jit(make_train(cfg))(key)``, or ``jax.vmap``
    over keys for several seeds)."""
    check_train_config(config)
    algo = make_algorithm(config)
    params = make_params(config.env)
    iters = iterations_per_chunk(config)
    n_chunks = max(1, -(-config.total_steps // (iters * steps_per_iteration(config))))

    def train(key):
        ts = init_state(config, algo, params, key, demos)
        if ts.demos is not None and config.demos.pretrain_steps > 0:
            ts, _ = pretrain(config, algo, ts, config.demos.pretrain_steps)
        return jax.lax.scan(lambda t, _: run_iterations(config, algo, params, t, iters), ts, None, length=n_chunks)

    return train


__all__ = ["STAT_KEYS", "TrainingState", "Trainer", "training_mesh", "state_shardings", "constrain_state", "make_trainer", "make_train", "init_state", "iteration",
           "collect", "executed_actions", "run_iterations", "pretrain", "mixed_batch", "replay_batch", "bc_weight", "demo_rows",
           "iterations_per_chunk"]
