"""The lattice guide: a cost-to-go over the lot's static map, followed once the car is stuck.

A car that the shield holds and the back-off frees (:mod:`jaxpark.shield`, point 7) often
drives back into the same block: the policy does not know the way round a row of parked cars.
With ``EnvConfig.guide = G``, from the ``G``-th back-off on, the car follows a search for the
``WINDOW`` decisions after the start of each back-off, then the policy drives again. A car that
wanders or stands still without ever being held (no back-off) is caught by its lack of
progress: when its Reeds-Shepp distance to the parked pose has not fallen by ``PROGRESS`` m for
``STALL_DECISIONS`` decisions, it has stalled, and the guide drives it for ``WINDOW`` decisions
too (``info["since_stall"]``). The finish
still takes over wherever a clear Reeds-Shepp path exists, the shield still judges every
action; the guide replaces the policy's action in between (``info["guided"]``).

The search is a value iteration over a lattice of poses, computed once per lot when the
episode starts (:func:`cost_to_go`, kept in :attr:`jaxpark.env.State.guide`):

- **states**: the rear-axle pose on a ``n x n`` grid of cells over the lot (``CELL`` m for the
  default 20 m lot) times ``HEADINGS`` headings;
- **free**: the footprint at the cell's centre and heading, grown by ``MARGIN``, stays in the
  lot clear of every static obstacle (:meth:`jaxpark.geometry.StaticMap.hits`);
- **moves**: six arcs of one heading step (forward or reverse; full left, straight or full
  right at ``jaxpark.finish.RADIUS_SCALE`` x the minimum turning radius), each of length
  ``L = R * 2 pi / HEADINGS``, costing ``L`` forward and ``REVERSE_COST * L`` in reverse; a move
  is allowed when its start, middle and end states are free;
- **goals**: of the ``GOALS`` free states nearest the parked pose by Reeds-Shepp length (at
  most ``TERMINAL`` m), those whose shortest path is clear of the map (what the finish needs to
  take over); a goal costs its path's length, and every other state the cheapest sum of moves
  to a goal (``inf`` where none can be reached).

Following it (:func:`guide_action`), the car sweeps each move from its own pose against the
static map and the moving obstacles where they are now (a move blocked further on is kept up
to its clear part), scores it by its cost plus the value where it ends (plus ``GEAR_COST`` for a
change of direction) and drives the best at ``SPEED`` m/s, to its end unless it becomes
blocked. The lattice's rounding can send a car round a cycle; each fresh choice therefore
raises the value of the state the car is in to what its best move costs (learning real-time
search, LRTA*), so a cycle grows dearer until the car leaves it. Everything has static shapes:
``jit`` and ``vmap`` over lots, inside the one decision loop (:func:`jaxpark.decisions.drive`).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxpark import geometry, reeds_shepp
from jaxpark.finish import CHECK_STEP, PEDESTRIAN_MARGIN, RADIUS_SCALE, parked_pose

#: Headings of the lattice (one move turns by one of them).
HEADINGS = 16
#: m: the lattice cell, for the env config's lot (a case's own lot is split in as many cells).
CELL = 0.5
#: m by which the footprint is grown on every side when a lattice state is checked.
MARGIN = 0.1
#: Multiplies the length of a move in reverse.
REVERSE_COST = 1.5
#: m: added to a followed move that changes the direction of travel.
GEAR_COST = 2.0
#: m of Reeds-Shepp path to the parked pose within which a free state may be a goal.
TERMINAL = 6.0
#: The free states nearest the parked pose whose shortest Reeds-Shepp path is checked as goals.
GOALS = 256
#: m by which the footprint is grown along a goal's path (the finish's own margin and a little).
GOAL_MARGIN = 0.08
#: Decisions after the start of each back-off during which the guide drives (then the policy again).
WINDOW = 30
#: A car whose Reeds-Shepp distance to the parked pose has not fallen by ``PROGRESS`` m for
#: ``STALL_DECISIONS`` decisions (the finish not driving) has stalled: the guide drives it for
#: ``WINDOW`` decisions too, back-offs or not.
STALL_DECISIONS = 45
PROGRESS = 1.0
#: m/s: the speed at which the guide drives its moves.
SPEED = 1.0
#: Poses along a followed move checked against the static map (every ~0.2 m of it).
SWEEP_SAMPLES = 8
#: m: the margin of the sweeps, static and moving obstacles alike, of a car already within the others.
TIGHT_MARGIN = 0.02
#: Share of a move that must be clear for the guide to drive it (up to where it is blocked).
MIN_SHARE = 0.25
#: Value-iteration sweeps at most (a path of this many moves).
MAX_SWEEPS = 160

#: (direction, steering) of the six moves: forward then reverse; left, straight, right.
MOVES = tuple((d, s) for d in (1.0, -1.0) for s in (1.0, 0.0, -1.0))


def cells_for(lot_size: float) -> int:
    """Cells per side of the lattice of a square lot of ``lot_size`` m (the larger side)."""
    return int(math.ceil(float(lot_size) / CELL))


def _moves(radius, yaw, fraction=1.0):
    """``(dx, dy, dyaw)`` ``f32[..., 6]`` of each move from heading ``yaw`` ``f32[...]`` (world
    frame), over ``fraction`` of its length."""
    length = radius * 2.0 * math.pi / HEADINGS * fraction
    d = jnp.asarray([m[0] for m in MOVES], jnp.float32)
    s = jnp.asarray([m[1] for m in MOVES], jnp.float32)
    ell = d * length
    dyaw = s * ell / radius
    curved = s != 0.0
    safe = jnp.where(curved, s / radius, 1.0)
    fwd = jnp.where(curved, jnp.sin(dyaw) / safe, ell)
    side = jnp.where(curved, (1.0 - jnp.cos(dyaw)) / safe, 0.0)
    c, sn = jnp.cos(yaw)[..., None], jnp.sin(yaw)[..., None]
    return c * fwd - sn * side, sn * fwd + c * side, jnp.broadcast_to(dyaw, jnp.shape(c * fwd))


def move_costs(radius):
    """``f32[6]``: the cost of each move (m, reverse weighted)."""
    length = radius * 2.0 * math.pi / HEADINGS
    d = jnp.asarray([m[0] for m in MOVES], jnp.float32)
    return jnp.where(d > 0, length, REVERSE_COST * length)


def _lattice(case, n: int):
    """``(cell f32[2], poses f32[n, n, H, 3])``: the cell size and each state's pose."""
    cell = case.lot / n
    xs = (jnp.arange(n, dtype=jnp.float32) + 0.5) * cell[0]
    ys = (jnp.arange(n, dtype=jnp.float32) + 0.5) * cell[1]
    yaws = jnp.arange(HEADINGS, dtype=jnp.float32) * (2.0 * math.pi / HEADINGS)
    gx, gy, gh = jnp.meshgrid(xs, ys, yaws, indexing="ij")
    return cell, jnp.stack([gx, gy, gh], axis=-1)


