"""Parking cases: the :class:`Case` arrays and the ``jaxpark-cases/1`` JSON format.

A case is one parking problem: the lot size, the car, its start pose, the target spot, static
boxes and moving boxes. In memory it is a ``flax.struct.dataclass`` of fixed-shape arrays, the
obstacle lists padded to a capacity and marked by a mask, so cases can be stacked and vmapped.
On disk it is the JSON format of DESIGN.md §5; :func:`load_cases` validates every field and
refuses a malformed file or an impossible case with a :class:`CaseError` that names the file,
the case and the field.
"""

from __future__ import annotations

import json
import math
import os
from typing import Iterable, Sequence

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from jaxpark import geometry
from jaxpark.vehicle import DEFAULT_CAR, Car, make_car

FORMAT = "jaxpark-cases/1"
#: Capacities every case file is padded to at least; larger files get larger arrays.
MAX_OBSTACLES = 32
MAX_MOVING = 8


@struct.dataclass
class Case:
    """One parking problem as arrays.

    Attributes:
      car: the :class:`~jaxpark.vehicle.Car` that parks.
      lot: ``f32[2]`` lot width and height (m); the lot is ``[0, W] x [0, H]``, walled.
      start: ``f32[3]`` start rear-axle pose ``(x, y, yaw)``.
      spot: ``f32[5]`` target spot box ``(x, y, yaw, length, width)``; the car should face ``yaw``.
      obstacles: ``f32[N, 5]`` static boxes; ``obstacle_mask: bool[N]`` marks the real ones.
      moving: ``f32[M, 7]`` moving boxes ``(x, y, yaw, length, width, vx, vy)`` at t = 0;
        ``moving_mask: bool[M]`` marks the real ones.
      name, scenario: metadata (not traced).
    """

    car: Car
    lot: jnp.ndarray
    start: jnp.ndarray
    spot: jnp.ndarray
    obstacles: jnp.ndarray
    obstacle_mask: jnp.ndarray
    moving: jnp.ndarray
    moving_mask: jnp.ndarray
    name: str = struct.field(pytree_node=False, default="")
    scenario: str = struct.field(pytree_node=False, default="")

    @property
    def capacity(self) -> tuple[int, int]:
        """``(N, M)``: the static and moving obstacle capacities of these arrays."""
        return self.obstacles.shape[-2], self.moving.shape[-2]

    def strip(self) -> "Case":
        """The same arrays without metadata (so jitted functions don't retrace per name)."""
        return self.replace(name="", scenario="")


class CaseError(ValueError):
    """A malformed case file or an impossible case; the message names file, case and field."""


def pad_case(case: Case, max_obstacles: int, max_moving: int) -> Case:
    """Pads the obstacle arrays of ``case`` (unbatched or batched) up to the given capacities."""
    n, m = case.capacity
    if n > max_obstacles or m > max_moving:
        raise ValueError(
            f"case {case.name!r} holds {n} static / {m} moving obstacle slots, more than the capacity "
            f"{max_obstacles} / {max_moving}; make the environment with max_obstacles>={n}, max_moving>={m}")

    def pad(a, axis, size, value):
        widths = [(0, 0)] * a.ndim
        widths[axis] = (0, size - a.shape[axis])
        return jnp.pad(a, widths, constant_values=value)

    return case.replace(
        obstacles=pad(case.obstacles, -2, max_obstacles, 0.0),
        obstacle_mask=pad(case.obstacle_mask, -1, max_obstacles, False),
        moving=pad(case.moving, -2, max_moving, 0.0),
        moving_mask=pad(case.moving_mask, -1, max_moving, False))


def stack_cases(cases: Sequence[Case]) -> Case:
    """Stacks cases (padded to a common capacity) along a new leading axis for ``vmap``."""
    if not cases:
        raise ValueError("stack_cases needs at least one case")
    n = max(c.capacity[0] for c in cases)
    m = max(c.capacity[1] for c in cases)
    padded = [pad_case(c.strip(), n, m) for c in cases]
    return jax.tree_util.tree_map(lambda *xs: jnp.stack(xs), *padded)


def unstack_cases(batch: Case, names: Sequence[str] | None = None, scenario: str = "") -> list[Case]:
    """Splits a batched :class:`Case` into a list, naming them ``names`` (or ``case-000``...)."""
    n = batch.start.shape[0]
    names = list(names) if names is not None else [f"{scenario or 'case'}-{i:03d}" for i in range(n)]
    host = jax.device_get(batch)  # one transfer, then cheap NumPy slices
    return [jax.tree_util.tree_map(lambda a: a[i], host).replace(name=names[i], scenario=scenario)
            for i in range(n)]


# ----------------------------------------------------------------------------------------------
# Validation of the geometry (shared by the loader and by tests of the generators).

