"""Hybrid A* with Reeds-Shepp expansion (Dolgov et al. 2008): the classical parking baseline.

Pure NumPy on the host (no JAX is imported by this package), split by concern:

- :mod:`.config`: :class:`HybridAStarConfig`, :func:`load_hybrid_astar_config`,
  :func:`node_budget_config` (no clock limit: reproducible plans), ``DEFAULT_CONFIG_PATH``.
- :mod:`.arcs`: constant-curvature arcs and chains of them (:class:`~.arcs.ArcPath`).
- :mod:`.collision`: the simulator's oriented-box and polygon tests in NumPy.
- :mod:`.problem`: one case's car, goal pose and obstacles (boxes and polygons), with the
  collision sweep.
- :mod:`.primitives`: the forward and reverse arcs a node is expanded with.
- :mod:`.heuristic`: max(obstacle-free Reeds-Shepp tables, 2-D grid Dijkstra).
- :mod:`.search`: the (bidirectional) tree search, analytic shots and the search budget.
- :mod:`.profile`: the speed profile that samples the path every dt.
- :mod:`.waiting`: the start delay that lets the predicted pedestrians pass.
- :mod:`.planner`: :func:`plan`, which puts them together.

The search runs over a grid of cells ``(x, y, yaw)`` that each hold one *continuous* pose. A
node is expanded with forward and reverse motion primitives; analytic Reeds-Shepp shots end the
search. The goal is the exact centred pose: the footprint centred in the spot, facing the
spot's yaw. Collision checks use the simulator's exact footprint geometry (oriented boxes, and
simple polygons, convex or not, edge by edge) with the footprint inflated by ``margin``; poses
are checked at most ``collision_step`` apart, and when ``margin`` covers the motion in between
(``info["sweep_covered"]``) the continuous sweep is collision-free. Grids and tables size
themselves from the case's lot (TPCAP lots reach 54 m x 21 m). In a tight spot (a node from
which no primitive runs its whole length: a car in a narrow slot) the node is expanded with the
smaller ``tight_margin``, sampled so that it covers the sweep, and its children are told apart
on a much finer grid, so the many small back-and-forth moves out of a slot survive.
By default two trees run, forward from the start and backward from the goal, joined by shots.
Moving obstacles are treated as static boxes at their t = 0 place (this is a static planner);
:mod:`.waiting` then holds a found path at its start until the pedestrians, predicted along it
by the simulator's law, meet it nowhere (``wait_for_moving_s``).

A search stops at ``max_expansions`` or, when ``time_limit_s > 0``, at that clock budget
(``time_limit_s = 0``: the node budget only, so the plan does not depend on the machine).

Public API: :func:`plan` ``(case, config=None) -> Trajectory``, :class:`HybridAStarConfig`,
:func:`load_hybrid_astar_config` ``(path=None, overrides=())``, :func:`node_budget_config`
``(**overrides)``, ``DEFAULT_CONFIG_PATH`` (the shipped ``configs/hybrid_astar.yaml``), and the
NumPy box tests :func:`boxes_overlap_np`, :func:`box_outside_lot_np`.
"""

from .collision import box_outside_lot_np, boxes_overlap_np
from .config import DEFAULT_CONFIG_PATH, HybridAStarConfig, load_hybrid_astar_config, node_budget_config
from .planner import plan

__all__ = ["HybridAStarConfig", "plan", "load_hybrid_astar_config", "node_budget_config", "boxes_overlap_np",
           "box_outside_lot_np", "DEFAULT_CONFIG_PATH"]
