"""The parking environment: pure ``reset`` / ``step`` over :class:`State`, and a thin ``Env`` wrapper.

Observation (``f32[obs_dim]``, ``obs_dim = 9 + n_rays + grid_size**2 + 5 * track_moving``), in this order:

====================  =========================================================================
slice                 content
====================  =========================================================================
``[0:2]``             target rear-axle position (car centred in the spot) in the car frame, / 10 m
``[2:4]``             cos, sin of the heading error ``yaw - spot_yaw``
``[4]``               signed speed / ``max_speed``
``[5]``               steering angle / ``max_steer``
``[6]``               distance footprint centre -> spot centre, / 10 m
``[7:9]``             spot length / car length, spot width / car width
``[9:9+R]``           LiDAR ranges / ``lidar_range`` (R = ``n_rays``)
``[9+R:9+R+G]``       ego occupancy grid (``grid_size x grid_size = G``, row-major, forward-major)
``[9+R+G:]``          tracked moving obstacles (``track_moving = K`` rows of 5, nearest first):
                      centre relative to the footprint centre in the car frame, / 10 m; ground
                      velocity in the car frame, / ``max_speed``; 1 when the row holds an
                      obstacle within ``lidar_range``, else the row is all 0
====================  =========================================================================

Action: ``f32[2]`` in [-1, 1]: ``(steer, throttle)``; see :mod:`jaxpark.vehicle`. NaN components
count as 0 (``info["nan_actions"]`` counts such steps), out-of-range values are clipped.

Reward (weights in :class:`RewardConfig`)::

    - w_distance * dist - w_heading * |yaw error| - w_collision * collision - w_time
    + w_progress * (dist_before - dist) + w_heading_progress * (|err_before| - |err|)
    + w_rs_progress * (rs_before - rs) + w_success * strict_success

``rs`` (``info["rs_dist"]``, m) is the length of the shortest Reeds-Shepp path from the rear axle
to its parked pose (the car centred in the spot, on the spot's heading), obstacles ignored: the
distance a car that drives both ways and turns no tighter than its minimum radius still has to
go. It is computed only when ``w_rs_progress`` is not 0 (else ``rs_dist`` reads 0).

Termination: ``terminated`` on strict success or collision, ``truncated`` when ``steps`` reaches
``max_steps``; ``done = terminated | truncated``. This module is the core: :func:`reset_env` and
:func:`step_env` (gymnax-shaped, the key passed in) never reset, and a done state steps on as it
is. The auto-reset (``jaxpark.step``, ``env.step``, the trainer) is :mod:`jaxpark.autoreset`.
``info`` holds ``success`` (strict), ``loose_success``, ``collision``, ``terminated``,
``truncated``, ``steps``, ``lidar`` (metres), ``nan_actions``, ``dist`` (m), ``yaw_error`` (rad),
``rs_dist`` (m), ``shielded`` (the safety shield acted on the last decision), ``finishing``
(the Reeds-Shepp finish drove the last decision, :mod:`jaxpark.finish`), ``action``
(``f32[2]``, what the car drove: the last step's action, of a decision its first step's) and
the shield's back-off (``EnvConfig.shield_recover``, :func:`jaxpark.shield.recovery`): the
counters ``blocked`` and ``backing`` and the flag ``backed_off`` (the last decision backed off),
``backoffs`` (back-offs begun) and ``since_backoff`` (decisions since the last began). With the
lattice guide on (``EnvConfig.guide``, :mod:`jaxpark.guide`) also ``guided`` (the guide drove
the last decision), ``guide_move``, ``guide_left``, ``guide_end``, ``guide_ready`` and the
stall's ``best_rs`` (m), ``no_progress`` and ``since_stall`` (decisions), and
``State.guide`` holds the lot's lattice value ``f32[n, n, 16]``.

Safety shield (``EnvConfig.shield``, off by default): part of the decision loop
(:func:`jaxpark.decisions.drive`), not of this core. Before each decision it may replace the
throttle by a brake when the action would drive the footprint within reach of a LiDAR return
(``shield_margin`` plus ``shield_gap`` of the angle between rays; see :mod:`jaxpark.shield`), or
with ``shield_substitute="nearest"`` by the safe action nearest to it; with ``shield_map`` it
also sweeps the lot's map, what the finish knows: the static obstacles (what Hybrid A* knows)
and the pedestrians, predicted along the car's motion. ``reward.shield`` is
charged for each such decision. Every driver (``jaxpark.step``, the trainer, ``evaluate``,
``plan``) goes through it.

Dense scans: the LiDAR casts ``scan_rays = max(n_rays, lidar_rays, shield_rays if shield)`` rays,
all of them in ``info["lidar"]``. The shield checks ``max(n_rays, shield_rays)`` of them, evenly
spaced (all of them unless ``lidar_rays`` is larger). The observation keeps ``n_rays`` of
them (:func:`reduce_scan`): by default every ``scan_rays / n_rays``-th, the same directions as
without the dense scan; with ``lidar_reduce="min"`` the nearest return of each sector, so small
obstacles between the observed directions are still seen (with 32 rays, neighbouring rays are
0.6 m apart at 3 m, twice a cone's width).

Tracked moving obstacles (``EnvConfig.track_moving``, 0 by default): one LiDAR scan shows where a
pedestrian is, not where it is going, and a car braked in its way still gets hit. With
``track_moving = K`` the observation also holds the K nearest moving obstacles within
``lidar_range`` as an object tracker would report them (:func:`observe_moving`).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import jax
import jax.numpy as jnp
from flax import struct

from jaxpark import geometry, scenarios, sensors
from jaxpark.pedestrians import move_obstacles
from jaxpark.cases import Case, pad_case
from jaxpark.finish import FINISHES, control_steps
from jaxpark.guide import HEADINGS, cells_for, cost_to_go, initial_info as initial_guide_info
from jaxpark.reeds_shepp import shortest_length_jax
from jaxpark.shield import SUBSTITUTES as SHIELD_SUBSTITUTES, brake_steps_for
from jaxpark.vehicle import Car, VehicleState, bicycle_step, car_preset, sanitize_action

OBS_HEAD = 9
#: Numbers per tracked moving obstacle in the observation (see ``EnvConfig.track_moving``).
TRACK_FIELDS = 5
LIDAR_REDUCTIONS = ("subsample", "min")


@dataclasses.dataclass(frozen=True)
class RewardConfig:
    """Reward weights: the paper's four terms, then the named shaping terms (per env step)."""

    distance: float = 0.01       # per metre of footprint-centre distance to the spot centre (paper w1)
    heading: float = 0.01        # per radian of heading error (paper w2)
    collision: float = 10.0      # on the step that collides (paper w3)
    time: float = 0.01           # per step (paper w4)
    progress: float = 1.0        # per metre of that distance gained
    heading_progress: float = 0.5  # per radian of heading error gained
    success: float = 10.0        # on the step that parks strictly
    shield: float = 0.0          # per decision the safety shield brakes (EnvConfig.shield)
    rs_progress: float = 0.0     # per metre of Reeds-Shepp distance to the parked pose gained


