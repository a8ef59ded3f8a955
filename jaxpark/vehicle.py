"""The car: kinematic bicycle model about the rear axle, action mapping, footprint and presets.

Pose ``(x, y, yaw)`` is the centre of the rear axle (metres, radians). The footprint runs from
``-rear_overhang`` to ``wheelbase + front_overhang`` along the body x axis and ``±width / 2``
across it. An action ``a ∈ [-1, 1]^2`` sets the steering angle ``a[0] * max_steer`` and the
longitudinal acceleration ``a[1] * max_accel`` on the signed speed, clipped to ``±max_speed``.
"""

from __future__ import annotations

import math

import jax.numpy as jnp
import numpy as np
from flax import struct

from jaxpark.geometry import array_module, make_box, wrap_angle


@struct.dataclass
class Car:
    """Car geometry (metres) and steering limit (radians). Fields are arrays, so cars vmap."""

    length: jnp.ndarray
    width: jnp.ndarray
    wheelbase: jnp.ndarray
    rear_overhang: jnp.ndarray
    max_steer: jnp.ndarray

    @property
    def front_overhang(self):
        return self.length - self.wheelbase - self.rear_overhang

    @property
    def min_turn_radius(self):
        """Radius (m) of the rear-axle circle at full steering lock."""
        return self.wheelbase / jnp.tan(self.max_steer)

    @property
    def center_offset(self):
        """Distance (m) from the rear axle forward to the footprint centre."""
        return 0.5 * self.length - self.rear_overhang

    def footprint(self, x, y, yaw):
        """Footprint box ``f32[..., 5]`` of the car at rear-axle poses ``(x, y, yaw)``."""
        off = self.center_offset
        xp = array_module(x, y, yaw, off)
        return make_box(x + off * xp.cos(yaw), y + off * xp.sin(yaw), yaw, self.length, self.width)

    def rear_axle_from_center(self, cx, cy, yaw):
        """Rear-axle position for a footprint centred at ``(cx, cy)`` with heading ``yaw``."""
        off = self.center_offset
        xp = array_module(cx, cy, yaw, off)
        return cx - off * xp.cos(yaw), cy - off * xp.sin(yaw)

    def to_dict(self) -> dict:
        return {k: float(getattr(self, k)) for k in ("length", "width", "wheelbase", "rear_overhang", "max_steer")}


def make_car(length, width, wheelbase, rear_overhang, max_steer) -> Car:
    """Builds a :class:`Car` of float32 scalars, checking that its overhangs make sense."""
    if not (length > 0 and width > 0 and wheelbase > 0 and rear_overhang >= 0):
        raise ValueError(f"car dimensions must be positive: length={length}, width={width}, wheelbase={wheelbase}, rear_overhang={rear_overhang}")
    if length - wheelbase - rear_overhang < 0:
        raise ValueError(f"car length {length} is shorter than wheelbase {wheelbase} + rear_overhang {rear_overhang}")
    if not 0 < max_steer < math.pi / 2:
        raise ValueError(f"max_steer must be in (0, pi/2) radians, got {max_steer}")
    f = lambda v: np.float32(v)
    return Car(f(length), f(width), f(wheelbase), f(rear_overhang), f(max_steer))


#: Fiat 500 class city car that fits the paper's 4 m x 2 m spot (min turning radius ~ 4 m).
DEFAULT_CAR = dict(length=3.57, width=1.63, wheelbase=2.30, rear_overhang=0.55, max_steer=math.radians(30.0))
#: The TPCAP benchmark car.
TPCAP_CAR = dict(length=2.8 + 0.96 + 0.929, width=1.942, wheelbase=2.8, rear_overhang=0.929, max_steer=0.75)
CAR_PRESETS = {"default": DEFAULT_CAR, "tpcap": TPCAP_CAR}


def car_preset(name: str) -> Car:
    """The named car preset: ``"default"`` (city car) or ``"tpcap"``."""
    if name not in CAR_PRESETS:
        raise ValueError(f"unknown car preset {name!r}; choose one of {sorted(CAR_PRESETS)}")
    return make_car(**CAR_PRESETS[name])


@struct.dataclass
class VehicleState:
    """Rear-axle pose (m, rad), signed speed (m/s, negative = reverse) and steering angle (rad)."""

    x: jnp.ndarray
    y: jnp.ndarray
    yaw: jnp.ndarray
    v: jnp.ndarray
    steer: jnp.ndarray


def sanitize_action(action):
    """Replaces NaN components by 0 and clips to [-1, 1]; also returns whether any was NaN."""
    action = jnp.asarray(action, jnp.float32)
    nan = jnp.isnan(action)
    return jnp.clip(jnp.where(nan, 0.0, action), -1.0, 1.0), jnp.any(nan)


def bicycle_step(car: Car, state: VehicleState, action, dt, max_speed, max_accel) -> VehicleState:
    """One kinematic-bicycle step of ``dt`` seconds under a (sanitised) action ``f32[2]``.

    The new speed ``clip(v + a[1] * max_accel * dt, ±max_speed)`` and steering ``a[0] * max_steer``
    are applied first, then the rear axle moves ``v dt`` along the old heading and the heading
    turns by ``v / L * tan(steer) * dt``.
    """
    steer = action[0] * car.max_steer
    v = jnp.clip(state.v + action[1] * max_accel * dt, -max_speed, max_speed)
    x = state.x + v * jnp.cos(state.yaw) * dt
    y = state.y + v * jnp.sin(state.yaw) * dt
    yaw = wrap_angle(state.yaw + v / car.wheelbase * jnp.tan(steer) * dt)
    return VehicleState(x=x, y=y, yaw=yaw, v=v, steer=steer)
