"""The decision loop: policy -> safety shield -> the action held for ``repeat`` steps, written once.

Everything that drives a car through the simulator goes through :func:`drive`: the trainer's
collection (via :mod:`jaxpark.autoreset`), its evaluation (:func:`evaluate_fresh`), the
demonstration tracker, ``evaluate``, ``plan``, ``render`` and Table II (via
:func:`run_episode`, :func:`make_rollout` and :func:`rollout_cases`). So a policy is judged
exactly as it was trained, and ``evaluate --cases F`` and ``plan`` drive every case with the
same key through the same loop. They agree case for case up to rounding: a vmapped batch
(``evaluate``) and one case per call (``plan``) are different XLA programs whose floats may
differ in the last bits, and a case that parks at the time limit can end either way
(``sac_mixed`` on ``cases/mixed.json``: mixed-014 parks at step 995 of 1000 one case at a time,
and times out in the batch of 20).

One *decision*, from a running state::

    action = act(state)                                    # f32[2], e.g. policy(state.obs)
    action = back_off(action) while the car backs off      # when params.shield_recover
    action' = shield(state, action)                        # when params.shield (jaxpark.shield)
    actions = finish(state) if a clear path exists else action'   # when params.finish (jaxpark.finish)
    repeat x env.advance(actions[k])                       # stops at the first done step
    observe with key fold_in(state.key, state.info["steps"])

``reward`` is the sum over the held steps, ``info`` that of the last one (``steps`` counts every
``dt``). The observation's key depends only on the state's own key and its step count, so an
episode's noise is the same whichever loop runs it.
"""

from __future__ import annotations

import time
from typing import Any, Callable, Iterator, NamedTuple, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from jaxpark import sharding
from jaxpark.cases import Case, common_capacity, pad_case, stack_cases
from jaxpark.env import EnvParams, State, advance, observe_state, reset_env, reset_to
from jaxpark.finish import plan_finish
from jaxpark.guide import guide_decision, guide_record
from jaxpark.pedestrians import Pedestrians
from jaxpark.shield import back_off, recovery, shield_action
from jaxpark.trajectory import Trajectory

#: The vehicle fields recorded every ``dt`` (a pose row of :class:`Episode`).
POSE_FIELDS = ("x", "y", "yaw", "v", "steer")


