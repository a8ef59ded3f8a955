"""TPCAP benchmark cases: the CSV format of the Trajectory Planning Competition for Automated
Parking, loaded as :class:`~jaxpark.cases.Case` arrays, and what success means on them.

A TPCAP file is one row of comma-separated floats: the start ``x, y, θ`` and goal ``x, y, θ`` of
the rear-axle centre (m, rad); the number of obstacles ``N``; ``N`` vertex counts; then each
obstacle's vertices ``x1, y1, x2, y2, ...`` (not closed, either orientation, convex or not).
The car is the TPCAP car (``vehicle.car_preset("tpcap")``).

The lot of a TPCAP case is TPCAP's planning area: from :data:`AREA_MARGIN` (8 m) below the smaller
to 8 m beyond the larger of the start and goal coordinates, in x and in y; its border is a wall and
obstacles may reach outside it. Some cases sit at coordinates near 1e9 m, which float32 cannot
hold, so every case is re-centred: the file is read in float64 and the area's lower-left corner
becomes the origin of the case (``case.origin`` keeps it; :meth:`Trajectory.shifted
<jaxpark.trajectory.Trajectory.shifted>` returns a trajectory to the file's frame).

Success on a TPCAP case (:func:`tpcap_success`): the trajectory ends stopped with its rear axle
within :data:`POSITION_TOLERANCE` (0.10 m) of the goal and its heading within
:data:`YAW_TOLERANCE_DEG` (2°), with no contact with any obstacle and inside the area
(:func:`jaxpark.trajectory.check_trajectory` checks the contacts, the walls and the turning limit).
In the simulator the target spot of a TPCAP case is the car's footprint at the goal pose grown by
:data:`SPOT_GROWTH` on every side, so the env's strict rule (all corners in the spot, heading
within ``strict_yaw_deg``) is a little looser than the TPCAP rule; planners aim at the exact goal.
"""

from __future__ import annotations

import math
import os

import numpy as np

from jaxpark import geometry, vehicle
from jaxpark.cases import (MAX_MOVING, MAX_OBSTACLES, MAX_VERTICES, Case, CaseError, case_problems, polygon_arrays,
                           read_case_text)

#: m from the start / goal coordinates to the border of the planning area, in x and y.
AREA_MARGIN = 8.0
#: m of rear-axle distance to the goal at most, for success.
POSITION_TOLERANCE = 0.10
#: degrees of heading error at most, for success.
YAW_TOLERANCE_DEG = 2.0
#: m by which the goal footprint is grown on every side to make the simulator's target spot.
SPOT_GROWTH = 0.10
#: m/s at most at the end of a trajectory ("stopped").
STOPPED_SPEED = 0.2
SCENARIO = "tpcap"


def _fail(path: str, name: str, field: str, message: str):
    raise CaseError(f"{path}: case {name!r}: field '{field}': {message}")


def read_tpcap(path: str | os.PathLike, max_vertices: int = MAX_VERTICES):
    """The raw contents of a TPCAP CSV in the file's frame (float64): ``(start f64[3], goal f64[3],
    polygons)``, each polygon ``f64[n, 2]``. Raises :class:`CaseError` naming the file, the case
    (the file's stem) and the field for an unreadable file, a value that is not a finite number,
    counts that are not whole numbers, a vertex list of the wrong length, or a polygon that is not
    simple or has more than ``max_vertices`` vertices."""
    path = os.fspath(path)
    name = os.path.splitext(os.path.basename(path))[0]
    text = read_case_text(path, "TPCAP CSV")
    tokens = [t.strip() for t in text.replace("\n", ",").replace("\r", ",").split(",")]
    tokens = [t for t in tokens if t]
    labels = ["start.x", "start.y", "start.yaw", "goal.x", "goal.y", "goal.yaw", "obstacles"]
    values = []
    for i, token in enumerate(tokens):
        label = labels[i] if i < len(labels) else f"value[{i}]"
        try:
            value = float(token)
        except ValueError:
            _fail(path, name, label, f"must be a number, got {token!r}")
        if not math.isfinite(value):
            _fail(path, name, label, f"must be finite, got {token!r}")
        values.append(value)
    if len(values) < 7:
        missing = labels[len(values)]
        _fail(path, name, missing, f"is missing: a TPCAP row starts with start x, y, yaw, goal x, y, yaw "
                                   f"and the number of obstacles (the file has {len(values)} values)")
    start, goal = np.asarray(values[0:3]), np.asarray(values[3:6])
    n = values[6]
    if n != int(n) or n < 0:
        _fail(path, name, "obstacles", f"the number of obstacles must be a whole number >= 0, got {n}")
    n = int(n)
    counts = values[7:7 + n]
    if len(counts) < n:
        _fail(path, name, "vertex_counts", f"{n} obstacles need {n} vertex counts, the file has {len(counts)}")
    for j, c in enumerate(counts):
        if c != int(c) or not 3 <= c <= max_vertices:
            _fail(path, name, f"vertex_counts[{j}]", f"must be a whole number from 3 to {max_vertices}, got {c}")
    counts = [int(c) for c in counts]
    coords = values[7 + n:]
    if len(coords) != 2 * sum(counts):
        _fail(path, name, "vertices", f"the vertex counts need {2 * sum(counts)} coordinates, "
                                      f"the file has {len(coords)}")
    polygons, at = [], 0
    for j, c in enumerate(counts):
        points = geometry.drop_repeated_vertices(np.asarray(coords[at:at + 2 * c], np.float64).reshape(c, 2))
        at += 2 * c
        if len(points) < 3 or not geometry.polygon_is_simple(points - points.mean(axis=0)):
            _fail(path, name, f"obstacles[{j}].vertices",
                  "is not a simple polygon (its edges cross or touch, or it has no area)")
        polygons.append(points)
    return start, goal, polygons


