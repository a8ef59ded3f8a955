"""Hybrid A* parameters: :class:`HybridAStarConfig`, its YAML loader and the node-budget config.

The search stops at ``max_expansions`` node expansions (over both trees) or, when
``time_limit_s`` is positive, after that many seconds on ``time_limit_clock``, whichever comes
first. The shipped config (``configs/hybrid_astar.yaml``, equal to the dataclass defaults) keeps
a 1 s CPU-time limit for the command line and the benchmarks. ``time_limit_s = 0`` turns the
clock off, so the node budget alone ends a search and a plan depends only on the case and the
config, not on how fast or busy the machine is: :func:`node_budget_config` returns such a
config, for work that must be reproducible (demonstrations, tests).
"""

from __future__ import annotations

import dataclasses
import os
from typing import Iterable

from jaxpark.config import from_dict, load_config

__all__ = ["HybridAStarConfig", "load_hybrid_astar_config", "node_budget_config", "as_config",
           "DEFAULT_CONFIG_PATH", "DIRECTIONS", "CLOCKS"]

#: The shipped config (``configs/hybrid_astar.yaml`` of the repository).
DEFAULT_CONFIG_PATH = os.path.join(
    os.path.dirname(os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))),
    "configs", "hybrid_astar.yaml")
#: Values of :attr:`HybridAStarConfig.direction`.
DIRECTIONS = ("forward", "backward", "both")
#: Values of :attr:`HybridAStarConfig.time_limit_clock`.
CLOCKS = ("cpu", "wall")


@dataclasses.dataclass(frozen=True)
class HybridAStarConfig:
    """Hybrid A* parameters (the commented YAML is ``configs/hybrid_astar.yaml``)."""

    # Search grid.
    xy_resolution: float = 0.5          # m, cell size in x and y
    yaw_bins: int = 72                  # heading cells over 360 degrees
    # Motion primitives.
    steer_samples: int = 5              # steering angles per direction, from -max to +max lock
    curvature_scale: float = 1.0        # plan with at most this share of the car's curvature limit
                                        # (< 1 leaves a tracking controller steering headroom)
    step_length: float = 0.0            # m, arc length of a primitive; 0: one cell diagonal
    min_step_length: float = 0.2        # m, a primitive blocked further on is kept up to its
                                        # last free sample when at least this long (0: never cut)
    # Costs (metres of driving equivalent).
    reverse_cost: float = 1.5           # multiplies the length driven in reverse
    gear_switch_cost: float = 2.0       # per change between forward and reverse
    steer_cost: float = 0.1             # per metre at full lock (proportional to |steer|)
    steer_change_cost: float = 0.2      # per full-lock change of steering between primitives
    heuristic_weight: float = 4.0       # f = g + weight * h (1: classical A*)
    # Heuristic.
    grid_resolution: float = 0.5        # m, cell of the 2-D Dijkstra
    rs_table_resolution: float = 0.25   # m, x/y cell of the Reeds-Shepp lookup table
    rs_table_extent: float = 10.0       # m, table covers |x|, |y| <= extent in the goal frame
    rs_far_resolution: float = 1.0      # m, x/y cell of a coarser table beyond that, across the
                                        # whole lot (0: Euclidean distance beyond rs_table_extent)
    # Collisions.
    margin: float = 0.05                # m, footprint inflation on every side
    collision_step: float = 0.05        # m, max arc length between checked poses
    # Analytic Reeds-Shepp shots.
    shot_every: int = 5                 # try a shot at most every N expansions ...
    shot_distance: float = 15.0         # ... when the Reeds-Shepp heuristic is below this (m);
    shot_near: float = 2.0              # m: every max(1, h / shot_near) expansions (closer: more often)
    shot_candidates: int = 6            # how many Reeds-Shepp paths (shortest first) a shot checks
    shot_targets: int = 2               # with two trees: how many nodes of the other tree a shot aims at
    shot_backoff: int = 50              # a tree's shot interval grows by its base value per this many
                                        # failed shots (0: never)
    direction: str = "both"             # "forward" (start -> goal), "backward" (goal -> start) or "both"
    refine_levels: int = 2              # a tree whose open list runs dry restarts on a grid twice as
                                        # fine (cells / 2, yaw bins * 2), at most this many times
    # Tight spots: a node from which no primitive gets as far as ``tight_reach`` of its length with
    # ``margin`` (a car in a narrow slot) is expanded again with ``tight_margin`` (sampled finely
    # enough that this margin covers the sweep), keeps cut primitives down to
    # ``tight_min_step_length``, and its children are told apart on cells of ``tight_cell`` m and
    # ``tight_yaw_bins`` headings.
    tight_margin: float = 0.02          # m; 0: no tight mode
    tight_reach: float = 0.75           # share of a primitive's length
    tight_min_step_length: float = 0.05  # m
    tight_cell: float = 0.025           # m, x/y cell of the children of tight nodes
    tight_yaw_bins: int = 1440          # their heading cells over 360 degrees (0.25 degree)
    # Limits.
    time_limit_s: float = 1.0           # s, budget of one search, on the clock below; 0: no clock
                                        # limit (only max_expansions stops the search)
    time_limit_clock: str = "cpu"       # "cpu": this process's CPU time (steady on a shared
                                        # machine); "wall": elapsed real time
    max_expansions: int = 20000         # node expansions over both trees
    # Moving obstacles: planned around where they stand at t = 0, then waited for (.waiting).
    wait_for_moving_s: float = 10.0     # s: the start is delayed, 0.5 s at a time and at most this
                                        # long, until the predicted pedestrians meet the path nowhere; 0: never
    # Speed profile of the output trajectory.
    dt: float = 0.1                     # s, sample period
    max_speed: float = 2.5              # m/s
    max_accel: float = 2.0              # m/s^2


