"""Trajectories: the one result type of every planner, its CSV/JSON files and its check.

A :class:`Trajectory` holds arrays ``t, x, y, yaw, v, steer`` (``f64[T]``) sampled every ``dt``
from the start pose (rear axle, DESIGN.md §6), plus ``success``, ``collision``, ``time_s`` (the
planning wall time) and the ``method`` name. :func:`check_trajectory` verifies that a trajectory
is drivable by the case's car, free of collisions (static, moving and walls, with sub-step
interpolation) and ends parked.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import os
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from jaxpark import geometry
from jaxpark.cases import Case
from jaxpark.fileio import atomic_write
from jaxpark.pedestrians import YIELD_MARGIN, move_obstacles

COLUMNS = ("t", "x", "y", "yaw", "v", "steer")
#: Rounding allowance (m and rad) of the drivability checks: float32 poses in a 20 m lot.
POSE_TOLERANCE = 2e-5


@dataclasses.dataclass
class Trajectory:
    """A planned or driven trajectory (arrays of equal length ``T``, SI units, radians)."""

    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    yaw: np.ndarray
    v: np.ndarray
    steer: np.ndarray
    success: bool = False
    collision: bool = False
    time_s: float = 0.0
    method: str = ""
    info: dict[str, Any] = dataclasses.field(default_factory=dict)

    def __post_init__(self):
        for name in COLUMNS:
            setattr(self, name, np.asarray(getattr(self, name), np.float64).reshape(-1))
        lengths = {len(getattr(self, name)) for name in COLUMNS}
        if len(lengths) != 1:
            raise ValueError(f"trajectory arrays have different lengths: { {n: len(getattr(self, n)) for n in COLUMNS} }")

    def __len__(self) -> int:
        return len(self.t)

    def shifted(self, origin) -> "Trajectory":
        """The same trajectory translated by ``origin = (x0, y0)`` (m, float64): a case's
        trajectory in the frame of the file the case came from (``case.origin``)."""
        x0, y0 = (float(v) for v in origin)
        return dataclasses.replace(self, x=self.x + x0, y=self.y + y0, info=dict(self.info))

    @property
    def dt(self) -> float:
        return float(self.t[1] - self.t[0]) if len(self) > 1 else 0.0

    def save_csv(self, path: str | os.PathLike) -> None:
        """Writes ``t,x,y,yaw,v,steer`` rows (TPCAP-style columns)."""
        with atomic_write(path) as f:
            writer = csv.writer(f)
            writer.writerow(COLUMNS)
            for row in zip(*(getattr(self, n) for n in COLUMNS)):
                writer.writerow([f"{v:.6f}" for v in row])

    def to_json(self) -> dict:
        return {"method": self.method, "success": bool(self.success), "collision": bool(self.collision),
                "time_s": float(self.time_s), "info": _jsonable(self.info),
                **{n: getattr(self, n).tolist() for n in COLUMNS}}

    def save_json(self, path: str | os.PathLike) -> None:
        with atomic_write(path) as f:
            json.dump(self.to_json(), f)

    @classmethod
    def from_json(cls, data: dict) -> "Trajectory":
        missing = [n for n in COLUMNS if n not in data]
        if missing:
            raise ValueError(f"trajectory JSON lacks {missing}")
        return cls(**{n: data[n] for n in COLUMNS}, success=bool(data.get("success", False)),
                   collision=bool(data.get("collision", False)), time_s=float(data.get("time_s", 0.0)),
                   method=str(data.get("method", "")), info=dict(data.get("info", {})))

    @classmethod
    def load(cls, path: str | os.PathLike) -> "Trajectory":
        """Loads a trajectory from ``.json`` or ``.csv`` (CSV carries no success/method)."""
        path = os.fspath(path)
        if path.endswith(".json"):
            with open(path, encoding="utf-8") as f:
                return cls.from_json(json.load(f))
        with open(path, newline="", encoding="utf-8") as f:
            reader = csv.reader(f)
            header = next(reader, None)
            if header is None or tuple(h.strip() for h in header) != COLUMNS:
                raise ValueError(f"{path}: expected the header {','.join(COLUMNS)}, got {header}")
            rows = np.asarray([[float(v) for v in row] for row in reader if row], np.float64).reshape(-1, 6)
        return cls(*rows.T)


def _jsonable(value):
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, (np.ndarray, jnp.ndarray)):
        return np.asarray(value).tolist()
    if isinstance(value, (np.generic,)):
        return value.item()
    return value


# ---------------------------------------------------------------------------------------------
# Checks.

@dataclasses.dataclass
class TrajectoryCheck:
    """What :func:`check_trajectory` found. ``ok`` = drivable, collision-free and strictly parked."""

    ok: bool
    drivable: bool
    collision_free: bool
    strict: bool
    loose: bool
    problems: list[str]
    length_m: float
    gear_shifts: int
    max_curvature: float
    curvature_limit: float
    final_position_error: float
    final_yaw_error: float

    def to_json(self) -> dict:
        return dataclasses.asdict(self)


def path_stats(traj: Trajectory) -> tuple[float, int]:
    """``(length_m, gear_shifts)``: arc length and number of driving-direction reversals."""
    ds = _signed_steps(traj)
    moving = ds[np.abs(ds) > 1e-4]
    shifts = int(np.count_nonzero(np.diff(np.sign(moving)))) if moving.size > 1 else 0
    return float(np.abs(ds).sum()), shifts


#: The keys of :func:`path_quality`.
QUALITY_KEYS = ("length_m", "gear_shifts", "duration_s", "max_steer_rate")


def path_quality(traj: Trajectory) -> dict:
    """How good a path is, success or not: ``length_m`` (arc length), ``gear_shifts`` (driving
    direction reversals), ``duration_s`` (time from the start to the last sample: the time to
    park when it parks) and ``max_steer_rate`` (rad/s, the largest change of the steering angle
    between samples per second)."""
    length, shifts = path_stats(traj)
    rate = float(np.max(np.abs(np.diff(traj.steer))) / traj.dt) if len(traj) > 1 and traj.dt > 0 else 0.0
    duration = float(traj.t[-1] - traj.t[0]) if len(traj) else 0.0
    return {"length_m": round(length, 3), "gear_shifts": shifts, "duration_s": round(duration, 3),
            "max_steer_rate": round(rate, 4)}


def quality_summary(rows: list[dict], success_key: str = "strict") -> dict:
    """Median, 95th percentile and mean of each :data:`QUALITY_KEYS` metric over ``rows`` (dicts
    holding them), for all rows and apart for those that succeeded (``success_key``) and those
    that did not: ``{"all" | "success" | "failure": {"n", METRIC: {"median", "p95", "mean"}}}``."""
    out = {}
    for group, keep in (("all", lambda r: True), ("success", lambda r: bool(r[success_key])),
                        ("failure", lambda r: not r[success_key])):
        chosen = [r for r in rows if keep(r)]
        entry = {"n": len(chosen)}
        for key in QUALITY_KEYS:
            values = np.asarray([r[key] for r in chosen], np.float64)
            entry[key] = ({"median": round(float(np.median(values)), 3), "p95": round(float(np.percentile(values, 95)), 3),
                           "mean": round(float(values.mean()), 3)} if len(values) else None)
        out[group] = entry
    return out


def _signed_steps(traj: Trajectory) -> np.ndarray:
    dx, dy = np.diff(traj.x), np.diff(traj.y)
    mid = traj.yaw[:-1] + 0.5 * np.angle(np.exp(1j * np.diff(traj.yaw)))
    return dx * np.cos(mid) + dy * np.sin(mid)


def moving_obstacle_track(case: Case, n_samples: int, dt: float, car_poses=None) -> np.ndarray:
    """Moving boxes ``f32[n_samples, M, 7]`` at ``t = k dt`` under the simulator's motion law,
    yielding to the car at the rear-axle poses ``car_poses`` (``[T, 3]``: the car at sample
    ``k``, its last pose once they end; no car when None)."""
    case = jax.device_get(case)
    track = [np.asarray(case.moving, np.float32)]
    lot = np.asarray(case.lot, np.float32)
    static = tuple(np.asarray(a) for a in case.static_obstacles())
    poses = None if car_poses is None else np.asarray(car_poses, np.float32).reshape(-1, 3)
    for k in range(1, n_samples):
        car = None
        if poses is not None and len(poses):
            x, y, yaw = poses[min(k, len(poses) - 1)]
            car = np.asarray(case.car.footprint(x, y, yaw), np.float32)
        track.append(move_obstacles(track[-1], lot, np.float32(dt), static, car))
    return np.stack(track)


def substep_poses(traj: Trajectory, substeps: int = 4):
    """Poses between the samples: ``(x, y, yaw, t)``, each ``f64[(T - 1) substeps + 1]``, with
    ``substeps`` evenly spaced poses per interval (linear in position, yaw along the shorter
    turn), then the last sample."""
    if len(traj) < 2:
        return traj.x, traj.y, traj.yaw, np.zeros(len(traj))
    frac = np.arange(substeps) / substeps
    dyaw = np.angle(np.exp(1j * np.diff(traj.yaw)))
    between = lambda a, d: np.append((a[:-1, None] + d[:, None] * frac).reshape(-1), a[-1])
    xs, ys = between(traj.x, np.diff(traj.x)), between(traj.y, np.diff(traj.y))
    yaws = between(traj.yaw, dyaw)
    dt = traj.dt
    return xs, ys, yaws, np.arange(xs.size) / substeps * (dt if dt > 0 else 0.0)


def _may_come_near(case: Case, feet: np.ndarray, pose_time: np.ndarray, dt: float, margin: float) -> np.ndarray:
    """``bool[M]``: the moving obstacles that could come within the yield distance (or
    ``margin``) of the car's footprints ``feet`` ``[S, 5]`` at times ``pose_time`` ``[S]`` (every
    pose that is checked, the samples it yields to among them). A pedestrian walks at a
    constant speed (walls and obstacles only turn it, the car only stops it), so one whose start
    is farther from the footprint's centre at every pose's time ``t`` than its speed times
    ``t + dt`` plus both bounding radii and the margins never yields to the car and never meets it."""
    moving, mask = np.asarray(case.moving, np.float64), np.asarray(case.moving_mask, bool)
    feet = np.asarray(feet, np.float64)
    car_radius = np.hypot(0.5 * feet[0, 3] + YIELD_MARGIN, 0.5 * feet[0, 4] + YIELD_MARGIN)
    own_radius = 0.5 * np.hypot(moving[:, 3], moving[:, 4]) + np.sqrt(2.0) * margin
    speed = np.hypot(moving[:, 5], moving[:, 6])
    reach = speed[:, None] * (pose_time[None] + dt) + own_radius[:, None] + car_radius + 0.01
    dist = np.hypot(feet[None, :, 0] - moving[:, None, 0], feet[None, :, 1] - moving[:, None, 1])
    return mask & np.any(dist <= reach, axis=1)


def _moving_hits_at(case: Case, traj: Trajectory, feet: np.ndarray, pose_time: np.ndarray, substeps: int,
                    margin: float) -> np.ndarray:
    """:func:`moving_hits` for a NumPy ``case`` whose footprints at the :func:`substep_poses`
    (``feet`` ``[S, 5]`` at ``pose_time``) are already known."""
    n, dt = len(traj), traj.dt
    if not bool(np.any(case.moving_mask)) or n < 2 or dt <= 0:
        return np.zeros(len(feet), bool)
    near = _may_come_near(case, feet, pose_time, dt, margin)
    if not near.any():
        return np.zeros(len(feet), bool)
    # Pedestrians do not interact, so the ones that never come near move alike without them.
    case = case.replace(moving=np.asarray(case.moving)[near], moving_mask=np.asarray(case.moving_mask)[near])
    track = moving_obstacle_track(case, n, dt, np.stack([traj.x, traj.y, traj.yaw], axis=1))
    k = np.minimum(np.floor(pose_time / dt).astype(int), n - 1)
    w = (pose_time / dt - k)[:, None, None]
    boxes = (track[k] * (1 - w) + track[np.minimum(k + 1, n - 1)] * w)[..., :5]
    boxes = boxes + np.asarray([0.0, 0.0, 0.0, 2.0 * margin, 2.0 * margin], np.float32)
    return np.asarray(np.any(geometry.boxes_overlap(feet[:, None], boxes) & case.moving_mask, axis=1))


def moving_hits(case: Case, traj: Trajectory, substeps: int = 4, margin: float = 0.0) -> np.ndarray:
    """``bool[S]``: at each pose of :func:`substep_poses`, whether the footprint meets a moving
    obstacle (grown by ``margin`` m on every side) where the simulator's motion law puts it,
    yielding to this trajectory's car (:func:`moving_obstacle_track`, interpolated between
    samples). All False without moving obstacles."""
    case = jax.device_get(case)
    xs, ys, yaws, pose_time = substep_poses(traj, substeps)
    return _moving_hits_at(case, traj, case.car.footprint(xs, ys, yaws), pose_time, substeps, margin)


def check_trajectory(case: Case, traj: Trajectory, substeps: int = 4, max_speed: float = 2.5,
                     strict_yaw_deg: float = 5.0, strict_speed: float = 0.2, loose_distance: float = 0.5,
                     loose_yaw_deg: float = 10.0, start_tolerance: float = 1e-3) -> TrajectoryCheck:
    """Checks a trajectory on its case.

    - drivable: finite, uniform ``t``, starts at the case's start pose, every displacement along
      the heading (no sideways slip beyond the chord of an arc), curvature ``|dyaw / ds|`` within
      ``tan(max_steer) / wheelbase``, speed within ``max_speed``;
    - collision-free: the footprint at every sample and ``substeps`` interpolated poses between
      samples stays in the lot and clear of static boxes and polygons and of moving boxes
      (interpolated too);
    - strict / loose parked at the last sample (DESIGN.md §4).
    """
    problems: list[str] = []
    case = jax.device_get(case)  # NumPy from here on: eager geometry, nothing to compile
    car = case.car
    arrays = np.stack([getattr(traj, n) for n in COLUMNS])
    wheelbase, max_steer = float(car.wheelbase), float(car.max_steer)
    limit = np.tan(max_steer) / wheelbase
    if len(traj) == 0 or not np.all(np.isfinite(arrays)):
        return TrajectoryCheck(False, False, False, False, False, ["trajectory is empty or not finite"],
                               0.0, 0, float("inf"), limit, float("inf"), float("inf"))
    start = np.asarray(case.start, np.float64)
    if np.hypot(traj.x[0] - start[0], traj.y[0] - start[1]) > start_tolerance or \
            abs(np.angle(np.exp(1j * (traj.yaw[0] - start[2])))) > start_tolerance:
        problems.append(f"does not start at the case's start pose {start.tolist()}")
    dt = traj.dt
    if len(traj) > 1:
        steps_t = np.diff(traj.t)
        if dt <= 0 or np.max(np.abs(steps_t - dt)) > 1e-6 + 1e-6 * dt:
            problems.append("time stamps are not uniformly spaced")
    dx, dy = np.diff(traj.x), np.diff(traj.y)
    dyaw = np.angle(np.exp(1j * np.diff(traj.yaw)))
    mid = traj.yaw[:-1] + 0.5 * dyaw
    ds = dx * np.cos(mid) + dy * np.sin(mid)
    lateral = -dx * np.sin(mid) + dy * np.cos(mid)
    # An Euler step moves along the old heading: off the mid heading by |ds| sin(|dyaw| / 2).
    slip = np.abs(lateral) - np.abs(ds) * np.abs(np.sin(0.5 * dyaw)) - 1e-4
    if slip.size and slip.max() > 0:
        problems.append(f"sideways displacement of {np.abs(lateral).max():.4f} m at sample {int(slip.argmax()) + 1}")
    # Curvature |dyaw| / chord within the limit, up to the float32 rounding of stored poses
    # (POSE_TOLERANCE m, rad), which dominates for the millimetre steps of a crawling car.
    chord = np.hypot(dx, dy)
    excess = np.abs(dyaw) - limit * (1 + 1e-3) * (chord + POSE_TOLERANCE) - POSE_TOLERANCE
    measurable = chord > 1e-3
    max_curv = float(np.max(np.abs(dyaw[measurable]) / chord[measurable])) if measurable.any() else 0.0
    if excess.size and excess.max() > 0:
        i = int(excess.argmax())
        problems.append(f"curvature {abs(dyaw[i]) / max(chord[i], 1e-12):.4f} 1/m exceeds the car's limit "
                        f"{limit:.4f} 1/m at sample {i + 1}")
    if dt > 0 and ds.size and np.max(np.abs(ds)) / dt > max_speed * (1 + 1e-3) + 1e-6:
        problems.append(f"speed {np.max(np.abs(ds)) / dt:.3f} m/s exceeds max_speed {max_speed} m/s")
    drivable = not problems

    # Collisions, with `substeps` interpolated poses per interval.
    xs, ys, yaws, sample_time = substep_poses(traj, substeps)
    feet = car.footprint(xs, ys, yaws)
    lot = np.asarray(case.lot)
    wall = np.asarray(geometry.box_outside_lot(feet, lot[0], lot[1]))
    static = np.asarray(geometry.overlaps_static(feet, *case.static_obstacles()))
    hits = wall | static
    if bool(np.any(case.moving_mask)) and dt > 0:
        hits = hits | _moving_hits_at(case, traj, feet, sample_time, substeps, 0.0)
    if hits.any():
        first = int(np.argmax(hits))
        what = "a wall" if wall[first] else ("a static obstacle" if static[first] else "a moving obstacle")
        problems.append(f"collides with {what} at t = {sample_time[first]:.2f} s")
    collision_free = not hits.any()

    # Parked state at the end.
    spot = np.asarray(case.spot)
    foot = feet[-1]
    inside = bool(geometry.box_inside_box(foot, spot))
    yaw_err = float(np.angle(np.exp(1j * (traj.yaw[-1] - spot[2]))))
    pos_err = float(np.hypot(foot[0] - spot[0], foot[1] - spot[1]))
    strict = inside and abs(yaw_err) <= np.radians(strict_yaw_deg) and abs(traj.v[-1]) <= strict_speed and collision_free
    loose = pos_err <= loose_distance and abs(yaw_err) <= np.radians(loose_yaw_deg) and collision_free
    if not strict:
        problems.append(f"not strictly parked at the end (inside={inside}, yaw error {np.degrees(yaw_err):.1f} deg, "
                        f"speed {traj.v[-1]:.2f} m/s)")
    length, shifts = path_stats(traj)
    return TrajectoryCheck(ok=drivable and collision_free and strict, drivable=drivable,
                           collision_free=collision_free, strict=bool(strict), loose=bool(loose), problems=problems,
                           length_m=length, gear_shifts=shifts, max_curvature=max_curv, curvature_limit=float(limit),
                           final_position_error=pos_err, final_yaw_error=yaw_err)
