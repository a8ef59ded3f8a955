"""Pictures of parking lots and trajectories (matplotlib, Agg backend), animations and learning curves.

Library functions:

- :func:`draw_case` ``(ax, case, trajectory=None)``: one lot, top-down: the walls, static
  obstacles (boxes and polygons, convex or not) filled, moving obstacles with their paths over
  the episode (dotted), the spot as a dashed rectangle with an arrow for its heading, the start
  pose, and the trajectory coloured by gear (forward / reverse) with the car's footprint every
  ~1 s. A lot of any size (``case.lot``); ticks in the frame of the file the case came from.
- TPCAP cases (``jaxpark.load_cases("Case1.csv")``) are drawn in the competition's style: dark
  obstacles, the planning area's border, the start and goal footprints outlined, the car's
  footprint every 0.5-1 s along the rear-axle path, axes in metres in the CSV's frame (offsets
  from the origin, said in the axis labels, for the cases near 1e9 m), and a title with the
  TPCAP verdict (:func:`jaxpark.tpcap.tpcap_success`), plan time, length and gear changes.
- :func:`render_cases` ``(cases, trajectories, out)``: several lots side by side in a grid (like
  the paper's Fig. 2), each titled with its name, method, strict success and times.
- :func:`animate` ``(case, trajectory, out_gif)``: one episode as a GIF (pillow writer): the car's
  footprint and the moving obstacles move.
- :func:`plot_learning_curves` ``(metrics_jsonl_paths, out_png)``: strict / loose success, return
  and alpha against env steps and wall time, one line per run.

``render`` only draws: with ``--method`` the command line plans through the one planner
interface, :func:`jaxpark.planners.dispatch.make_planner` (as ``python -m jaxpark.plan`` does,
with the same ``--seed`` default, so it draws the trajectories ``plan`` writes). A case the
planner does not solve is drawn with what it returned (a partial path) and "failed" in its title.

Command line::

    python -m jaxpark.render --cases cases/perpendicular.json --out lots.png            # lots only
    python -m jaxpark.render --cases FILE --method hybrid_astar --out fig2.png           # plan + draw
    python -m jaxpark.render --cases FILE --method sac --policy policies/sac_mixed --seed 12345 --out sac.png
    python -m jaxpark.render --cases FILE --method sac --policy policies/sac_mixed --fallback hybrid_astar --out hybrid.png
    python -m jaxpark.render --cases FILE --trajectory plans/ --out plans.png            # plan's DIR
    python -m jaxpark.render --cases FILE --case perp-003 --method hybrid_astar --out ep.gif
    python -m jaxpark.render --cases tpcap/Case1.csv --method hybrid_astar --out case1.png   # a TPCAP case
    python -m jaxpark.render --metrics runs/a/metrics.jsonl runs/b/metrics.jsonl --out curves.png

"Strict" in a title is judged by :func:`jaxpark.check_trajectory` (drivable, collision-free
against static boxes and polygons, moving boxes and the walls, and strictly parked at the end),
the same judge for every method; "success" on a TPCAP case by :func:`jaxpark.tpcap.tpcap_success`.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import sys
import time
import warnings
from typing import Sequence

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib import animation  # noqa: E402
from matplotlib.collections import LineCollection, PolyCollection  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.patches import FancyArrow, Patch, Polygon, Rectangle  # noqa: E402
from matplotlib.ticker import EngFormatter  # noqa: E402

from jaxpark.cases import Case, CaseError, load_cases, polygon_vertices  # noqa: E402
from jaxpark.fileio import WriteError, atomic_write  # noqa: E402
from jaxpark.trajectory import (Trajectory, TrajectoryCheck, check_trajectory, moving_obstacle_track,  # noqa: E402
                                path_stats)

# Colours (colour-blind friendly: blue / vermilion for the gears).
C_FLOOR, C_WALL = "#f5f4ef", "#3b3b3b"
C_OBST, C_OBST_EDGE = "#9aa0a6", "#4a4f55"
C_SPOT = "#1b9e77"
C_START = "#6c5ce7"
C_MOVING = "#e69f00"
C_FORWARD, C_REVERSE = "#0072b2", "#d55e00"
C_OK, C_FAIL = "#1b7f3b", "#b00020"
# The TPCAP look (the competition's figures): white planning area with a black border, dark
# obstacles, the start and goal footprints outlined.
C_TP_FLOOR, C_TP_OUTSIDE, C_TP_AREA = "#ffffff", "#e4e4e4", "#111111"
C_TP_OBST, C_TP_OBST_EDGE = "#5f6368", "#202124"
C_TP_START, C_TP_GOAL = "#009e73", "#c2185b"

#: Picture styles: "lot" (jaxpark's lots), "tpcap" (the competition's figures), "auto" (by scenario).
STYLES = ("auto", "lot", "tpcap")
#: m of wall drawn around a jaxpark lot.
WALL = 0.35
#: m of view around TPCAP's planning area (obstacles outside the area are drawn up to there).
TPCAP_MARGIN = 1.0
#: m: an origin this far from 0 is shown as offsets from it (float labels cannot show 1e9 + 0.1).
BIG_ORIGIN = 1e5


# ---------------------------------------------------------------------------------------------
# Geometry helpers (NumPy: drawing must not compile anything).

def _corners(box) -> np.ndarray:
    """Corners ``[..., 4, 2]`` of boxes ``[..., 5]`` (same order as ``geometry.box_corners``)."""
    box = np.asarray(box, np.float64)
    x, y, yaw, length, width = (box[..., i] for i in range(5))
    c, s = np.cos(yaw), np.sin(yaw)
    along = np.array([-0.5, 0.5, 0.5, -0.5])
    across = np.array([-0.5, -0.5, 0.5, 0.5])
    lx, ly = along * length[..., None], across * width[..., None]
    return np.stack([x[..., None] + lx * c[..., None] - ly * s[..., None],
                     y[..., None] + lx * s[..., None] + ly * c[..., None]], axis=-1)


def _footprints(case: Case, x, y, yaw) -> np.ndarray:
    """Footprint boxes ``[T, 5]`` of the case's car at rear-axle poses (DESIGN.md §1)."""
    car = case.car
    length, width, rear = float(car.length), float(car.width), float(car.rear_overhang)
    off = 0.5 * length - rear
    x, y, yaw = (np.atleast_1d(np.asarray(a, np.float64)) for a in (x, y, yaw))
    return np.stack([x + off * np.cos(yaw), y + off * np.sin(yaw), yaw,
                     np.full_like(x, length), np.full_like(x, width)], axis=-1)


