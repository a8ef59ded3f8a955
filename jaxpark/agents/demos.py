"""Demonstrations: Hybrid A* plans of random training lots, driven through the env by a tracker.

A demonstration is made in three steps:

1. :func:`plan_references` samples lots from the env's own generator (a key the evaluation never
   uses) and plans each with :func:`jaxpark.planners.hybrid_astar.plan` on the host (~30 ms a
   lot) under a node budget (:func:`planner_config`: ``max_expansions`` only, no clock, so the
   same config plans the same demonstrations on any machine). The planner's trajectory is a
   reference, not yet env experience: it follows exact arcs.
2. :func:`track` drives each lot through the decision loop (:func:`jaxpark.decisions.run_episode`
   with the tracker as the policy; ``jax.vmap`` over lots): at env step ``k`` the tracker picks
   the held action that reaches reference sample ``k + r`` (``r`` the action repeat) along the
   current heading and turns to the chord's heading (plus a small correction of the lateral
   offset). Every transition is therefore a real env transition with its noisy observation and
   reward, shield included. ``quantize`` maps each action onto an action set first (DQN's grid).
3. :func:`demo_transitions` keeps the transitions of the lots the tracker parked (strict success)
   as a flat dict of arrays, the same fields the replay buffer stores.

:func:`plan_demos` does all three for a training config. The trainer
(:mod:`jaxpark.agents.trainer`) mixes a share of demonstration rows into every batch, the
algorithms add an imitation term on them, and the curriculum starts episodes along them.

Why ``curvature_scale = 0.9``: on a full-lock arc the tracker has no steering left to correct
the half-step heading lag of the Euler model and drifts ~6 cm per arc (measured: 75 % of
perpendicular lots parked at 1.0, 100 % at 0.9 with a 5 mm worst tracking error).
"""

from __future__ import annotations

import time
from typing import Callable

import jax
import jax.numpy as jnp
import numpy as np

from flax import struct

from jaxpark import geometry
from jaxpark.agents import replay as rb
from jaxpark.agents.config import DemoConfig, TrainConfig
from jaxpark.cases import Case, stack_cases, unstack_cases
from jaxpark.env import EnvParams, make_params, reset_to, sample_lot
from jaxpark.decisions import run_episode
from jaxpark.vehicle import Car

#: Key salt of the demonstration lots (the evaluation draws from other keys).
DEMO_SALT = 0xDE30


def planner_config(config: DemoConfig = DemoConfig()):
    """The Hybrid A* config of the demonstrations: the node budget ``config.max_expansions`` and
    no clock limit (:func:`jaxpark.planners.hybrid_astar.node_budget_config`), within
    ``config.curvature_scale`` of the curvature limit. It does not wait for the pedestrians
    (``wait_for_moving_s=0``): the tracker drives the path through the simulator, whose
    pedestrians yield, and the shipped policies were trained on demonstrations planned so."""
    from jaxpark.planners.hybrid_astar import node_budget_config

    return node_budget_config(curvature_scale=config.curvature_scale, max_expansions=config.max_expansions,
                              wait_for_moving_s=0.0)


