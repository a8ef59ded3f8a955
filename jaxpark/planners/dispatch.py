"""One planner interface for every method: Hybrid A* and the learned policies plan cases alike.

>>> planner = make_planner("sac", policy="policies/sac_perpendicular", seed=0)
>>> for case, traj in zip(cases, planner.plan(cases)):     # one Trajectory per case, in order
...     traj.time_s                                        # that case's planning wall time (s)
>>> planner.compile_s                                      # the one-time cost before the first case
>>> hybrid = make_planner("sac", policy="policies/sac_mixed", fallback="hybrid_astar")

``python -m jaxpark.plan``, ``python -m jaxpark.render`` and ``benchmarks/plan_time.py`` all plan
through this module. A learned policy is driven by the one decision loop,
:func:`jaxpark.decisions.rollout_cases`, with the per-case noise keys of ``evaluate``, one case per
call so that each case is timed on its own: ``plan`` and ``evaluate --cases`` give the same
outcome for every case with the same seed.

A learned method with ``fallback="hybrid_astar"`` is the hybrid planner (:func:`fallback_planner`):
the policy plans every case, and a case its rollout does not park (the simulator's strict
success) is planned again by Hybrid A*, whose trajectory is returned, timed as both together;
one it parks only with more than ``DITHER_SHIFTS`` gear shifts is planned again too, and the
plan with fewer shifts is kept.
"""

from __future__ import annotations

import dataclasses
import importlib
import os
from typing import Any, Callable, Iterator, Sequence

from jaxpark.cases import Case
from jaxpark.trajectory import Trajectory

LEARNED = ("sac", "dqn", "ddqn")
METHODS = LEARNED + ("hybrid_astar",)
#: Planners a learned method can fall back on (``make_planner(..., fallback=)``).
FALLBACKS = ("hybrid_astar",)


@dataclasses.dataclass
class Planner:
    """A method ready to plan. ``plan(cases)`` yields each case's :class:`Trajectory` (its
    ``time_s`` is that case's planning wall time); ``compile_s`` is the one-time cost before the
    first case (jit compilation, or Hybrid A*'s Reeds-Shepp table), known once planning began;
    ``config`` is what the method ran with (JSON-ready)."""

    method: str
    config: dict
    run: Callable[["Planner", Sequence[Case]], Iterator[Trajectory]]
    compile_s: float = 0.0
    policy: Any = None

    def plan(self, cases: Sequence[Case]) -> Iterator[Trajectory]:
        return self.run(self, list(cases))


def hybrid_astar_planner(config=None, overrides: Sequence[str] = ()) -> Planner:
    """Hybrid A* with ``config`` (a ``HybridAStarConfig``, a YAML path, or None for
    ``configs/hybrid_astar.yaml`` when present, else the built-in defaults) and ``key=value``
    ``overrides``; a bad config raises ``jaxpark.config.ConfigError``."""
    from jaxpark.config import to_dict
    from jaxpark.planners import hybrid_astar

    if config is None or isinstance(config, (str, os.PathLike)):
        path = config
        if path is None and os.path.exists(hybrid_astar.DEFAULT_CONFIG_PATH):
            path = hybrid_astar.DEFAULT_CONFIG_PATH
        config = hybrid_astar.load_hybrid_astar_config(path, overrides)
    elif overrides:
        from jaxpark.config import apply_overrides
        config = apply_overrides(config, overrides)

    def run(planner: Planner, cases: list[Case]) -> Iterator[Trajectory]:
        for case in cases:
            traj = hybrid_astar.plan(case, config)
            # The Reeds-Shepp table is built once per process, on the first case.
            planner.compile_s = max(planner.compile_s, float(traj.info.get("setup_s", 0.0)))
            yield traj

    return Planner(method="hybrid_astar", config=to_dict(config), run=run)


def policy_planner(policy, method: str | None = None, seed: int = 0, batch: int = 1) -> Planner:
    """A learned policy (anything with ``env_config``, ``act(obs)`` and ``action_repeat``, such
    as :func:`jaxpark.policies.load_policy`'s) driven on each case by the one decision loop, with
    the noise key of case ``i`` of :func:`jaxpark.decisions.case_keys` (``seed``); ``batch``
    cases per call (1: every case timed on its own)."""
    from jaxpark.config import to_dict
    from jaxpark.env import make_params
    from jaxpark.decisions import policy_runner, rollout_cases, trajectory_from_rollout

    method = method or getattr(policy, "method", "policy")
    params = make_params(policy.env_config)
    dt = float(policy.env_config.dt)

    def run(planner: Planner, cases: list[Case]) -> Iterator[Trajectory]:
        timing: dict = {}
        fn, weights = policy_runner(policy)
        for _, _, rows in rollout_cases(params, fn, cases, policy.action_repeat, seed, batch, timing,
                                        policy_params=weights):
            planner.compile_s = timing.get("compile_s", 0.0)
            yield trajectory_from_rollout(rows, dt, method, float(rows["time_s"]))

    return Planner(method=method, config=to_dict(policy.env_config), run=run, policy=policy)


#: A plan of the first planner that parks with more gear shifts than this (it dithered its way
#: in) is planned by the fallback too, and the one with fewer shifts is kept.
DITHER_SHIFTS = 6