def moving_track(case: Case, n_samples: int, dt: float, trajectory: Trajectory | None = None) -> np.ndarray:
    """Real moving boxes ``[n_samples, M_real, 7]`` at ``t = k dt``, moved by the simulator's own
    law (:func:`jaxpark.pedestrians.move_obstacles`, through
    :func:`jaxpark.trajectory.moving_obstacle_track`), so the pictures show where the simulator
    and the trajectory check put them (yielding to the car as it drives ``trajectory``)."""
    mask = np.asarray(case.moving_mask, bool)
    poses = None if trajectory is None else np.stack([trajectory.x, trajectory.y, trajectory.yaw], axis=1)
    return moving_obstacle_track(case, max(int(n_samples), 1), dt, poses)[:, mask].astype(np.float64)


def _gear_signs(traj: Trajectory) -> np.ndarray:
    """+1 / -1 per sample interval (forward / reverse); standstill intervals take a neighbour's."""
    dx, dy = np.diff(traj.x), np.diff(traj.y)
    mid = traj.yaw[:-1] + 0.5 * np.angle(np.exp(1j * np.diff(traj.yaw)))
    ds = dx * np.cos(mid) + dy * np.sin(mid)
    sign = np.sign(ds)
    sign[np.abs(ds) < 1e-6] = 0.0
    speed_sign = np.sign(traj.v[1:])
    sign = np.where(sign == 0, speed_sign, sign)
    # Fill the remaining zeros forward, then backward.
    last = 1.0
    for i in range(sign.size):
        if sign[i] == 0:
            sign[i] = last
        last = sign[i]
    return sign


def _sample_gear(traj: Trajectory) -> np.ndarray:
    """+1 / -1 per sample (the gear of the interval that ends there; the first takes the next)."""
    if len(traj) < 2:
        return np.ones(len(traj))
    seg = _gear_signs(traj)
    return np.concatenate([seg[:1], seg])


# ---------------------------------------------------------------------------------------------
# Drawing.

def _fmt_time(seconds: float) -> str:
    if seconds < 1e-3:
        return f"{seconds * 1e6:.0f} µs"
    if seconds < 1.0:
        return f"{seconds * 1e3:.0f} ms"
    return f"{seconds:.2f} s"


def style_of(case: Case, style: str = "auto") -> str:
    """The look of a case's picture: ``"tpcap"`` (the competition's figures) for a TPCAP case,
    else ``"lot"``; an explicit ``"lot"`` / ``"tpcap"`` is kept."""
    if style not in STYLES:
        raise ValueError(f"style must be one of {', '.join(STYLES)}, got {style!r}")
    if style == "auto":
        from jaxpark.tpcap import is_tpcap_case
        return "tpcap" if is_tpcap_case(case) else "lot"
    return style


def polygons_of(case: Case) -> list[np.ndarray]:
    """The real polygon obstacles of ``case``, each its vertices ``f64[n, 2]`` in order (the
    padding dropped); ``[]`` for a case without polygons."""
    polygons = getattr(case, "polygons", None)
    if polygons is None or not np.size(polygons):
        return []
    mask = np.asarray(case.polygon_mask, bool)
    return [polygon_vertices(p) for p in np.asarray(polygons, np.float64)[mask]]


def goal_footprint(case: Case) -> np.ndarray:
    """The car's footprint box ``(x, y, yaw, length, width)`` centred in the spot on its heading
    (for a TPCAP case: the footprint at the goal pose, the spot less its growth)."""
    spot = np.asarray(case.spot, np.float64)
    return np.array([spot[0], spot[1], spot[2], float(case.car.length), float(case.car.width)])


def _origin(case: Case) -> tuple[float, float]:
    origin = getattr(case, "origin", None) or (0.0, 0.0)
    return float(origin[0]), float(origin[1])


def _nice_step(span: float, max_ticks: int = 7) -> float:
    for step in (0.5, 1.0, 2.0, 2.5, 5.0, 10.0, 20.0, 25.0, 50.0, 100.0, 200.0, 250.0, 500.0):
        if span / step <= max_ticks:
            return step
    return 10.0 ** math.ceil(math.log10(span / max_ticks))


def _frame_axes(ax, case: Case, xlim, ylim, labelled: bool) -> None:
    """Ticks and labels in the frame of the file the case came from (``case.origin`` added to
    the case's coordinates). An origin of :data:`BIG_ORIGIN` m or more (TPCAP cases near 1e9 m,
    where float labels cannot show centimetres) is shown as offsets from the origin instead,
    and the axis label says so."""
    ox, oy = _origin(case)
    big = max(abs(ox), abs(oy)) >= BIG_ORIGIN
    for axis, (lo, hi), o, name in ((ax.xaxis, xlim, ox, "x"), (ax.yaxis, ylim, oy, "y")):
        shift = 0.0 if big else o
        step = _nice_step(hi - lo)
        k0, k1 = math.ceil((lo + shift) / step - 1e-9), math.floor((hi + shift) / step + 1e-9)
        values = np.arange(k0, k1 + 1) * step
        axis.set_ticks(values - shift)
        axis.set_ticklabels([f"{v + 0.0:g}" for v in values])
        if big:
            axis.set_label_text(f"{name} − {name}₀ (m), {name}₀ = {o:.3f} m", fontsize=7, color="#555555")
        elif labelled or o:
            axis.set_label_text(f"{name} (m)", fontsize=7, color="#555555")


def _tpcap_verdict(case: Case, traj: Trajectory) -> dict:
    """:func:`jaxpark.tpcap.tpcap_success` of ``traj``, with a short reason when it fails."""
    from jaxpark.tpcap import POSITION_TOLERANCE, YAW_TOLERANCE_DEG, tpcap_success

    if len(traj) < 2:
        return {"success": False, "reason": "no path"}
    verdict = dict(tpcap_success(case, traj))
    reason = ""
    if not verdict["success"]:
        problems = " ".join(verdict.get("problems", []))
        if "collides" in problems or "leaves" in problems or "outside" in problems:
            reason = "collision"
        elif not verdict.get("valid", True):
            reason = "not drivable"
        elif verdict["goal_error_m"] > POSITION_TOLERANCE or verdict["goal_error_deg"] > YAW_TOLERANCE_DEG:
            reason = f"{verdict['goal_error_m']:.2f} m, {verdict['goal_error_deg']:.1f}° off the goal"
        elif not verdict["stopped"]:
            reason = "not stopped"
    verdict["reason"] = reason
    return verdict