@dataclasses.dataclass(frozen=True)
class EnvConfig:
    """Everything that defines an environment; ``jaxpark.make(**fields)`` overrides any of them.

    The fields are flat, so that ``jaxpark.make("perpendicular", lidar_noise=0.0)`` and
    ``--set env.shield_rays=128`` name them directly; they are grouped below by concern (lot and
    car, sensors, safety shield, success) and each group shares a prefix.
    """

    # The lot and the car.
    scenario: str = "perpendicular"      # lot generator: "perpendicular", "parallel", "mixed" or "tpcap"
    car: str = "default"                 # car preset: "default" or "tpcap"
    lot_width: float = 20.0              # m
    lot_height: float = 20.0             # m
    dt: float = 0.1                      # s
    max_speed: float = 2.5               # m/s
    max_accel: float = 2.0               # m/s^2
    max_steps: int = 1000                # steps of dt before an episode is truncated
    max_obstacles: int = 0               # static obstacle slots; 0: the scenario's own capacity
    max_moving: int = 0                  # moving obstacle slots; 0: the scenario's own capacity
    lot_bank: int = 0                    # > 0: auto-reset draws from this many pre-sampled lots
    lot_bank_seed: int = 0               # key of the lot bank's lots
    # Sensors.
    n_rays: int = 64                     # LiDAR rays the policy observes, over 360 degrees
    lidar_range: float = 10.0            # m
    lidar_noise: float = 0.05            # m, std of the Gaussian noise on each hit
    lidar_rays: int = 0                  # > n_rays: the LiDAR casts this many rays (a multiple of n_rays)
    lidar_reduce: str = "subsample"      # how a denser scan becomes the n_rays observed: "subsample"
                                         # (every k-th ray) or "min" (nearest return in each sector)
    grid_size: int = 16                  # cells per side of the ego occupancy grid (1: a single cell)
    grid_cell: float = 1.0               # m
    track_moving: int = 0                # observe the K nearest moving obstacles' positions and velocities
    # The LiDAR safety shield (jaxpark.shield; reward.shield charges for it).
    shield: bool = False                 # brake (or substitute) before a predicted hit
    shield_margin: float = 0.03          # m, clearance the shield keeps to LiDAR returns
    shield_gap: float = 0.25             # share of the angle between rays a return also covers
    shield_rays: int = 0                 # > n_rays: the shield checks this many rays (a denser scan)
    shield_substitute: str = "brake"     # what replaces a blocked action: "brake" or "nearest" safe action
    shield_map: bool = False             # also sweep the lot's map and its predicted pedestrians (what the finish knows)
    shield_recover: int = 0              # > 0: after this many shielded decisions in a row, back off for as many
    guide: int = 0                       # > 0: after this many back-offs, or a stall, the lattice guide drives (jaxpark.guide)
    # The Reeds-Shepp finish (jaxpark.finish): a checked analytic path to the spot once one is clear.
    finish: str = "none"                 # "none" or "reeds_shepp"
    finish_reach: float = 8.0            # m of Reeds-Shepp path to the parked pose at most
    finish_margin: float = 0.05          # m by which the footprint is inflated when a path is checked
    finish_candidates: int = 3           # shortest paths checked per decision, shortest first
    finish_detour: float = 0.0           # m of one arc or straight tried first when no path is clear (0: none)
    # What "parked" means (strict: all corners in the spot; loose: the centre near it).
    strict_yaw_deg: float = 5.0          # degrees of heading error at most, strict
    strict_speed: float = 0.2            # m/s at most, strict
    loose_distance: float = 0.5          # m from the spot centre at most, loose
    loose_yaw_deg: float = 10.0          # degrees of heading error at most, loose
    reward: RewardConfig = RewardConfig()


