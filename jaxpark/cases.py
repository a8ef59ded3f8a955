"""Parking cases: the :class:`Case` arrays and the ``jaxpark-cases/1`` JSON format.

A case is one parking problem: the lot size, the car, its start pose, the target spot, static
boxes, static polygons and moving boxes. In memory it is a ``flax.struct.dataclass`` of fixed-shape arrays, the
obstacle lists padded to a capacity and marked by a mask, so cases can be stacked and vmapped.
On disk it is the JSON format of DESIGN.md §5 (``jaxpark-cases/1``; ``jaxpark-cases/2`` adds the
``polygons`` field) or a TPCAP benchmark CSV (:mod:`jaxpark.tpcap`); :func:`load_cases` validates
every field and refuses a malformed file or an impossible case with a :class:`CaseError` that
names the file, the case and the field.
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

FORMAT = "jaxpark-cases/2"
#: Format tags the loader reads: version 1 has no polygons, version 2 adds the ``polygons`` field.
FORMATS = ("jaxpark-cases/1", "jaxpark-cases/2")
#: Capacities every case file is padded to at least; larger files get larger arrays.
MAX_OBSTACLES = 32
MAX_MOVING = 8
#: Most vertices a polygon obstacle may have (the configured limit of the loaders).
MAX_VERTICES = 16


def no_polygons(n_vertices: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """Empty polygon arrays ``(f32[0, n_vertices, 2], bool[0])`` for a case without polygons."""
    return np.zeros((0, n_vertices, 2), np.float32), np.zeros((0,), bool)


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
      polygons: ``f32[P, V, 2]`` static simple polygons, convex or not, their vertices in order and
        padded to ``V`` by repeating the first (:mod:`jaxpark.geometry`); ``polygon_mask: bool[P]``
        marks the real ones. Empty (``P = 0``) unless the case has polygons.
      name, scenario: metadata (not traced).
      origin: ``(x, y)`` (m, float64) of the lot's lower-left corner in the frame of the file the
        case came from (TPCAP cases are re-centred: their coordinates reach 1e9 m); metadata.
    """

    car: Car
    lot: jnp.ndarray
    start: jnp.ndarray
    spot: jnp.ndarray
    obstacles: jnp.ndarray
    obstacle_mask: jnp.ndarray
    moving: jnp.ndarray
    moving_mask: jnp.ndarray
    polygons: jnp.ndarray = struct.field(default_factory=lambda: no_polygons()[0])
    polygon_mask: jnp.ndarray = struct.field(default_factory=lambda: no_polygons()[1])
    name: str = struct.field(pytree_node=False, default="")
    scenario: str = struct.field(pytree_node=False, default="")
    origin: tuple[float, float] = struct.field(pytree_node=False, default=(0.0, 0.0))

    @property
    def capacity(self) -> tuple[int, int, int, int]:
        """``(N, M, P, V)``: the static box, moving box, polygon and vertex capacities."""
        return self.obstacles.shape[-2], self.moving.shape[-2], self.polygons.shape[-3], self.polygons.shape[-2]

    def static_obstacles(self):
        """``(obstacles, obstacle_mask, polygons, polygon_mask)``: what pedestrians do not walk
        through (:func:`jaxpark.pedestrians.move_obstacles`)."""
        return self.obstacles, self.obstacle_mask, self.polygons, self.polygon_mask

    def static_map(self, box_trig=None) -> geometry.StaticMap:
        """The lot's walls and static obstacles as one :class:`jaxpark.geometry.StaticMap`
        (``box_trig``: optional cached cos and sin of the boxes, the static ones first, e.g. a
        state's ``box_trig`` ``f32[2, N + M]``; only the static ones are kept)."""
        static_trig = None if box_trig is None else box_trig[:, :self.obstacles.shape[0]]
        return geometry.StaticMap(self.lot, *self.static_obstacles(), static_trig)

    def strip(self) -> "Case":
        """The same arrays without metadata (so jitted functions don't retrace per name)."""
        return self.replace(name="", scenario="", origin=(0.0, 0.0))


