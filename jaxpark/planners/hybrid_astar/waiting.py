"""Waiting for the pedestrians: a static plan, held at its start until the moving obstacles
predicted along it leave it clear.

Hybrid A\\* plans around the moving obstacles as if they stood where they are at t = 0. The
lot's pedestrians then walk, by the simulator's own law (:mod:`jaxpark.pedestrians`: straight
on, turning off obstacles and walls, stopping for the car), so a path that was clear at t = 0
may meet one later. :func:`wait_for_moving` predicts them along the timed path
(:func:`jaxpark.trajectory.moving_hits`, yielding to this car, with the search's ``margin``)
and, when one is met, delays the start by ``WAIT_STEP_S`` at a time, the car standing still
with its wheels already at the first steering angle, up to ``wait_for_moving_s`` seconds: the
first delay whose path meets no one is taken, else the plan is returned as it was.
"""

from __future__ import annotations

import dataclasses

import numpy as np

#: s between the start delays tried.
WAIT_STEP_S = 0.5


def delayed(traj, delay_steps: int):
    """``traj`` with ``delay_steps`` samples of standing still at its start pose prepended."""
    if delay_steps <= 0:
        return traj
    hold = lambda a, value=None: np.concatenate([np.full(delay_steps, a[0] if value is None else value), a])
    dt = traj.dt
    return dataclasses.replace(traj, t=np.arange(len(traj) + delay_steps) * dt, x=hold(traj.x), y=hold(traj.y),
                               yaw=hold(traj.yaw), v=hold(traj.v, 0.0), steer=hold(traj.steer))


def wait_for_moving(case, traj, max_wait_s: float, margin: float):
    """``(trajectory, waited_s, clear)``: ``traj`` delayed by the shortest multiple of
    :data:`WAIT_STEP_S` (at most ``max_wait_s``) after which no predicted moving obstacle meets
    it, and whether one was found (``traj`` unchanged, ``waited_s = 0`` and ``clear = False``
    when none is)."""
    from jaxpark.trajectory import moving_hits

    dt = traj.dt
    if len(traj) < 2 or dt <= 0:
        return traj, 0.0, True
    step = max(1, int(round(WAIT_STEP_S / dt)))
    for delay in range(0, int(round(max_wait_s / dt)) + 1, step):
        candidate = delayed(traj, delay)
        if not moving_hits(case, candidate, margin=margin).any():
            return candidate, delay * dt, True
    return traj, 0.0, False


__all__ = ["WAIT_STEP_S", "delayed", "wait_for_moving"]