def _index(cell, n, x, y, yaw):
    """``(i, j, h, inside)``: the lattice state nearest to poses ``x, y, yaw`` (any shape)."""
    i = jnp.floor(x / cell[0]).astype(jnp.int32)
    j = jnp.floor(y / cell[1]).astype(jnp.int32)
    h = jnp.mod(jnp.round(yaw / (2.0 * math.pi / HEADINGS)).astype(jnp.int32), HEADINGS)
    inside = (i >= 0) & (i < n) & (j >= 0) & (j < n)
    return jnp.clip(i, 0, n - 1), jnp.clip(j, 0, n - 1), h, inside


def free_states(case, n: int, box_trig=None):
    """``bool[n, n, H]``: the lattice states whose footprint, grown by ``MARGIN``, stays in the
    lot clear of every static obstacle."""
    _, poses = _lattice(case, n)
    car = case.car
    feet = car.footprint(poses[..., 0], poses[..., 1], poses[..., 2])
    return ~case.static_map(box_trig).hits(feet, MARGIN)


def _clear_goals(case, poses, rs, goal, radius, box_trig):
    """``f32[n, n, H]``: the shortest path's length at the ``GOALS`` states nearest the parked
    pose by Reeds-Shepp length ``rs`` (at most ``TERMINAL`` m) whose shortest path is clear of the static map (the
    footprint grown by ``GOAL_MARGIN``, every ``CHECK_STEP`` m), ``inf`` elsewhere."""
    flat_rs = rs.reshape(-1)
    neg, index = jax.lax.top_k(-flat_rs, GOALS)
    starts = poses.reshape(-1, 3)[index]
    paths = jax.vmap(lambda p: reeds_shepp.candidate_paths_jax(p, goal, radius, 1))(starts)
    samples = reeds_shepp.sample_paths_jax(starts[:, None], paths.types, paths.lengths, radius, CHECK_STEP,
                                           reeds_shepp.n_samples_for(TERMINAL, CHECK_STEP))
    feet = case.car.footprint(samples.pose[..., 0], samples.pose[..., 1], samples.pose[..., 2])
    hits = jnp.any(case.static_map(box_trig).hits(feet, GOAL_MARGIN) & samples.mask, axis=-1)[:, 0]
    ok = paths.valid[:, 0] & ~hits & (-neg <= TERMINAL)
    cost = jnp.where(ok, paths.length[:, 0], jnp.inf)
    return jnp.full(flat_rs.shape, jnp.inf).at[index].set(cost).reshape(rs.shape)