class CaseError(ValueError):
    """A malformed case file or an impossible case; the message names file, case and field."""


def pad_case(case: Case, max_obstacles: int, max_moving: int, max_polygons: int = 0, max_vertices: int = 0) -> Case:
    """Pads the obstacle arrays of ``case`` (unbatched or batched) up to the given capacities
    (polygons and their vertex lists only grow: a smaller ``max_polygons`` / ``max_vertices``
    keeps the case's own)."""
    n, m, p, v = case.capacity
    if n > max_obstacles or m > max_moving:
        raise ValueError(
            f"case {case.name!r} holds {n} static / {m} moving obstacle slots, more than the capacity "
            f"{max_obstacles} / {max_moving}; make the environment with max_obstacles>={n}, max_moving>={m}")
    max_polygons, max_vertices = max(max_polygons, p), max(max_vertices, v)

    def pad(a, axis, size, value):
        widths = [(0, 0)] * a.ndim
        widths[axis] = (0, size - a.shape[axis])
        return jnp.pad(a, widths, constant_values=value)

    polygons = case.polygons
    if max_vertices > v:  # repeat each polygon's first vertex: zero-length edges
        first = jnp.broadcast_to(polygons[..., :1, :], polygons.shape[:-2] + (max_vertices - v, 2))
        polygons = jnp.concatenate([polygons, first], axis=-2)
    return case.replace(
        obstacles=pad(case.obstacles, -2, max_obstacles, 0.0),
        obstacle_mask=pad(case.obstacle_mask, -1, max_obstacles, False),
        moving=pad(case.moving, -2, max_moving, 0.0),
        moving_mask=pad(case.moving_mask, -1, max_moving, False),
        polygons=pad(polygons, -3, max_polygons, 0.0),
        polygon_mask=pad(case.polygon_mask, -1, max_polygons, False))


def common_capacity(cases: Sequence[Case]) -> tuple[int, int, int, int]:
    """The smallest ``(N, M, P, V)`` capacity that holds every one of ``cases``."""
    return tuple(max(c.capacity[i] for c in cases) for i in range(4))


def stack_cases(cases: Sequence[Case]) -> Case:
    """Stacks cases (padded to a common capacity) along a new leading axis for ``vmap``."""
    if not cases:
        raise ValueError("stack_cases needs at least one case")
    capacity = common_capacity(cases)
    padded = [pad_case(c.strip(), *capacity) for c in cases]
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
    polygons = np.asarray(case.polygons, np.float64)
    for i in np.flatnonzero(np.asarray(geometry.box_polygon_overlap(start_box, polygons) & case.polygon_mask)):
        problems.append(("start", f"the car's footprint at the start pose overlaps polygons[{i}]"))
    for i in np.flatnonzero(np.asarray(geometry.box_polygon_overlap(case.spot, polygons) & case.polygon_mask)):
        problems.append(("spot", f"the spot is not free: it overlaps polygons[{i}]"))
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


    def polygons(self, parent: dict, max_vertices: int) -> list[np.ndarray]:
        """The ``polygons`` field: a list of ``{"vertices": [[x, y], ...]}`` simple polygons."""
        items = parent.get("polygons", [])
        if not isinstance(items, list):
            self.fail("polygons", f"must be a list, got {type(items).__name__}")
        out = []
        for j, item in enumerate(items):
            field = f"polygons[{j}].vertices"
            if not isinstance(item, dict):
                self.fail(f"polygons[{j}]", f"must be an object, got {type(item).__name__}")
            vertices = item.get("vertices")
            if not isinstance(vertices, list):
                self.fail(field, "must be a list of [x, y] pairs" if vertices is not None else "is missing")
            if not 3 <= len(vertices) <= max_vertices:
                self.fail(field, f"needs 3 to {max_vertices} vertices, got {len(vertices)}")
            points = []
            for k, vertex in enumerate(vertices):
                if (not isinstance(vertex, list) or len(vertex) != 2
                        or any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in vertex)):
                    self.fail(f"{field}[{k}]", f"must be an [x, y] pair of numbers, got {json.dumps(vertex)}")
                if not all(math.isfinite(v) for v in vertex):
                    self.fail(f"{field}[{k}]", f"must be finite, got {vertex}")
                points.append([float(v) for v in vertex])
            points = geometry.drop_repeated_vertices(points)
            if len(points) < 3 or not geometry.polygon_is_simple(points):
                self.fail(field, "is not a simple polygon (its edges cross or touch, or it has no area)")
            out.append(points)
        return out


