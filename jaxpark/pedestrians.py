"""Moving obstacles (pedestrian-sized boxes): how they move, as one pure function.

A moving obstacle is a row ``f32[7]`` = ``(x, y, yaw, length, width, vx, vy)``: a box by its
centre (m, rad) and its walking velocity (m/s). The simulator, the Reeds-Shepp finish's
prediction, the trajectory check and the pictures all move them with :func:`move_obstacles`, on
NumPy or JAX arrays alike, so a trajectory is judged against exactly the obstacles it was driven
among.

The pedestrian model, one ``dt`` at a time (deterministic: no randomness after the lot is drawn):

1. **Walls**: a velocity component flips when the centre would leave the lot (reflection).
2. **Static obstacles**: a pedestrian whose next box would enter a static box or polygon it does
   not already overlap turns back (its velocity flips) and stays where it is for this step. (One
   that starts overlapping an obstacle may walk out of it.)
3. **Yielding to the car**: a pedestrian heading towards the car (its velocity has a positive
   component towards the car's footprint centre) whose next box would come within
   :data:`YIELD_MARGIN` of the car's footprint (the car's pose after this step) stops and waits,
   keeping its velocity, until the way is clear or the car has moved off. So a pedestrian never
   walks into the car: every collision with one is the car's doing.

Yaw and size are kept. Before 2026-12-16 pedestrians followed rule 1 only.

The model is deterministic and known, so a planner can predict the pedestrians along a motion
of its own: :func:`first_meeting` moves them step by step beside the car's planned footprints
(yielding to them as they will) and says whether one comes within a margin. The Reeds-Shepp
finish checks its paths with it, and the shield's map check (``EnvConfig.shield_map``) its
held actions.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct

from jaxpark import geometry

#: m: a pedestrian heading for the car does not step closer than this to its footprint.
YIELD_MARGIN = 0.3


def move_obstacles(moving, lot, dt, static=None, car=None, yield_margin: float = YIELD_MARGIN, trig=None):
    """Advances moving boxes ``f32[M, 7]`` by ``dt`` seconds (see the module docstring).

    Args:
      moving: ``f32[M, 7]`` rows ``(x, y, yaw, length, width, vx, vy)``.
      lot: ``f32[2]`` lot width and height (m); the walls are its border.
      dt: seconds.
      static: optional ``(boxes f32[N, 5], box_mask bool[N], polygons f32[P, V, 2],
        polygon_mask bool[P])``, the static obstacles pedestrians do not walk through
        (:meth:`jaxpark.cases.Case.static_obstacles`); None: walls only.
      car: optional ``f32[5]`` footprint box of the car after this step, which pedestrians yield
        to; None: no car.
      trig: optional ``(static_trig f32[2, N], moving_trig f32[2, M])``, the cos and sin of the
        static and moving boxes' headings (:func:`jaxpark.geometry.heading_trig`; headings do not
        change as they walk), so that they are not recomputed for every pair; the same result.
    """
    xp = geometry.array_module(moving, lot, dt)
    pos, shape, vel = moving[:, :2], moving[:, 2:5], moving[:, 5:7]
    ahead = pos + vel * dt
    vel = xp.where((ahead < 0.0) | (ahead > lot), -vel, vel)
    ahead = pos + vel * dt
    if static is not None:
        boxes, box_mask, polygons, polygon_mask = static
        now = moving[:, None, :5]
        nxt = xp.concatenate([ahead, shape], axis=1)[:, None, :]
        ta = tb = None
        if trig is not None:
            ta, tb = (trig[1][0][:, None], trig[1][1][:, None]), (trig[0][0][None], trig[0][1][None])
        enters = (geometry.boxes_overlap(nxt, boxes[None], ta, tb)
                  & ~geometry.boxes_overlap(now, boxes[None], ta, tb)) & box_mask
        enters = xp.any(enters, axis=1)
        if polygons.shape[-3]:
            into = (geometry.box_polygon_overlap(nxt, polygons[None])
                    & ~geometry.box_polygon_overlap(now, polygons[None])) & polygon_mask
            enters = enters | xp.any(into, axis=1)
        vel = xp.where(enters[:, None], -vel, vel)
        ahead = xp.where(enters[:, None], pos, ahead)
    if car is not None:
        grown = xp.concatenate([car[:3], car[3:5] + 2.0 * yield_margin])
        near = geometry.boxes_overlap(xp.concatenate([ahead, shape], axis=1), grown,
                                      None if trig is None else (trig[1][0], trig[1][1]))
        towards = xp.sum(vel * (car[:2] - pos), axis=1) > 0.0
        ahead = xp.where((near & towards)[:, None], pos, ahead)
    return xp.concatenate([ahead, shape, vel], axis=1)


def first_meeting(moving, moving_mask, lot, dt, static, feet, n_active, margin, trig=None):
    """``bool[]`` (JAX): a pedestrian, moved by :func:`move_obstacles` beside the car's planned
    footprints ``f32[n, 5]`` (one per ``dt`` step, the pose after that step), comes within
    ``margin`` m of the footprint at one of the steps ``1..n_active``.

    ``moving`` ``f32[M, 7]`` and ``moving_mask`` ``bool[M]`` are the pedestrians now; ``lot``,
    ``static`` and ``trig`` as in :func:`move_obstacles`. A loop over the steps that stops at the
    first meeting (pedestrians do not interact, so later steps cannot change the answer), and
    does not start in a lot without pedestrians."""
    moving_trig = None if trig is None else trig[1]
    anyone = jnp.any(moving_mask)

    def go_on(carry):
        i, _, hit = carry
        return anyone & (i < n_active) & ~hit

    def step(carry):
        i, m, _ = carry
        foot = feet[i]
        m = move_obstacles(m, lot, dt, static, foot, trig=trig)
        grown = m[:, :5].at[:, 3:5].add(2.0 * margin)
        hit = jnp.any(geometry.boxes_overlap(foot, grown, trig_b=moving_trig) & moving_mask)
        return i + 1, m, hit

    start = (jnp.zeros((), jnp.int32), moving, jnp.zeros((), bool))
    return jax.lax.while_loop(go_on, step, start)[2]


@struct.dataclass
class Pedestrians:
    """What a planner knows of a lot's pedestrians to predict them: ``moving`` ``f32[M, 7]`` and
    ``mask`` ``bool[M]`` now, the ``lot`` ``f32[2]``, the ``static`` obstacles they do not walk
    through (``Case.static_obstacles()``) and optionally ``trig``, the ``(static, moving)`` box
    headings' cos and sin (see :func:`move_obstacles`)."""

    moving: jnp.ndarray
    mask: jnp.ndarray
    lot: jnp.ndarray
    static: tuple
    trig: tuple | None = None

    @classmethod
    def of(cls, state) -> "Pedestrians":
        """The pedestrians of an env state (``jaxpark.env.State``: its case, its moving boxes now
        and its cached box trig)."""
        case = state.case
        return cls(state.moving, case.moving_mask, case.lot, case.static_obstacles(),
                   geometry.split_trig(state.box_trig, case.obstacles.shape[0]))

    def meet(self, feet, n_active, dt, margin):
        """:func:`first_meeting` of these pedestrians and the footprints ``f32[n, 5]``."""
        return first_meeting(self.moving, self.mask, self.lot, dt, self.static, feet, n_active, margin, self.trig)