def plan_references(params: EnvParams, n_lots: int, seed: int, planner=None, max_steps: int = 600,
                    progress: Callable | None = None):
    """Plans ``n_lots`` fresh lots of ``params.scenario``.

    ``planner`` is a :class:`~jaxpark.planners.hybrid_astar.HybridAStarConfig` (default:
    :func:`planner_config`). Returns ``(cases, refs, lengths, stats)``: the planned lots (a stacked :class:`Case` of the
    solved ones), ``refs f32[n, max_steps, 4]`` (rear-axle ``x, y, yaw`` and ``steer`` of each
    reference sample, the last sample repeated to the end), ``lengths int32[n]`` and a dict of
    planning statistics. Lots the planner does not solve, or whose plan is longer than
    ``max_steps`` samples, are dropped.
    """
    from jaxpark.planners import hybrid_astar

    if planner is None:
        planner = planner_config()
    if n_lots < 1:
        raise ValueError(f"n_lots must be >= 1, got {n_lots}")
    keys = jax.random.split(jax.random.fold_in(jax.random.PRNGKey(seed), DEMO_SALT), n_lots)
    batch = jax.device_get(jax.jit(jax.vmap(sample_lot, in_axes=(None, 0)))(params, keys))
    lots = unstack_cases(batch, scenario=params.scenario)
    max_steps = min(max_steps, int(params.max_steps))  # a longer plan could not park before truncation
    kept, refs, lengths, times = [], [], [], []
    unsolved = too_long = 0
    t0 = time.perf_counter()
    for i, case in enumerate(lots):
        traj = hybrid_astar.plan(case, planner)
        times.append(traj.time_s)
        if progress is not None:
            progress(i + 1, n_lots)
        if not traj.success:
            unsolved += 1
            continue
        if len(traj) > max_steps:
            too_long += 1
            continue
        ref = np.stack([traj.x, traj.y, traj.yaw, traj.steer], axis=1)
        pad = np.repeat(ref[-1:], max_steps - len(ref), axis=0)
        kept.append(case)
        refs.append(np.concatenate([ref, pad]).astype(np.float32))
        lengths.append(len(traj))
    if not kept:
        raise RuntimeError(f"Hybrid A* solved none of the {n_lots} demonstration lots of {params.scenario!r}")
    stats = {"lots": n_lots, "planned": len(kept), "unsolved": unsolved, "too_long": too_long,
             "plan_s": time.perf_counter() - t0, "median_plan_ms": 1e3 * float(np.median(times))}
    return stack_cases(kept), np.stack(refs), np.asarray(lengths, np.int32), stats


def tracker_action(car, vehicle, target, after, dt, max_speed, max_accel, lateral_gain: float = 0.3,
                   repeat: int = 1):
    """The action ``f32[2]`` that, held for ``repeat`` env steps, drives ``vehicle`` to the
    reference sample ``target`` (``x, y, yaw, steer``), ``after`` being the sample that follows it.

    Throttle: the constant acceleration ``u`` that covers the distance ``D`` to ``target`` along
    the heading in ``k = repeat`` steps, ``D = k v dt + u a_max dt^2 k (k + 1) / 2`` (the env
    updates the speed before the position); steering: the constant curvature that turns the car
    over the distance those ``k`` steps drive. The env moves the car along its *old* heading, so
    the heading it turns to is the direction of the next chord (``target -> after``: the mean of
    their headings), not ``target``'s own heading; steering to the reference headings would drift
    off an arc by about one step length.
    """
    c, s = jnp.cos(vehicle.yaw), jnp.sin(vehicle.yaw)
    dx, dy = target[0] - vehicle.x, target[1] - vehicle.y
    along, lateral = dx * c + dy * s, -dx * s + dy * c
    along = jnp.clip(along, -repeat * max_speed * dt, repeat * max_speed * dt)
    ramp = max_accel * dt * dt * repeat * (repeat + 1) / 2
    throttle = jnp.clip((along - repeat * vehicle.v * dt) / ramp, -1.0, 1.0)
    speeds = jnp.clip(vehicle.v + throttle * max_accel * dt * jnp.arange(1, repeat + 1), -max_speed, max_speed)
    travel = jnp.sum(speeds) * dt
    chord = target[2] + 0.5 * geometry.wrap_angle(after[2] - target[2])
    turn = geometry.wrap_angle(chord - vehicle.yaw) + lateral_gain * lateral * jnp.sign(travel)
    moving = jnp.abs(travel) > 1e-4
    steer = jnp.where(moving, jnp.arctan(car.wheelbase * turn / jnp.where(moving, travel, 1.0)), target[3])
    return jnp.stack([jnp.clip(steer / car.max_steer, -1.0, 1.0), throttle])