def _title_of(case: Case, traj: Trajectory | None, check: TrajectoryCheck | None, method: str | None,
              style: str = "lot"):
    name = case.name or "case"
    if traj is None:
        scen = f" ({case.scenario})" if case.scenario else ""
        return f"{name}{scen}", C_WALL
    method = method or traj.method or "trajectory"
    line1 = f"{name} · {method}"
    parts = []
    if style == "tpcap":
        verdict = _tpcap_verdict(case, traj)
        ok = bool(verdict["success"])
        parts.append("success ✓" if ok else ("failed: " + verdict["reason"] if verdict["reason"] else "failed"))
        if traj.time_s:
            parts.append(f"plan {_fmt_time(traj.time_s)}")
        if len(traj) > 1:
            length, shifts = path_stats(traj)
            parts.append(f"{length:.1f} m")
            parts.append(f"{shifts} gear change{'' if shifts == 1 else 's'}")
        return line1 + "\n" + " · ".join(parts), (C_OK if ok else C_FAIL)
    if check is not None:
        parts.append("strict ✓" if check.strict else ("loose ✓, strict ✗" if check.loose else "strict ✗"))
        if not check.collision_free:
            parts.append("collision")
    if traj.time_s:
        parts.append(f"plan {_fmt_time(traj.time_s)}")
    if len(traj) > 1:
        parts.append(f"drive {traj.t[-1] - traj.t[0]:.1f} s")
    else:
        parts.append("no path")
    colour = C_WALL if check is None else (C_OK if check.strict else C_FAIL)
    return line1 + ("\n" + " · ".join(parts) if parts else ""), colour


def _collision_index(check: TrajectoryCheck, traj: Trajectory) -> int | None:
    """The sample nearest to the first collision that ``check`` reports (None without one)."""
    if check.collision_free:
        return None
    for p in check.problems:
        m = re.search(r"collides with .* at t = ([-+0-9.eE]+) s", p)
        if m:
            t = float(m.group(1))
            return int(np.clip(np.searchsorted(traj.t - traj.t[0], t - 1e-9), 0, len(traj) - 1))
    return len(traj) - 1


def _draw_box(ax, box, **kw):
    patch = Polygon(_corners(box), closed=True, **kw)
    ax.add_patch(patch)
    return patch


def _draw_arrow(ax, x, y, yaw, length, colour, width=0.12, zorder=5, alpha=1.0):
    dx, dy = length * math.cos(yaw), length * math.sin(yaw)
    ax.add_patch(FancyArrow(x, y, dx, dy, width=width, head_width=3.2 * width, head_length=3.0 * width,
                            length_includes_head=True, color=colour, zorder=zorder, alpha=alpha, lw=0))


def view_limits(case: Case, style: str = "auto") -> tuple[tuple[float, float], tuple[float, float]]:
    """``(xlim, ylim)`` of a case's picture in the case's frame: the lot (``case.lot``, any size)
    and its wall (``"lot"``) or a 1 m margin around TPCAP's planning area (``"tpcap"``)."""
    lot_w, lot_h = (float(v) for v in np.asarray(case.lot))
    pad = (WALL + 0.1) if style_of(case, style) == "lot" else TPCAP_MARGIN
    return (-pad, lot_w + pad), (-pad, lot_h + pad)