@struct.dataclass
class RewardWeights:
    distance: jnp.ndarray
    heading: jnp.ndarray
    collision: jnp.ndarray
    time: jnp.ndarray
    progress: jnp.ndarray
    heading_progress: jnp.ndarray
    success: jnp.ndarray
    shield: jnp.ndarray
    rs_progress: jnp.ndarray


@struct.dataclass
class EnvParams:
    """Environment parameters: arrays (vmappable) plus the static, shape-determining fields."""

    car: Car
    lot: jnp.ndarray
    dt: jnp.ndarray
    max_speed: jnp.ndarray
    max_accel: jnp.ndarray
    max_steps: jnp.ndarray
    lidar_range: jnp.ndarray
    lidar_noise: jnp.ndarray
    grid_cell: jnp.ndarray
    strict_yaw: jnp.ndarray
    strict_speed: jnp.ndarray
    loose_distance: jnp.ndarray
    loose_yaw: jnp.ndarray
    shield_margin: jnp.ndarray
    shield_gap: jnp.ndarray
    finish_margin: jnp.ndarray
    reward: RewardWeights
    bank: Case | None = None
    scenario: str = struct.field(pytree_node=False, default="perpendicular")
    n_rays: int = struct.field(pytree_node=False, default=64)
    grid_size: int = struct.field(pytree_node=False, default=16)
    max_obstacles: int = struct.field(pytree_node=False, default=12)
    max_moving: int = struct.field(pytree_node=False, default=0)
    max_polygons: int = struct.field(pytree_node=False, default=0)
    max_vertices: int = struct.field(pytree_node=False, default=4)
    shield: bool = struct.field(pytree_node=False, default=False)
    scan_rays: int = struct.field(pytree_node=False, default=64)
    shield_scan: int = struct.field(pytree_node=False, default=64)      # rays the shield checks
    shield_substitute: str = struct.field(pytree_node=False, default="brake")
    shield_map: bool = struct.field(pytree_node=False, default=False)  # the shield also sweeps the static map
    shield_recover: int = struct.field(pytree_node=False, default=0)    # decisions blocked before a back-off (0: never)
    guide: int = struct.field(pytree_node=False, default=0)             # back-offs before the lattice guide drives (0: never)
    guide_cells: int = struct.field(pytree_node=False, default=40)      # lattice cells per side (jaxpark.guide)
    guide_lazy: bool = struct.field(pytree_node=False, default=False)   # the lattice computed when first due (one lot)
    lidar_reduce: str = struct.field(pytree_node=False, default="subsample")
    rs_shaping: bool = struct.field(pytree_node=False, default=False)  # reward.rs_progress != 0
    track_moving: int = struct.field(pytree_node=False, default=0)
    finish: bool = struct.field(pytree_node=False, default=False)       # the Reeds-Shepp finish is on
    finish_reach: float = struct.field(pytree_node=False, default=8.0)  # m
    finish_candidates: int = struct.field(pytree_node=False, default=3)
    finish_detour: float = struct.field(pytree_node=False, default=0.0)  # m
    finish_steps: int = struct.field(pytree_node=False, default=1)      # dt steps a finish plan holds
    brake_steps: int = struct.field(pytree_node=False, default=1)       # dt steps a full brake from max_speed takes

    @property
    def obs_dim(self) -> int:
        return OBS_HEAD + self.n_rays + self.grid_size ** 2 + TRACK_FIELDS * self.track_moving