def shielded_action(params: EnvParams, state: State, action, repeat: int = 1):
    """``(action, shielded)``: the action the car drives for the next ``repeat`` steps. With
    ``params.shield`` the safety shield (:mod:`jaxpark.shield`) may replace it by a brake (on
    the commanded steering if braking along it is clear, else on the current one) or, with
    ``shield_substitute="nearest"``, by the nearest safe action, judging from the speed,
    steering and LiDAR ranges of ``state`` (with ``params.shield_map`` also from its pose in the
    lot's static map); otherwise it is ``action``."""
    if not params.shield:
        return action, jnp.zeros((), bool)
    car, vehicle = state.case.car, state.vehicle
    ranges = state.info["lidar"][::params.scan_rays // params.shield_scan]
    static_map = pedestrians = None
    if params.shield_map:  # the lot's map too: what the finish and Hybrid A* plan on
        static_map = state.case.static_map(state.box_trig)
        if state.moving.shape[0]:  # and its pedestrians, predicted as the finish predicts them
            pedestrians = Pedestrians.of(state)
    return shield_action(car, vehicle.v, ranges, action,
                         lidar_range=params.lidar_range, max_speed=params.max_speed, max_accel=params.max_accel,
                         dt=params.dt, margin=params.shield_margin, gap=params.shield_gap, repeat=repeat,
                         steer=vehicle.steer / car.max_steer, substitute=params.shield_substitute,
                         pose=jnp.stack([vehicle.x, vehicle.y, vehicle.yaw]), static_map=static_map,
                         pedestrians=pedestrians, brake_steps=params.brake_steps)


def _pose(state: State):
    v = state.vehicle
    return jnp.stack([getattr(v, f) for f in POSE_FIELDS])


def drive_recorded(params: EnvParams, state: State, action, repeat: int = 1):
    """:func:`drive`, also returning the pose after each held step: ``(state, poses f32[repeat,
    5], taken bool[repeat])``; ``taken[k]`` is False for the steps after the episode ended."""
    action = jnp.asarray(action, jnp.float32)
    backed_off = jnp.zeros((), bool)
    if params.shield_recover:  # a car the shield kept stopping backs off (jaxpark.shield, point 7)
        backed_off = state.info["backing"] > 0
        action = jnp.where(backed_off, back_off(action), action)
    guided = jnp.zeros((), bool)
    if params.guide:  # from its params.guide-th back-off on, the car follows the lattice for a while (jaxpark.guide)
        state, move = guide_decision(params, state, repeat)
        guided = move.found
        action = jnp.where(guided, move.action, action)
    if params.finish:  # a clear Reeds-Shepp path to the spot takes the decision over
        plan = plan_finish(params, state, repeat)
        finishing = plan.found
        # The shield judges the policy's action only when the finish does not drive (a real
        # branch when one lot is driven; under vmap both sides run).
        action, shielded = jax.lax.cond(
            finishing, lambda: (action, jnp.zeros((), bool)),
            lambda: tuple(jnp.asarray(x, t) for x, t in zip(shielded_action(params, state, action, repeat),
                                                             (jnp.float32, bool))))
        actions = jnp.where(finishing, plan.actions, jnp.broadcast_to(action, (repeat, 2)))
    else:
        action, shielded = shielded_action(params, state, action, repeat)
        actions = jnp.broadcast_to(action, (repeat, 2))
        finishing = jnp.zeros((), bool)
    first = advance(params, state, actions[0])
    poses, taken = _pose(first)[None], jnp.ones((1,), bool)
    if repeat > 1:
        def one(st, act):
            nxt = advance(params, st, act)
            nxt = nxt.replace(reward=st.reward + nxt.reward)
            nxt = jax.tree_util.tree_map(lambda a, b: jnp.where(st.done, b, a), nxt, st)
            return nxt, (_pose(nxt), ~st.done)

        first, (more, more_taken) = jax.lax.scan(one, first, actions[1:])
        poses, taken = jnp.concatenate([poses, more]), jnp.concatenate([taken, more_taken])
    reward = first.reward - params.reward.shield * shielded
    info = {**first.info, "shielded": shielded, "finishing": finishing, "action": actions[0].astype(jnp.float32)}
    if params.shield_recover:
        info["blocked"], info["backing"] = recovery(params.shield_recover, state.info["blocked"],
                                                    state.info["backing"], shielded)
        info["backed_off"] = backed_off & ~finishing & ~guided   # where the finish or the guide drove, it drove
        started = (info["backing"] > 0) & (state.info["backing"] == 0)
        info["backoffs"] = state.info["backoffs"] + started
        info["since_backoff"] = jnp.where(started, 0, state.info["since_backoff"] + 1)
    if params.guide:  # the move being driven, how much of it is left, the lattice as the guide raised it
        info.update(guide_record(move, state, first, finishing))
        first = first.replace(guide=move.value)
    first = first.replace(reward=reward.astype(jnp.float32), info=info)
    return first, poses, taken


def drive(params: EnvParams, state: State, action, repeat: int = 1) -> State:
    """One decision of a running episode: the shield's verdict on ``action`` (``f32[2]``), then
    up to ``repeat`` (static) ``dt`` steps under it, stopping at the first done step. With
    ``params.finish`` a clear Reeds-Shepp path to the spot (:mod:`jaxpark.finish`) drives the
    steps instead (``info["finishing"]``); with ``params.shield_recover`` a car the shield kept
    stopping backs off (``info["backed_off"]``, :func:`jaxpark.shield.recovery`). ``reward`` is
    the sum of the steps' rewards less ``reward.shield`` when the shield acted
    (``info["shielded"]``); ``obs`` is not updated (see the module docstring)."""
    return drive_recorded(params, state, action, repeat)[0]


def decision_key(state: State):
    """The sensor-noise key of the observation after a decision taken from ``state``."""
    return jax.random.fold_in(state.key, state.info["steps"])


class Episode(NamedTuple):
    """What :func:`run_episode` returns. ``poses`` and ``transitions`` are None unless asked for."""

    final: State                 # the state the episode ended in (or the cap's)
    ret: jnp.ndarray             # f32[]: the episode's return
    poses: Any = None            # f32[max_steps + 1, 5]: x, y, yaw, v, steer every dt, the start first
    transitions: Any = None      # dict of per-decision arrays (see run_episode)


def run_episode(params: EnvParams, act: Callable, state: State, repeat: int = 1, max_steps: int | None = None,
                poses: bool = False, transitions: bool = False) -> Episode:
    """Drives ``act`` (``State -> f32[2]``, traceable; a learned policy is
    ``lambda s: policy(s.obs)``) from ``state`` until the episode ends or ``max_steps`` (static,
    default ``params.max_steps``) steps have passed; no auto-reset. A ``lax.while_loop`` over
    decisions, so a short episode costs only its own steps; under ``jax.vmap`` the loop runs
    until the longest episode ends and finished ones are frozen.

    ``poses=True`` records the pose every ``dt`` (``Episode.poses``, valid up to index
    ``final.info["steps"]``). ``transitions=True`` records every decision (arrays of
    ``ceil(max_steps / repeat)`` rows): ``obs``, ``action`` (as ``act`` gave it), ``reward``,
    ``next_obs``, ``terminated``, ``valid`` (the row holds a decision) and ``pose`` (the
    vehicle's ``x, y, yaw, v, steer`` before it).
    """
    if max_steps is None:
        max_steps = int(params.max_steps)
    else:  # a shorter cap truncates the episode there, as the env's own max_steps would
        max_steps = int(max_steps)
        params = params.replace(max_steps=jnp.minimum(params.max_steps, max_steps))
    n_decisions = -(-max_steps // repeat)
    rows = jnp.zeros((max_steps + 1, len(POSE_FIELDS)), jnp.float32).at[0].set(_pose(state)) if poses else None
    trans = None
    if transitions:
        example = {"obs": state.obs, "action": jnp.zeros((2,), jnp.float32), "reward": state.reward,
                   "next_obs": state.obs, "terminated": state.done, "valid": state.done, "pose": _pose(state)}
        trans = jax.tree_util.tree_map(lambda a: jnp.zeros((n_decisions,) + a.shape, a.dtype), example)

    def running(carry):
        st = carry[0]
        return (st.info["steps"] < max_steps) & ~st.done

    def body(carry):
        st, d, ret, rows, trans = carry
        action = jnp.asarray(act(st), jnp.float32)
        nxt, stepped, taken = drive_recorded(params, st, action, repeat)
        nxt = observe_state(params, nxt, decision_key(st))
        if rows is not None:
            index = st.info["steps"] + 1 + jnp.arange(repeat)
            index = jnp.where(taken & (index <= max_steps), index, max_steps + 1)
            rows = rows.at[index].set(stepped, mode="drop")
        if trans is not None:
            row = {"obs": st.obs, "action": action, "reward": nxt.reward, "next_obs": nxt.obs,
                   "terminated": nxt.info["terminated"], "valid": jnp.ones((), bool), "pose": _pose(st)}
            trans = jax.tree_util.tree_map(lambda buf, x: buf.at[d].set(x), trans, row)
        return nxt, d + 1, ret + nxt.reward, rows, trans

    init = (state, jnp.zeros((), jnp.int32), jnp.zeros((), jnp.float32), rows, trans)
    final, _, ret, rows, trans = jax.lax.while_loop(running, body, init)
    return Episode(final=final, ret=ret, poses=rows, transitions=trans)


def summarize(final: State, ret) -> dict:
    """Means over a batch of ended episodes: ``strict_success``, ``loose_success``,
    ``collision_rate``, ``return`` and ``mean_steps`` (``f32[]`` each)."""
    f = lambda x: jnp.mean(jnp.asarray(x, jnp.float32))
    info = final.info
    return {"strict_success": f(info["success"]), "loose_success": f(info["loose_success"]),
            "collision_rate": f(info["collision"]), "return": f(ret), "mean_steps": f(info["steps"])}


def evaluate_fresh(params: EnvParams, policy: Callable, repeat: int, n_episodes: int, mesh=None) -> Callable:
    """A jitted ``(policy_params, key) -> metrics`` (:func:`summarize`): the deterministic
    ``policy(policy_params, obs)`` on ``n_episodes`` fresh lots (``reset_env`` of
    ``split(key, n_episodes)``, the scenario's own starts), each run to its end; the lots split
    over ``mesh`` when one is given (:mod:`jaxpark.sharding`)."""
    def evaluate(policy_params, key):
        states = jax.vmap(reset_env, in_axes=(0, None))(jax.random.split(key, n_episodes), params)
        states = sharding.constrain_lots(states, mesh)

        def episodes_of(states, policy_params):
            act = lambda s: policy(policy_params, s.obs)
            return jax.vmap(lambda s: run_episode(params, act, s, repeat))(states)

        episodes = sharding.over_lots(episodes_of, mesh, replicated=(1,))(states, policy_params)
        return summarize(episodes.final, episodes.ret)

    return jax.jit(evaluate)


# ---------------------------------------------------------------------------------------------
# Cases: a policy ``obs -> action`` driven on given lots.

def make_rollout(params: EnvParams, policy: Callable, max_steps: int | None = None, action_repeat: int = 1) -> Callable:
    """A jitted ``(case, key, policy_params=None) -> rows`` that drives ``policy`` on ``case``
    (:func:`jaxpark.env.reset_to` with ``key``) until the episode ends or ``max_steps`` steps,
    without auto-reset, one decision every ``action_repeat`` (static) steps. ``policy`` is
    ``obs f32[D] -> action f32[2]`` (traceable), or ``(policy_params, obs) -> action`` when
    ``policy_params`` (a pytree, e.g. a loaded policy's weights) is passed: the weights are then an
    argument of the compiled program rather than constants in it, so policies of one network in
    one env config run the same program (JAX's persistent compilation cache serves the next one).

    Returns a dict of arrays: ``x, y, yaw, v, steer`` (``f32[max_steps + 1]``, the start first,
    valid up to index ``steps``), ``success``, ``collision``, ``loose_success``, ``steps``.
    ``jax.vmap`` over stacked cases plans a whole file in one call.
    """
    repeat = int(action_repeat)
    if repeat < 1:
        raise ValueError(f"action_repeat must be >= 1, got {action_repeat}")

    def run(case: Case, key, policy_params=None):
        act = (lambda s: policy(s.obs)) if policy_params is None else (lambda s: policy(policy_params, s.obs))
        episode = run_episode(params, act, reset_to(params, case, key), repeat, max_steps, poses=True)
        info = episode.final.info
        return {**{f: episode.poses[:, i] for i, f in enumerate(POSE_FIELDS)}, "success": info["success"],
                "collision": info["collision"], "loose_success": info["loose_success"], "steps": info["steps"]}

    return jax.jit(run)


def policy_runner(policy) -> tuple[Callable, Any]:
    """``(fn, policy_params)`` that drive ``policy`` (anything with ``act(obs)``) through
    :func:`rollout_cases`: a loaded policy's ``apply`` and weights (:class:`jaxpark.policies.
    LoadedPolicy`), so its weights are an argument of the compiled rollout; otherwise
    ``(policy.act, None)``."""
    if callable(getattr(policy, "apply", None)) and getattr(policy, "params", None) is not None:
        return policy.apply, policy.params
    return policy.act, None


def trajectory_from_rollout(rows: dict, dt: float, method: str, time_s: float = 0.0) -> Trajectory:
    """Cuts a rollout (one case, see :func:`make_rollout`) at its end and wraps it."""
    rows = jax.device_get(rows)
    n = int(rows["steps"]) + 1
    t = np.arange(n) * dt
    return Trajectory(t=t, **{k: rows[k][:n] for k in POSE_FIELDS},
                      success=bool(rows["success"]), collision=bool(rows["collision"]), time_s=time_s,
                      method=method, info={"loose_success": bool(rows["loose_success"]), "steps": int(rows["steps"])})


def rollout(params: EnvParams, policy: Callable, case: Case, key=None, method: str = "policy",
            max_steps: int | None = None, runner: Callable | None = None) -> Trajectory:
    """Drives ``policy`` on ``case`` and returns the :class:`Trajectory`; ``time_s`` is the wall
    time of the (already compiled, when ``runner`` is reused) rollout."""
    runner = runner or make_rollout(params, policy, max_steps)
    key = jax.random.key(0) if key is None else key
    start = time.perf_counter()
    rows = jax.block_until_ready(runner(case.strip(), key))
    return trajectory_from_rollout(rows, float(params.dt), method, time.perf_counter() - start)


def case_keys(seed: int, n: int):
    """The sensor-noise keys of ``n`` cases: case ``i`` is driven with ``split(PRNGKey(seed), n)[i]``
    by every command (``evaluate``, ``plan``, ``render``, Table II)."""
    return jax.random.split(jax.random.PRNGKey(seed), n)


def _vmap_lots(fn: Callable, n: int, shared: int = 0) -> Callable:
    """``jax.vmap(fn)`` over ``n`` lots, its last ``shared`` arguments the same for every lot; for
    one lot ``fn`` itself under a leading axis of 1, so that its ``lax.cond`` branches stay real
    branches (the finish's search, the shield) instead of both running, as they do under ``vmap``."""
    if n > 1:
        return lambda *args: jax.vmap(fn, in_axes=(0,) * (len(args) - shared) + (None,) * shared)(*args)

    def one_lot(*args):
        lots, rest = args[:len(args) - shared], args[len(args) - shared:]
        one = fn(*jax.tree_util.tree_map(lambda x: x[0], lots), *rest)
        return jax.tree_util.tree_map(lambda x: x[None], one)

    return one_lot


def rollout_cases(params: EnvParams, policy: Callable, cases: Sequence[Case], action_repeat: int = 1, seed: int = 0,
                  batch: int = 256, timing: dict | None = None, mesh=None,
                  policy_params=None) -> Iterator[tuple[int, Case, dict]]:
    """Yields ``(index, case, rows)`` for every case: ``rows`` is the case's :func:`make_rollout`
    output (NumPy) plus ``time_s`` (the warm wall time of its batch, divided among its cases),
    with the key of :func:`case_keys`; ``policy`` and ``policy_params`` as in
    :func:`make_rollout` (:func:`policy_runner` gives both for a loaded policy). Cases run
    ``batch`` at a time in one vmapped call (the last batch padded, so one shape compiles;
    ``batch=1`` times every case on its own, without ``vmap``, so its ``lax.cond`` branches are
    real and a case pays only for its own), split over the devices of ``mesh`` (default: all
    local ones, :func:`jaxpark.sharding.local_mesh`; a batch is padded to a multiple of their
    number, the weights are on every device). The rollout is compiled ahead of the first batch,
    so every batch runs once and warm; ``timing`` receives ``compile_s`` (tracing and compiling)
    and ``run_s`` (warm seconds in all)."""
    if batch < 1:
        raise ValueError(f"batch must be >= 1, got {batch}")
    cases = list(cases)
    if not cases:
        return
    mesh = sharding.local_mesh() if mesh is None else mesh
    if min(batch, len(cases)) < sharding.mesh_size(mesh):     # fewer cases than devices: one device
        mesh = sharding.single_device_mesh(mesh)
    capacity = common_capacity(cases)
    padded = [pad_case(c.strip(), *capacity) for c in cases]   # one shape compiles, whatever the batch
    keys = case_keys(seed, len(cases))
    n_dev = sharding.mesh_size(mesh)
    size = -(-min(batch, len(cases)) // n_dev) * n_dev
    if size // n_dev == 1 and params.guide:   # one lot per call: the guide's lattice only where it is due
        params = params.replace(guide_lazy=True)
    rollout_lots = _vmap_lots(make_rollout(params, policy, action_repeat=action_repeat), size // n_dev, shared=1)
    runner = jax.jit(sharding.over_lots(rollout_lots, mesh, replicated=(2,)))
    policy_params = sharding.put_replicated(policy_params, mesh)
    compiled, compile_s, run_s = None, 0.0, 0.0
    for lo in range(0, len(cases), size):
        chunk = cases[lo:lo + size]
        pad = size - len(chunk)          # the padded rows' results are dropped
        stacked = stack_cases(padded[lo:lo + size] + [padded[lo + len(chunk) - 1]] * pad)
        chunk_keys = keys[np.asarray(list(range(lo, lo + len(chunk))) + [lo] * pad)]
        stacked, chunk_keys = sharding.put_lots((stacked, chunk_keys), mesh)
        if compiled is None:             # traced and compiled ahead of the first batch, timed apart
            t = time.perf_counter()
            compiled = runner.lower(stacked, chunk_keys, policy_params).compile()
            compile_s = time.perf_counter() - t
        t = time.perf_counter()
        rows = jax.block_until_ready(compiled(stacked, chunk_keys, policy_params))
        elapsed = time.perf_counter() - t
        run_s += elapsed
        if timing is not None:
            timing.update(compile_s=compile_s, run_s=run_s)
        rows = jax.device_get(rows)
        for i, case in enumerate(chunk):
            yield lo + i, case, {**{k: v[i] for k, v in rows.items()}, "time_s": elapsed / len(chunk)}


__all__ = ["POSE_FIELDS", "shielded_action", "drive", "drive_recorded", "decision_key", "Episode", "run_episode",
           "summarize", "evaluate_fresh", "make_rollout", "policy_runner", "trajectory_from_rollout", "rollout",
           "case_keys", "rollout_cases"]
