"""Shared, session-scoped fixtures: compiled functions and sampled lots are built once.

JAX compile time dominates this suite on a small CPU machine, so every jitted function that
several test files need lives here (or is the library's own module-level jit, which is shared
automatically), and the batch shapes are fixed.
"""

import os
import signal
import sys

# A suite started as a background job of a non-interactive shell inherits SIGINT *ignored*; the
# Ctrl-C tests need Python's own handler here, and the commands they start need SIGINT's default
# disposition (a handled signal is reset to the default across exec, an ignored one is not).
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)

import jax  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

# A persistent compilation cache shared by both workers and the runs tests/test_faults.py kills
# (a program compiled in one process is loaded in the others); it starts empty on a fresh clone.
CACHE_DIR = os.path.join(os.path.dirname(__file__), "..", "build", "jax_cache")
jax.config.update("jax_compilation_cache_dir", CACHE_DIR)
jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)
# The commands the tests start (python -m jaxpark.X, jaxpark.cli.run_main) use it too, not ~/.cache.
os.environ["JAXPARK_CACHE_DIR"] = os.path.abspath(CACHE_DIR)

sys.path.insert(0, os.path.dirname(__file__))

import jaxpark  # noqa: E402
from jaxpark import geometry  # noqa: E402
from jaxpark.scenarios import sample_case  # noqa: E402

N_LOTS = 10_000


@pytest.fixture(scope="session")
def perp_env():
    return jaxpark.make("perpendicular", lidar_noise=0.0)


def lot_validity(case):
    """Per-lot validity flags of one (unbatched, traced) case, from jaxpark.geometry only.

    The start footprint is built here from DESIGN §1 (rear axle, -rear_overhang .. length -
    rear_overhang), not with Car.footprint.
    """
    car = case.car
    x, y, yaw = case.start[0], case.start[1], case.start[2]
    off = 0.5 * car.length - car.rear_overhang
    foot = geometry.make_box(x + off * jax.numpy.cos(yaw), y + off * jax.numpy.sin(yaw), yaw, car.length, car.width)
    lw, lh = case.lot[0], case.lot[1]
    moving = case.moving[:, :5]
    return {
        "start_in_lot": ~geometry.box_outside_lot(foot, lw, lh),
        "start_clear_static": ~jax.numpy.any(geometry.boxes_overlap(foot, case.obstacles) & case.obstacle_mask),
        "start_clear_moving": ~jax.numpy.any(geometry.boxes_overlap(foot, moving) & case.moving_mask),
        "spot_in_lot": ~geometry.box_outside_lot(case.spot, lw, lh),
        "spot_free_static": ~jax.numpy.any(geometry.boxes_overlap(case.spot, case.obstacles) & case.obstacle_mask),
        "spot_free_moving": ~jax.numpy.any(geometry.boxes_overlap(case.spot, moving) & case.moving_mask),
        "moving_in_lot": ~jax.numpy.any(geometry.box_outside_lot(moving, lw, lh) & case.moving_mask),
    }


_LOTS = {}


@pytest.fixture(scope="session")
def sampled_lots():
    """``sampled_lots(name) -> (cases, validity)``: 10 000 lots of a scenario (numpy pytrees),
    sampled and checked in one jitted vmap; cached for the session."""
    car = jaxpark.car_preset("default")

    def get(name):
        if name not in _LOTS:
            def one(k):
                case = sample_case(name, k, car)
                return case, lot_validity(case)
            keys = jax.random.split(jax.random.key(2024), N_LOTS)
            fn = jax.jit(jax.vmap(one))
            cases, valid = jax.device_get(fn(keys))
            again = jax.device_get(fn(keys))[0]
            _LOTS[name] = (cases, valid, again, keys)
        return _LOTS[name]

    return get