class Lattice(NamedTuple):
    """The search graph of a lot (:func:`lattice_graph`), over states ``[n, n, HEADINGS]``:
    ``terminal`` ``f32[n, n, H]`` (a goal's Reeds-Shepp length, ``inf`` elsewhere), ``cost``
    ``f32[n, n, H, 6]`` (each move's cost, ``inf`` where it is not allowed) and ``successor``
    ``i32[n, n, H, 6]`` (the flat index of the state each move ends in)."""

    terminal: jnp.ndarray
    cost: jnp.ndarray
    successor: jnp.ndarray


def lattice_graph(case, n: int, box_trig=None) -> Lattice:
    """The lattice of ``case`` with ``n`` (static, :func:`cells_for`) cells per side: free
    states, allowed moves and goals (see the module docstring)."""
    car = case.car
    radius = car.min_turn_radius * RADIUS_SCALE
    cell, poses = _lattice(case, n)
    free = free_states(case, n, box_trig)
    goal = parked_pose(car, case.spot)
    rs = jnp.where(free, reeds_shepp.shortest_length_jax(poses, goal, radius), jnp.inf)
    terminal = _clear_goals(case, poses, rs, goal, radius, box_trig)

    def target(fraction):  # the state each move reaches from each state, over fraction of it
        dx, dy, dyaw = _moves(radius, poses[..., 2], fraction)
        return _index(cell, n, poses[..., 0, None] + dx, poses[..., 1, None] + dy, poses[..., 2, None] + dyaw)

    ei, ej, eh, e_in = target(1.0)
    mi, mj, mh, m_in = target(0.5)
    mid_free = free[mi, mj, mh] & free[mi, mj, eh]
    allowed = free[..., None] & e_in & m_in & free[ei, ej, eh] & mid_free          # [n, n, H, 6]
    return Lattice(terminal=terminal, cost=jnp.where(allowed, move_costs(radius), jnp.inf),
                   successor=((ei * n + ej) * HEADINGS + eh).astype(jnp.int32))


