"""Moving obstacles (pedestrian-sized boxes): how they move, as one pure function.

A moving obstacle is a row ``f32[7]`` = ``(x, y, yaw, length, width, vx, vy)``: a box by its
centre (m, rad) and its ground velocity (m/s). The simulator, the trajectory check and the
pictures all move them with :func:`move_obstacles`, on NumPy or JAX arrays alike, so a
trajectory is judged against exactly the obstacles it was driven among.
"""

from __future__ import annotations

from jaxpark import geometry


def move_obstacles(moving, lot, dt):
    """Advances moving boxes ``f32[M, 7]`` by ``dt`` seconds in a lot ``f32[2]`` (width,
    height, m); a velocity component flips when the centre would leave the lot (reflection off
    the walls). Yaw and size are kept."""
    xp = geometry.array_module(moving, lot, dt)
    vel = moving[:, 5:7]
    ahead = moving[:, :2] + vel * dt
    vel = xp.where((ahead < 0.0) | (ahead > lot), -vel, vel)
    return xp.concatenate([moving[:, :2] + vel * dt, moving[:, 2:5], vel], axis=1)
