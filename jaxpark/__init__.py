"""jaxpark: learned automated parking in pure JAX.

>>> import jax, jaxpark
>>> env = jaxpark.make("perpendicular", lidar_noise=0.0)
>>> state = env.reset(jax.random.key(0))
>>> state = env.step(state, jax.numpy.zeros(2))
"""

from jaxpark.cases import Case, CaseError, load_cases, save_cases, stack_cases
from jaxpark import env as _env
from jaxpark.env import Env, EnvConfig, EnvParams, RewardConfig, State, make, make_params
from jaxpark.scenarios import SCENARIOS, sample_cases
from jaxpark.trajectory import Trajectory, TrajectoryCheck, check_trajectory, make_rollout, rollout
from jaxpark.vehicle import Car, VehicleState, car_preset

# The pure functions of jaxpark.env, jitted: still pure (params are an argument, so nothing
# recompiles per env) and vmappable, but fast when called directly from Python too.
# They are the very functions behind Env's methods, so both share one compile cache.
reset = _env._reset_jit
reset_to = _env._reset_to_jit
step = _env._step_jit

__version__ = "0.1.0"

__all__ = [
    "Case", "CaseError", "load_cases", "save_cases", "stack_cases", "Env", "EnvConfig", "EnvParams",
    "RewardConfig", "State", "make", "make_params", "reset", "reset_to", "step", "SCENARIOS",
    "sample_cases", "Car", "VehicleState", "car_preset", "Trajectory", "TrajectoryCheck",
    "check_trajectory", "make_rollout", "rollout",
]