def value_iteration(graph: Lattice):
    """``f32[n, n, H]``: the least cost from each state to a goal, ``min(terminal, min over moves
    of cost + value[successor])`` swept to its fixed point (at most ``MAX_SWEEPS`` sweeps, a
    path of that many moves); ``inf`` where no goal can be reached."""
    def sweep(carry):
        value, _, k = carry
        flat = value.reshape(-1)
        new = jnp.minimum(graph.terminal, jnp.min(graph.cost + flat[graph.successor], axis=-1))
        return new, jnp.any(new < value), k + 1

    value, _, _ = jax.lax.while_loop(lambda c: c[1] & (c[2] < MAX_SWEEPS), sweep,
                                     (graph.terminal, jnp.ones((), bool), jnp.zeros((), jnp.int32)))
    return value


def cost_to_go(case, n: int, box_trig=None):
    """``f32[n, n, H]``: the lattice value of each state, metres of (reverse-weighted) moves to a
    goal state plus that state's Reeds-Shepp length to the parked pose; ``inf`` where no goal
    can be reached (see the module docstring). ``n`` is static (:func:`cells_for`)."""
    return value_iteration(lattice_graph(case, n, box_trig))


def value_at(case, value, x, y, yaw):
    """The lattice value (``f32[...]``) of the state nearest each pose; ``inf`` outside the lot."""
    n = value.shape[0]
    i, j, h, inside = _index(case.lot / n, n, x, y, yaw)
    return jnp.where(inside, value[i, j, h], jnp.inf)


class GuideStep(NamedTuple):
    """What :func:`guide_action` chose: ``action`` ``f32[2]``, ``found`` (a move of finite
    value is clear), ``move`` (its index in ``MOVES``), ``left`` (m of it still to drive before
    the guide chooses again), ``value`` (the lattice value after the choice) and ``end`` (the
    flat index of the state the move is to end in, ``-1`` none)."""

    action: jnp.ndarray
    found: jnp.ndarray
    move: jnp.ndarray
    left: jnp.ndarray
    value: jnp.ndarray
    end: jnp.ndarray

    @classmethod
    def idle(cls, value) -> "GuideStep":
        """No move: the guide does not drive, the lattice ``value`` unchanged."""
        return cls(action=jnp.zeros((2,), jnp.float32), found=jnp.zeros((), bool), move=jnp.full((), -1, jnp.int32),
                   left=jnp.zeros((), jnp.float32), value=value, end=jnp.full((), -1, jnp.int32))


def initial_info(lazy: bool, rs_dist) -> dict:
    """The guide's entries of a fresh episode's ``info`` for a car ``rs_dist`` m of Reeds-Shepp
    path from the parked pose: no move, no stall, and the lattice ready unless it is computed
    ``lazy`` (when first due)."""
    return {"guided": jnp.zeros((), bool), "guide_move": jnp.full((), -1, jnp.int32),
            "guide_left": jnp.zeros((), jnp.float32), "guide_end": jnp.full((), -1, jnp.int32),
            "guide_ready": jnp.asarray(not lazy), "best_rs": jnp.asarray(rs_dist, jnp.float32),
            "no_progress": jnp.zeros((), jnp.int32), "since_stall": jnp.full((), WINDOW, jnp.int32)}


def guide_decision(params, state, repeat: int):
    """``(state, step)`` for one decision from ``state``: the guide is due from the car's
    ``params.guide``-th back-off on, for ``WINDOW`` decisions after the start of each; ``step``
    is :func:`guide_action`'s move (``found`` only where due) or :meth:`GuideStep.idle`. With
    ``params.guide_lazy`` (one lot, not vmapped) the lattice is computed when first due and
    ``state`` carries it from then on. Both are real ``lax.cond`` branches when one lot is
    driven, so a car the guide does not drive does not pay for it."""
    info = state.info
    due = ((info["backoffs"] >= params.guide) & (info["since_backoff"] < WINDOW)) | (info["since_stall"] < WINDOW)
    if params.guide_lazy:
        ready = info["guide_ready"]
        value = jax.lax.cond(due & ~ready, lambda: cost_to_go(state.case, params.guide_cells, state.box_trig),
                             lambda: state.guide)
        state = state.replace(guide=value, info={**info, "guide_ready": ready | due})
    step = jax.lax.cond(due, lambda: guide_action(params, state, repeat, due), lambda: GuideStep.idle(state.guide))
    return state, step._replace(found=due & step.found)