def draw_case(ax, case: Case, trajectory: Trajectory | None = None, *, check: TrajectoryCheck | None = None,
              method: str | None = None, title: str | bool | None = True, footprint_every_s: float | None = None,
              moving_horizon_s: float = 20.0, dt: float = 0.1, show_footprints: bool = True,
              show_path: bool = True, show_end: bool = True, moving_at_start: bool = True,
              style: str = "auto") -> None:
    """Draws one lot (and a trajectory on it) top-down on a matplotlib ``ax``.

    Args:
      case: an unbatched :class:`~jaxpark.cases.Case`; its lot may have any size (the axes
        follow ``case.lot``), its static obstacles are boxes and polygons (convex or not), both
        filled; ticks are in the frame of the file it came from (``case.origin`` added).
      trajectory: optional :class:`~jaxpark.trajectory.Trajectory` (rear-axle poses); its path is
        coloured by gear (forward blue, reverse vermilion) and the car's footprint is drawn every
        ``footprint_every_s`` seconds (default 1 s; 0.5 s on a TPCAP case driven in 40 s or less)
        and at the end.
      check: the :func:`~jaxpark.check_trajectory` result for the title and the collision mark
        (a red footprint and cross where the first collision happens); computed when ``None`` and
        a trajectory is given; ``False`` skips it.
      method: the method name for the title (default: ``trajectory.method``).
      title: ``True`` for the default title (name, method, strict success, plan and drive time;
        on a TPCAP case: TPCAP success, plan time, length and gear changes), a string for a
        custom one, ``False``/``None`` for none.
      moving_horizon_s: how far the paths of moving obstacles are drawn without a trajectory
        (with one they cover the episode).
      moving_at_start: draw the moving boxes filled at their t = 0 place (else only outlined,
        as :func:`animate` does, which draws them moving).
      style: ``"lot"`` (jaxpark's lots: walls, the spot dashed), ``"tpcap"`` (the competition's
        figures: obstacles dark grey, the planning area's border, the start and goal footprints
        outlined, axes labelled in metres) or ``"auto"`` (``"tpcap"`` for a TPCAP case).
    """
    style = style_of(case, style)
    tp = style == "tpcap"
    if check is None and trajectory is not None and len(trajectory):
        check = check_trajectory(case, trajectory)
    check = check or None  # False: not judged
    lot_w, lot_h = (float(v) for v in np.asarray(case.lot))
    xlim, ylim = view_limits(case, style)
    if tp:
        ax.set_facecolor(C_TP_OUTSIDE)
        ax.add_patch(Rectangle((0, 0), lot_w, lot_h, facecolor=C_TP_FLOOR, edgecolor="none", zorder=0.1))
        ax.add_patch(Rectangle((0, 0), lot_w, lot_h, fill=False, edgecolor=C_TP_AREA, lw=1.4, zorder=3.5))
        obst_face, obst_edge = C_TP_OBST, C_TP_OBST_EDGE
    else:
        ax.add_patch(Rectangle((-WALL, -WALL), lot_w + 2 * WALL, lot_h + 2 * WALL, facecolor=C_WALL,
                               edgecolor="none", zorder=0))
        ax.add_patch(Rectangle((0, 0), lot_w, lot_h, facecolor=C_FLOOR, edgecolor="none", zorder=0.1))
        obst_face, obst_edge = C_OBST, C_OBST_EDGE

    # Static obstacles: boxes and polygons (any simple polygon, non-convex ones too).
    obstacles = np.asarray(case.obstacles)[np.asarray(case.obstacle_mask, bool)]
    shapes = [c for c in _corners(obstacles)] if len(obstacles) else []
    shapes += polygons_of(case)
    if shapes:
        ax.add_collection(PolyCollection(shapes, closed=True, facecolors=obst_face, edgecolors=obst_edge,
                                         linewidths=0.8, zorder=2))

    spot = np.asarray(case.spot, np.float64)
    if tp:  # the goal footprint, outlined, with its heading
        goal = goal_footprint(case)
        _draw_box(ax, goal, fill=False, edgecolor=C_TP_GOAL, linewidth=1.6, zorder=6.5)
        _draw_arrow(ax, goal[0], goal[1], goal[2], 0.45 * goal[3], C_TP_GOAL, width=0.09, zorder=6.5)
    else:  # the spot: dashed rectangle and heading arrow
        _draw_box(ax, spot, fill=True, facecolor=C_SPOT, alpha=0.10, edgecolor="none", zorder=1)
        _draw_box(ax, spot, fill=False, edgecolor=C_SPOT, linestyle=(0, (4, 2.5)), linewidth=1.6, zorder=3)
        _draw_arrow(ax, spot[0] - 0.25 * spot[3] * math.cos(spot[2]), spot[1] - 0.25 * spot[3] * math.sin(spot[2]),
                    spot[2], 0.5 * spot[3], C_SPOT, width=0.1, zorder=3, alpha=0.9)

    # Moving obstacles: box at t = 0, dotted path of the centre, faint box at the end.
    n_moving = int(np.asarray(case.moving_mask).sum())
    if n_moving:
        if trajectory is not None and len(trajectory) > 1:
            step, n = trajectory.dt, len(trajectory)
        else:
            step, n = dt, int(round(moving_horizon_s / dt)) + 1
        track = moving_track(case, n, step, trajectory)
        for j in range(n_moving):
            ax.plot(track[:, j, 0], track[:, j, 1], linestyle=(0, (1, 2)), color=C_MOVING, lw=1.3, zorder=2.5)
            _draw_box(ax, track[-1, j, :5], fill=False, edgecolor=C_MOVING, linestyle=(0, (1, 1.5)), lw=1.0, zorder=2.5)
            if moving_at_start:
                _draw_box(ax, track[0, j, :5], facecolor=C_MOVING, edgecolor="#8a5a00", lw=0.8, zorder=4)
            else:
                _draw_box(ax, track[0, j, :5], fill=False, edgecolor=C_MOVING, linestyle=(0, (1, 1.5)), lw=1.0, zorder=2.5)

    # Start pose.
    start = np.asarray(case.start, np.float64)
    foot0 = _footprints(case, *start)[0]
    if tp:
        _draw_box(ax, foot0, fill=False, edgecolor=C_TP_START, lw=1.6, zorder=6.5)
        _draw_arrow(ax, foot0[0], foot0[1], start[2], 0.45 * foot0[3], C_TP_START, width=0.09, zorder=6.5)
    else:
        _draw_box(ax, foot0, facecolor=C_START, alpha=0.18, edgecolor="none", zorder=3)
        _draw_box(ax, foot0, fill=False, edgecolor=C_START, lw=1.4, zorder=6)
        _draw_arrow(ax, foot0[0], foot0[1], start[2], 0.45 * foot0[3], C_START, width=0.09, zorder=6)

    if trajectory is not None and len(trajectory):
        traj = trajectory
        gear = _sample_gear(traj)
        if footprint_every_s is None:
            footprint_every_s = 0.5 if tp and traj.t[-1] - traj.t[0] <= 40.0 else 1.0
        if show_footprints and len(traj) > 1:
            every = max(1, int(round(footprint_every_s / max(traj.dt, 1e-9)))) if footprint_every_s > 0 else 0
            idx = list(range(every, len(traj) - 1, every)) if every else []
            if idx:
                feet = _corners(_footprints(case, traj.x[idx], traj.y[idx], traj.yaw[idx]))
                cols = [C_FORWARD if gear[i] > 0 else C_REVERSE for i in idx]
                ax.add_collection(PolyCollection(feet, closed=True, facecolors="none", edgecolors=cols,
                                                 linewidths=0.7, alpha=0.55, zorder=4))
        if show_path and len(traj) > 1:
            pts = np.stack([traj.x, traj.y], axis=-1)
            segs = np.stack([pts[:-1], pts[1:]], axis=1)
            seg_gear = _gear_signs(traj)
            cols = [C_FORWARD if g > 0 else C_REVERSE for g in seg_gear]
            ax.add_collection(LineCollection(segs, colors=cols, linewidths=1.6 if tp else 2.0, zorder=7,
                                             capstyle="round"))
        if show_end and len(traj) > 1:  # final pose
            end_foot = _footprints(case, traj.x[-1], traj.y[-1], traj.yaw[-1])[0]
            end_col = C_FORWARD if gear[-1] > 0 else C_REVERSE
            _draw_box(ax, end_foot, facecolor=end_col, alpha=0.15 if tp else 0.28, edgecolor="none", zorder=5)
            _draw_box(ax, end_foot, fill=False, edgecolor=end_col, lw=1.2 if tp else 1.5, zorder=6)
            _draw_arrow(ax, end_foot[0], end_foot[1], traj.yaw[-1], 0.45 * end_foot[3], end_col, width=0.09, zorder=6)
        hit = _collision_index(check, traj) if check and show_end else None
        if hit is not None:
            foot = _footprints(case, traj.x[hit], traj.y[hit], traj.yaw[hit])[0]
            _draw_box(ax, foot, fill=False, edgecolor=C_FAIL, lw=2.0, zorder=8)
            ax.plot(foot[0], foot[1], marker="X", color=C_FAIL, markersize=9, markeredgecolor="white", zorder=9)

    ax.set_xlim(*xlim)
    ax.set_ylim(*ylim)
    ax.set_aspect("equal")
    _frame_axes(ax, case, xlim, ylim, labelled=tp)
    ax.tick_params(labelsize=7, length=2, colors="#666666")
    for s in ax.spines.values():
        s.set_visible(False)
    if title:
        if isinstance(title, str):
            ax.set_title(title, fontsize=9)
        else:
            text, colour = _title_of(case, trajectory, check, method, style)
            ax.set_title(text, fontsize=9, color=colour)


def _legend_handles(with_trajectory: bool, with_moving: bool, styles: Sequence[str] = ("lot",)):
    handles = []
    if "lot" in styles:
        handles += [Patch(facecolor=C_OBST, edgecolor=C_OBST_EDGE, label="obstacle"),
                    Patch(facecolor=C_SPOT, alpha=0.25, edgecolor=C_SPOT, linestyle="--", label="spot"),
                    Patch(facecolor=C_START, alpha=0.3, edgecolor=C_START, label="start")]
    if "tpcap" in styles:
        both = " (TPCAP)" if "lot" in styles else ""
        handles += [Patch(facecolor=C_TP_OBST, edgecolor=C_TP_OBST_EDGE, label="obstacle" + both),
                    Patch(facecolor="none", edgecolor=C_TP_AREA, label="planning area"),
                    Patch(facecolor="none", edgecolor=C_TP_START, lw=1.5, label="start" + both),
                    Patch(facecolor="none", edgecolor=C_TP_GOAL, lw=1.5, label="goal")]
    if with_moving:
        handles.append(Line2D([], [], color=C_MOVING, linestyle=":", marker="s", markersize=6, label="moving obstacle"))
    if with_trajectory:
        handles += [Line2D([], [], color=C_FORWARD, lw=2, label="forward"),
                    Line2D([], [], color=C_REVERSE, lw=2, label="reverse")]
    return handles