def with_fallback(first_traj: Trajectory, plan_second: Callable[[], Trajectory],
                  dither_shifts: int | None = DITHER_SHIFTS) -> tuple[Trajectory, str]:
    """The hybrid planner's choice for one case: ``(trajectory, why)`` from the first planner's
    trajectory and ``plan_second()`` (the fallback, called only when needed), ``why`` one of
    ``"first"`` (it parked, within ``dither_shifts`` gear shifts), ``"failed"`` (it did not park:
    the fallback's plan is taken, whatever it is), ``"dithered"`` (it parked with more shifts and
    the fallback parked, clear of the predicted moving obstacles, with fewer: the fallback's is
    taken) or ``"kept"`` (it dithered and the fallback did no better). ``None``: no dither rule.
    The returned ``time_s`` is that of every planner that ran."""
    from jaxpark.trajectory import path_stats

    shifts = path_stats(first_traj)[1]
    if first_traj.success and (dither_shifts is None or shifts <= dither_shifts):
        return first_traj, "first"
    again = plan_second()
    spent = dict(time_s=float(first_traj.time_s) + float(again.time_s))
    if not first_traj.success:
        return dataclasses.replace(again, **spent), "failed"
    better = again.success and again.info.get("clear_of_moving") is not False and path_stats(again)[1] < shifts
    return dataclasses.replace(again if better else first_traj, **spent), "dithered" if better else "kept"


def fallback_planner(first: Planner, second: Planner, dither_shifts: int | None = DITHER_SHIFTS) -> Planner:
    """The hybrid planner: ``first`` plans every case; where its trajectory does not park
    (``Trajectory.success`` False: for a learned policy the simulator's strict success, known
    without planning anything more), ``second`` plans the case from its start and its
    trajectory is returned instead; where it parks with more than ``dither_shifts`` gear shifts,
    ``second`` plans it too and the one with fewer shifts is returned (:func:`with_fallback`).
    A case's ``time_s`` is the time of every planner that ran on it; ``info["fallback"]`` says
    whether the returned trajectory is the second's, ``info["fallback_reason"]`` is
    :func:`with_fallback`'s ``why`` and ``info["first_time_s"]`` the first's share.
    ``compile_s`` is the sum of both one-time costs; the method is ``"FIRST+SECOND"``, e.g.
    ``sac+hybrid_astar``."""

    def run(planner: Planner, cases: list[Case]) -> Iterator[Trajectory]:
        for case, traj in zip(cases, first.plan(cases)):
            out, why = with_fallback(traj, lambda: next(iter(second.plan([case]))), dither_shifts)
            info = {**out.info, "first_method": first.method, "first_time_s": float(traj.time_s),
                    "fallback": why in ("failed", "dithered"), "fallback_reason": why}
            planner.compile_s = first.compile_s + second.compile_s
            yield dataclasses.replace(out, info=info)

    return Planner(method=f"{first.method}+{second.method}", run=run, policy=first.policy,
                   config={first.method: first.config, "fallback": {second.method: second.config},
                           "dither_shifts": dither_shifts})


def load_policy(directory: str, overrides: Sequence[str] = ()):
    """:func:`jaxpark.policies.load_policy` of ``directory`` deployed with env ``overrides``
    (``key=value`` on its ``EnvConfig``); a ``ValueError`` that names the directory if it cannot."""
    # importlib, so that a stand-in module placed in sys.modules (tests) is found.
    policies = importlib.import_module("jaxpark.policies")
    if not os.path.isdir(directory):
        raise ValueError(f"no policy directory {directory!r}")
    try:
        policy = policies.load_policy(directory)
    except (ValueError, OSError) as e:
        raise ValueError(f"cannot load the policy in {directory}: {e}") from None
    return policy.with_env(overrides) if overrides else policy


def make_planner(method: str, policy=None, config=None, overrides: Sequence[str] = (), seed: int = 0,
                 batch: int = 1, fallback: str | None = None) -> Planner:
    """The :class:`Planner` of ``method`` (one of :data:`METHODS`). Learned methods need
    ``policy`` (a directory or a loaded policy; ``overrides`` then change its env); Hybrid A*
    takes ``config`` and ``overrides`` of its own config. ``fallback="hybrid_astar"`` (learned
    methods only) plans the cases the policy does not park with Hybrid A* (``config`` is then
    its config): :func:`fallback_planner`."""
    if method not in METHODS:
        raise ValueError(f"unknown method {method!r}; choose one of {', '.join(METHODS)}")
    if fallback is not None and fallback not in FALLBACKS:
        raise ValueError(f"unknown fallback {fallback!r}; choose one of {', '.join(FALLBACKS)}")
    if method == "hybrid_astar":
        if policy is not None:
            raise ValueError("a policy is only for the learned methods (sac, dqn, ddqn)")
        if fallback is not None:
            raise ValueError("a fallback is only for the learned methods (Hybrid A* is the fallback)")
        return hybrid_astar_planner(config, overrides)
    if policy is None:
        raise ValueError(f"method {method!r} needs a policy directory (a trained policy)")
    if config is not None and fallback is None:
        raise ValueError("config is the Hybrid A* config; change a learned policy's env with overrides")
    if isinstance(policy, (str, os.PathLike)):
        policy = load_policy(os.fspath(policy), overrides)
    elif overrides:
        policy = policy.with_env(overrides)
    learned = policy_planner(policy, method, seed, batch)
    return learned if fallback is None else fallback_planner(learned, hybrid_astar_planner(config))


__all__ = ["LEARNED", "METHODS", "FALLBACKS", "DITHER_SHIFTS", "Planner", "hybrid_astar_planner", "policy_planner",
           "with_fallback", "fallback_planner",
           "load_policy", "make_planner"]
