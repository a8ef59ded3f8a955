"""Checks that need several JAX devices, run in a subprocess by ``tests/test_devices.py``.

``python tests/multidevice.py [ALGO ...]`` (default ``sac``; ``sac ddqn`` for both) with
``XLA_FLAGS=--xla_force_host_platform_device_count=4`` prints one JSON line of measurements (the
test asserts on them):

- ``agreement``: the same config trained on 1 and on 4 devices, chunk by chunk for 104 iterations
  of 4 gradient steps: the losses of every chunk, the final parameters, the episode counters;
- ``checkpoints`` (with SAC): a run checkpointed on 4 devices and resumed on 1 (and the other way
  round) against the uninterrupted run on one device;
- ``rollouts`` (with SAC): the trained policy on 8 fresh lots through
  :func:`jaxpark.decisions.rollout_cases`, its lots split over the 4 devices (its weights an
  argument, on every device) and on one device.
"""

from __future__ import annotations

import dataclasses
import json
import sys
import tempfile

import jax
import numpy as np

from jaxpark import sharding
from jaxpark.agents import trainer as tr
from jaxpark.agents.config import CurriculumConfig, DQNConfig, TrainConfig
from jaxpark.checkpoint import Checkpointer
from jaxpark.env import EnvConfig

#: 8 lots, batches of 16, 4 gradient steps per collection step: 26 chunks of 4 iterations after
#: learning starts = 104 gradient steps.
BASE = TrainConfig(hidden=(32, 32), num_envs=8, batch_size=16, buffer_size=1024, learning_starts=32,
                   updates_per_step=4, log_every=32, eval_episodes=8, total_steps=32 * 27,
                   env=EnvConfig(n_rays=8, grid_size=4, max_steps=40),
                   curriculum=CurriculumConfig(walk_min=1.0, walk_max=3.0))


def _configs():
    return {"sac": BASE,
            "ddqn": dataclasses.replace(BASE, algo="ddqn", sac=None, dqn=DQNConfig(eps_decay_steps=400, target_period=20))}


def _leaves(tree) -> list[np.ndarray]:
    return [np.asarray(x, np.float64) for x in jax.tree_util.tree_leaves(sharding.to_host(tree))]


def _gap(a, b) -> float:
    """The largest absolute difference between two pytrees of arrays, relative to the scale of ``a``."""
    la, lb = _leaves(a), _leaves(b)
    scale = max(max(float(np.max(np.abs(x))) for x in la if x.size), 1e-6)
    return max(float(np.max(np.abs(x - y))) for x, y in zip(la, lb) if x.size) / scale


def _train(trainer, ts, chunks: int):
    losses = []
    for _ in range(chunks):
        ts, m = trainer.train_chunk(ts, trainer.iters_per_chunk)
        losses.append({k: float(v) for k, v in m.items()})
    return ts, losses


def agreement(algos: list[str], trainers: dict) -> dict:
    out = {}
    for name in algos:
        cfg = _configs()[name]
        runs = {}
        for n in (1, 4):
            trainer = trainers.setdefault((name, n), tr.make_trainer(dataclasses.replace(cfg, devices=n)))
            chunks = cfg.total_steps // (trainer.iters_per_chunk * cfg.num_envs)
            ts, losses = _train(trainer, trainer.init(jax.random.PRNGKey(0)), chunks)
            runs[n] = (trainer, ts, losses)
        (t1, one, l1), (t4, four, l4) = runs[1], runs[4]
        loss_gap = max(abs(a[k] - b[k]) / max(abs(a[k]), 1e-3) for a, b in zip(l1, l4) for k in a if k.endswith("loss"))
        learning_iters = (int(one.step) - cfg.learning_starts) // cfg.num_envs
        evals = [float(t.evaluate(t.algo.export(s.agent), jax.random.PRNGKey(9))["strict_success"])
                 for t, s in ((t1, one), (t4, four))]
        out[name] = {
            "devices": [sharding.mesh_size(t1.mesh), sharding.mesh_size(t4.mesh)],
            "lots_on": len(four.env_states.obs.sharding.device_set),
            "lot_shard_rows": int(four.env_states.obs.addressable_shards[0].data.shape[0]),
            "params_replicated": bool(jax.tree_util.tree_leaves(four.agent)[0].sharding.is_fully_replicated),
            "chunks": len(l1), "grad_steps": learning_iters * cfg.updates_per_step, "steps": [int(one.step), int(four.step)],
            "max_loss_gap": loss_gap, "param_gap": _gap(one.agent, four.agent),
            "episodes": [float(one.stats["episodes"]), float(four.stats["episodes"])],
            "success": [float(one.stats["success"]), float(four.stats["success"])], "eval_strict": evals,
        }
    return out