def make_params(config: EnvConfig) -> EnvParams:
    """Validates an :class:`EnvConfig` and turns it into :class:`EnvParams`."""
    scenarios.generator(config.scenario)  # raises on an unknown name
    checks = {"dt": config.dt, "max_speed": config.max_speed, "max_accel": config.max_accel,
              "lidar_range": config.lidar_range, "grid_cell": config.grid_cell, "lot_width": config.lot_width,
              "lot_height": config.lot_height}
    for key, value in checks.items():
        if not (math.isfinite(value) and value > 0):
            raise ValueError(f"env config {key} must be a positive number, got {value}")
    if config.track_moving < 0:
        raise ValueError(f"env config track_moving must be >= 0, got {config.track_moving}")
    for key in ("max_steps", "n_rays", "grid_size"):
        if getattr(config, key) < 1:
            raise ValueError(f"env config {key} must be at least 1, got {getattr(config, key)}")
    for key in ("lidar_noise", "shield_margin", "shield_gap"):
        value = getattr(config, key)
        if not (math.isfinite(value) and value >= 0):
            raise ValueError(f"env config {key} must be >= 0, got {value}")
    for key in ("shield_rays", "lidar_rays"):
        value = getattr(config, key)
        if value < 0 or (value > config.n_rays and value % config.n_rays):
            raise ValueError(f"env config {key} must be 0 or a multiple of n_rays ({config.n_rays}), got {value}")
    if config.shield_substitute not in SHIELD_SUBSTITUTES:
        raise ValueError(f"env config shield_substitute must be one of {', '.join(SHIELD_SUBSTITUTES)}, "
                         f"got {config.shield_substitute!r}")
    if config.shield_recover < 0:
        raise ValueError(f"env config shield_recover must be >= 0 (0: no back-off), got {config.shield_recover}")
    if config.shield_recover and not config.shield:
        raise ValueError("env config shield_recover needs shield: true (it backs off from what the shield "
                         "blocks); with shield=false set shield_recover=0 too")
    if config.guide < 0:
        raise ValueError(f"env config guide must be >= 0 (0: no lattice guide), got {config.guide}")
    if config.guide and config.finish == "none":
        raise ValueError("env config guide needs finish: reeds_shepp (the guide drives the car to where the finish "
                         "takes over); with finish=none set guide=0 too")
    if config.guide and not config.shield_recover:
        raise ValueError("env config guide needs shield_recover > 0 (the guide drives after the car has backed "
                         "off guide times); with shield_recover=0 set guide=0 too")
    if config.shield_map and not config.shield:
        raise ValueError("env config shield_map needs shield: true (the map is a check of the shield)")
    if config.finish not in FINISHES:
        raise ValueError(f"env config finish must be one of {', '.join(FINISHES)}, got {config.finish!r}")
    if not (math.isfinite(config.finish_reach) and 0 < config.finish_reach <= 30):
        raise ValueError(f"env config finish_reach must be in (0, 30] m, got {config.finish_reach}")
    if not (math.isfinite(config.finish_margin) and 0 <= config.finish_margin < 1):
        raise ValueError(f"env config finish_margin must be in [0, 1) m, got {config.finish_margin}")
    if not (math.isfinite(config.finish_detour) and 0 <= config.finish_detour < config.finish_reach):
        raise ValueError(f"env config finish_detour must be in [0, finish_reach) m, got {config.finish_detour}")
    if not 1 <= config.finish_candidates <= 44:
        raise ValueError(f"env config finish_candidates must be in [1, 44], got {config.finish_candidates}")
    if config.lidar_reduce not in LIDAR_REDUCTIONS:
        raise ValueError(f"env config lidar_reduce must be one of {', '.join(LIDAR_REDUCTIONS)}, "
                         f"got {config.lidar_reduce!r}")
    scan_rays = max(config.n_rays, config.lidar_rays, config.shield_rays if config.shield else 0)
    shield_scan = max(config.n_rays, config.shield_rays)
    if config.shield and scan_rays % shield_scan:
        raise ValueError(f"env config: the shield checks every k-th of the {scan_rays} LiDAR rays, so lidar_rays "
                         f"({config.lidar_rays}) must be a multiple of shield_rays ({config.shield_rays})")
    for key in ("max_obstacles", "max_moving"):
        if getattr(config, key) < 0:
            raise ValueError(f"env config {key} must be >= 0, got {getattr(config, key)}")
    # The scenario's polygon slots (a case with more gets more in reset_to): (0, 4) without any.
    own_static, own_moving, own_polygons, own_vertices = (*scenarios.CAPACITY[config.scenario], 0, 4)[:4]
    f = lambda v: jnp.asarray(v, jnp.float32)
    params = EnvParams(
        car=car_preset(config.car), lot=f([config.lot_width, config.lot_height]), dt=f(config.dt),
        max_speed=f(config.max_speed), max_accel=f(config.max_accel),
        max_steps=jnp.asarray(config.max_steps, jnp.int32), lidar_range=f(config.lidar_range),
        lidar_noise=f(config.lidar_noise), grid_cell=f(config.grid_cell),
        strict_yaw=f(math.radians(config.strict_yaw_deg)), strict_speed=f(config.strict_speed),
        loose_distance=f(config.loose_distance), loose_yaw=f(math.radians(config.loose_yaw_deg)),
        shield_margin=f(config.shield_margin), shield_gap=f(config.shield_gap), finish_margin=f(config.finish_margin),
        reward=RewardWeights(**{k: f(v) for k, v in dataclasses.asdict(config.reward).items()}),
        scenario=config.scenario, n_rays=config.n_rays, grid_size=config.grid_size,
        max_obstacles=max(config.max_obstacles, own_static), max_moving=max(config.max_moving, own_moving),
        max_polygons=own_polygons, max_vertices=own_vertices,
        shield=bool(config.shield), scan_rays=scan_rays, shield_scan=shield_scan,
        lidar_reduce=config.lidar_reduce, rs_shaping=config.reward.rs_progress != 0.0,
        track_moving=config.track_moving, shield_substitute=config.shield_substitute,
        shield_map=bool(config.shield_map), shield_recover=int(config.shield_recover),
        guide=int(config.guide), guide_cells=cells_for(max(config.lot_width, config.lot_height)),
        finish=config.finish != "none", finish_reach=float(config.finish_reach),
        finish_candidates=config.finish_candidates, finish_detour=float(config.finish_detour),
        finish_steps=control_steps(config.finish_reach, config.max_accel, config.dt),
        brake_steps=brake_steps_for(config.max_speed, config.max_accel, config.dt))
    if config.lot_bank < 0:
        raise ValueError(f"env config lot_bank must be >= 0, got {config.lot_bank}")
    if config.lot_bank:
        params = refresh_bank(params, jax.random.key(config.lot_bank_seed), config.lot_bank)
    return params