def load_hybrid_astar_config(path: str | os.PathLike | None = None, overrides: Iterable[str] = ()) -> HybridAStarConfig:
    """Loads :class:`HybridAStarConfig` from YAML (``None``: the dataclass defaults) plus
    ``key=value`` overrides, via :func:`jaxpark.config.load_config`."""
    return load_config(HybridAStarConfig, path, overrides)


def node_budget_config(**overrides) -> HybridAStarConfig:
    """The default :class:`HybridAStarConfig` with ``overrides`` and no clock limit
    (``time_limit_s = 0``): only ``max_expansions`` stops a search, so the same case and config
    give the same trajectory on any machine, however loaded.

    >>> node_budget_config(curvature_scale=0.9).time_limit_s
    0.0
    """
    if "time_limit_s" in overrides:
        raise TypeError("node_budget_config() sets time_limit_s=0 itself; use HybridAStarConfig for a clock limit")
    return HybridAStarConfig(time_limit_s=0.0, **overrides)


def as_config(config: HybridAStarConfig | dict | None) -> HybridAStarConfig:
    """``config`` as a checked :class:`HybridAStarConfig` (``None``: the defaults; a dict goes
    through :func:`jaxpark.config.from_dict`). Raises ``ValueError`` on a bad ``direction``,
    ``time_limit_clock``, a negative ``time_limit_s`` or ``wait_for_moving_s`` outside [0, 120]."""
    cfg = HybridAStarConfig() if config is None else config
    if isinstance(cfg, dict):
        cfg = from_dict(HybridAStarConfig, cfg)
    if cfg.direction not in DIRECTIONS:
        raise ValueError(f"direction must be 'forward', 'backward' or 'both', got {cfg.direction!r}")
    if cfg.time_limit_clock not in CLOCKS:
        raise ValueError(f"time_limit_clock must be 'cpu' or 'wall', got {cfg.time_limit_clock!r}")
    if not 0.0 <= cfg.tight_margin <= cfg.margin:
        raise ValueError(f"tight_margin must be in [0, margin = {cfg.margin}], got {cfg.tight_margin}")
    if not 0.0 < cfg.tight_reach <= 1.0:
        raise ValueError(f"tight_reach must be in (0, 1], got {cfg.tight_reach}")
    if not cfg.tight_cell > 0.0 or cfg.tight_yaw_bins < 1:
        raise ValueError(f"tight_cell must be > 0 and tight_yaw_bins >= 1, got {cfg.tight_cell}, {cfg.tight_yaw_bins}")
    if not cfg.time_limit_s >= 0.0:
        raise ValueError(f"time_limit_s must be >= 0 (0: no clock limit), got {cfg.time_limit_s}")
    if not 0.0 <= cfg.wait_for_moving_s <= 120.0:
        raise ValueError(f"wait_for_moving_s must be in [0, 120] s (0: never wait), got {cfg.wait_for_moving_s}")
    return cfg
