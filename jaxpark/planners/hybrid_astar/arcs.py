"""Curves of the planner: constant-curvature arcs and chains of them (:class:`ArcPath`).

A path is a start pose plus pieces of constant curvature ``kappa`` (1/m, positive to the left)
and signed arc length ``d`` (m, negative in reverse). Motion primitives, Reeds-Shepp shots and
the final path are all such chains; sampling them is exact (closed-form arcs, no integration).
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from jaxpark import reeds_shepp as rs

__all__ = ["TWO_PI", "wrap", "arc_end", "arc_points", "ArcPath", "sample_paths", "rs_to_path", "reversed_path"]

TWO_PI = 2.0 * math.pi


def wrap(a):
    """Wraps radians to (-pi, pi]."""
    return math.pi - np.mod(math.pi - a, TWO_PI)


def arc_end(x, y, yaw, kappa, d):
    """Pose after signed arc length ``d`` at curvature ``kappa`` (floats)."""
    if abs(kappa * d) < 1e-12:
        return x + d * math.cos(yaw), y + d * math.sin(yaw), yaw + kappa * d
    yaw1 = yaw + kappa * d
    return (x + (math.sin(yaw1) - math.sin(yaw)) / kappa, y - (math.cos(yaw1) - math.cos(yaw)) / kappa, yaw1)


def arc_points(x0, y0, yaw0, kappa, d):
    """Poses after signed arc lengths ``d`` (arrays, broadcast) at curvatures ``kappa``."""
    half = 0.5 * kappa * d
    small = np.abs(half) < 1e-9
    chord = np.where(small, d, 2.0 * np.sin(half) / np.where(small, 1.0, kappa))
    heading = yaw0 + half
    return x0 + chord * np.cos(heading), y0 + chord * np.sin(heading), yaw0 + 2.0 * half


class ArcPath:
    """A chain of constant-curvature pieces from a start pose: curvatures and signed lengths."""

    def __init__(self, start, kappas: Sequence[float], lengths: Sequence[float]):
        self.start = tuple(float(v) for v in start)
        self.kappas = [float(k) for k in kappas]
        self.lengths = [float(d) for d in lengths]

    def merged(self, tiny: float = 1e-9) -> "ArcPath":
        """Drops (near) zero pieces and joins neighbours of equal curvature and gear."""
        ks, ds = [], []
        for k, d in zip(self.kappas, self.lengths):
            if abs(d) < tiny:
                continue
            if ks and abs(ks[-1] - k) < 1e-12 and (ds[-1] > 0) == (d > 0):
                ds[-1] += d
            else:
                ks.append(k)
                ds.append(d)
        return ArcPath(self.start, ks, ds)

    def piece_starts(self):
        """The pose at the start of every piece, then the end pose."""
        poses = [self.start]
        for k, d in zip(self.kappas, self.lengths):
            poses.append(arc_end(*poses[-1], k, d))
        return poses

    @property
    def length(self) -> float:
        return float(sum(abs(d) for d in self.lengths))

    def gear_shifts(self) -> int:
        signs = [d > 0 for d in self.lengths if abs(d) > 1e-9]
        return sum(a != b for a, b in zip(signs, signs[1:]))

    def sample(self, step: float):
        """Poses ``(x, y, yaw)`` at most ``step`` apart along the path, both ends included."""
        poses = self.piece_starts()
        rows, us = [], [np.zeros(1)]
        for (x0, y0, w0), k, d in zip(poses, self.kappas, self.lengths):
            n = max(1, math.ceil(abs(d) / step - 1e-9))
            rows.append((x0, y0, w0, k, n))
            us.append(d * (np.arange(1, n + 1) / n))
        if not rows:
            return (np.array([v]) for v in self.start)
        table = np.array(rows)
        counts = table[:, 4].astype(np.intp)
        counts[0] += 1
        x0, y0, w0, k, _ = np.repeat(table, counts, axis=0).T
        return arc_points(x0, y0, w0, k, np.concatenate(us))


def sample_paths(paths: Sequence[ArcPath], step: float):
    """``(x, y, yaw, owner)``: the poses of :meth:`ArcPath.sample` for several paths at once,
    ``owner`` telling which path each pose belongs to."""
    rows, us = [], []
    for q, path in enumerate(paths):
        first = True
        for (x0, y0, w0), k, d in zip(path.piece_starts(), path.kappas, path.lengths):
            n = max(1, math.ceil(abs(d) / step - 1e-9))
            rows.append((x0, y0, w0, k, n + first, q))
            us.append(d * (np.arange(1 - first, n + 1) / n))
            first = False
    if not rows:
        return np.zeros(0), np.zeros(0), np.zeros(0), np.zeros(0, np.intp)
    table = np.array(rows)
    x0, y0, w0, k, _, owner = np.repeat(table, table[:, 4].astype(np.intp), axis=0).T
    x, y, w = arc_points(x0, y0, w0, k, np.concatenate(us))
    return x, y, w, owner.astype(np.intp)


def rs_to_path(start, path: rs.ReedsSheppPath, radius: float) -> ArcPath:
    """A Reeds-Shepp path from ``start`` (turning radius ``radius``) as an :class:`ArcPath`."""
    kappa = {"L": 1.0 / radius, "S": 0.0, "R": -1.0 / radius}
    return ArcPath(start, [kappa[t] for t in path.types], path.lengths)


def reversed_path(path: ArcPath, end) -> ArcPath:
    """The same curve driven the other way: from ``end`` (the last pose of ``path``) back to its
    start, pieces in reverse order with negated lengths (an arc driven backwards keeps its
    curvature)."""
    return ArcPath(end, path.kappas[::-1], [-d for d in path.lengths[::-1]])
