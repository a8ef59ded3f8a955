"""The speed profile: a geometric path timed and sampled every dt into trajectory columns.

Each gear run starts and ends at rest, accelerates and brakes within ``max_accel`` and drives at
most ``max_speed``; wherever the curvature changes sign within a run (left to right lock), the
run is re-timed so that a dt sample falls exactly on that point, because a sample interval that
straddles such a change is not a single arc and would slip sideways. Every sample lies exactly
on the geometric path, so :func:`jaxpark.check_trajectory` accepts the result.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from .arcs import ArcPath, arc_points, wrap
from .config import HybridAStarConfig

__all__ = ["run_profile", "timed_trajectory"]


def _piece_time(u0, u1, vc, length, a):
    t1, t3 = abs(vc - u0) / a, abs(vc - u1) / a
    d1, d3 = 0.5 * (u0 + vc) * t1, 0.5 * (vc + u1) * t3
    return t1 + t3 + max(length - d1 - d3, 0.0) / max(vc, 1e-12)


def _piece_positions(u0, u1, vc, length, a, times):
    """Arc positions at ``times`` of the profile u0 -> vc -> u1 (max accel a) over ``length``."""
    s1 = 1.0 if vc >= u0 else -1.0
    s3 = 1.0 if u1 >= vc else -1.0
    t1, t3 = abs(vc - u0) / a, abs(vc - u1) / a
    d1, d3 = 0.5 * (u0 + vc) * t1, 0.5 * (vc + u1) * t3
    t2 = max(length - d1 - d3, 0.0) / max(vc, 1e-12)
    t = np.asarray(times, float)
    p1 = u0 * np.minimum(t, t1) + 0.5 * s1 * a * np.minimum(t, t1) ** 2
    tc = np.clip(t - t1, 0.0, t2)
    tr = np.clip(t - t1 - t2, 0.0, t3)
    s = p1 + vc * tc + vc * tr + 0.5 * s3 * a * tr ** 2
    return np.minimum(s, length)


def run_profile(pieces: Sequence[float], dt: float, vmax: float, a: float) -> np.ndarray:
    """Arc positions (m from the run's start) at dt steps 1..M of a run made of ``pieces`` whose
    boundaries must each be hit exactly by a sample; the run starts and ends at rest."""
    m = len(pieces)
    caps = np.full(m + 1, vmax)
    caps[0] = caps[-1] = 0.0
    for j in range(1, m):
        caps[j] = min(vmax, 0.9 * min(pieces[j - 1], pieces[j]) / dt)
    for _ in range(60):
        u = caps.copy()
        for j in range(1, m + 1):
            u[j] = min(u[j], math.sqrt(u[j - 1] ** 2 + 2 * a * pieces[j - 1]))
        for j in range(m - 1, -1, -1):
            u[j] = min(u[j], math.sqrt(u[j + 1] ** 2 + 2 * a * pieces[j]))
        plans, bad = [], []
        for j, ell in enumerate(pieces):
            u0, u1 = u[j], u[j + 1]
            vpeak = min(vmax, math.sqrt(a * ell + 0.5 * (u0 * u0 + u1 * u1)))
            vpeak = max(vpeak, u0, u1)
            tmin = _piece_time(u0, u1, vpeak, ell, a)
            n = max(1, math.ceil(tmin / dt - 1e-9))
            dur = n * dt
            vc = vpeak
            if dur - tmin > 1e-12:
                vlo = math.sqrt(max(0.0, 0.5 * (u0 * u0 + u1 * u1) - a * ell))
                lo = max(vlo, 1e-9) * (1 + 1e-9) + 1e-12
                if _piece_time(u0, u1, lo, ell, a) < dur:
                    bad.append(j)
                    continue
                hi = vpeak
                for _ in range(40):
                    mid = 0.5 * (lo + hi)
                    if _piece_time(u0, u1, mid, ell, a) > dur:
                        lo = mid
                    else:
                        hi = mid
                vc = 0.5 * (lo + hi)
            plans.append((u0, u1, vc, ell, n))
        if not bad:
            break
        for j in bad:
            for b in (j, j + 1):
                if 0 < b < m:
                    caps[b] = 0.6 * u[b]
    else:  # pragma: no cover - caps shrink to 0 (stop at each boundary), which always works
        raise RuntimeError("speed profile did not converge")
    out, offset = [], 0.0
    for u0, u1, vc, ell, n in plans:
        pos = _piece_positions(u0, u1, vc, ell, a, dt * np.arange(1, n + 1))
        pos[-1] = ell
        out.append(offset + pos)
        offset += ell
    return np.concatenate(out)


def timed_trajectory(path: ArcPath, wheelbase: float, cfg: HybridAStarConfig):
    """Samples ``path`` every ``cfg.dt`` under the speed profile; returns the six column arrays
    ``t, x, y, yaw, v, steer`` (DESIGN.md section 6)."""
    path = path.merged()
    sx, sy, sw = path.start
    xs, ys, ws, vs, steers = [sx], [sy], [sw], [0.0], [0.0]
    starts = path.piece_starts()
    # Gear runs: maximal stretches of pieces of one driving direction.
    i, n = 0, len(path.lengths)
    while i < n:
        j = i
        sign = 1.0 if path.lengths[i] > 0 else -1.0
        while j + 1 < n and (path.lengths[j + 1] > 0) == (sign > 0):
            j += 1
        ks = path.kappas[i:j + 1]
        ls = [abs(d) for d in path.lengths[i:j + 1]]
        cum = np.concatenate([[0.0], np.cumsum(ls)])
        # Snap points: where the curvature changes sign, possibly across straight pieces (at the
        # end of the last arc of the old sign), so no dt interval holds arcs of both signs.
        snaps, last_sign, last_end = [0.0], 0.0, 0.0
        for q, kq in enumerate(ks):
            if kq != 0.0:
                if kq * last_sign < 0 and last_end > snaps[-1]:
                    snaps.append(last_end)
                last_sign, last_end = math.copysign(1.0, kq), cum[q + 1]
        snaps.append(cum[-1])
        pieces = np.diff(snaps)
        pos = run_profile(list(pieces), cfg.dt, cfg.max_speed, cfg.max_accel)
        prev = np.concatenate([[0.0], pos[:-1]])
        # Pose at each position: the piece holding it, then the exact arc.
        q = np.clip(np.searchsorted(cum, pos, side="left") - 1, 0, len(ks) - 1)
        base = np.array(starts[i:j + 1])
        kq = np.asarray(ks)[q]
        px, py, pw = arc_points(base[q, 0], base[q, 1], base[q, 2], kq, sign * (pos - cum[q]))
        # Curvature of each interval at its middle, for the steering column.
        mq = np.clip(np.searchsorted(cum, 0.5 * (pos + prev), side="left") - 1, 0, len(ks) - 1)
        steer = np.arctan(wheelbase * np.asarray(ks)[mq])
        xs.extend(px), ys.extend(py), ws.extend(pw)
        vs.extend(sign * (pos - prev) / cfg.dt), steers.extend(steer)
        # Come to rest: one stationary sample.
        xs.append(px[-1]), ys.append(py[-1]), ws.append(pw[-1]), vs.append(0.0), steers.append(steer[-1])
        i = j + 1
    t = cfg.dt * np.arange(len(xs))
    return t, np.array(xs), np.array(ys), wrap(np.array(ws)), np.array(vs), np.array(steers)