def guide_record(step: GuideStep, before, after, finishing) -> dict:
    """The guide's ``info`` entries after a decision from ``before`` to ``after`` in which it
    chose ``step`` and the finish drove or not (``finishing``, ``bool[]``; where it did, the guide
    did not drive): the move, and whether the car has stalled."""
    drove = step.found & ~finishing
    travelled = jnp.hypot(after.vehicle.x - before.vehicle.x, after.vehicle.y - before.vehicle.y)
    info = before.info
    rs = after.info["rs_dist"]
    progress = (rs < info["best_rs"] - PROGRESS) | finishing
    waited = jnp.where(progress, 0, info["no_progress"] + 1)
    stalled = waited >= STALL_DECISIONS
    stall = {"best_rs": jnp.where(progress | stalled, rs, info["best_rs"]).astype(jnp.float32),
             "no_progress": jnp.where(stalled, 0, waited).astype(jnp.int32),
             "since_stall": jnp.where(stalled, 0, jnp.minimum(info["since_stall"] + 1, WINDOW)).astype(jnp.int32)}
    return {**stall, "guided": drove, "guide_move": jnp.where(drove, step.move, -1).astype(jnp.int32),
            "guide_left": jnp.where(drove, step.left - travelled, 0.0).astype(jnp.float32),
            "guide_end": jnp.where(drove, step.end, -1).astype(jnp.int32)}


def _blocked(state, feet, tight=False):
    """``bool[...]``: footprints ``f32[..., 5]`` that, grown by ``MARGIN``, leave the lot or meet a
    static obstacle, or, grown by ``PEDESTRIAN_MARGIN``, a moving one where it is now; where
    ``tight`` (``bool[]``, a car already that close) by ``TIGHT_MARGIN`` instead of either."""
    case = state.case
    margin = jnp.where(tight, TIGHT_MARGIN, MARGIN)
    hits = case.static_map(state.box_trig).hits(feet, margin)
    if state.moving.shape[0]:
        grow = jnp.where(tight, TIGHT_MARGIN, PEDESTRIAN_MARGIN)
        grown = jnp.concatenate([feet[..., :3], feet[..., 3:5] + 2.0 * grow], axis=-1)
        hits = hits | jnp.any(geometry.boxes_overlap(grown[..., None, :], state.moving[:, :5]) & case.moving_mask, -1)
    return hits


