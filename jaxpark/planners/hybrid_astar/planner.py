"""The entry point :func:`plan`: one case in, one timed :class:`~jaxpark.trajectory.Trajectory` out."""

from __future__ import annotations

import time

from jaxpark.trajectory import Trajectory

from .config import HybridAStarConfig, as_config
from .heuristic import rs_tables
from .primitives import Primitives
from .problem import Problem
from .profile import timed_trajectory
from .search import SearchBudget, run_searches
from .waiting import wait_for_moving

__all__ = ["plan"]


def plan(case, config: HybridAStarConfig | dict | None = None) -> Trajectory:
    """Plans a parking manoeuvre for ``case`` with Hybrid A* and returns a timed
    :class:`~jaxpark.trajectory.Trajectory` (``method="hybrid_astar"``).

    ``config``: a :class:`HybridAStarConfig`, a dict of its fields, or ``None`` (the defaults,
    with the 1 s CPU-time limit; :func:`~jaxpark.planners.hybrid_astar.node_budget_config` gives
    one without a clock, whose plans are the same on every machine).

    With moving obstacles in the lot and ``wait_for_moving_s > 0``, a found path is then held at
    its start until the pedestrians predicted along it leave it clear (:mod:`.waiting`;
    ``info["waited_s"]``, and ``info["clear_of_moving"]`` False when no delay up to the limit
    does: ``success`` still says only that the search found a path clear of the static map and
    of the pedestrians where they stood). The wait is not bounded by ``time_limit_s``: it tries
    at most ``wait_for_moving_s / 0.5 + 1`` delays, each one prediction along the path.

    ``time_s`` is the planning wall time (setup of the 2-D heuristic, search, shot, timing and wait;
    the once-per-process Reeds-Shepp tables are reported separately as ``info["setup_s"]``).
    ``success`` says the search reached the goal pose with a collision-free path; it never raises
    for an unsolved case: the best partial path (the expanded node closest to the goal by the
    heuristic) is returned with ``success=False`` and ``info["failure"]`` set.
    """
    cfg = as_config(config)
    prob = Problem(case, cfg)
    table_before = time.perf_counter()
    rs_tables(prob, cfg)
    setup_s = time.perf_counter() - table_before
    t_start = time.perf_counter()
    cpu_start = time.process_time()
    budget = SearchBudget(cfg)
    prims = Primitives(prob, cfg)
    result = run_searches(prob, cfg, prims, budget)
    t, x, y, yaw, v, steer = timed_trajectory(result.path, prob.wheelbase, cfg)
    traj = Trajectory(t=t, x=x, y=y, yaw=yaw, v=v, steer=steer, success=result.success, method="hybrid_astar")
    waited_s, wait_clear = 0.0, None
    if prob.n_moving and cfg.wait_for_moving_s > 0 and result.success:   # the pedestrians walk meanwhile
        traj, waited_s, wait_clear = wait_for_moving(case, traj, cfg.wait_for_moving_s, cfg.margin)
    time_s = time.perf_counter() - t_start
    cpu_s = time.process_time() - cpu_start
    path = result.path.merged()
    max_k = max((abs(k) for k in path.kappas), default=0.0)
    info = {
        "expansions": result.expansions, "nodes": result.nodes, "shots": result.shots,
        "solved_by": result.solved_by, "cpu_s": cpu_s,
        "path_length_m": path.length, "gear_shifts": path.gear_shifts(),
        "max_curvature": max_k, "curvature_limit": prob.curvature_limit, "setup_s": setup_s,
        "goal": list(prob.goal), "margin": cfg.margin, "sweep_covered": prob.sweep_covered(cfg),
        "tight_expansions": result.tight_expansions, "tight_margin": cfg.tight_margin,
        "polygons": len(prob.polygons),
        "moving_obstacles": (f"{prob.n_moving} moving obstacle(s) seen as static boxes at their t = 0 place "
                             "(static planner), then waited for") if prob.n_moving else "none",
        "waited_s": waited_s, "clear_of_moving": wait_clear,
    }
    if not result.success:
        info["failure"] = result.reason
    traj.time_s, traj.info = time_s, info
    return traj