def refresh_bank(params: EnvParams, key, size: int | None = None) -> EnvParams:
    """``params`` with a new bank of ``size`` (default: the current bank's size) pre-sampled lots.

    With a bank, the auto-reset in :func:`step` picks a random lot from it instead of generating
    one: generating a lot costs about as much as the rest of a step, and every env of a batch
    pays it on every step because ``jnp.where`` evaluates both branches. Trainers can refresh the
    bank between chunks so that the lots stay fresh.
    """
    size = size if size is not None else params.bank.start.shape[0]
    keys = jax.random.split(key, size)
    bank = jax.jit(jax.vmap(lambda k: sample_lot(params.replace(bank=None), k)))(keys)
    return params.replace(bank=bank)


@struct.dataclass
class State:
    """One lot being driven. ``case`` is the lot as it started; ``moving`` the moving boxes now.

    ``box_trig`` (``f32[2, N + M]``) caches the cos and sin of the headings of ``case.obstacles``
    then ``moving`` (:func:`box_trig`; a pedestrian keeps its heading), so that the sensors, the
    collision test and the pedestrians do not recompute them on every step; None: computed where
    needed (the same numbers). ``guide`` (``f32[n, n, 16]``, with ``EnvConfig.guide`` only) is
    the lot's lattice value (:func:`jaxpark.guide.cost_to_go`), raised where the guided car has
    been.
    """

    vehicle: VehicleState
    case: Case
    moving: jnp.ndarray
    obs: jnp.ndarray
    reward: jnp.ndarray
    done: jnp.ndarray
    key: jnp.ndarray
    info: dict[str, Any]
    box_trig: jnp.ndarray | None = None
    guide: jnp.ndarray | None = None


def box_trig(case: Case, moving=None):
    """``f32[2, N + M]``: cos and sin of the headings of ``case.obstacles`` then of the moving
    boxes (``moving``, default ``case.moving``)."""
    moving = case.moving if moving is None else moving
    return geometry.heading_trig(jnp.concatenate([case.obstacles[:, :5], moving[:, :5]]))