def case_problems(case: Case) -> list[tuple[str, str]]:
    """Geometric problems of an unbatched case as ``(field, message)`` pairs (empty when valid)."""
    problems = []
    case = jax.device_get(case)  # NumPy: eager geometry, nothing to compile
    car, lot = case.car, np.asarray(case.lot)
    start_box = car.footprint(*case.start)
    if bool(geometry.box_outside_lot(start_box, lot[0], lot[1])):
        problems.append(("start", "the car's footprint at the start pose leaves the lot (hits a wall)"))
    if bool(geometry.box_outside_lot(case.spot, lot[0], lot[1])):
        problems.append(("spot", "the spot is not inside the lot"))
    if float(car.length) > float(case.spot[3]) or float(car.width) > float(case.spot[4]):
        problems.append(("spot", f"the car ({float(car.length):.2f} x {float(car.width):.2f} m) does not fit "
                                 f"in the spot ({float(case.spot[3]):.2f} x {float(case.spot[4]):.2f} m)"))
    hits_start = np.asarray(geometry.boxes_overlap(start_box, case.obstacles) & case.obstacle_mask)
    hits_spot = np.asarray(geometry.boxes_overlap(case.spot, case.obstacles) & case.obstacle_mask)
    for i in np.flatnonzero(hits_start):
        problems.append(("start", f"the car's footprint at the start pose overlaps obstacles[{i}]"))
    for i in np.flatnonzero(hits_spot):
        problems.append(("spot", f"the spot is not free: it overlaps obstacles[{i}]"))
    moving_boxes = case.moving[:, :5]
    for i in np.flatnonzero(np.asarray(geometry.boxes_overlap(start_box, moving_boxes) & case.moving_mask)):
        problems.append(("start", f"the car's footprint at the start pose overlaps moving[{i}] at t = 0"))
    for i in np.flatnonzero(np.asarray(geometry.boxes_overlap(case.spot, moving_boxes) & case.moving_mask)):
        problems.append(("spot", f"the spot is not free: moving[{i}] is inside it at t = 0"))
    return problems


# ----------------------------------------------------------------------------------------------
# JSON <-> Case.

class _Reader:
    """Reads typed fields from a JSON object, raising CaseError with the full location."""

    def __init__(self, path: str, case_label: str):
        self.path, self.case_label = path, case_label

    def fail(self, field: str, message: str):
        raise CaseError(f"{self.path}: case {self.case_label}: field '{field}': {message}")

    def obj(self, parent: dict, key: str, field: str, required: bool = True):
        if key not in parent:
            if required:
                self.fail(field, "is missing")
            return None
        value = parent[key]
        if not isinstance(value, dict):
            self.fail(field, f"must be an object, got {type(value).__name__}")
        return value

    def number(self, parent: dict, key: str, field: str, positive: bool = False, default=None) -> float:
        if key not in parent:
            if default is not None:
                return float(default)
            self.fail(field, "is missing")
        value = parent[key]
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            self.fail(field, f"must be a number, got {json.dumps(value)}")
        if not math.isfinite(value):
            self.fail(field, f"must be finite, got {value}")
        if positive and value <= 0:
            self.fail(field, f"must be positive, got {value}")
        return float(value)

    def box(self, parent: dict, field: str, extra: Iterable[str] = ()) -> list[float]:
        values = [self.number(parent, k, f"{field}.{k}") for k in ("x", "y", "yaw")]
        values += [self.number(parent, k, f"{field}.{k}", positive=True) for k in ("length", "width")]
        return values + [self.number(parent, k, f"{field}.{k}") for k in extra]

    def boxes(self, parent: dict, key: str, extra: Iterable[str] = ()) -> list[list[float]]:
        items = parent.get(key, [])
        if not isinstance(items, list):
            self.fail(key, f"must be a list, got {type(items).__name__}")
        out = []
        for j, item in enumerate(items):
            if not isinstance(item, dict):
                self.fail(f"{key}[{j}]", f"must be an object, got {type(item).__name__}")
            out.append(self.box(item, f"{key}[{j}]", extra))
        return out


def _car_from_json(r: _Reader, data: dict | None) -> Car:
    if data is None:
        return make_car(**DEFAULT_CAR)
    fields = {k: r.number(data, k, f"vehicle.{k}", positive=True, default=DEFAULT_CAR[k]) for k in DEFAULT_CAR}
    if "front_overhang" in data:
        front = r.number(data, "front_overhang", "vehicle.front_overhang")
        implied = fields["length"] - fields["wheelbase"] - fields["rear_overhang"]
        if abs(front - implied) > 1e-3:
            r.fail("vehicle.front_overhang", f"is {front} but length - wheelbase - rear_overhang = {implied:.4f}")
    try:
        return make_car(**fields)
    except ValueError as e:
        r.fail("vehicle", str(e))