def load_tpcap(path: str | os.PathLike, max_vertices: int = MAX_VERTICES) -> Case:
    """One TPCAP CSV as a re-centred :class:`Case` named after the file's stem (see the module
    docstring for the lot, the car, the spot and ``origin``)."""
    path = os.fspath(path)
    name = os.path.splitext(os.path.basename(path))[0]
    start, goal, polygons = read_tpcap(path, max_vertices)
    low = np.minimum(start[:2], goal[:2]) - AREA_MARGIN
    high = np.maximum(start[:2], goal[:2]) + AREA_MARGIN
    origin = (float(low[0]), float(low[1]))
    car = vehicle.car_preset("tpcap")
    offset = 0.5 * float(car.length) - float(car.rear_overhang)   # rear axle -> footprint centre
    gx, gy = goal[0] - low[0], goal[1] - low[1]
    gyaw = float(geometry.wrap_angle(goal[2]))
    spot = [gx + offset * math.cos(gyaw), gy + offset * math.sin(gyaw), gyaw,
            float(car.length) + 2 * SPOT_GROWTH, float(car.width) + 2 * SPOT_GROWTH]
    polys, polygon_mask = polygon_arrays([p - low for p in polygons])
    case = Case(
        car=car, lot=np.asarray(high - low, np.float32),
        start=np.asarray([start[0] - low[0], start[1] - low[1], geometry.wrap_angle(start[2])], np.float32),
        spot=np.asarray(spot, np.float32),
        obstacles=np.zeros((MAX_OBSTACLES, 5), np.float32), obstacle_mask=np.zeros(MAX_OBSTACLES, bool),
        moving=np.zeros((MAX_MOVING, 7), np.float32), moving_mask=np.zeros(MAX_MOVING, bool),
        polygons=polys, polygon_mask=polygon_mask, name=name, scenario=SCENARIO, origin=origin)
    goal_case = case.replace(spot=np.asarray(spot[:3] + [float(car.length), float(car.width)], np.float32))
    found = case_problems(goal_case)
    problems = [(f, m) for f, m in found if f == "start"]
    problems += [("goal", m.replace("the spot is not free: it", "the car at the goal pose"))
                 for f, m in found if f == "spot" and "fit" not in m]
    if problems:
        _fail(path, name, *problems[0])
    return case


def is_tpcap_case(case: Case) -> bool:
    """Whether ``case`` is a TPCAP benchmark case, judged by :func:`tpcap_success`: scenario
    ``"tpcap"`` and a spot that is the car's footprint grown by :data:`SPOT_GROWTH` (a goal pose,
    as :func:`load_tpcap` makes it; also after a round trip through a JSON case file). Random
    ``tpcap`` lots (:mod:`jaxpark.scenarios`) have a marked bay or gap instead and are judged by
    the simulator's strict rule."""
    if getattr(case, "scenario", "") != SCENARIO:
        return False
    spot, car = np.asarray(case.spot, np.float64), case.car
    return bool(abs(spot[3] - float(car.length) - 2 * SPOT_GROWTH) < 1e-3
                and abs(spot[4] - float(car.width) - 2 * SPOT_GROWTH) < 1e-3)


def goal_pose(case: Case) -> np.ndarray:
    """``f64[3]``: the rear-axle goal pose ``(x, y, yaw)`` of a TPCAP case in the case's frame
    (the car centred in the spot on its heading)."""
    spot = np.asarray(case.spot, np.float64)
    offset = 0.5 * float(case.car.length) - float(case.car.rear_overhang)
    return np.array([spot[0] - offset * math.cos(spot[2]), spot[1] - offset * math.sin(spot[2]), spot[2]])


def tpcap_success(case: Case, traj, position_tolerance: float = POSITION_TOLERANCE,
                  yaw_tolerance_deg: float = YAW_TOLERANCE_DEG) -> dict:
    """Whether ``traj`` (in the case's frame) solves the TPCAP case: ``{"success", "goal_error_m",
    "goal_error_deg", "stopped", "valid", "problems"}``; ``valid`` and ``problems`` come from
    :func:`jaxpark.trajectory.check_trajectory` (drivable by the car, no contact with any
    obstacle, inside the area), the goal is met within the tolerances and the car is stopped."""
    from jaxpark.trajectory import check_trajectory
    goal = goal_pose(case)
    report = check_trajectory(case, traj)
    problems = [p for p in report.problems if not p.startswith("not strictly parked")]
    error_m = float(math.hypot(traj.x[-1] - goal[0], traj.y[-1] - goal[1])) if len(traj) else math.inf
    error_deg = float(abs(math.degrees(geometry.wrap_angle(traj.yaw[-1] - goal[2])))) if len(traj) else math.inf
    stopped = bool(len(traj) and abs(traj.v[-1]) <= STOPPED_SPEED)
    if error_m > position_tolerance:
        problems.append(f"ends {error_m:.3f} m from the goal (tolerance {position_tolerance} m)")
    if error_deg > yaw_tolerance_deg:
        problems.append(f"ends {error_deg:.2f} deg off the goal heading (tolerance {yaw_tolerance_deg} deg)")
    if not stopped:
        problems.append(f"does not end stopped (|v| = {abs(traj.v[-1]) if len(traj) else math.nan:.2f} m/s)")
    return {"success": not problems, "goal_error_m": error_m, "goal_error_deg": error_deg, "stopped": stopped,
            "valid": bool(report.drivable and report.collision_free), "problems": problems}
