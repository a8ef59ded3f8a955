"""A replay buffer of pure arrays: a ring buffer with wrap-around and uniform sampling, jittable.

The buffer is generic: it stores any pytree of per-transition arrays (for SAC: ``obs``,
``action`` f32[A], ``reward``, ``next_obs``, ``terminated``, ``valid``; DQN stores an integer
``action``). Every leaf has a leading axis of length ``capacity``; :func:`add` writes a batch of
transitions at ``pos`` (wrapping around and overwriting the oldest), :func:`sample` draws
``batch_size`` indices uniformly from the filled part. Rows flagged invalid (e.g. the reset
transition out of a done state) are still written, so the write pattern stays static; the
learner weighs them out with the ``valid`` field.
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
    idx = jax.random.randint(key, (batch_size,), 0, jnp.maximum(buffer.size, 1))

    def take(d):
        x = d[idx]
        return x.astype(jnp.float32) if jnp.issubdtype(x.dtype, jnp.floating) else x

    return jax.tree_util.tree_map(take, buffer.data)
