"""jaxpark: learned automated parking in pure JAX.

>>> import jax, jaxpark
>>> env = jaxpark.make("perpendicular", lidar_noise=0.0)
>>> state = env.reset(jax.random.key(0))
>>> state = env.step(state, jax.numpy.zeros(2))

The gymnax-shaped core below the auto-reset (one ``dt``, never resets, no safety shield):

>>> state = jaxpark.reset_env(jax.random.key(0), env.params)
>>> state = jaxpark.step_env(jax.random.key(1), state, jax.numpy.zeros(2), env.params)
"""

# First, before JAX is imported: a Ctrl-C during the imports of a `python -m jaxpark.X` command
# ends it with one line (jaxpark.cli); importing jaxpark anywhere else changes nothing.
from jaxpark.cli import catch_early_interrupts as _catch_early_interrupts

_catch_early_interrupts()

import jax as _jax  # noqa: E402

from jaxpark.cases import Case, CaseError, load_cases, save_cases, stack_cases
from jaxpark.env import EnvConfig, EnvParams, RewardConfig, State, make_params
from jaxpark import env as _env
from jaxpark.autoreset import Env, make, reset_jit as reset, reset_to_jit as reset_to, step_jit as step
from jaxpark.decisions import make_rollout, rollout
from jaxpark.scenarios import SCENARIOS, sample_cases
from jaxpark.trajectory import Trajectory, TrajectoryCheck, check_trajectory
from jaxpark.vehicle import Car, VehicleState, car_preset

# The core, jitted (still pure and vmappable; fast when called from Python too).
reset_env = _jax.jit(_env.reset_env)
step_env = _jax.jit(_env.step_env)

__version__ = "0.1.0"

__all__ = [
    "Case", "CaseError", "load_cases", "save_cases", "stack_cases", "Env", "EnvConfig", "EnvParams",
    "RewardConfig", "State", "make", "make_params", "reset", "reset_to", "step", "reset_env", "step_env",
    "SCENARIOS", "sample_cases", "Car", "VehicleState", "car_preset", "Trajectory", "TrajectoryCheck",
    "check_trajectory", "make_rollout", "rollout",
]
