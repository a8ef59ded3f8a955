"""Adapters that put jaxpark lots inside the RL tools people already use (optional extras).

- :mod:`jaxpark.adapters.gymnax`: :class:`~jaxpark.adapters.gymnax.ParkingGymnax`, a real
  ``gymnax`` environment (``pip install -e ".[gym]"``), for PureJaxRL-style code;
- :mod:`jaxpark.adapters.gym`: Gymnasium ids ``jaxpark/Perpendicular-v0``, ``jaxpark/Parallel-v0``,
  ``jaxpark/Mixed-v0`` (registered on import), the single-lot
  :class:`~jaxpark.adapters.gym.ParkingEnv` and the jitted, vmapped
  :class:`~jaxpark.adapters.gym.ParkingVectorEnv` (``".[gym]"``);
- :mod:`jaxpark.adapters.sb3`: :class:`~jaxpark.adapters.sb3.ParkingVecEnv`, a Stable-Baselines3
  ``VecEnv`` (``".[peers]"``), and the policy adapter that turns a trained SB3 or SBX SAC actor
  into a jaxpark policy directory for ``python -m jaxpark.evaluate`` and ``python -m jaxpark.plan``.

Every adapter drives the car through the one decision loop (:func:`jaxpark.decisions.drive`:
the safety shield when ``shield=True``, each action held ``action_repeat`` dt steps). The
Gymnasium and SB3 adapters also key the observation noise as
:func:`jaxpark.decisions.run_episode` does, so an episode run through them is the episode
``evaluate`` would run from the same first state; the gymnax one takes the noise key gymnax
passes to ``step_env``. ``action_repeat`` is an adapter option; every other keyword is an
:class:`jaxpark.EnvConfig` field, as in ``jaxpark.make``. Importing this package imports none of
the optional libraries.
"""

__all__ = ["gymnax", "gym", "sb3"]