def _panel_aspect(cases: Sequence[Case], styles: Sequence[str]) -> float:
    """Height / width of the panels: the tallest lot's view, within [0.45, 2.2]."""
    ratios = []
    for case, style in zip(cases, styles):
        (x0, x1), (y0, y1) = view_limits(case, style)
        ratios.append((y1 - y0) / (x1 - x0))
    return float(np.clip(max(ratios), 0.45, 2.2))


def render_cases(cases: Sequence[Case], trajectories: Sequence[Trajectory | None] | None = None,
                 out: str | os.PathLike = "cases.png", *, methods: Sequence[str | None] | None = None,
                 checks: Sequence[TrajectoryCheck | None] | None = None, ncols: int | None = None,
                 panel_inches: float | None = None, dpi: int = 130, suptitle: str | None = None,
                 style: str = "auto") -> str:
    """Draws ``cases`` (with their ``trajectories``, ``None`` entries allowed) side by side in a
    grid and saves the figure to ``out`` (any format matplotlib writes: .png, .pdf, .svg).
    ``panel_inches`` is a panel's width (default 3.6, 5.5 for a single TPCAP case); its height
    follows the lots' shape. ``style`` as :func:`draw_case`'s. Returns ``out``."""
    cases = list(cases)
    if not cases:
        raise ValueError("render_cases needs at least one case")
    trajectories = list(trajectories) if trajectories is not None else [None] * len(cases)
    if len(trajectories) != len(cases):
        raise ValueError(f"{len(cases)} cases but {len(trajectories)} trajectories")
    methods = list(methods) if methods is not None else [None] * len(cases)
    checks = list(checks) if checks is not None else [None] * len(cases)
    styles = [style_of(c, style) for c in cases]
    n = len(cases)
    if panel_inches is None:
        panel_inches = 5.5 if n == 1 and styles[0] == "tpcap" else 3.6
    ncols = ncols or (n if n <= 3 else (2 if n == 4 else 3))
    ncols = min(ncols, n)
    nrows = math.ceil(n / ncols)
    has_traj = any(t is not None for t in trajectories)
    aspect = _panel_aspect(cases, styles)
    labels = "tpcap" in styles                     # axis labels: less width, more height a panel
    extra = 0.55 + (0.3 if has_traj else 0) + (0.45 * nrows if labels else 0)
    height = (panel_inches - (0.6 if labels else 0.0)) * aspect * nrows + extra
    fig, axes = plt.subplots(nrows, ncols, figsize=(panel_inches * ncols, height), squeeze=False)
    for i, ax in enumerate(axes.flat):
        if i >= n:
            ax.axis("off")
            continue
        draw_case(ax, cases[i], trajectories[i], check=checks[i], method=methods[i], style=styles[i])
    with_moving = any(int(np.asarray(c.moving_mask).sum()) for c in cases)
    handles = _legend_handles(has_traj, with_moving, sorted(set(styles)))
    fig.legend(handles=handles, loc="lower center", ncol=min(len(handles), 7 if ncols > 1 else 4), fontsize=8,
               frameon=False)
    if suptitle:
        fig.suptitle(suptitle, fontsize=11)
    rows_of_legend = math.ceil(len(handles) / min(len(handles), 7 if ncols > 1 else 4))
    bottom = (0.05 if nrows == 1 else 0.035) * (1 + 0.6 * (rows_of_legend - 1))
    fig.tight_layout(rect=(0, min(bottom, 0.2), 1, 0.96 if suptitle else 1))
    out = os.fspath(out)
    _save_figure(fig, out, dpi)
    return out


def animate(case: Case, trajectory: Trajectory | None, out_gif: str | os.PathLike, *, fps: float | None = None,
            max_frames: int = 120, dpi: int = 80, inches: float = 5.0, duration_s: float = 10.0,
            dt: float = 0.1, method: str | None = None, style: str = "auto") -> str:
    """Animates one episode to a GIF (matplotlib's pillow writer): the car's footprint drives the
    trajectory and the moving obstacles move; the path is drawn faintly behind. Without a
    trajectory only the moving obstacles move (for ``duration_s``). Frames are every k-th sample
    (at most ``max_frames``), played at about real time (``fps``, at most 20). ``inches`` is the
    width (the height follows the lot's shape); ``style`` as :func:`draw_case`'s. Returns the path."""
    out_gif = os.fspath(out_gif)
    if trajectory is not None and len(trajectory):
        n, step = len(trajectory), (trajectory.dt or dt)
    else:
        trajectory, n, step = None, int(round(duration_s / dt)) + 1, dt
    stride = max(1, math.ceil(n / max_frames))
    frames = list(range(0, n, stride))
    if frames[-1] != n - 1:
        frames.append(n - 1)
    fps = fps or min(20.0, 1.0 / (step * stride))
    aspect = _panel_aspect([case], [style_of(case, style)])
    labels = 0.35 if style_of(case, style) == "tpcap" else 0.0
    fig, ax = plt.subplots(figsize=(inches, inches * aspect + 0.4 + labels))
    check = check_trajectory(case, trajectory) if trajectory is not None else None
    draw_case(ax, case, trajectory, check=check, method=method, show_footprints=False, show_end=False,
              moving_at_start=False, style=style)
    # Fade the drawn path: the moving car is the subject.
    for coll in ax.collections:
        if isinstance(coll, LineCollection):
            coll.set_alpha(0.35)
    track = moving_track(case, n, step, trajectory)
    mov_patches = [_draw_box(ax, track[0, j, :5], facecolor=C_MOVING, edgecolor="#8a5a00", lw=1.0, zorder=8)
                   for j in range(track.shape[1])]
    car_patch = None
    if trajectory is not None:
        gear = _sample_gear(trajectory)
        feet = _footprints(case, trajectory.x, trajectory.y, trajectory.yaw)
        car_patch = _draw_box(ax, feet[0], facecolor=C_FORWARD, alpha=0.55, edgecolor="#102030", lw=1.2, zorder=9)
        hit = _collision_index(check, trajectory) if check else None
    clock = ax.text(0.02, 0.975, "", transform=ax.transAxes, ha="left", va="top", fontsize=9, zorder=10,
                    bbox=dict(boxstyle="round,pad=0.25", facecolor="white", alpha=0.8, edgecolor="none"))
    fig.tight_layout()

    def update(k):
        artists = [clock]
        for j, p in enumerate(mov_patches):
            p.set_xy(_corners(track[k, j, :5]))
            artists.append(p)
        if car_patch is not None:
            car_patch.set_xy(_corners(feet[k]))
            car_patch.set_facecolor(C_FORWARD if gear[k] > 0 else C_REVERSE)
            crashed = hit is not None and k >= hit
            car_patch.set_edgecolor(C_FAIL if crashed else "#102030")
            car_patch.set_linewidth(2.2 if crashed else 1.2)
            artists.append(car_patch)
            v = trajectory.v[k]
            clock.set_text(f"t = {k * step:4.1f} s   v = {v:+.2f} m/s   {'D' if gear[k] > 0 else 'R'}"
                           + ("   collision" if crashed else ""))
        else:
            clock.set_text(f"t = {k * step:4.1f} s")
        return artists

    anim = animation.FuncAnimation(fig, update, frames=frames, blit=False)
    out_gif = os.fspath(out_gif)
    _ensure_dir(out_gif)
    # PillowWriter writes to a path: a temporary one beside the target, renamed when complete.
    tmp = os.path.join(os.path.dirname(os.path.abspath(out_gif)), f".{os.path.basename(out_gif)}.tmp.gif")
    try:
        anim.save(tmp, writer=animation.PillowWriter(fps=fps), dpi=dpi)
        os.replace(tmp, out_gif)
    except OSError as e:
        raise WriteError(f"cannot write {out_gif}: {e.strerror or e}") from None
    finally:
        plt.close(fig)
        if os.path.exists(tmp):
            os.unlink(tmp)
    return out_gif