def checkpoints(trainers: dict) -> dict:
    """SAC: 6 chunks on one device, against 3 on ``a`` devices, a checkpoint, 3 more on ``b``."""
    cfg = _configs()["sac"]
    for n in (1, 4):
        trainers.setdefault(("sac", n), tr.make_trainer(dataclasses.replace(cfg, devices=n)))
    first = trainers[("sac", 1)]
    whole, _ = _train(first, first.init(jax.random.PRNGKey(0)), 6)
    out = {}
    for a, b in ((4, 1), (1, 4)):
        ta, tb = trainers[("sac", a)], trainers[("sac", b)]
        ts, _ = _train(ta, ta.init(jax.random.PRNGKey(0)), 3)
        with tempfile.TemporaryDirectory() as d:
            ck = Checkpointer(d, keep=1)
            ck.save(int(ts.step), sharding.to_host(ts))
            back = ck.restore(jax.eval_shape(tb.init, jax.random.PRNGKey(0)))
        exact = _gap(ts, back) == 0.0
        resumed, _ = _train(tb, back, 3)
        out[f"{a}->{b}"] = {"restored_exactly": exact, "step": int(resumed.step),
                            "lots_on": len(resumed.env_states.obs.sharding.device_set),
                            "param_gap": _gap(whole.agent, resumed.agent),
                            "buffer_gap": _gap(whole.buffer.data["reward"], resumed.buffer.data["reward"])}
    return out


def rollouts(trainers: dict) -> dict:
    """The trained SAC policy driven on 8 fresh lots, split over 4 devices and on 1."""
    import jaxpark
    from jaxpark import decisions

    trainer = trainers[("sac", 1)]
    ts, _ = _train(trainer, trainer.init(jax.random.PRNGKey(0)), 6)
    weights = trainer.algo.export(ts.agent)
    cases = jaxpark.sample_cases("perpendicular", 8, seed=3)
    runs = {}
    for n, mesh in ((4, sharding.local_mesh()), (1, sharding.single_device_mesh(sharding.local_mesh()))):
        rows = [r for _, _, r in decisions.rollout_cases(trainer.params, trainer.algo.policy, cases,
                                                         trainer.config.action_repeat, seed=0, batch=8, mesh=mesh,
                                                         policy_params=weights)]
        runs[n] = {"devices": sharding.mesh_size(mesh), "steps": [int(r["steps"]) for r in rows],
                   "success": [bool(r["success"]) for r in rows], "x": np.stack([r["x"] for r in rows])}
    return {"devices": [runs[4]["devices"], runs[1]["devices"]], "steps": [runs[4]["steps"], runs[1]["steps"]],
            "success": [runs[4]["success"], runs[1]["success"]],
            "max_x_gap": float(np.max(np.abs(runs[4]["x"] - runs[1]["x"])))}


if __name__ == "__main__":
    algos = sys.argv[1:] or ["sac"]
    trainers: dict = {}
    result = {"devices": jax.device_count(), "agreement": agreement(algos, trainers)}
    if "sac" in algos:
        result["checkpoints"] = checkpoints(trainers)
        result["rollouts"] = rollouts(trainers)
    print(json.dumps(result))
