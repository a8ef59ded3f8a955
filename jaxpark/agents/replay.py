"""A replay buffer of pure arrays: a ring buffer with wrap-around and uniform sampling, jittable.

The buffer is generic: it stores any pytree of per-transition arrays (for SAC: ``obs``,
``action`` f32[A], ``reward``, ``next_obs``, ``terminated``, ``valid``; DQN stores an integer
``action``). Every leaf has a leading axis of length ``capacity``; :func:`add` writes a batch of
transitions at ``pos`` (wrapping around and overwriting the oldest), :func:`sample` draws
``batch_size`` indices uniformly from the filled part. Rows flagged invalid (e.g. the reset
transition out of a done state) are still written, so the write pattern stays static; the
learner weighs them out with the ``valid`` field.

:func:`sample_n_step` reads n-step transitions out of a buffer that ``add`` fed ``stride`` lots
at a time (one row per lot per collection step): a lot's next transition sits ``stride`` rows on.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
from flax import struct


@struct.dataclass
class ReplayBuffer:
    data: Any                # pytree, each leaf [capacity, ...]
    pos: jnp.ndarray         # int32[]: next row to write
    size: jnp.ndarray        # int32[]: filled rows (<= capacity)
    capacity: int = struct.field(pytree_node=False, default=0)


def init(example: Any, capacity: int, dtypes: dict | None = None) -> ReplayBuffer:
    """An empty buffer for transitions shaped like ``example`` (one unbatched transition).

    ``dtypes`` optionally maps top-level keys to storage dtypes (e.g. ``{"obs": jnp.float16}``).
    """
    if capacity < 1:
        raise ValueError(f"replay capacity must be >= 1, got {capacity}")
    dtypes = dtypes or {}

    def alloc(path, leaf):
        leaf = jnp.asarray(leaf)
        name = getattr(path[0], "key", None) if path else None
        dtype = dtypes.get(name, leaf.dtype)
        return jnp.zeros((capacity,) + leaf.shape, dtype)

    data = jax.tree_util.tree_map_with_path(alloc, example)
    return ReplayBuffer(data=data, pos=jnp.zeros((), jnp.int32), size=jnp.zeros((), jnp.int32), capacity=capacity)


def add(buffer: ReplayBuffer, batch: Any) -> ReplayBuffer:
    """Writes a batch (leaves with a leading axis of ``n`` rows) at ``pos``, wrapping around."""
    n = jax.tree_util.tree_leaves(batch)[0].shape[0]
    if n > buffer.capacity:
        raise ValueError(f"batch of {n} transitions exceeds the replay capacity {buffer.capacity}")
    idx = (buffer.pos + jnp.arange(n)) % buffer.capacity
    data = jax.tree_util.tree_map(lambda d, b: d.at[idx].set(jnp.asarray(b).astype(d.dtype)), buffer.data, batch)
    return buffer.replace(data=data, pos=(buffer.pos + n) % buffer.capacity,
                          size=jnp.minimum(buffer.size + n, buffer.capacity))


def sample(buffer: ReplayBuffer, key, batch_size: int) -> Any:
    """``batch_size`` transitions drawn uniformly (with replacement) from the filled rows.

    Float leaves stored in a narrower dtype come back as float32. Sampling an empty buffer
    returns row 0 (zeros); callers gate learning on ``size``.
    """
    idx = _draw(buffer, key, batch_size)
    return jax.tree_util.tree_map(lambda d: _take(d, idx), buffer.data)


def _draw(buffer: ReplayBuffer, key, batch_size: int):
    """``i32[batch_size]`` row indices drawn uniformly (with replacement) from the filled rows."""
    return jax.random.randint(key, (batch_size,), 0, jnp.maximum(buffer.size, 1))


def _take(leaf, rows):
    """``leaf[rows]``, float leaves widened to float32 (observations may be stored as float16)."""
    x = leaf[rows]
    return x.astype(jnp.float32) if jnp.issubdtype(x.dtype, jnp.floating) else x


def sample_n_step(buffer: ReplayBuffer, key, batch_size: int, n: int, stride: int, gamma: float) -> Any:
    """``batch_size`` n-step transitions: :func:`sample`'s rows with ``reward`` replaced by the
    discounted sum of up to ``n`` rewards of the same lot, ``next_obs`` and ``terminated`` taken from
    the last of them, and a ``discount`` f32[B] (``gamma ** m`` for the ``m`` rewards summed).

    The buffer must have been filled ``stride`` rows per :func:`add` (one per lot), with a capacity
    that is a multiple of ``stride``. The sum stops early, bootstrapping from the last state reached,
    at a termination, at the end of an episode (the next row of the lot is an invalid reset row)
    and at the newest row written. Entropy bonuses of the intermediate steps are not added (the
    usual n-step SAC simplification).
    """
    if n < 1:
        raise ValueError(f"n-step length must be >= 1, got {n}")
    if buffer.capacity % stride:
        raise ValueError(f"replay capacity {buffer.capacity} is not a multiple of the stride {stride}")
    idx = _draw(buffer, key, batch_size)
    offsets = stride * jnp.arange(n)
    rows = (idx[:, None] + offsets[None, :]) % buffer.capacity                    # [B, n]
    ahead = (buffer.pos - 1 - idx) % buffer.capacity                              # rows written after idx
    data = buffer.data
    reachable = data["valid"][rows] & (offsets[None, :] <= ahead[:, None])
    after_running = jnp.concatenate([jnp.ones((batch_size, 1), bool), ~data["terminated"][rows[:, :-1]]], axis=1)
    step_ok = (reachable & after_running).at[:, 0].set(True)
    included = jnp.cumprod(step_ok, axis=1).astype(bool)                         # a prefix of each row
    m = jnp.sum(included, axis=1)                                                 # >= 1
    gamma = jnp.asarray(gamma, jnp.float32)
    powers = gamma ** jnp.arange(n, dtype=jnp.float32)
    reward = jnp.sum(jnp.where(included, data["reward"][rows].astype(jnp.float32) * powers, 0.0), axis=1)
    last = rows[jnp.arange(batch_size), m - 1]
    # reward, next_obs and terminated come from the rows summed; the rest is gathered at idx.
    rest = {k: v for k, v in data.items() if k not in ("reward", "next_obs", "terminated")}
    batch = jax.tree_util.tree_map(lambda d: _take(d, idx), rest)
    return {**batch, "reward": reward, "next_obs": _take(data["next_obs"], last),
            "terminated": data["terminated"][last], "discount": gamma ** m}