# ---------------------------------------------------------------------------------------------
# Learning curves.

_STEP_KEYS = ("env_steps", "env_step", "steps", "step", "total_steps", "timesteps", "global_step")
_WALL_KEYS = ("wall_s", "wall_time_s", "wall_time", "elapsed_s", "time_s", "elapsed", "time")
_CURVES = {  # panel -> metric names matched against the last component of a (flattened) key
    "strict": ("strict_success", "strict"),
    "loose": ("loose_success", "loose"),
    "return": ("return", "episode_return", "mean_return", "ep_return"),
    "alpha": ("alpha",),
}


def _flatten(record: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in record.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(_flatten(v, key + "/"))
        elif isinstance(v, (int, float)) and not isinstance(v, bool) and v is not None:
            out[key] = float(v)
    return out


def _leaf(key: str) -> str:
    leaf = key.replace(".", "/").split("/")[-1]
    for prefix in ("eval_", "train_", "mean_"):
        if leaf.startswith(prefix) and leaf[len(prefix):]:
            leaf = leaf[len(prefix):]
    return leaf


def read_metrics(path: str | os.PathLike) -> list[dict]:
    """The records of a ``metrics.jsonl`` (one JSON object a line; nested objects flattened to
    ``a/b`` keys, non-numbers dropped, blank or broken lines skipped with a warning)."""
    path = os.fspath(path)
    if not os.path.exists(path):
        raise FileNotFoundError(f"{path}: no such metrics file")
    records = []
    with open(path, encoding="utf-8") as f:
        for i, line in enumerate(f, 1):
            line = line.strip()
            if not line:
                continue
            try:
                rec = json.loads(line)
            except json.JSONDecodeError as e:
                warnings.warn(f"{path}:{i}: skipping a line that is not JSON ({e})")
                continue
            if isinstance(rec, dict):
                records.append(_flatten(rec))
    return records


def _series(records: list[dict], x_keys: Sequence[str], names: Sequence[str]):
    """``{metric_key: (x, y)}`` for every key whose leaf is one of ``names`` (x from the first
    ``x_keys`` present in a record)."""
    keys = sorted({k for r in records for k in r if _leaf(k) in names and k not in _STEP_KEYS + _WALL_KEYS})
    out = {}
    for key in keys:
        xs, ys = [], []
        for r in records:
            if key not in r or not math.isfinite(r[key]):
                continue
            x = next((r[k] for k in x_keys if k in r), None)
            if x is None:
                continue
            xs.append(x), ys.append(r[key])
        if xs:
            order = np.argsort(xs, kind="stable")
            out[key] = (np.asarray(xs)[order], np.asarray(ys)[order])
    return out


def plot_learning_curves(metrics_jsonl_paths: Sequence[str | os.PathLike] | str, out_png: str | os.PathLike, *,
                         labels: Sequence[str] | None = None, dpi: int = 120) -> str:
    """Plots learning curves of one or more runs: success (strict solid, loose dashed), return and
    the SAC temperature alpha (log scale), against env steps (top row) and wall time (bottom row).

    Each ``metrics.jsonl`` holds one JSON object a line. Accepted keys (nested objects are
    flattened, so ``{"eval": {"strict_success": ..}}`` works too): x axes ``env_steps`` (or
    ``steps``/``step``/``total_steps``) and ``wall_s`` (or ``wall_time``/``elapsed_s``/``time_s``);
    metrics whose last key part (less an ``eval_``/``train_`` prefix) is ``strict_success``,
    ``loose_success``, ``return``/``episode_return`` or ``alpha``. A metric missing from a run is
    left out of its panel. Returns ``out_png``.
    """
    if isinstance(metrics_jsonl_paths, (str, os.PathLike)):
        metrics_jsonl_paths = [metrics_jsonl_paths]
    paths = [os.fspath(p) for p in metrics_jsonl_paths]
    if not paths:
        raise ValueError("plot_learning_curves needs at least one metrics.jsonl")
    runs = [read_metrics(p) for p in paths]
    if labels is None:
        labels = [_run_label(p) for p in paths]
    fig, axes = plt.subplots(2, 3, figsize=(13, 6.6), squeeze=False)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    panels = [("success", ("strict", "loose")), ("return", ("return",)), ("alpha", ("alpha",))]
    plotted = np.zeros((2, 3), bool)
    for row, (x_keys, x_label, x_scale) in enumerate([(_STEP_KEYS, "env steps", 1.0), (_WALL_KEYS, "wall time (min)", 1 / 60)]):
        for col, (panel, metrics) in enumerate(panels):
            ax = axes[row, col]
            for r, (records, label) in enumerate(zip(runs, labels)):
                colour = colours[r % len(colours)]
                for metric in metrics:
                    series = _series(records, x_keys, _CURVES[metric])
                    styles = ["-", "--", ":", "-."]
                    for s, (key, (x, y)) in enumerate(series.items()):
                        style = "--" if metric == "loose" else styles[s % len(styles)]
                        name = f"{label} {metric}" if panel == "success" else label
                        if len(series) > 1:
                            name = f"{name} [{key}]"
                        ax.plot(x * x_scale, y, style, color=colour, lw=1.5, label=name, marker="." if len(x) < 30 else None)
                        plotted[row, col] = True
            ax.set_xlabel(x_label, fontsize=9)
            ax.set_ylabel({"success": "success rate", "return": "episode return", "alpha": "alpha (SAC temperature)"}[panel], fontsize=9)
            ax.grid(True, alpha=0.3)
            ax.tick_params(labelsize=8)
            if row == 0:
                ax.xaxis.set_major_formatter(EngFormatter(sep=""))
            if panel == "success":
                ax.set_ylim(-0.03, 1.03)
            if panel == "alpha" and plotted[row, col]:
                ax.set_yscale("log")
            if not plotted[row, col]:
                ax.text(0.5, 0.5, "not logged", transform=ax.transAxes, ha="center", va="center", color="#999999")
            elif col == 0 or len(runs) > 1:
                ax.legend(fontsize=7, loc="best")
    axes[0, 0].set_title("success (strict —, loose - -)", fontsize=10)
    axes[0, 1].set_title("return", fontsize=10)
    axes[0, 2].set_title("alpha", fontsize=10)
    if not plotted.any():
        warnings.warn(f"no known metric found in {paths}; keys seen: {sorted({k for r in runs for rec in r for k in rec})[:20]}")
    fig.tight_layout()
    out_png = os.fspath(out_png)
    _save_figure(fig, out_png, dpi)
    return out_png


def _run_label(path: str) -> str:
    parent = os.path.basename(os.path.dirname(os.path.abspath(path)))
    return parent or os.path.basename(path)


# ---------------------------------------------------------------------------------------------
# The command line.

def _plan(cases: list[Case], method: str, policy: str | None, hybrid_config: str | None, seed: int,
          finish: str = "policy", fallback: str | None = None) -> list[Trajectory]:
    """The trajectories of ``method`` on ``cases``, planned by the one planner interface
    (:func:`jaxpark.planners.dispatch.make_planner`), as ``python -m jaxpark.plan`` plans them
    (with ``fallback``, the hybrid planner; ``hybrid_config`` is then the fallback's)."""
    from jaxpark.planners.dispatch import make_planner

    if method == "hybrid_astar":
        planner = make_planner(method, config=hybrid_config)
    else:
        from jaxpark.cli import finish_overrides

        overrides = finish_overrides(finish)
        extra = {"fallback": fallback, "config": hybrid_config} if fallback else {}
        planner = make_planner(method, policy=policy, seed=seed, **({"overrides": overrides} if overrides else {}),
                               **extra)
        got = getattr(planner.policy, "method", method)
        if got and got != method:
            warnings.warn(f"{policy} holds a {got!r} policy, drawn as --method {method}")
    out: list[Trajectory] = []
    while len(out) < len(cases):
        # A planner that raises on a case does not stop the picture: that case is drawn as
        # failed (its start pose only, the error in the trajectory's info) and planning goes on
        # with the cases after it.
        plans = planner.plan(cases[len(out):])
        try:
            for traj in plans:
                out.append(traj)
                if len(out) == len(cases):
                    break
        except Exception as e:  # noqa: BLE001 - reported, drawn as a failure
            case = cases[len(out)]
            print(f"warning: {method} failed on case {case.name!r}: {type(e).__name__}: {e}", file=sys.stderr)
            out.append(_no_path(case, method, f"planner error: {type(e).__name__}: {e}"))
        else:
            if len(out) < len(cases):
                raise ValueError(f"the {method} planner returned {len(out)} trajectories for {len(cases)} cases")
    return out


def _no_path(case: Case, method: str, failure: str) -> Trajectory:
    """A one-sample trajectory at the start pose: a case the planner gave no path for."""
    x, y, yaw = (np.array([float(v)]) for v in np.asarray(case.start, np.float64))
    return Trajectory(t=np.zeros(1), x=x, y=y, yaw=yaw, v=np.zeros(1), steer=np.zeros(1), success=False,
                      collision=False, time_s=0.0, method=method, info={"failure": failure})


def _to_case_frame(case: Case, traj: Trajectory) -> Trajectory:
    """``traj`` in the case's frame: one saved in the file's frame (it starts at the start pose
    plus ``case.origin``, as :meth:`Trajectory.shifted` writes it) is shifted back."""
    ox, oy = _origin(case)
    if not (ox or oy) or not len(traj):
        return traj
    sx, sy = (float(v) for v in np.asarray(case.start, np.float64)[:2])
    if math.hypot(traj.x[0] - sx, traj.y[0] - sy) > 0.01 and math.hypot(traj.x[0] - sx - ox, traj.y[0] - sy - oy) <= 0.01:
        return traj.shifted((-ox, -oy))
    return traj


def _trajectories_from(path: str, cases: Sequence[Case]) -> tuple[list[Trajectory | None], str | None]:
    """Trajectories for ``cases`` from a CSV/JSON file (one case) or a directory of ``NAME.csv``
    / ``NAME.json`` (``python -m jaxpark.plan``'s output; its ``summary.json`` names the method)."""
    if os.path.isdir(path):
        method, times, files = None, {}, {}
        summary = os.path.join(path, "summary.json")
        if os.path.exists(summary):
            try:
                with open(summary, encoding="utf-8") as f:
                    data = json.load(f)
                method = data.get("method")
                times = {k: float(v["time_s"]) for k, v in (data.get("cases") or {}).items()
                         if isinstance(v, dict) and isinstance(v.get("time_s"), (int, float))}
            except (OSError, json.JSONDecodeError, AttributeError, TypeError, ValueError):
                method, times, files = None, {}, {}
        out = []
        for c in cases:
            candidates = ([files[c.name]] if c.name in files else []) + [c.name + ".json", c.name + ".csv"]
            found = [os.path.join(path, f) for f in candidates if os.path.exists(os.path.join(path, f))]
            if not found:
                warnings.warn(f"no trajectory for case {c.name!r} in {path} (looked for {c.name}.json / {c.name}.csv)")
                out.append(None)
                continue
            traj = _to_case_frame(c, Trajectory.load(found[0]))
            if not traj.time_s and c.name in times:
                traj.time_s = times[c.name]
            if not traj.method and method:
                traj.method = method
            out.append(traj)
        if all(t is None for t in out):
            raise FileNotFoundError(f"{path} holds no trajectory for any of the cases {[c.name for c in cases]}")
        return out, method
    if not os.path.exists(path):
        raise FileNotFoundError(f"{path}: no such trajectory file")
    if len(cases) != 1:
        raise ValueError(f"--trajectory {path} is one trajectory but {len(cases)} cases are selected; "
                         f"pick one with --case NAME (or give a directory of NAME.csv files)")
    return [_to_case_frame(cases[0], Trajectory.load(path))], None


def _ensure_dir(path: str) -> None:
    d = os.path.dirname(os.path.abspath(path))
    os.makedirs(d, exist_ok=True)


def _save_figure(fig, out: str, dpi: int) -> None:
    """Saves ``fig`` to ``out`` atomically (the format from the extension) and closes it."""
    _ensure_dir(out)
    fmt = os.path.splitext(out)[1].lstrip(".").lower() or "png"
    try:
        with atomic_write(out, "wb") as f:
            fig.savefig(f, dpi=dpi, format=fmt)
    finally:
        plt.close(fig)


def _select(cases: list[Case], names: Sequence[str] | None, max_cases: int, path: str) -> list[Case]:
    if names:
        by_name = {c.name: c for c in cases}
        missing = [n for n in names if n not in by_name]
        if missing:
            avail = ", ".join(c.name for c in cases[:40]) + (" ..." if len(cases) > 40 else "")
            raise CaseError(f"{path}: no case named {', '.join(map(repr, missing))}; available: {avail}")
        return [by_name[n] for n in names]
    return cases[:max_cases]


def main(argv: Sequence[str] | None = None) -> int:
    from jaxpark.planners.dispatch import FALLBACKS, LEARNED, METHODS

    parser = argparse.ArgumentParser(
        prog="python -m jaxpark.render", description=__doc__.split("\n\n")[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="Examples:\n" + "\n".join(l for l in __doc__.splitlines() if l.strip().startswith("python -m jaxpark.render")))
    parser.add_argument("--cases", metavar="FILE",
                        help="a case file: jaxpark-cases/1 or /2 JSON, or a TPCAP benchmark CSV (one case, e.g. Case1.csv)")
    parser.add_argument("--case", action="append", metavar="NAME",
                        help="draw only this case (repeatable); default: the first --max-cases cases of the file")
    parser.add_argument("--max-cases", type=int, default=6, help="at most this many cases when --case is omitted (default 6)")
    parser.add_argument("--method", choices=METHODS, help="plan the trajectories with this method")
    parser.add_argument("--policy", metavar="DIR", help="trained policy directory for a learned --method")
    from jaxpark.cli import add_finish_argument

    add_finish_argument(parser)
    parser.add_argument("--fallback", choices=FALLBACKS,
                        help="a learned --method with this planner on the cases it does not park (the hybrid planner)")
    parser.add_argument("--hybrid-config", metavar="YAML",
                        help="Hybrid A* config, of --method hybrid_astar or the --fallback (default: "
                             "configs/hybrid_astar.yaml when present, else the planner's defaults)")
    parser.add_argument("--seed", type=int, default=12345,
                        help="seed of the sensor noise of a learned --method (default 12345, as evaluate and plan)")
    parser.add_argument("--trajectory", metavar="CSV_OR_JSON_OR_DIR",
                        help="a trajectory file for one case, or a directory of NAME.csv/NAME.json (jaxpark.plan --out)")
    parser.add_argument("--metrics", nargs="+", metavar="JSONL", help="plot learning curves of these metrics.jsonl files")
    parser.add_argument("--labels", nargs="+", help="run labels for --metrics (default: the run directories' names)")
    parser.add_argument("--out", required=True, help="output .png (or .pdf/.svg) picture, or .gif animation")
    parser.add_argument("--ncols", type=int, help="grid columns (default: up to 3)")
    parser.add_argument("--dpi", type=int, help="resolution (default 130 for pictures, 80 for GIFs)")
    parser.add_argument("--fps", type=float, help="GIF frames per second (default: about real time, at most 20)")
    args = parser.parse_args(argv)

    ext = os.path.splitext(args.out)[1].lower()
    if ext not in (".png", ".gif", ".pdf", ".svg", ".jpg", ".jpeg"):
        parser.error(f"--out must end in .png, .gif, .pdf or .svg, got {args.out!r}")
    try:
        if args.metrics:
            if ext == ".gif":
                parser.error("--metrics draws a static picture: use --out FILE.png")
            if args.labels and len(args.labels) != len(args.metrics):
                parser.error(f"{len(args.metrics)} --metrics files but {len(args.labels)} --labels")
            out = plot_learning_curves(args.metrics, args.out, labels=args.labels)
            print(f"wrote {out}")
            return 0
        if not args.cases:
            parser.error("give --cases FILE (or --metrics JSONL ...)")
        if args.method and args.trajectory:
            parser.error("give either --method (plan here) or --trajectory (draw a saved one), not both")
        if args.policy and not args.method:
            parser.error("--policy needs --method sac|dqn|ddqn")
        if args.method in LEARNED and not args.policy:
            parser.error(f"--method {args.method} needs --policy DIR (e.g. policies/{args.method}_perpendicular)")
        if args.method == "hybrid_astar" and args.policy:
            parser.error("--policy is only for the learned methods (sac, dqn, ddqn)")
        if args.fallback and args.method not in LEARNED:
            parser.error("--fallback needs a learned --method (sac, dqn, ddqn)")
        if args.hybrid_config and args.method != "hybrid_astar" and not args.fallback:
            parser.error("--hybrid-config needs --method hybrid_astar or --fallback hybrid_astar")
        if args.finish != "policy" and args.method not in LEARNED:
            parser.error("--finish needs a learned --method (sac, dqn, ddqn)")
        if args.max_cases < 1:
            parser.error("--max-cases must be at least 1")
        all_cases = load_cases(args.cases)
        cases = _select(all_cases, args.case, args.max_cases, args.cases)
        if not args.case and len(all_cases) > len(cases):
            print(f"drawing the first {len(cases)} of {len(all_cases)} cases (--max-cases, --case NAME)", file=sys.stderr)
        method = args.method
        trajectories: list[Trajectory | None] = [None] * len(cases)
        if args.method:
            t0 = time.perf_counter()
            trajectories = _plan(cases, args.method, args.policy, args.hybrid_config, args.seed, args.finish,
                                 args.fallback)
            print(f"planned {len(cases)} case(s) with {args.method} in {time.perf_counter() - t0:.1f} s", file=sys.stderr)
        elif args.trajectory:
            trajectories, method = _trajectories_from(args.trajectory, cases)
        if ext == ".gif":
            if len(cases) > 1:
                print(f"a GIF animates one episode: {cases[0].name} (choose with --case NAME)", file=sys.stderr)
            out = animate(cases[0], trajectories[0], args.out, fps=args.fps, dpi=args.dpi or 80, method=method)
        else:
            checks = [check_trajectory(c, t) if t is not None else None for c, t in zip(cases, trajectories)]
            out = render_cases(cases, trajectories, args.out, methods=[method] * len(cases), checks=checks,
                               ncols=args.ncols, dpi=args.dpi or 130)
            for c, t, k in zip(cases, trajectories, checks):
                if t is not None:
                    length, shifts = path_stats(t) if len(t) > 1 else (0.0, 0)
                    line = (f"{c.name:>14}  strict={int(k.strict)} loose={int(k.loose)} collision={int(not k.collision_free)} "
                            f"plan={t.time_s:.3f}s drive={t.t[-1] - t.t[0]:.1f}s length={length:.1f}m shifts={shifts}")
                    if style_of(c) == "tpcap":
                        verdict = _tpcap_verdict(c, t)
                        line += f" tpcap_success={int(verdict['success'])}"
                        if "goal_error_m" in verdict:
                            line += f" goal_error={verdict['goal_error_m']:.3f}m/{verdict['goal_error_deg']:.2f}deg"
                    failure = (t.info or {}).get("failure")
                    print(line + (f"  ({failure})" if failure else ""))
        print(f"wrote {out}")
        return 0
    except (CaseError, OSError, ValueError, ImportError) as e:   # ConfigError is a ValueError
        print(f"error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    from jaxpark.cli import run_main
    sys.exit(run_main(main, "render"))
