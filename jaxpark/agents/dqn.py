"""DQN (Mnih et al. 2015) and Double DQN (van Hasselt et al. 2016) on a discretised action grid.

The paper compares SAC with DQN and DDQN; both value-based agents here plug into the shared
off-policy trainer of :mod:`jaxpark.agents.sac` (same collection loop, replay buffer, reverse
curriculum, checkpoints, CLI, evaluation) as :class:`~jaxpark.agents.sac.Algorithm` s registered
as ``"dqn"`` and ``"ddqn"``. Their keys live in ``TrainConfig.dqn`` (:class:`jaxpark.agents.DQNConfig`).

Action set. The env's continuous ``(steer, throttle)`` in [-1, 1]^2 is replaced by the grid
``steer_bins x throttle_bins``, index ``i -> (steer_bins[i // T], throttle_bins[i % T])``
(:func:`action_grid`, :func:`index_to_action`, :func:`action_to_index`). The default is 5 steer
levels ``(-1, -0.5, 0, 0.5, 1)`` x 3 throttle levels ``(-1, 0, 1)`` = 15 actions. Why: throttle is
an *acceleration* (``a[1] * max_accel``), so ``-1`` brakes and then reverses, ``0`` holds the speed
and ``+1`` accelerates forward; with ``max_accel * dt = 0.2 m/s`` per step the speed stays on a
0.2 m/s lattice from a standstill, so "stop" (|v| <= 0.2 m/s, the strict-success speed) is reachable
exactly and full reverse is in the set. Full lock (+-30 deg) is needed for the tightest manoeuvres
(minimum turning radius ~4 m), the half-lock and straight levels for alignment; more levels
multiply the output layer and the exploration problem.

Exploration. epsilon-greedy: with probability ``eps`` a uniform random index, otherwise
``argmax_a Q(s, a)``. ``eps`` follows :func:`epsilon` over env steps *after* ``learning_starts``
(before that the trainer asks for uniform actions). The trainer's ``explore`` sees only the agent,
not the env-step count, so the agent keeps a gradient-step counter (``opt_states["grad_steps"]``,
checkpointed with the rest); since every collection step after ``learning_starts`` makes exactly
``updates_per_step`` gradient steps on ``num_envs`` env steps, the env steps since learning began
are ``grad_steps // updates_per_step * num_envs * action_repeat`` exactly.

Learning. One gradient step on a batch ``(s, a, r, s', terminated, valid)``::

    DQN:   y = r + gamma * (1 - terminated) * max_a' Q_target(s', a')
    DDQN:  y = r + gamma * (1 - terminated) * Q_target(s', argmax_a' Q_online(s', a'))
    L = mean_w loss(Q_online(s, a) - y)                       loss: Huber(delta) or 1/2 x^2

With ``config.n_step > 1`` the replay rows carry m-step returns and ``gamma`` becomes their
``gamma ** m`` (:func:`jaxpark.agents.replay.sample_n_step`).
Termination (success or collision) stops the bootstrap, truncation at ``max_steps`` does not
(the trainer stores ``terminated``, not ``done``); rows flagged ``valid = False`` (the reset
transitions) are weighed out. The target net is copied every ``target_period`` gradient steps
(``target_update = "hard"``) or Polyak-averaged with ``tau`` (``"polyak"``). The Q network is the
shared MLP (``hidden``, paper: 3 x 256 ReLU) with ``|A|`` outputs; Adam with global-norm clipping.

What a shipped policy keeps (``export``) is the online Q network's params; ``policy(config)``
maps ``obs -> grid[argmax Q]`` (deterministic, jittable, any leading batch shape).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import optax

from jaxpark.agents import DQNConfig, TrainConfig, steps_per_iteration
from jaxpark.agents.networks import MLP
from jaxpark.agents.sac import ACTION_DIM, Algorithm

SCHEDULES = ("linear", "exponential")
TARGET_UPDATES = ("hard", "polyak")
LOSSES = ("huber", "mse")


# ---------------------------------------------------------------------------------------------
# The action grid.

def action_grid(dqn: DQNConfig) -> jnp.ndarray:
    """``f32[n_actions, 2]``: row ``i`` is ``(steer_bins[i // T], throttle_bins[i % T])``."""
    steer = jnp.asarray(dqn.steer_bins, jnp.float32)
    throttle = jnp.asarray(dqn.throttle_bins, jnp.float32)
    s, t = jnp.meshgrid(steer, throttle, indexing="ij")
    return jnp.stack([s.reshape(-1), t.reshape(-1)], axis=-1)


def n_actions(dqn: DQNConfig) -> int:
    return len(dqn.steer_bins) * len(dqn.throttle_bins)


def index_to_action(dqn: DQNConfig, index) -> jnp.ndarray:
    """Env actions ``f32[..., 2]`` of grid indices ``int[...]``."""
    return action_grid(dqn)[index]


def action_to_index(dqn: DQNConfig, action) -> jnp.ndarray:
    """The grid index ``int32[...]`` of the nearest steer and nearest throttle level of ``action``."""
    action = jnp.asarray(action, jnp.float32)
    steer = jnp.asarray(dqn.steer_bins, jnp.float32)
    throttle = jnp.asarray(dqn.throttle_bins, jnp.float32)
    si = jnp.argmin(jnp.abs(action[..., 0:1] - steer), axis=-1)
    ti = jnp.argmin(jnp.abs(action[..., 1:2] - throttle), axis=-1)
    return (si * len(dqn.throttle_bins) + ti).astype(jnp.int32)


def check_config(dqn: DQNConfig) -> None:
    """Raises ``ValueError`` on an unusable :class:`DQNConfig`."""
    bins = tuple(dqn.steer_bins) + tuple(dqn.throttle_bins)
    if not dqn.steer_bins or not dqn.throttle_bins:
        raise ValueError("dqn.steer_bins and dqn.throttle_bins must not be empty")
    if any(not -1.0 <= b <= 1.0 for b in bins):
        raise ValueError(f"dqn action bins must lie in [-1, 1], got {bins}")
    if dqn.eps_schedule not in SCHEDULES:
        raise ValueError(f"dqn.eps_schedule must be one of {SCHEDULES}, got {dqn.eps_schedule!r}")
    if dqn.target_update not in TARGET_UPDATES:
        raise ValueError(f"dqn.target_update must be one of {TARGET_UPDATES}, got {dqn.target_update!r}")
    if dqn.loss not in LOSSES:
        raise ValueError(f"dqn.loss must be one of {LOSSES}, got {dqn.loss!r}")
    if dqn.target_period < 1:
        raise ValueError(f"dqn.target_period must be >= 1, got {dqn.target_period}")


# ---------------------------------------------------------------------------------------------
# Exploration schedule.

def epsilon(dqn: DQNConfig, steps):
    """epsilon after ``steps`` env steps of learning (``f32[]``; ``steps`` may be traced)."""
    frac = jnp.clip(jnp.asarray(steps, jnp.float32) / max(dqn.eps_decay_steps, 1), 0.0, 1.0)
    if dqn.eps_schedule == "exponential":
        return dqn.eps_end + (dqn.eps_start - dqn.eps_end) * (0.01 ** frac)
    return dqn.eps_start + (dqn.eps_end - dqn.eps_start) * frac


def learning_env_steps(config: TrainConfig, grad_steps):
    """Env steps since learning began, from the gradient-step counter (see the module docstring)."""
    return (grad_steps // max(config.updates_per_step, 1)) * steps_per_iteration(config)


# ---------------------------------------------------------------------------------------------
# Targets and losses.

def q_target(reward, terminated, next_q_target, next_q_online, gamma, double: bool):
    """``y`` of a batch: next Q values are ``[B, |A|]``; ``double`` picks the action online."""
    if double:
        a_star = jnp.argmax(next_q_online, axis=-1)
        boot = jnp.take_along_axis(next_q_target, a_star[..., None], axis=-1)[..., 0]
    else:
        boot = jnp.max(next_q_target, axis=-1)
    return reward + gamma * (1.0 - terminated.astype(jnp.float32)) * boot


def td_loss(dqn: DQNConfig, td):
    if dqn.loss == "huber":
        return optax.huber_loss(td, delta=dqn.huber_delta)
    return 0.5 * td ** 2


def margin_loss(q_all, action, margin: float):
    """DQfD's large-margin loss ``max_a (Q(s, a) + margin [a != a_E]) - Q(s, a_E)`` per row
    (``q_all f32[B, K]``, demonstrated ``action int32[B]``): zero once ``a_E`` leads by ``margin``."""
    k = q_all.shape[-1]
    bonus = margin * (1.0 - jax.nn.one_hot(action, k))
    q_e = jnp.take_along_axis(q_all, action[:, None], axis=-1)[:, 0]
    return jnp.max(q_all + bonus, axis=-1) - q_e


def demo_actions(config: TrainConfig):
    """Demonstrations for DQN: the tracker's action snapped to the nearest grid action (so the
    applied action is one the agent can take), stored as its grid index."""
    dqn = config.dqn
    return (lambda a: index_to_action(dqn, action_to_index(dqn, a))), (lambda a: action_to_index(dqn, a))


def _wmean(x, w):
    return jnp.sum(x * w) / jnp.maximum(jnp.sum(w), 1.0)


def _net(config: TrainConfig):
    return MLP(tuple(config.hidden), n_actions(config.dqn))


def _optimizer(config: TrainConfig):
    return optax.chain(optax.clip_by_global_norm(config.grad_clip), optax.adam(config.dqn.lr))


# ---------------------------------------------------------------------------------------------
# The Algorithm functions.

def dqn_init(config: TrainConfig, key, obs_dim: int, action_dim: int = ACTION_DIM):
    check_config(config.dqn)
    params = {"q": _net(config).init(key, jnp.zeros((1, obs_dim), jnp.float32))}
    return {"params": params, "target_params": {"q": params["q"]},
            "opt_states": {"q": _optimizer(config).init(params["q"]), "grad_steps": jnp.zeros((), jnp.int32)},
            # The trainer's state has a log_alpha slot (SAC's temperature); DQN leaves it at 0.
            "log_alpha": jnp.zeros((), jnp.float32)}


def dqn_explore(config: TrainConfig, agent, obs, key, uniform):
    """epsilon-greedy grid indices (uniform ones while ``uniform``) and their env actions."""
    k_coin, k_rand = jax.random.split(key)
    q = _net(config).apply(agent["params"]["q"], obs)
    greedy = jnp.argmax(q, axis=-1).astype(jnp.int32)
    random = jax.random.randint(k_rand, greedy.shape, 0, n_actions(config.dqn), jnp.int32)
    eps = epsilon(config.dqn, learning_env_steps(config, agent["opt_states"]["grad_steps"]))
    explore = uniform | (jax.random.uniform(k_coin, greedy.shape) < eps)
    index = jnp.where(explore, random, greedy)
    return index_to_action(config.dqn, index), index


def make_update(double: bool | None):
    """``update(config, agent, batch, key)``; ``double=None`` reads ``config.dqn.double``."""

    def update(config: TrainConfig, agent, batch, key):
        del key
        dqn = config.dqn
        use_double = dqn.double if double is None else double
        net = _net(config)
        params, target, opt = agent["params"], agent["target_params"], agent["opt_states"]
        w = batch["valid"].astype(jnp.float32)
        next_t = net.apply(target["q"], batch["next_obs"])
        next_o = net.apply(params["q"], batch["next_obs"]) if use_double else next_t
        y = jax.lax.stop_gradient(q_target(batch["reward"], batch["terminated"], next_t, next_o,
                                           batch.get("discount", config.gamma), use_double))
        action = batch["action"].astype(jnp.int32)

        def loss_fn(q_params):
            q_all = net.apply(q_params, batch["obs"])
            q = jnp.take_along_axis(q_all, action[:, None], axis=-1)[:, 0]
            loss = _wmean(td_loss(dqn, q - y), w)
            if "demo" in batch:  # DQfD large-margin loss on the demonstration rows
                loss = loss + batch["bc_weight"] * _wmean(margin_loss(q_all, action, config.demos.margin),
                                                          w * batch["demo"].astype(jnp.float32))
            return loss, (q, q_all)

        (loss, (q, q_all)), grads = jax.value_and_grad(loss_fn, has_aux=True)(params["q"])
        updates, opt_q = _optimizer(config).update(grads, opt["q"], params["q"])
        new_q = optax.apply_updates(params["q"], updates)
        steps = opt["grad_steps"] + 1
        if dqn.target_update == "polyak":
            new_target = optax.incremental_update(new_q, target["q"], config.tau)
        else:
            copy = (steps % dqn.target_period) == 0
            new_target = jax.tree_util.tree_map(lambda n, t: jnp.where(copy, n, t), new_q, target["q"])
        metrics = {"q_loss": loss, "q": _wmean(q, w), "target": _wmean(y, w),
                   "q_max": _wmean(jnp.max(q_all, axis=-1), w),
                   "epsilon": epsilon(dqn, learning_env_steps(config, steps))}
        return {"params": {"q": new_q}, "target_params": {"q": new_target},
                "opt_states": {"q": opt_q, "grad_steps": steps}, "log_alpha": agent["log_alpha"]}, metrics

    return update


def dqn_policy(config: TrainConfig):
    """``act(q_params, obs f32[..., D]) -> f32[..., 2]``: the grid action of ``argmax Q``."""
    net = _net(config)
    grid = action_grid(config.dqn)

    def act(q_params, obs):
        q = net.apply(q_params, jnp.asarray(obs, jnp.float32))
        return grid[jnp.argmax(q, axis=-1)]

    return act


def _stored_action(action_dim):
    del action_dim
    return jnp.zeros((), jnp.int32)


def _export(agent):
    return agent["params"]["q"]


DQN = Algorithm(name="dqn", init=dqn_init, explore=dqn_explore, update=make_update(None), policy=dqn_policy,
                export=_export, stored_action=_stored_action, demo_actions=demo_actions)
DDQN = Algorithm(name="ddqn", init=dqn_init, explore=dqn_explore, update=make_update(True), policy=dqn_policy,
                 export=_export, stored_action=_stored_action, demo_actions=demo_actions)

__all__ = ["DQN", "DDQN", "DQNConfig", "action_grid", "n_actions", "index_to_action", "action_to_index",
           "epsilon", "learning_env_steps", "q_target", "td_loss", "make_update", "check_config",
           "margin_loss", "demo_actions"]