# ---------------------------------------------------------------------------------------------
# Pieces of the step.

def parking_errors(car: Car, vehicle: VehicleState, spot):
    """``(dist, yaw_error, inside)``: footprint-centre distance to the spot centre (m), wrapped
    heading error (rad) and whether all four footprint corners lie in the spot."""
    foot = car.footprint(vehicle.x, vehicle.y, vehicle.yaw)
    dist = jnp.hypot(foot[0] - spot[0], foot[1] - spot[1])
    yaw_error = geometry.wrap_angle(vehicle.yaw - spot[2])
    return dist, yaw_error, geometry.box_inside_box(foot, spot)


def reeds_shepp_to_spot(params: EnvParams, car: Car, vehicle: VehicleState, spot):
    """Shortest Reeds-Shepp length (m) from the rear-axle pose to the parked one (the car centred
    in ``spot`` on its heading), at the car's minimum turning radius; 0 unless
    ``params.rs_shaping`` (the reward uses it)."""
    if not params.rs_shaping:
        return jnp.zeros((), jnp.float32)
    tx, ty = car.rear_axle_from_center(spot[0], spot[1], spot[2])
    radius = car.wheelbase / jnp.tan(car.max_steer)
    return shortest_length_jax(jnp.stack([vehicle.x, vehicle.y, vehicle.yaw]), jnp.stack([tx, ty, spot[2]]), radius)


def in_collision(car: Car, vehicle: VehicleState, case: Case, moving, trig=None):
    """True when the footprint leaves the lot or overlaps a static box or polygon or a moving box
    (``trig``: optional :func:`box_trig` of the boxes)."""
    foot = car.footprint(vehicle.x, vehicle.y, vehicle.yaw)
    static_trig, moving_trig = geometry.split_trig(trig, case.obstacles.shape[0]) or (None, None)
    hit = geometry.box_outside_lot(foot, case.lot[0], case.lot[1])
    hit |= geometry.overlaps_static(foot, *case.static_obstacles(), box_trig=static_trig)
    hit |= jnp.any(geometry.boxes_overlap(foot, moving[:, :5], trig_b=moving_trig) & case.moving_mask)
    return hit


def observe(params: EnvParams, vehicle: VehicleState, case: Case, moving, key, trig=None):
    """The observation vector (see the module docstring) and the LiDAR ranges in metres,
    ``f32[params.scan_rays]`` (the observation keeps ``n_rays`` of them, evenly spaced);
    ``trig``: optional :func:`box_trig` of the boxes."""
    car, spot = case.car, case.spot
    foot = car.footprint(vehicle.x, vehicle.y, vehicle.yaw)
    boxes = jnp.concatenate([case.obstacles, moving[:, :5]])
    mask = jnp.concatenate([case.obstacle_mask, case.moving_mask])
    ranges, grid = sensors.sense(foot[0], foot[1], vehicle.yaw, boxes, mask, case.lot, params.scan_rays,
                                 params.lidar_range, params.lidar_noise, params.grid_size, params.grid_cell, key,
                                 case.polygons, case.polygon_mask, trig)
    tx, ty = car.rear_axle_from_center(spot[0], spot[1], spot[2])
    c, s = jnp.cos(vehicle.yaw), jnp.sin(vehicle.yaw)
    dx, dy = tx - vehicle.x, ty - vehicle.y
    dist, yaw_error, _ = parking_errors(car, vehicle, spot)
    head = jnp.stack([
        (dx * c + dy * s) / 10.0, (-dx * s + dy * c) / 10.0, jnp.cos(yaw_error), jnp.sin(yaw_error),
        vehicle.v / params.max_speed, vehicle.steer / car.max_steer, dist / 10.0,
        spot[3] / car.length, spot[4] / car.width])
    seen = reduce_scan(ranges, params.n_rays, params.lidar_reduce)
    parts = [head, seen / params.lidar_range, grid.reshape(-1)]
    if params.track_moving:
        parts.append(observe_moving(params, vehicle, case, moving, params.track_moving).reshape(-1))
    return jnp.concatenate(parts), ranges