def guide_action(params, state, repeat: int, active=True) -> GuideStep:
    """The move the guide drives from ``state`` for a decision of ``repeat`` steps (see the
    module docstring). Each move is swept from the car's own pose, ``SWEEP_SAMPLES`` poses
    along it; a move blocked further on is kept up to its clear part if that is at least
    ``MIN_SHARE`` of it. A move once chosen is driven to its end (``state.info["guide_left"]``
    m remain of ``state.info["guide_move"]``) while what is left of it is clear and the shield
    let the last decision through; otherwise the best move is chosen afresh (one the shield
    just blocked excluded). ``value`` is the state's lattice value after the choice, raised
    only where ``active`` (``bool[]``: the guide drives this decision)."""
    case, car, v = state.case, state.case.car, state.vehicle
    radius = car.min_turn_radius * RADIUS_SCALE
    length = radius * 2.0 * math.pi / HEADINGS
    n_moves = len(MOVES)
    fractions = jnp.arange(1, SWEEP_SAMPLES + 1, dtype=jnp.float32) / SWEEP_SAMPLES
    sx, sy, syaw = jax.vmap(lambda f: _moves(radius, v.yaw, f))(fractions)          # [S, 6] each
    tight = _blocked(state, car.footprint(v.x, v.y, v.yaw))   # already within the margins: sweep tighter
    hits = _blocked(state, car.footprint(v.x + sx, v.y + sy, v.yaw + syaw), tight)
    clear_samples = jnp.argmin(jnp.concatenate([~hits, jnp.zeros((1, n_moves), bool)]), axis=0)  # [6]
    share = clear_samples / SWEEP_SAMPLES
    at_end = jnp.maximum(clear_samples - 1, 0)
    pick = lambda a: jnp.take_along_axis(a, at_end[None], axis=0)[0]
    end = value_at(case, state.guide, v.x + pick(sx), v.y + pick(sy), v.yaw + pick(syaw))
    previous = state.info["guide_move"]
    was_guided = previous >= 0
    blocked = was_guided & state.info["shielded"]
    usable = (share >= MIN_SHARE) & ~(blocked & (jnp.arange(n_moves) == previous))
    direction = jnp.asarray([m[0] for m in MOVES], jnp.float32)
    gear = jnp.where((jnp.abs(v.v) > 0.1) & (jnp.sign(v.v) != direction), GEAR_COST, 0.0)
    score = jnp.where(usable, share * move_costs(radius) + end + gear, jnp.inf)
    # The move being driven is kept while what is left of it is clear.
    left = state.info["guide_left"]
    prev = jnp.maximum(previous, 0)
    rx, ry, ryaw = jax.vmap(lambda f: _moves(radius, v.yaw, f * jnp.maximum(left, 0.0) / length))(fractions)
    rest_hits = _blocked(state, car.footprint(v.x + rx[:, prev], v.y + ry[:, prev], v.yaw + ryaw[:, prev]), tight)
    keep = was_guided & (left > 0.0) & ~blocked & ~jnp.any(rest_hits)
    best = jnp.where(keep, previous, jnp.argmin(score))
    steer = jnp.asarray([m[1] for m in MOVES], jnp.float32)[best]
    steer = steer * jnp.arctan(jnp.tan(car.max_steer) / RADIUS_SCALE) / car.max_steer
    throttle = jnp.clip((direction[best] * SPEED - v.v) / (params.max_accel * params.dt * repeat), -1.0, 1.0)
    # Learning real-time search: a fresh choice raises the value of the state the car is in, and
    # of the state its last move was to end in, to what the best move from here costs, so a car
    # that the lattice's rounding sends round a cycle finds the cycle dearer each time and leaves.
    n = state.guide.shape[0]
    cell = case.lot / n
    i, j, h, inside = _index(cell, n, v.x, v.y, v.yaw)
    expected = state.info["guide_end"]
    fresh = jnp.isfinite(score[best]) & ~keep
    raise_at = jnp.stack([jnp.where(inside, (i * n + j) * HEADINGS + h, -1), expected])
    update = active & fresh & (raise_at >= 0)
    flat = state.guide.reshape(-1)
    at = jnp.where(update, raise_at, flat.size)                 # out of range: dropped
    value = flat.at[at].max(jnp.where(fresh, score[best], 0.0), mode="drop").reshape(state.guide.shape)
    ei, ej, eh, e_inside = _index(cell, n, v.x + pick(sx)[best], v.y + pick(sy)[best], v.yaw + pick(syaw)[best])
    end_index = jnp.where(keep, expected, jnp.where(e_inside, (ei * n + ej) * HEADINGS + eh, -1))
    return GuideStep(action=jnp.stack([steer, throttle]).astype(jnp.float32),
                     found=keep | jnp.isfinite(score[best]), move=best.astype(jnp.int32),
                     left=jnp.where(keep, left, share[best] * length).astype(jnp.float32), value=value,
                     end=end_index.astype(jnp.int32))