def track(params: EnvParams, case: Case, ref, length, key, max_steps: int, quantize: Callable | None = None,
          repeat: int = 1):
    """Drives one lot along its reference through the decision loop
    (:func:`jaxpark.decisions.run_episode`, the tracker as the policy, each action held ``repeat``
    env steps as ``TrainConfig.action_repeat``) for at most ``max_steps`` env steps.

    Returns ``(transitions, success)``: the episode's per-decision arrays (``obs``, ``action`` as
    applied (quantized), ``reward`` summed over the held steps, ``next_obs``, ``terminated``,
    ``valid``: the row holds a decision, ``pose``: the vehicle's ``x, y, yaw, v, steer`` before
    it) and whether it parked (strict).
    """
    def act(st):
        i = st.info["steps"]
        target, after = ref[jnp.minimum(i + repeat, length - 1)], ref[jnp.minimum(i + repeat + 1, length - 1)]
        action = tracker_action(st.case.car, st.vehicle, target, after, params.dt, params.max_speed, params.max_accel,
                                repeat=repeat)
        return action if quantize is None else quantize(action)

    episode = run_episode(params, act, reset_to(params, case, key), repeat, max_steps, transitions=True)
    return episode.transitions, episode.final.info["success"]


def demo_transitions(params: EnvParams, n_lots: int, seed: int, planner=None, max_steps: int = 600,
                     quantize: Callable | None = None, progress: Callable | None = None, repeat: int = 1):
    """Demonstration transitions of the parked lots: ``(data, lots, stats)``.

    ``data`` maps ``obs f32[M, D]``, ``action f32[M, 2]``, ``reward f32[M]``, ``next_obs``,
    ``terminated bool[M]``, ``valid bool[M]`` (all True), ``pose f32[M, 5]`` and ``lot int32[M]``
    (index into ``lots``, the stacked parked cases, NumPy) over the ``M`` transitions of the lots
    that the tracker parked; ``stats`` adds the tracking success to the planning statistics.
    """
    cases, refs, lengths, stats = plan_references(params, n_lots, seed, planner, max_steps, progress)
    n_steps = repeat * -(-(int(lengths.max()) + 20) // repeat)   # env steps: the longest plan and 2 s
    keys = jax.random.split(jax.random.PRNGKey(seed + 1), len(lengths))
    run = jax.jit(jax.vmap(lambda c, r, l, k: track(params, c, r, l, k, n_steps, quantize, repeat)))
    rows, success = jax.device_get(run(cases, jnp.asarray(refs), jnp.asarray(lengths), keys))
    keep = rows["valid"] & success[:, None]
    data = {k: v[keep] for k, v in rows.items()}
    stats = {**stats, "parked": int(success.sum()), "transitions": int(keep.sum()),
             "mean_steps": float(keep.sum() / max(int(success.sum()), 1))}
    if stats["parked"] == 0:
        raise RuntimeError(f"the tracker parked none of the {len(lengths)} planned lots of {params.scenario!r}")
    parked = np.flatnonzero(success)
    data["lot"] = np.repeat(np.arange(len(parked), dtype=np.int32), keep[parked].sum(axis=1))
    lots = jax.tree_util.tree_map(lambda a: np.asarray(a)[parked], jax.device_get(cases))
    return data, lots, stats


@struct.dataclass
class Demos:
    """A fixed demonstration set: its transitions (a full :class:`ReplayBuffer` of the fields the
    trainer's buffer stores) and, for curriculum starts, the parked lots with the vehicle state of
    every row (``pose f32[M, 5]``), each lot's first row and row count."""

    buffer: rb.ReplayBuffer
    pose: jnp.ndarray        # f32[M, 5]: x, y, yaw, v, steer before each transition
    cases: Case              # [K] the demonstration lots
    first: jnp.ndarray       # int32[K]: first row of each lot
    count: jnp.ndarray       # int32[K]: rows of each lot


def build_demos(params: EnvParams, config: DemoConfig, stored_action: Callable | None = None,
                quantize: Callable | None = None, obs_dtype="float16", progress: Callable | None = None,
                repeat: int = 1):
    """A :class:`Demos` for ``config`` and its statistics, tracked with each action held
    ``repeat`` env steps (the agent's ``action_repeat``).

    ``quantize`` maps a tracker action onto the agent's action set before it is applied;
    ``stored_action`` maps the applied action to what the buffer stores (DQN: a grid index).
    """
    data, lots, stats = demo_transitions(params, config.n_lots, config.seed, planner_config(config),
                                         config.max_plan_steps, quantize, progress, repeat)
    action = data["action"] if stored_action is None else np.asarray(stored_action(jnp.asarray(data["action"])))
    rows = {"obs": data["obs"], "action": action, "reward": data["reward"], "next_obs": data["next_obs"],
            "terminated": data["terminated"], "valid": data["valid"]}
    example = jax.tree_util.tree_map(lambda a: a[0], rows)
    dtype = jnp.dtype(obs_dtype)
    buffer = rb.add(rb.init(example, len(data["obs"]), {"obs": dtype, "next_obs": dtype}), rows)
    count = np.bincount(data["lot"], minlength=len(np.asarray(lots.start))).astype(np.int32)
    first = np.concatenate([[0], np.cumsum(count)[:-1]]).astype(np.int32)
    demos = Demos(buffer=buffer, pose=jnp.asarray(data["pose"], jnp.float32),
                  cases=jax.tree_util.tree_map(jnp.asarray, lots), first=jnp.asarray(first), count=jnp.asarray(count))
    return demos, stats


def plan_demos(config: TrainConfig, progress: Callable | None = None):
    """``(Demos, stats)`` of a training config: ``config.demos`` planned on ``config.env``'s lots,
    tracked with its ``action_repeat`` and its algorithm's action set
    (:attr:`~jaxpark.agents.core.Algorithm.demo_actions`); ``progress(done, total)`` after each lot."""
    from jaxpark.agents.core import make_algorithm

    algo = make_algorithm(config)
    quantize, store = algo.demo_actions if algo.demo_actions is not None else (None, None)
    return build_demos(make_params(config.env), config.demos, store, quantize, config.obs_dtype, progress,
                       config.action_repeat)


_CAR_FIELDS = ("length", "width", "wheelbase", "rear_overhang", "max_steer")
_CASE_FIELDS = ("lot", "start", "spot", "obstacles", "obstacle_mask", "moving", "moving_mask")
#: Saved since polygons exist; a file without them holds lots without polygons.
_POLYGON_FIELDS = ("polygons", "polygon_mask")


#: Demo config keys that change what :func:`plan_demos` makes (the others only shape training).
_PLANNING_KEYS = ("n_lots", "seed", "curvature_scale", "max_expansions", "max_plan_steps")
DEMOS_FORMAT = "jaxpark-demos/1"


def demos_binding(config: TrainConfig) -> str:
    """A hash of everything in ``config`` that changes the demonstrations :func:`plan_demos` makes
    (the env, the planning keys of ``demos``, the algorithm's action set, the action repeat, the
    storage dtype): a ``demos.npz`` made for another config does not match it."""
    import hashlib
    import json

    from jaxpark.config import to_dict

    keys = {"format": DEMOS_FORMAT, "env": to_dict(config.env),
            "demos": {k: getattr(config.demos, k) for k in _PLANNING_KEYS},
            "algo": config.algo, "action_repeat": config.action_repeat, "obs_dtype": config.obs_dtype}
    if config.dqn is not None:
        keys["actions"] = [list(config.dqn.steer_bins), list(config.dqn.throttle_bins)]
    return hashlib.sha256(json.dumps(keys, sort_keys=True, default=str).encode()).hexdigest()


def save_demos(path, demos: Demos, binding: str | None = None) -> None:
    """Writes ``demos`` to an ``.npz`` file atomically (whole or absent; a failure is a
    :class:`~jaxpark.fileio.WriteError`); ``binding`` (:func:`demos_binding` of the config that
    made them) is stored with them, so a resumed run reuses them only for the same config."""
    from jaxpark.fileio import atomic_write

    host = jax.device_get(demos)
    arrays = {f"buffer.{k}": v for k, v in host.buffer.data.items()}
    arrays.update({"pose": host.pose, "first": host.first, "count": host.count})
    arrays.update({f"car.{f}": getattr(host.cases.car, f) for f in _CAR_FIELDS})
    arrays.update({f"cases.{f}": getattr(host.cases, f) for f in _CASE_FIELDS + _POLYGON_FIELDS})
    if binding is not None:
        arrays["binding"] = np.asarray(binding)
    with atomic_write(path, "wb") as f:
        np.savez(f, **arrays)


def _damage(error: BaseException) -> str:
    text = str(error).strip().splitlines()[0] if str(error).strip() else type(error).__name__
    return f"truncated or corrupt: {text[:120]}"


def load_demos(path, binding: str | None = None) -> Demos:
    """Reads a file written by :func:`save_demos`. A ``ValueError`` (one line naming the file)
    when it is damaged or lacks a field, or, with ``binding``, when it was made for another
    config (or stores no binding)."""
    try:
        with np.load(path) as z:
            arrays = {k: np.asarray(z[k]) for k in z.files}
    except FileNotFoundError:
        raise ValueError(f"{path}: no such demonstration file") from None
    except Exception as e:  # noqa: BLE001 - zipfile/numpy raise many types on a damaged file
        raise ValueError(f"{path}: unreadable ({_damage(e)})") from None
    if binding is not None:
        stored = str(arrays["binding"]) if "binding" in arrays else None
        if stored is None:
            raise ValueError(f"{path}: records no config binding (written before demonstrations were bound "
                             f"to their config), so it may belong to another config")
        if stored != binding:
            raise ValueError(f"{path}: made for another config (its env, demos or action keys differ)")
    arrays.pop("binding", None)
    need = ["pose", "first", "count", *(f"car.{f}" for f in _CAR_FIELDS), *(f"cases.{f}" for f in _CASE_FIELDS)]
    missing = [k for k in need if k not in arrays]
    if missing or "buffer.obs" not in arrays:
        raise ValueError(f"{path}: not a jaxpark demonstration file (missing {', '.join(missing or ['buffer.obs'])})")
    arrays = {k: jnp.asarray(v) for k, v in arrays.items()}
    data = {k[len("buffer."):]: v for k, v in arrays.items() if k.startswith("buffer.")}
    rows = int(data["obs"].shape[0])
    if any(int(v.shape[0]) != rows for v in data.values()) or int(arrays["pose"].shape[0]) != rows:
        raise ValueError(f"{path}: not a jaxpark demonstration file (its arrays disagree in length)")
    buffer = rb.ReplayBuffer(data=data, pos=jnp.zeros((), jnp.int32), size=jnp.asarray(rows, jnp.int32), capacity=rows)
    car = Car(**{f: arrays[f"car.{f}"] for f in _CAR_FIELDS})
    fields = {f: arrays[f"cases.{f}"] for f in _CASE_FIELDS}
    n = len(fields["start"])
    fields["polygons"] = arrays.get("cases.polygons", np.zeros((n, 0, 4, 2), np.float32))
    fields["polygon_mask"] = arrays.get("cases.polygon_mask", np.zeros((n, 0), bool))
    cases = Case(car=car, **fields)
    return Demos(buffer=buffer, pose=arrays["pose"], cases=cases, first=arrays["first"], count=arrays["count"])


def demo_start(demos: Demos, key, level):
    """``(case, vehicle pose f32[5])``: a random demonstration lot started ``U * level`` of the
    way back from the end of its demonstration (level 0: its last state, 1: anywhere)."""
    k_lot, k_back = jax.random.split(key)
    j = jax.random.randint(k_lot, (), 0, demos.first.shape[0])
    count = demos.count[j]
    back = jnp.floor(jax.random.uniform(k_back) * level * count).astype(jnp.int32)
    row = demos.first[j] + jnp.clip(count - 1 - back, 0, count - 1)
    case = jax.tree_util.tree_map(lambda a: a[j], demos.cases)
    return case, demos.pose[row]


__all__ = ["planner_config", "plan_references", "tracker_action", "track", "demo_transitions", "Demos", "build_demos",
           "plan_demos", "demo_start", "save_demos", "load_demos", "demos_binding", "DEMO_SALT"]
