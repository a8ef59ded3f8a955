"""Checkpoints of whole training states (orbax) and small policy exports (actor + config).

- :class:`Checkpointer`: ``save(step, state)`` / ``restore(like, step=None)`` of any pytree (the
  whole :class:`~jaxpark.agents.trainer.TrainingState`: the agent's networks and optimisers, the
  lots, the replay buffer, counters, PRNG key, demonstrations), keeping the last ``keep`` checkpoints.
- :func:`export_policy` / :func:`read_policy`: a policy directory with ``policy.json`` (format,
  method, the training config including the env config) and ``params.msgpack`` (only the
  actor's parameters), a few hundred kB: what ``evaluate`` and ``plan`` need.
"""

from __future__ import annotations

import json
import os
from typing import Any

import jax
import numpy as np
from flax import serialization

POLICY_FORMAT = "jaxpark-policy/1"
POLICY_FILE = "policy.json"
PARAMS_FILE = "params.msgpack"


class Checkpointer:
    """Orbax checkpoints of a pytree under ``directory`` (one sub-folder per step, last ``keep`` kept)."""

    def __init__(self, directory: str | os.PathLike, keep: int = 2):
        import orbax.checkpoint as ocp

        self._ocp = ocp
        self.directory = os.path.abspath(os.fspath(directory))
        options = ocp.CheckpointManagerOptions(max_to_keep=max(1, keep), create=True,
                                               enable_async_checkpointing=False)
        self.manager = ocp.CheckpointManager(self.directory, options=options)

    def save(self, step: int, state: Any) -> None:
        # orbax refuses zero-size arrays (e.g. the lots' moving boxes where max_moving = 0): store a
        # one-element placeholder for each, restored to its empty shape by restore().
        state = jax.tree_util.tree_map(lambda x: np.zeros((1,), x.dtype) if np.size(x) == 0 else x, state)
        self.manager.save(int(step), args=self._ocp.args.StandardSave(state), force=True)
        self.manager.wait_until_finished()

    def latest_step(self) -> int | None:
        return self.manager.latest_step()

    def all_steps(self) -> list[int]:
        return list(self.manager.all_steps())

    def restore(self, like: Any, step: int | None = None) -> Any:
        """Restores the checkpoint at ``step`` (default: the latest) into the structure of ``like``
        (a pytree of arrays or of ``jax.ShapeDtypeStruct``)."""
        step = self.latest_step() if step is None else step
        if step is None:
            raise FileNotFoundError(f"no checkpoint in {self.directory}")
        abstract = jax.tree_util.tree_map(lambda x: jax.ShapeDtypeStruct(np.shape(x) if np.prod(np.shape(x)) else (1,), x.dtype), like)
        restored = self.manager.restore(int(step), args=self._ocp.args.StandardRestore(abstract))
        return jax.tree_util.tree_map(lambda r, x: r if np.prod(np.shape(x)) else jax.numpy.zeros(np.shape(x), x.dtype), restored, like)

    def close(self) -> None:
        self.manager.close()


def export_policy(directory: str | os.PathLike, method: str, config: dict, params: Any, extra: dict | None = None) -> str:
    """Writes a policy directory: ``policy.json`` (method, training config) and ``params.msgpack``."""
    directory = os.fspath(directory)
    os.makedirs(directory, exist_ok=True)
    meta = {"format": POLICY_FORMAT, "method": method, "config": config, **(extra or {})}
    with open(os.path.join(directory, PARAMS_FILE), "wb") as f:
        f.write(serialization.to_bytes(jax.device_get(params)))
    with open(os.path.join(directory, POLICY_FILE), "w", encoding="utf-8") as f:
        json.dump(meta, f, indent=1)
    return directory


def read_policy(directory: str | os.PathLike) -> tuple[dict, bytes]:
    """``(meta, params_bytes)`` of a policy directory; ``ValueError`` when it is not one."""
    directory = os.fspath(directory)
    meta_path = os.path.join(directory, POLICY_FILE)
    params_path = os.path.join(directory, PARAMS_FILE)
    if not os.path.isdir(directory):
        raise ValueError(f"{directory}: no such policy directory")
    if not (os.path.isfile(meta_path) and os.path.isfile(params_path)):
        raise ValueError(f"{directory} is not a jaxpark policy: it needs {POLICY_FILE} and {PARAMS_FILE} "
                         f"(written by python -m jaxpark.train into OUT/policy)")
    try:
        with open(meta_path, encoding="utf-8") as f:
            meta = json.load(f)
    except json.JSONDecodeError as e:
        raise ValueError(f"{meta_path}: not valid JSON: {e}") from None
    if not isinstance(meta, dict) or meta.get("format") != POLICY_FORMAT:
        raise ValueError(f"{meta_path}: not a {POLICY_FORMAT} file (format={meta.get('format') if isinstance(meta, dict) else None!r})")
    with open(params_path, "rb") as f:
        return meta, f.read()
