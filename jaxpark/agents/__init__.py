"""Learning agents, one module per concern.

- :mod:`~jaxpark.agents.config`: :class:`TrainConfig` (what ``configs/*.yaml`` hold) and its groups;
- :mod:`~jaxpark.agents.core`: the :class:`~jaxpark.agents.core.Algorithm` protocol and the registry;
- :mod:`~jaxpark.agents.sac`, :mod:`~jaxpark.agents.dqn`: the algorithms (SAC; DQN and Double DQN);
- :mod:`~jaxpark.agents.networks`, :mod:`~jaxpark.agents.replay`: their networks and the replay buffer;
- :mod:`~jaxpark.agents.trainer`: the scanned collection + update loop shared by every algorithm;
- :mod:`~jaxpark.agents.curriculum`: the reverse curriculum of start poses (a reset distribution);
- :mod:`~jaxpark.agents.demos`: Hybrid A* demonstrations.
"""

from jaxpark.agents.config import (ALGO_GROUPS, CurriculumConfig, DemoConfig, DQNConfig, SACConfig, TrainConfig,
                                   check_train_config, steps_per_iteration)
from jaxpark.agents.core import Algorithm, make_algorithm, register_algorithm

__all__ = ["TrainConfig", "SACConfig", "DQNConfig", "CurriculumConfig", "DemoConfig", "ALGO_GROUPS",
           "check_train_config", "steps_per_iteration", "Algorithm", "make_algorithm", "register_algorithm"]
