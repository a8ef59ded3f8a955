"""Motion primitives: the arcs a node is expanded with.

Forward and reverse arcs of constant curvature over ``steer_samples`` steering angles (evenly
from full right to full left lock, within ``curvature_scale`` of the car's limit), each
``step_length`` long (0: one grid cell diagonal), sampled at most ``collision_step`` apart in
the node's frame once per plan, so that expanding a node is one rotation and translation of
these samples plus one vectorised collision check.
"""

from __future__ import annotations

import math

import numpy as np

from .arcs import arc_points
from .config import HybridAStarConfig
from .problem import Problem

__all__ = ["Primitives"]


class Primitives:
    """Local-frame samples of every (direction, steer) arc: ``[P, n]`` offsets and end poses.

    ``kappas``, ``dirs`` (+1 forward, -1 reverse) and ``steer_frac`` (|kappa| / kmax) are per
    primitive ``[P]``; ``u`` ``[n]`` are the arc lengths of the samples; ``lx, ly, lw`` ``[P, n]``
    the sampled poses in the node's frame; ``reach`` bounds how far the footprint centre moves
    along a primitive (for the nearby-obstacle filter)."""

    def __init__(self, prob: Problem, cfg: HybridAStarConfig):
        length = cfg.step_length if cfg.step_length > 0 else cfg.xy_resolution * math.sqrt(2.0)
        k = np.linspace(-prob.kmax, prob.kmax, max(1, cfg.steer_samples)) if cfg.steer_samples > 1 else np.zeros(1)
        kappas = np.concatenate([k, k])
        dirs = np.concatenate([np.ones_like(k), -np.ones_like(k)])
        n = max(1, math.ceil(length / cfg.collision_step - 1e-9))
        u = length * np.arange(1, n + 1) / n
        self.u, self.step = u, length / n
        d = dirs[:, None] * u[None, :]
        self.lx, self.ly, self.lw = arc_points(0.0, 0.0, 0.0, kappas[:, None], d)
        self.kappas, self.dirs, self.length = kappas, dirs, length
        self.signed = dirs * length
        self.steer_frac = np.abs(kappas) / prob.kmax
        rev = np.where(dirs < 0, cfg.reverse_cost, 1.0)
        self.base_cost = length * (rev + cfg.steer_cost * self.steer_frac)
        self.reach = length  # footprint centres move at most this far from the node's centre (+ turning)
        self.reach += prob.center_offset * length * prob.kmax
