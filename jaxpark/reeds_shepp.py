"""Reeds-Shepp curves: shortest paths for a car that drives forwards and backwards.

A Reeds-Shepp path joins two poses with at most five pieces, each a left arc (``'L'``), a
straight line (``'S'``) or a right arc (``'R'``) of the minimum turning radius, driven forwards
(positive length) or in reverse (negative length). Reeds & Shepp (1990) showed that the shortest
such path is one of 48 words; this module evaluates them all with the formulas (the paper's typos
fixed) of OMPL's ``ReedsSheppStateSpace``, so its lengths agree with OMPL's ``distance``.

Conventions (DESIGN.md section 1): poses are ``(x, y, yaw)`` in metres and radians, yaw
counter-clockwise from +x; segment lengths are arc lengths in metres, negative when reversing.
``'L'`` means the steering is turned left: the yaw changes by ``+length / radius`` on an ``'L'``
piece (so it *decreases* when an ``'L'`` piece is driven in reverse) and by ``-length / radius``
on an ``'R'`` piece.

Public API
----------
- :class:`ReedsSheppPath`: segment types, signed segment lengths (m) and total length (m).
- :func:`shortest_path`: the shortest path between two poses.
- :func:`all_paths`: every feasible candidate path, shortest first.
- :func:`shortest_length`: the shortest length for many pose pairs at once (a planner heuristic),
  all words evaluated with NumPy array operations over the pairs.
- :func:`shortest_length_jax`: the same as a pure, jittable JAX function (the env's
  ``reward.rs_progress`` shaping).
- :func:`sample_path`: poses every ``step`` metres along a path, with gear and curvature.
- :func:`path_end`: the pose a path ends at.

How the words are found
-----------------------
The goal is expressed in the start's frame and divided by the radius, so every formula works for
a unit turning radius from the origin. Eight *base* formulas (``_lp_sp_lp`` ...) each solve one
word that starts with a forward left arc, e.g. ``L+ S+ L+``. The other words follow from three
symmetries applied to the goal ``(x, y, phi)``:

- *timeflip* ``(x, y, phi) -> (-x, y, -phi)``: the same word with every length negated;
- *reflect* ``(x, y, phi) -> (x, -y, -phi)``: ``L`` and ``R`` swapped;
- *backwards* ``(x, y, phi) -> (x cos phi + y sin phi, x sin phi - y cos phi, phi)``: the same
  pieces in reverse order (used for the CCC and CCSC families, whose words are not palindromes).

That gives 44 (formula, symmetry) candidates, which cover the paper's 48 words (``_lp_rm_l``
solves both ``C|C|C`` and ``C|CC``: its last arc may go either way).

The formula code is written once and runs on three back ends: NumPy arrays (vectorised over pose
pairs and the symmetries, for :func:`shortest_length`), Python floats with :mod:`math` (for one
pair, where NumPy's per-call overhead would dominate) and JAX (:func:`shortest_length_jax`).
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass
from types import SimpleNamespace
from typing import Callable, Iterator, NamedTuple, Sequence

import numpy as np

__all__ = [
    "ReedsSheppPath",
    "shortest_path",
    "all_paths",
    "shortest_length",
    "shortest_length_jax",
    "sample_path",
    "path_end",
]

PI = math.pi
TWO_PI = 2.0 * math.pi
HALF_PI = 0.5 * math.pi
_INV_TWO_PI = 1.0 / TWO_PI
_ZERO = 10.0 * sys.float_info.epsilon  # OMPL's feasibility tolerance (normalised units)
_TINY_SEGMENT = 1e-10  # metres; shorter segments get no samples of their own
#: Pose pairs per block of :func:`shortest_length` (keeps the temporaries in cache).
CHUNK = 2048
_SCALAR_MAX = 4  # shortest_length evaluates up to this many pairs one by one (faster)

# The two back ends of the formula code: Python floats with `math`, or NumPy arrays.
# `any` tells whether a feasibility mask holds anywhere (to skip a formula early).
_MATH = SimpleNamespace(
    sin=math.sin, cos=math.cos, atan2=math.atan2, sqrt=math.sqrt, asin=math.asin,
    acos=math.acos, rint=round, maximum=max, minimum=min, any=bool,
)
_NUMPY = SimpleNamespace(
    sin=np.sin, cos=np.cos, atan2=np.arctan2, sqrt=np.sqrt, asin=np.arcsin,
    acos=np.arccos, rint=np.rint, maximum=np.maximum, minimum=np.minimum, any=np.any,
)


def _jax_ops() -> SimpleNamespace:
    """The JAX back end (traceable; every formula is evaluated, there is no early exit)."""
    import jax.numpy as jnp

    return SimpleNamespace(sin=jnp.sin, cos=jnp.cos, atan2=jnp.arctan2, sqrt=jnp.sqrt, asin=jnp.arcsin,
                           acos=jnp.arccos, rint=jnp.round, maximum=jnp.maximum, minimum=jnp.minimum,
                           any=lambda mask: True)


# --------------------------------------------------------------------------------------------
# Path type
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ReedsSheppPath:
    """A Reeds-Shepp path.

    Attributes:
        types: segment types, each ``'L'`` (left arc), ``'S'`` (straight) or ``'R'`` (right arc).
        lengths: signed arc length of each segment in metres; negative means reverse gear.
            A segment may have (near) zero length.
        length: total path length in metres, ``sum(abs(lengths))``.
    """

    types: tuple[str, ...]
    lengths: tuple[float, ...]
    length: float

    @classmethod
    def from_segments(cls, types: Sequence[str], lengths: Sequence[float]) -> "ReedsSheppPath":
        """Builds a path from segment types and signed lengths (metres)."""
        lengths = tuple(float(d) for d in lengths)
        return cls(tuple(types), lengths, float(sum(abs(d) for d in lengths)))

    @property
    def word(self) -> str:
        """The word with gears, e.g. ``'L+R-S-L-'`` (a zero-length segment is marked ``0``)."""
        return "".join(
            t + ("+" if d > 0 else "-" if d < 0 else "0") for t, d in zip(self.types, self.lengths)
        )

    @property
    def gear_shifts(self) -> int:
        """Number of changes between forward and reverse (zero-length segments ignored)."""
        signs = [d > 0 for d in self.lengths if abs(d) >= _TINY_SEGMENT]
        return sum(a != b for a, b in zip(signs, signs[1:]))


# --------------------------------------------------------------------------------------------
# Base formulas, for a unit radius and the start at the origin facing +x. Each takes the
# normalised goal (x, y, phi), s = sin(phi), c = cos(phi) and a back end; it returns
# (feasible, segment lengths), or None when no goal of the batch is feasible. The first
# segment is a forward left arc.
# --------------------------------------------------------------------------------------------
def _mod2pi(a, ops):
    """Wraps an angle to [-pi, pi] (OMPL's mod2pi, computed with rint instead of fmod)."""
    return a - TWO_PI * ops.rint(a * _INV_TWO_PI)


def _tau_omega(u, v, xi, eta, phi, su, cu, cv, sd, cd, ops):
    """OMPL's tauOmega, used by the CCCC words.

    ``su, cu, cv, sd, cd`` are sin(u), cos(u), cos(v), sin(delta), cos(delta) with
    ``delta = mod2pi(u - v)``; the callers know them in closed form (no sin/cos calls needed).
    """
    a = su - sd
    b = cu - cd - 1.0
    t1 = ops.atan2(eta * a - xi * b, xi * a + eta * b)
    t2 = 2.0 * (cd - cv - cu) + 3.0
    tau = _mod2pi(t1 + PI * (t2 < 0.0), ops)
    omega = _mod2pi(tau - u + v - phi, ops)
    return tau, omega


def _lp_sp_lp(x, y, phi, s, c, ops):
    """L+ S+ L+ (formula 8.1)."""
    xi, eta = x - s, y - 1.0 + c
    u, t = ops.sqrt(xi * xi + eta * eta), ops.atan2(eta, xi)
    v = _mod2pi(phi - t, ops)
    return (t >= -_ZERO) & (v >= -_ZERO), (t, u, v)


def _lp_sp_rp(x, y, phi, s, c, ops):
    """L+ S+ R+ (formula 8.2)."""
    xi, eta = x + s, y - 1.0 - c
    rho2 = xi * xi + eta * eta
    reach = rho2 >= 4.0
    if not ops.any(reach):
        return None
    u = ops.sqrt(ops.maximum(rho2 - 4.0, 0.0))
    t = _mod2pi(ops.atan2(eta, xi) + ops.atan2(2.0, u), ops)
    v = _mod2pi(t - phi, ops)
    return reach & (t >= -_ZERO) & (v >= -_ZERO), (t, u, v)


def _lp_rm_l(x, y, phi, s, c, ops):
    """L+ R- L (formulas 8.3 / 8.4: C|C|C and C|CC)."""
    xi, eta = x - s, y - 1.0 + c
    rho = ops.sqrt(xi * xi + eta * eta)
    reach = rho <= 4.0
    if not ops.any(reach):
        return None
    u = -2.0 * ops.asin(ops.minimum(0.25 * rho, 1.0))
    t = _mod2pi(ops.atan2(eta, xi) + 0.5 * u + PI, ops)
    v = _mod2pi(phi - t + u, ops)
    return reach & (t >= -_ZERO) & (u <= _ZERO), (t, u, v)


def _lp_rup_lum_rm(x, y, phi, s, c, ops):
    """L+ R+ L- R- (formula 8.7: C Cu | Cu C)."""
    xi, eta = x + s, y - 1.0 - c
    rho = 0.25 * (2.0 + ops.sqrt(xi * xi + eta * eta))
    reach = rho <= 1.0
    if not ops.any(reach):
        return None
    cu = ops.minimum(rho, 1.0)  # u = acos(rho) in [0, pi/3]; v = -u; delta = 2u
    su = ops.sqrt(1.0 - cu * cu)
    u = ops.acos(cu)
    t, v = _tau_omega(u, -u, xi, eta, phi, su, cu, cu, 2.0 * su * cu, 2.0 * cu * cu - 1.0, ops)
    return reach & (t >= -_ZERO) & (v <= _ZERO), (t, u, -u, v)


def _lp_rum_lum_rp(x, y, phi, s, c, ops):
    """L+ R- L- R+ (formula 8.8: C | Cu Cu | C)."""
    xi, eta = x + s, y - 1.0 - c
    rho = (20.0 - xi * xi - eta * eta) / 16.0
    reach = (rho >= 0.0) & (rho <= 1.0)
    if not ops.any(reach):
        return None
    cu = ops.maximum(ops.minimum(rho, 1.0), 0.0)  # u = -acos(rho) in [-pi/2, 0]; v = u; delta = 0
    su = -ops.sqrt(1.0 - cu * cu)
    u = -ops.acos(cu)
    t, v = _tau_omega(u, u, xi, eta, phi, su, cu, cu, 0.0, 1.0, ops)
    return reach & (u >= -HALF_PI) & (t >= -_ZERO) & (v >= -_ZERO), (t, u, u, v)


def _lp_rm_sm_lm(x, y, phi, s, c, ops):
    """L+ R-(pi/2) S- L- (formula 8.9: C | C(pi/2) S C)."""
    xi, eta = x - s, y - 1.0 + c
    rho2 = xi * xi + eta * eta
    reach = rho2 >= 4.0
    if not ops.any(reach):
        return None
    r = ops.sqrt(ops.maximum(rho2 - 4.0, 0.0))
    u = 2.0 - r
    t = _mod2pi(ops.atan2(eta, xi) + ops.atan2(r, -2.0), ops)
    v = _mod2pi(phi - HALF_PI - t, ops)
    return reach & (t >= -_ZERO) & (u <= _ZERO) & (v <= _ZERO), (t, -HALF_PI, u, v)


def _lp_rm_sm_rm(x, y, phi, s, c, ops):
    """L+ R-(pi/2) S- R- (formula 8.10: C | C(pi/2) S C)."""
    xi, eta = x + s, y - 1.0 - c
    rho = ops.sqrt(xi * xi + eta * eta)
    reach = rho >= 2.0
    if not ops.any(reach):
        return None
    t = ops.atan2(xi, -eta)
    u = 2.0 - rho
    v = _mod2pi(t + HALF_PI - phi, ops)
    return reach & (t >= -_ZERO) & (u <= _ZERO) & (v <= _ZERO), (t, -HALF_PI, u, v)


def _lp_rm_s_lm_rp(x, y, phi, s, c, ops):
    """L+ R-(pi/2) S- L-(pi/2) R+ (formula 8.11: C | C(pi/2) S C(pi/2) | C)."""
    xi, eta = x + s, y - 1.0 - c
    rho2 = xi * xi + eta * eta
    u = 4.0 - ops.sqrt(ops.maximum(rho2 - 4.0, 0.0))
    reach = (rho2 >= 4.0) & (u <= _ZERO)
    if not ops.any(reach):
        return None
    t = _mod2pi(ops.atan2((4.0 - u) * xi - 2.0 * eta, -2.0 * xi + (u - 4.0) * eta), ops)
    v = _mod2pi(t - phi, ops)
    return reach & (t >= -_ZERO) & (v >= -_ZERO), (t, -HALF_PI, u, -HALF_PI, v)


class _Base(NamedTuple):
    types: str  # segment types of the base word
    solve: Callable
    n_variants: int  # 4: the timeflip x reflect words; 8: also their backwards words


_BASES = (
    _Base("LSL", _lp_sp_lp, 4),  # CSC
    _Base("LSR", _lp_sp_rp, 4),  # CSC
    _Base("LRL", _lp_rm_l, 8),  # CCC
    _Base("LRLR", _lp_rup_lum_rm, 4),  # CCCC
    _Base("LRLR", _lp_rum_lum_rp, 4),  # CCCC
    _Base("LRSL", _lp_rm_sm_lm, 8),  # CCSC
    _Base("LRSR", _lp_rm_sm_rm, 8),  # CCSC
    _Base("LRSLR", _lp_rm_s_lm_rp, 4),  # CCSCC
)

# (backwards, timeflip, reflect) of each variant, in the order _variant_goals returns them.
_VARIANTS = tuple(
    (bw, tf, rf)
    for bw in (False, True)
    for tf, rf in ((False, False), (True, False), (False, True), (True, True))
)
_REFLECT = str.maketrans("LR", "RL")


def _variant_goals(x, y, phi, s, c):
    """The normalised goal under each symmetry of _VARIANTS, as (x, y, phi, sin, cos) tuples."""
    xb, yb = x * c + y * s, x * s - y * c
    goals = []
    for gx, gy in ((x, y), (xb, yb)):
        goals += [(gx, gy, phi, s, c), (-gx, gy, -phi, -s, c),
                  (gx, -gy, -phi, -s, c), (-gx, -gy, phi, s, c)]
    return goals


def _map_back(types: str, segs: tuple, variant) -> tuple[str, tuple]:
    """Turns a base word solved for a transformed goal into the word for the real goal."""
    backwards, timeflip, reflect = variant
    if timeflip:
        segs = tuple(-d for d in segs)
    if reflect:
        types = types.translate(_REFLECT)
    if backwards:
        types, segs = types[::-1], segs[::-1]
    return types, segs


def _normalise(start, goal, radius: float) -> tuple[float, float, float]:
    """The goal in the start's frame, divided by the radius: (x, y, phi) as floats."""
    if not radius > 0.0:
        raise ValueError(f"radius must be positive, got {radius}")
    x0, y0, th0 = (float(v) for v in start)
    x1, y1, th1 = (float(v) for v in goal)
    dx, dy = x1 - x0, y1 - y0
    c, s = math.cos(th0), math.sin(th0)
    return (c * dx + s * dy) / radius, (-s * dx + c * dy) / radius, th1 - th0


def _candidates(start, goal, radius: float) -> Iterator[tuple[float, _Base, tuple, tuple]]:
    """(unit length, base, variant, unit segments) of each feasible candidate, in a fixed order."""
    x, y, phi = _normalise(start, goal, radius)
    if not math.isfinite(x + y + phi):
        return
    goals = _variant_goals(x, y, phi, math.sin(phi), math.cos(phi))
    for base in _BASES:
        for variant, g in zip(_VARIANTS[: base.n_variants], goals):
            res = base.solve(*g, _MATH)
            if res is not None and res[0]:
                segs = res[1]
                yield sum(abs(d) for d in segs), base, variant, segs


def _to_path(base: _Base, variant, segs, radius: float) -> ReedsSheppPath:
    types, segs = _map_back(base.types, segs, variant)
    return ReedsSheppPath.from_segments(types, [d * radius for d in segs])


# --------------------------------------------------------------------------------------------
# Public API
# --------------------------------------------------------------------------------------------
def shortest_path(start, goal, radius: float) -> ReedsSheppPath:
    """The shortest Reeds-Shepp path from ``start`` to ``goal``.

    Args:
        start: pose ``(x, y, yaw)``, metres / radians.
        goal: pose ``(x, y, yaw)``, metres / radians.
        radius: minimum turning radius in metres (> 0).

    Returns:
        The shortest path (a tie goes to the first candidate in the module's fixed word
        order). ``start == goal`` gives a path of length 0.

    Raises:
        ValueError: for a non-positive radius, or when no word fits (a non-finite pose).
    """
    best = min(_candidates(start, goal, radius), key=lambda c: c[0], default=None)
    if best is None:
        raise ValueError(f"no Reeds-Shepp path from {tuple(start)} to {tuple(goal)}")
    return _to_path(*best[1:], radius)


def all_paths(start, goal, radius: float) -> list[ReedsSheppPath]:
    """Every feasible Reeds-Shepp candidate path from ``start`` to ``goal``, shortest first.

    A planner can walk this list and take the first collision-free path. Duplicates (the same
    types and lengths reached through two symmetries) are removed. Arguments as
    :func:`shortest_path`.
    """
    unique: dict[tuple, ReedsSheppPath] = {}
    for _, base, variant, segs in sorted(_candidates(start, goal, radius), key=lambda c: c[0]):
        p = _to_path(base, variant, segs, radius)
        unique.setdefault((p.types, tuple(round(d, 9) for d in p.lengths)), p)
    return list(unique.values())


def shortest_length(starts, goals, radius: float) -> np.ndarray:
    """Shortest Reeds-Shepp path lengths for many pose pairs (vectorised; a planner heuristic).

    All 44 candidates are evaluated with NumPy array operations over the pairs and the
    symmetries (in blocks of ``CHUNK`` pairs); there is no Python loop over pairs, except that
    up to four pairs are evaluated one by one with the scalar code, which is faster for them.

    Args:
        starts: poses ``[..., 3]`` ``(x, y, yaw)``, metres / radians.
        goals: poses ``[..., 3]``, broadcast against ``starts`` (e.g. ``[N, 3]`` against ``[3]``).
        radius: minimum turning radius in metres (> 0).

    Returns:
        float64 array of the broadcast batch shape (``[N]`` for ``[N, 3]`` inputs, ``()`` for one
        pair): path lengths in metres, equal to OMPL's ``ReedsSheppStateSpace.distance``
        (``inf`` for a pair with a non-finite pose).
    """
    if not radius > 0.0:
        raise ValueError(f"radius must be positive, got {radius}")
    starts = np.asarray(starts, dtype=np.float64)
    goals = np.asarray(goals, dtype=np.float64)
    if starts.shape[-1:] != (3,) or goals.shape[-1:] != (3,):
        raise ValueError(f"poses must have shape [..., 3], got {starts.shape} and {goals.shape}")
    starts, goals = np.broadcast_arrays(starts, goals)
    batch = starts.shape[:-1]
    starts, goals = starts.reshape(-1, 3), goals.reshape(-1, 3)
    if len(starts) <= _SCALAR_MAX:
        best = [min((c[0] for c in _candidates(a, b, radius)), default=math.inf)
                for a, b in zip(starts, goals)]
        return (np.array(best, dtype=np.float64) * radius).reshape(batch)

    x, y, phi = _unit_goals(starts, goals, radius, np)
    best = np.concatenate([
        _shortest_unit(x[i : i + CHUNK], y[i : i + CHUNK], phi[i : i + CHUNK])
        for i in range(0, len(x), CHUNK)
    ])
    return (best * radius).reshape(batch)


def _unit_goals(starts, goals, radius, xp):
    """Each goal ``[..., 3]`` in its start's frame, divided by the radius: ``(x, y, phi)``,
    arrays of the batch shape (``xp``: numpy or jax.numpy)."""
    dx, dy = goals[..., 0] - starts[..., 0], goals[..., 1] - starts[..., 1]
    c0, s0 = xp.cos(starts[..., 2]), xp.sin(starts[..., 2])
    return (c0 * dx + s0 * dy) / radius, (-s0 * dx + c0 * dy) / radius, goals[..., 2] - starts[..., 2]


def _shortest_unit(x, y, phi, xp=np, ops=_NUMPY):
    """Shortest unit-radius lengths for normalised goals (arrays of one shape), all words at
    once, with array module ``xp`` and formula back end ``ops``."""
    # The eight symmetric goals, stacked: five arrays [8, ...].
    goals = _variant_goals(x, y, phi, xp.sin(phi), xp.cos(phi))
    stacked = [xp.stack(parts) for parts in zip(*goals)]
    best = xp.full(x.shape, xp.inf, x.dtype)
    for base in _BASES:
        res = base.solve(*(a[: base.n_variants] for a in stacked), ops)
        if res is not None:
            ok, segs = res
            total = sum(xp.abs(d) for d in segs)
            best = xp.minimum(best, xp.where(ok, total, xp.inf).min(axis=0))
    return best


def shortest_length_jax(starts, goals, radius):
    """:func:`shortest_length` as a pure JAX function: traceable, jittable and vmappable (no
    Python loop over pairs, no early exit), in the inputs' precision (float32 by default).

    Args:
        starts: poses ``f32[..., 3]`` ``(x, y, yaw)``, metres / radians.
        goals: poses ``f32[..., 3]``, broadcast against ``starts``.
        radius: minimum turning radius in metres (> 0; a traced value is fine, it is not checked).

    Returns:
        ``f32[...]``, the shortest Reeds-Shepp path lengths in metres. In float32 a near-tie
        between words may resolve to the other one; lengths agree with :func:`shortest_length`
        to about 1e-4 relative.
    """
    import jax.numpy as jnp

    x, y, phi = _unit_goals(jnp.asarray(starts), jnp.asarray(goals), radius, jnp)
    return _shortest_unit(x, y, phi, jnp, _jax_ops()) * radius


def _segment_end(x: float, y: float, yaw: float, curvature: float, d: float):
    """The pose after driving signed arc length ``d`` (m) at ``curvature`` (1/m)."""
    if curvature == 0.0:
        return x + d * math.cos(yaw), y + d * math.sin(yaw), yaw
    yaw1 = yaw + curvature * d
    return (x + (math.sin(yaw1) - math.sin(yaw)) / curvature,
            y - (math.cos(yaw1) - math.cos(yaw)) / curvature, yaw1)


def _curvatures(path: ReedsSheppPath, radius: float) -> list[float]:
    return [{"L": 1.0 / radius, "S": 0.0, "R": -1.0 / radius}[t] for t in path.types]


def _wrap(a):
    """Wraps angles to (-pi, pi]."""
    return PI - np.mod(PI - a, TWO_PI)


def path_end(start, path: ReedsSheppPath, radius: float) -> tuple[float, float, float]:
    """The pose ``(x, y, yaw)`` reached by driving ``path`` from ``start``; yaw in (-pi, pi]."""
    pose = tuple(float(v) for v in start)
    for k, d in zip(_curvatures(path, radius), path.lengths):
        pose = _segment_end(*pose, k, d)
    return pose[0], pose[1], float(_wrap(pose[2]))


def sample_path(start, path: ReedsSheppPath, radius: float, step: float):
    """Samples poses along a path, at most ``step`` metres of arc length apart.

    Every segment boundary (so each cusp, where the gear changes) and the exact end pose are
    samples; in between, each segment is cut into equal pieces no longer than ``step``. A segment
    shorter than 1e-10 m gets no samples of its own.

    Args:
        start: start pose ``(x, y, yaw)``, metres / radians.
        path: a path from :func:`shortest_path` or :func:`all_paths` built with ``radius``.
        radius: turning radius in metres that ``path`` was built with.
        step: maximum arc length between consecutive samples, metres (> 0).

    Returns:
        ``(x, y, yaw, direction, curvature)``: float64 arrays of one shape ``[M]``, ``M >= 1``;
        sample 0 is ``start``, sample ``M - 1`` the end pose; ``yaw`` is wrapped to (-pi, pi].
        ``direction[i]`` (+1 forward, -1 reverse) and ``curvature[i]`` (signed, 1/m: ``+1/radius``
        on ``'L'``, ``-1/radius`` on ``'R'``, 0 on ``'S'``; the steering curvature
        ``tan(steer) / wheelbase``, so reversing on ``'L'`` decreases the yaw) describe the motion
        from sample ``i`` to ``i + 1``; the last sample repeats the last segment's values.
    """
    if not step > 0.0:
        raise ValueError(f"step must be positive, got {step}")
    # Per sampled segment (Python floats): start pose, curvature, length, pieces, and the index
    # of the sample at its start.
    pose = tuple(float(v) for v in start)
    rows, n_pieces = [], 0
    for k, d in zip(_curvatures(path, radius), path.lengths):
        if abs(d) >= _TINY_SEGMENT:
            n = max(1, math.ceil(abs(d) / step - 1e-9))
            rows.append((*pose, k, d, n, n_pieces))
            n_pieces += n
        pose = _segment_end(*pose, k, d)
    if not rows:
        x, y, yaw = (np.array([v]) for v in pose)
        return x, y, _wrap(yaw), np.ones(1), np.zeros(1)

    # All samples at once. Sample j lies on segment r = row[j], at arc length
    # s = d_r (j - first_r) / n_r: the first segment also holds sample 0 (the start, s = 0).
    table = np.array(rows)
    counts = table[:, 5].astype(int)
    counts[0] += 1
    x0, y0, yaw0, k, d, n, first = np.repeat(table, counts, axis=0).T
    s = d * ((np.arange(n_pieces + 1) - first) / n)  # exactly d at each segment's last sample
    half_turn = 0.5 * k * s
    chord = s * np.sinc(half_turn / PI)  # = 2 sin(k s / 2) / k on an arc, s on a straight
    heading = yaw0 + half_turn  # the chord's direction
    x, y, yaw = x0 + chord * np.cos(heading), y0 + chord * np.sin(heading), yaw0 + k * s
    x[-1], y[-1], yaw[-1] = pose  # the exact end (differs only if trailing segments were tiny)

    # The motion from sample j to j + 1 is on the segment of sample j + 1; the last repeats it.
    direction = np.sign(d)
    return (x, y, _wrap(yaw), np.append(direction[1:], direction[-1]),
            np.append(k[1:], k[-1]))