def observe_moving(params: EnvParams, vehicle: VehicleState, case: Case, moving, k: int):
    """The ``k`` nearest moving obstacles within ``lidar_range`` of the footprint centre, as an
    object tracker reports them: ``f32[k, 5]`` rows ``(x / 10, y / 10, vx / max_speed,
    vy / max_speed, 1)``, the box centre relative to the footprint centre and its ground velocity,
    both in the car frame (m, m/s); nearest first, rows without an obstacle all 0."""
    foot = case.car.footprint(vehicle.x, vehicle.y, vehicle.yaw)
    c, s = jnp.cos(vehicle.yaw), jnp.sin(vehicle.yaw)
    dx, dy = moving[:, 0] - foot[0], moving[:, 1] - foot[1]
    vx, vy = moving[:, 5], moving[:, 6]
    rows = jnp.stack([(dx * c + dy * s) / 10.0, (-dx * s + dy * c) / 10.0,
                      (vx * c + vy * s) / params.max_speed, (-vx * s + vy * c) / params.max_speed,
                      jnp.ones_like(dx)], axis=-1)
    dist = jnp.hypot(dx, dy)
    tracked = case.moving_mask & (dist <= params.lidar_range)
    rows = jnp.where(tracked[:, None], rows, 0.0)
    if rows.shape[0] < k:  # fewer moving slots than tracks: pad with empty rows
        rows = jnp.concatenate([rows, jnp.zeros((k - rows.shape[0], TRACK_FIELDS), rows.dtype)])
        dist = jnp.concatenate([dist, jnp.full((k - dist.shape[0],), jnp.inf, dist.dtype)])
        tracked = jnp.concatenate([tracked, jnp.zeros((k - tracked.shape[0],), bool)])
    order = jnp.argsort(jnp.where(tracked, dist, jnp.inf))[:k]
    return rows[order].astype(jnp.float32)