def polygon_arrays(polygons: Sequence[np.ndarray], max_polygons: int = 0, n_vertices: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """``(f32[P, V, 2], bool[P])`` of vertex lists ``polygons`` (each ``[n, 2]``), padded to at
    least ``max_polygons`` polygons and ``n_vertices`` vertices."""
    n_vertices = max([n_vertices] + [len(p) for p in polygons])
    count = max(max_polygons, len(polygons))
    arr = np.zeros((count, n_vertices, 2), np.float32)
    for j, points in enumerate(polygons):
        arr[j] = geometry.pad_polygon(points, n_vertices)
    return arr, np.arange(count) < len(polygons)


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


def case_from_json(data, path: str = "<memory>", index: int = 0, max_obstacles: int = MAX_OBSTACLES,
                   max_moving: int = MAX_MOVING, max_polygons: int = 0, max_vertices: int = MAX_VERTICES,
                   n_vertices: int = 4, version: int = 2) -> Case:
    """Builds and validates one :class:`Case` from its decoded JSON object (``version`` 1 files
    may not hold polygons; polygons get at most ``max_vertices`` vertices and are padded to
    ``n_vertices``)."""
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
    if "polygons" in data and version < 2:
        r.fail("polygons", f"needs format 'jaxpark-cases/2' (the file says 'jaxpark-cases/{version}')")
    polygons, polygon_mask = polygon_arrays(r.polygons(data, max_vertices), max_polygons, n_vertices)
    n, m = max(max_obstacles, len(obstacles)), max(max_moving, len(moving))
    obs_arr = np.zeros((n, 5), np.float32)
    obs_arr[: len(obstacles)] = np.asarray(obstacles, np.float32).reshape(-1, 5)
    mov_arr = np.zeros((m, 7), np.float32)
    mov_arr[: len(moving)] = np.asarray(moving, np.float32).reshape(-1, 7)
    case = Case(
        car=car, lot=np.asarray(lot_size, np.float32), start=np.asarray(start_pose, np.float32),
        spot=np.asarray(spot, np.float32), obstacles=obs_arr, obstacle_mask=np.arange(n) < len(obstacles),
        moving=mov_arr, moving_mask=np.arange(m) < len(moving), polygons=polygons, polygon_mask=polygon_mask,
        name=name, scenario=scenario)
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
    polygons = np.asarray(case.polygons, np.float64)[np.asarray(case.polygon_mask)]
    extra = {"polygons": [{"vertices": polygon_vertices(p).tolist()} for p in polygons]} if len(polygons) else {}
    return {
        "name": case.name, "scenario": case.scenario,
        "lot": {"width": float(case.lot[0]), "height": float(case.lot[1])},
        "vehicle": case.car.to_dict(),
        "start": dict(zip(("x", "y", "yaw"), map(float, case.start))),
        "spot": as_box(case.spot),
        "obstacles": [as_box(b) for b in obstacles],
        "moving": [{**as_box(b), "vx": float(b[5]), "vy": float(b[6])} for b in moving],
        **extra,
    }


def polygon_vertices(polygon) -> np.ndarray:
    """The real vertices ``[n, 2]`` of one padded polygon ``[V, 2]`` (the padding dropped)."""
    polygon = np.asarray(polygon)
    n = len(polygon)
    while n > 3 and np.array_equal(polygon[n - 1], polygon[0]):
        n -= 1
    return polygon[:n]


def read_case_text(path: str, kind: str) -> str:
    """The UTF-8 text of a case file; a missing, unreadable or non-UTF-8 file raises
    :class:`CaseError` naming the file (``kind``: what the file should be, for the message)."""
    try:
        with open(path, encoding="utf-8") as f:
            return f.read()
    except FileNotFoundError:
        raise CaseError(f"{path}: no such case file") from None
    except IsADirectoryError:
        raise CaseError(f"{path}: is a directory, not a case file") from None
    except UnicodeDecodeError as e:
        raise CaseError(f"{path}: not valid UTF-8 {kind}: {e}") from None
    except OSError as e:
        raise CaseError(f"{path}: cannot read the case file: {e.strerror or e}") from None


def load_cases(path: str | os.PathLike, max_obstacles: int = MAX_OBSTACLES, max_moving: int = MAX_MOVING,
               max_vertices: int = MAX_VERTICES) -> list[Case]:
    """Loads and validates a ``jaxpark-cases/1`` or ``/2`` JSON file, or a TPCAP CSV (``*.csv``,
    one case named after the file's stem: :func:`jaxpark.tpcap.load_tpcap`).

    Every case is padded to the same capacity (at least ``max_obstacles`` / ``max_moving``; as
    many polygon and vertex slots as the file needs), so one compiled function serves the whole
    file. Raises :class:`CaseError` naming the file, the case and the field for malformed JSON, a
    wrong format tag, missing or non-finite fields, a polygon that is not simple or has more than
    ``max_vertices`` vertices, a start pose that overlaps an obstacle or a wall, or a spot that is
    not free.
    """
    path = os.fspath(path)
    if path.lower().endswith(".csv"):
        from jaxpark.tpcap import load_tpcap
        return [load_tpcap(path, max_vertices=max_vertices)]
    text = read_case_text(path, "JSON")
    try:
        data = json.loads(text)
    except json.JSONDecodeError as e:
        raise CaseError(f"{path}: not valid UTF-8 JSON: {e}") from None
    except RecursionError:
        raise CaseError(f"{path}: not a case file: JSON nested too deeply") from None
    if not isinstance(data, dict):
        raise CaseError(f"{path}: field 'format': the file must hold a JSON object with 'format' and 'cases'")
    if data.get("format") not in FORMATS:
        raise CaseError(f"{path}: field 'format': expected one of {', '.join(map(repr, FORMATS))}, "
                        f"got {data.get('format')!r}")
    version = FORMATS.index(data["format"]) + 1
    items = data.get("cases")
    if not isinstance(items, list) or not items:
        raise CaseError(f"{path}: field 'cases': must be a non-empty list")
    n = max([max_obstacles] + [len(c.get("obstacles", [])) for c in items if isinstance(c, dict) and isinstance(c.get("obstacles", []), list)])
    m = max([max_moving] + [len(c.get("moving", [])) for c in items if isinstance(c, dict) and isinstance(c.get("moving", []), list)])
    lists = [c.get("polygons") for c in items if isinstance(c, dict)]
    lists = [p for p in lists if isinstance(p, list)]
    n_polygons = max([0] + [len(p) for p in lists])
    n_vertices = max([4] + [len(q["vertices"]) for p in lists for q in p
                            if isinstance(q, dict) and isinstance(q.get("vertices"), list)
                            and len(q["vertices"]) <= max_vertices])
    cases, seen = [], {}
    for i, item in enumerate(items):
        case = case_from_json(item, path, i, n, m, n_polygons, max_vertices, n_vertices, version)
        if case.name in seen:
            raise CaseError(f"{path}: case {case.name!r} (#{i}): field 'name': duplicates case #{seen[case.name]}")
        seen[case.name] = i
        cases.append(case)
    return jax.device_put(cases)


def save_cases(path: str | os.PathLike, cases: Sequence[Case]) -> None:
    """Writes cases as a JSON case file: ``jaxpark-cases/1`` when none has polygons (so older
    readers still read it), else ``jaxpark-cases/2``."""
    from jaxpark.fileio import write_json
    items = [case_to_json(c) for c in cases]
    tag = FORMAT if any("polygons" in c for c in items) else FORMATS[0]
    write_json(path, {"format": tag, "cases": items})