def case_from_json(data, path: str = "<memory>", index: int = 0,
                   max_obstacles: int = MAX_OBSTACLES, max_moving: int = MAX_MOVING) -> Case:
    """Builds and validates one :class:`Case` from its decoded JSON object."""
    label = f"#{index}"
    if isinstance(data, dict) and isinstance(data.get("name"), str):
        label = f"{data['name']!r} (#{index})"
    r = _Reader(path, label)
    if not isinstance(data, dict):
        r.fail("", f"must be an object, got {type(data).__name__}")
    name = data.get("name")
    if not isinstance(name, str) or not name:
        r.fail("name", "must be a non-empty string")
    scenario = data.get("scenario")
    if not isinstance(scenario, str) or not scenario:
        r.fail("scenario", "must be a non-empty string (parallel, perpendicular or mixed)")
    lot = r.obj(data, "lot", "lot")
    lot_size = [r.number(lot, "width", "lot.width", positive=True), r.number(lot, "height", "lot.height", positive=True)]
    car = _car_from_json(r, r.obj(data, "vehicle", "vehicle", required=False))
    start = r.obj(data, "start", "start")
    start_pose = [r.number(start, k, f"start.{k}") for k in ("x", "y", "yaw")]
    spot = r.box(r.obj(data, "spot", "spot"), "spot")
    obstacles = r.boxes(data, "obstacles")
    moving = r.boxes(data, "moving", extra=("vx", "vy"))
    n, m = max(max_obstacles, len(obstacles)), max(max_moving, len(moving))
    obs_arr = np.zeros((n, 5), np.float32)
    obs_arr[: len(obstacles)] = np.asarray(obstacles, np.float32).reshape(-1, 5)
    mov_arr = np.zeros((m, 7), np.float32)
    mov_arr[: len(moving)] = np.asarray(moving, np.float32).reshape(-1, 7)
    case = Case(
        car=car, lot=np.asarray(lot_size, np.float32), start=np.asarray(start_pose, np.float32),
        spot=np.asarray(spot, np.float32), obstacles=obs_arr, obstacle_mask=np.arange(n) < len(obstacles),
        moving=mov_arr, moving_mask=np.arange(m) < len(moving), name=name, scenario=scenario)
    problems = case_problems(case)
    if problems:
        field, message = problems[0]
        r.fail(field, message)
    return case


def case_to_json(case: Case) -> dict:
    """The JSON object of one unbatched case (only the real obstacles)."""
    as_box = lambda b: dict(zip(("x", "y", "yaw", "length", "width"), map(float, b[:5])))
    obstacles = np.asarray(case.obstacles)[np.asarray(case.obstacle_mask)]
    moving = np.asarray(case.moving)[np.asarray(case.moving_mask)]
    return {
        "name": case.name, "scenario": case.scenario,
        "lot": {"width": float(case.lot[0]), "height": float(case.lot[1])},
        "vehicle": case.car.to_dict(),
        "start": dict(zip(("x", "y", "yaw"), map(float, case.start))),
        "spot": as_box(case.spot),
        "obstacles": [as_box(b) for b in obstacles],
        "moving": [{**as_box(b), "vx": float(b[5]), "vy": float(b[6])} for b in moving],
    }


def load_cases(path: str | os.PathLike, max_obstacles: int = MAX_OBSTACLES, max_moving: int = MAX_MOVING) -> list[Case]:
    """Loads and validates a ``jaxpark-cases/1`` file.

    Every case is padded to the same capacity (at least ``max_obstacles`` / ``max_moving``), so
    one compiled function serves the whole file. Raises :class:`CaseError` naming the file, the
    case and the field for malformed JSON, a wrong format tag, missing or non-finite fields, a
    start pose that overlaps an obstacle or a wall, or a spot that is not free.
    """
    path = os.fspath(path)
    try:
        with open(path, encoding="utf-8") as f:
            data = json.load(f)
    except FileNotFoundError:
        raise CaseError(f"{path}: no such case file") from None
    except IsADirectoryError:
        raise CaseError(f"{path}: is a directory, not a case file") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise CaseError(f"{path}: not valid UTF-8 JSON: {e}") from None
    except RecursionError:
        raise CaseError(f"{path}: not a case file: JSON nested too deeply") from None
    except OSError as e:
        raise CaseError(f"{path}: cannot read the case file: {e.strerror or e}") from None
    if not isinstance(data, dict):
        raise CaseError(f"{path}: field 'format': the file must hold a JSON object with 'format' and 'cases'")
    if data.get("format") != FORMAT:
        raise CaseError(f"{path}: field 'format': expected {FORMAT!r}, got {data.get('format')!r}")
    items = data.get("cases")
    if not isinstance(items, list) or not items:
        raise CaseError(f"{path}: field 'cases': must be a non-empty list")
    n = max([max_obstacles] + [len(c.get("obstacles", [])) for c in items if isinstance(c, dict) and isinstance(c.get("obstacles", []), list)])
    m = max([max_moving] + [len(c.get("moving", [])) for c in items if isinstance(c, dict) and isinstance(c.get("moving", []), list)])
    cases, seen = [], {}
    for i, item in enumerate(items):
        case = case_from_json(item, path, i, n, m)
        if case.name in seen:
            raise CaseError(f"{path}: case {case.name!r} (#{i}): field 'name': duplicates case #{seen[case.name]}")
        seen[case.name] = i
        cases.append(case)
    return jax.device_put(cases)


def save_cases(path: str | os.PathLike, cases: Sequence[Case]) -> None:
    """Writes cases as a ``jaxpark-cases/1`` JSON file."""
    from jaxpark.fileio import write_json
    write_json(path, {"format": FORMAT, "cases": [case_to_json(c) for c in cases]})