def reduce_scan(ranges, n_rays: int, how: str = "subsample"):
    """The ``n_rays`` observed ranges from a scan ``f32[k * n_rays]`` (ray ``j`` at ``2 pi j / (k n)``).

    ``"subsample"`` keeps rays ``0, k, 2k, ...``; ``"min"`` gives observed ray ``i`` the nearest
    return among the ``k`` rays of its sector, centred on ``i`` (rays ``i k - k // 2 ... i k + (k - 1) // 2``,
    wrapping round), so a cone between the observed directions still shows.
    """
    k = ranges.shape[-1] // n_rays
    if how == "subsample" or k == 1:
        return ranges[..., ::k]
    return jnp.roll(ranges, k // 2, axis=-1).reshape(*ranges.shape[:-1], n_rays, k).min(axis=-1)


def first_state(params: EnvParams, case: Case, key, speed=0.0, steer=0.0) -> State:
    """The state at the start of ``case`` (rear axle at ``case.start``, signed ``speed`` m/s,
    ``steer`` rad), not done, reward 0, ``key`` its own; ``obs`` not yet filled in
    (:func:`observe_state`)."""
    x, y, yaw = case.start[0], case.start[1], case.start[2]
    zero = jnp.zeros((), jnp.float32)
    vehicle = VehicleState(x=x, y=y, yaw=yaw, v=zero + speed, steer=zero + steer)
    dist, yaw_error, _ = parking_errors(case.car, vehicle, case.spot)
    false = jnp.zeros((), bool)
    info = {"success": false, "loose_success": false, "collision": false, "terminated": false,
            "truncated": false, "steps": jnp.zeros((), jnp.int32),
            "lidar": jnp.zeros((params.scan_rays,), jnp.float32), "nan_actions": jnp.zeros((), jnp.int32),
            "dist": dist, "yaw_error": yaw_error, "rs_dist": reeds_shepp_to_spot(params, case.car, vehicle, case.spot),
            "shielded": false, "finishing": false, "action": jnp.zeros((2,), jnp.float32),
            "blocked": jnp.zeros((), jnp.int32), "backing": jnp.zeros((), jnp.int32), "backed_off": false,
            "backoffs": jnp.zeros((), jnp.int32), "since_backoff": jnp.zeros((), jnp.int32)}
    trig = box_trig(case)
    value = None
    if params.guide:  # the lattice's value, or with guide_lazy a placeholder the decision loop fills in
        n = params.guide_cells
        value = jnp.full((n, n, HEADINGS), jnp.inf) if params.guide_lazy else cost_to_go(case, n, trig)
        info.update(initial_guide_info(params.guide_lazy, info["rs_dist"]))
    return State(vehicle=vehicle, case=case, moving=case.moving, obs=jnp.zeros((params.obs_dim,), jnp.float32),
                 reward=zero, done=false, key=key, info=info, box_trig=trig, guide=value)


def observe_state(params: EnvParams, state: State, key) -> State:
    """``state`` with its observation and LiDAR ranges (``info["lidar"]``) computed; ``key``
    draws the sensor noise."""
    obs, ranges = observe(params, state.vehicle, state.case, state.moving, key, state.box_trig)
    return state.replace(obs=obs, info={**state.info, "lidar": ranges})


def env_capacity(params: EnvParams) -> tuple[int, int, int, int]:
    """``(N, M, P, V)``: the env's static box, moving box, polygon and vertex slots."""
    return params.max_obstacles, params.max_moving, params.max_polygons, params.max_vertices


def sample_lot(params: EnvParams, key, capacity: tuple[int, ...] | None = None) -> Case:
    """A fresh random lot of ``params.scenario`` with the env's car, padded to ``capacity``
    (``(N, M, P, V)``, see :attr:`Case.capacity`; drawn from ``params.bank`` when the env has a
    lot bank)."""
    capacity = capacity or env_capacity(params)
    if params.bank is not None:
        index = jax.random.randint(key, (), 0, params.bank.start.shape[0])
        case = jax.tree_util.tree_map(lambda a: a[index], params.bank)
    else:
        case = scenarios.generator(params.scenario)(key, params.car, params.lot)
    return pad_case(case, *capacity).strip()


def reset_env(key, params: EnvParams) -> State:
    """The first state of a freshly sampled random lot (gymnax-shaped: the key first, params
    last). ``state.key`` is the key stream the auto-reset layer (:mod:`jaxpark.autoreset`) and
    the decision loop (:mod:`jaxpark.decisions`) draw from."""
    k_lot, k_obs, k_state = jax.random.split(key, 3)
    return observe_state(params, first_state(params, sample_lot(params, k_lot), k_state), k_obs)


def reset(params: EnvParams, key) -> State:
    """:func:`reset_env` with the arguments in the order of :func:`reset_to` and ``jaxpark.step``."""
    return reset_env(key, params)


def reset_to(params: EnvParams, case: Case, key) -> State:
    """The first state of a given case (padded to at least the env's obstacle capacity)."""
    case = pad_case(case.strip(), *map(max, case.capacity, env_capacity(params)))
    k_obs, k_state = jax.random.split(key)
    return observe_state(params, first_state(params, case, k_state), k_obs)


def advance(params: EnvParams, state: State, action) -> State:
    """One ``dt`` of a running episode under ``action`` (``f32[2]``): the car, the moving
    obstacles, collision, success, reward and ``info``; ``obs`` is not updated (the sensors are
    the expensive part: :func:`observe_state` runs them once where they are needed)."""
    action, had_nan = sanitize_action(action)
    case, car = state.case, state.case.car
    vehicle = bicycle_step(car, state.vehicle, action, params.dt, params.max_speed, params.max_accel)
    trig = state.box_trig
    moving = move_obstacles(state.moving, case.lot, params.dt, case.static_obstacles(),
                            car.footprint(vehicle.x, vehicle.y, vehicle.yaw),
                            trig=geometry.split_trig(trig, case.obstacles.shape[0]))
    collision = in_collision(car, vehicle, case, moving, trig)
    dist, yaw_error, inside = parking_errors(car, vehicle, case.spot)
    rs = reeds_shepp_to_spot(params, car, vehicle, case.spot)
    abs_err = jnp.abs(yaw_error)
    strict = inside & (abs_err <= params.strict_yaw) & (jnp.abs(vehicle.v) <= params.strict_speed) & ~collision
    loose = (dist <= params.loose_distance) & (abs_err <= params.loose_yaw) & ~collision
    steps = state.info["steps"] + 1
    terminated = strict | collision
    truncated = (steps >= params.max_steps) & ~terminated
    w = params.reward
    reward = (-w.distance * dist - w.heading * abs_err - w.collision * collision - w.time
              + w.progress * (state.info["dist"] - dist)
              + w.heading_progress * (jnp.abs(state.info["yaw_error"]) - abs_err)
              + w.rs_progress * (state.info["rs_dist"] - rs)
              + w.success * strict)
    info = {**state.info, "success": strict, "loose_success": loose, "collision": collision,
            "terminated": terminated, "truncated": truncated, "steps": steps,
            "nan_actions": state.info["nan_actions"] + had_nan.astype(jnp.int32), "dist": dist,
            "yaw_error": yaw_error, "rs_dist": rs, "action": jnp.asarray(action, jnp.float32)}
    return state.replace(vehicle=vehicle, moving=moving, reward=reward.astype(jnp.float32),
                         done=terminated | truncated, info=info)


def step_env(key, state: State, action, params: EnvParams) -> State:
    """One ``dt`` under ``action`` and the new observation (sensor noise from ``key``).

    The gymnax-shaped core: pure physics, never resets (a done state steps on as it is: callers
    that want episodes reset themselves, or use :mod:`jaxpark.autoreset`), and no safety shield
    (the shield is part of the decision loop, :func:`jaxpark.decisions.drive`).
    """
    return observe_state(params, advance(params, state, action), key)

