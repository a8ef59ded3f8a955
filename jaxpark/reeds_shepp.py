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

The same in JAX (pure, jittable and vmappable over pose pairs, e.g. one per lot; float32
works for 20 m lots), as arrays of static shape: a path is segment type codes ``int32[5]``
(``SEG_L = 1``, ``SEG_S = 0``, ``SEG_R = -1``: the steering curvature is ``code / radius``) and
signed segment lengths ``f32[5]`` in metres (unused segments 0):

- :func:`candidate_paths_jax`: the ``k`` shortest distinct candidates (:class:`Candidates`;
  candidate 0 is :func:`shortest_path`, the ``k`` are the first ``k`` of :func:`all_paths`).
- :func:`sample_paths_jax`: :func:`sample_path`'s poses, gears and curvatures, padded to
  ``n_samples`` with a mask (:class:`PathSamples`), e.g. for a collision sweep;
  :func:`n_samples_for` sizes it.
- :func:`path_poses_jax`: poses at any arc lengths.
- :func:`path_controls_jax`: speed and steering per ``dt`` that drive a path with the env's
  kinematic bicycle under its top speed and acceleration (:class:`PathControls`).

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
pair, where NumPy's per-call overhead would dominate) and JAX (:func:`shortest_length_jax` and
:func:`candidate_paths_jax`).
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
    "SEG_L",
    "SEG_S",
    "SEG_R",
    "SEGMENT_CODES",
    "MAX_SEGMENTS",
    "N_CANDIDATES",
    "Candidates",
    "PathSamples",
    "PathControls",
    "candidate_paths_jax",
    "sample_paths_jax",
    "n_samples_for",
    "path_poses_jax",
    "path_controls_jax",
    "stable_order",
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


def _stacked_goals(x, y, phi, xp):
    """The eight symmetric goals of :func:`_variant_goals`, stacked: five arrays ``[8, ...]``
    (x, y, phi, sin phi, cos phi)."""
    goals = _variant_goals(x, y, phi, xp.sin(phi), xp.cos(phi))
    return [xp.stack(parts) for parts in zip(*goals)]


def _shortest_unit(x, y, phi, xp=np, ops=_NUMPY):
    """Shortest unit-radius lengths for normalised goals (arrays of one shape), all words at
    once, with array module ``xp`` and formula back end ``ops``."""
    stacked = _stacked_goals(x, y, phi, xp)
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


# --------------------------------------------------------------------------------------------
# Paths in JAX: candidate words, poses along them, and per-dt controls to drive them
# --------------------------------------------------------------------------------------------
#: Segment type codes of the JAX paths; a segment's steering curvature is ``code / radius``.
SEG_R, SEG_S, SEG_L = -1, 0, 1
SEGMENT_CODES = {"L": SEG_L, "S": SEG_S, "R": SEG_R}
#: Segments per path in the JAX arrays (shorter words are padded with ``S`` segments of length 0).
MAX_SEGMENTS = 5
#: The (formula, symmetry) candidates, in the fixed order of :func:`all_paths` before sorting.
N_CANDIDATES = sum(b.n_variants for b in _BASES)  # 44
#: Two candidates are the same path when their segments (zero-length ones dropped) have the same
#: types and lengths within this (unit radius) tolerance; the later one is dropped.
_DEDUP_TOL = 1e-4
#: Segments shorter than this (metres) are not driven and get no samples in the JAX paths.
_TINY_SEGMENT_JAX = 1e-6
#: Relative slack of the sample count: a segment of ``(n + 1e-4) * step`` gets ``n`` pieces.
_PIECE_SLACK = 1e-4


def _candidate_types() -> np.ndarray:
    """``int32[N_CANDIDATES, MAX_SEGMENTS]``: the segment type codes of each candidate word."""
    rows = []
    for base in _BASES:
        for variant in _VARIANTS[: base.n_variants]:
            types, _ = _map_back(base.types, (0.0,) * len(base.types), variant)
            rows.append([SEGMENT_CODES[t] for t in types] + [SEG_S] * (MAX_SEGMENTS - len(types)))
    return np.array(rows, np.int32)


_CANDIDATE_TYPES = _candidate_types()


class Candidates(NamedTuple):
    """The shortest distinct Reeds-Shepp paths between two poses (a pytree of arrays).

    Attributes (``...`` is the batch shape, ``k`` the number asked for):
        types: ``int32[..., k, 5]`` segment type codes, ``SEG_L = 1``, ``SEG_S = 0``,
            ``SEG_R = -1`` (the steering curvature of a segment is ``code / radius``).
        lengths: ``f[..., k, 5]`` signed segment lengths in metres (negative = reverse); unused
            segments (short words, invalid candidates) are ``S`` segments of length 0.
        length: ``f[..., k]`` total lengths in metres, ascending; ``inf`` where not ``valid``.
        valid: ``bool[..., k]``; fewer than ``k`` distinct feasible words leave the rest invalid.
    """

    types: "jnp.ndarray"
    lengths: "jnp.ndarray"
    length: "jnp.ndarray"
    valid: "jnp.ndarray"


class PathSamples(NamedTuple):
    """Poses along paths (a pytree of arrays; ``...`` is the paths' batch shape, ``n`` samples).

    Attributes:
        pose: ``f[..., n, 3]`` ``(x, y, yaw)`` of the rear axle, metres / radians, yaw wrapped to
            (-pi, pi]; samples past the path's end repeat its end pose.
        gear: ``f[..., n]`` +1 forward, -1 reverse, for the motion from sample ``i`` to ``i + 1``
            (the last sample and the padding repeat the last segment's).
        curvature: ``f[..., n]`` signed steering curvature (1/m) of the same motion: ``+1/radius``
            on ``L``, ``-1/radius`` on ``R``, 0 on ``S`` (``tan(steer) / wheelbase``).
        s: ``f[..., n]`` arc length (m) from the start to each sample.
        mask: ``bool[..., n]`` the samples on the path (a prefix; at least sample 0).
    """

    pose: "jnp.ndarray"
    gear: "jnp.ndarray"
    curvature: "jnp.ndarray"
    s: "jnp.ndarray"
    mask: "jnp.ndarray"


class PathControls(NamedTuple):
    """Per-``dt`` commands that drive a path with a kinematic bicycle (``...`` is the paths'
    batch shape, ``n`` the steps asked for). Step ``t`` (0-based) is the ``t + 1``-th ``dt``.

    Attributes:
        speed: ``f[..., n]`` signed speed (m/s) during step ``t``: the bicycle's speed after its
            speed update, so the rear axle moves ``speed * dt`` in the step.
        accel: ``f[..., n]`` ``(speed[t] - speed[t - 1]) / dt`` (m/s^2; ``speed[-1]`` is ``v0``),
            ``|accel| <= max_accel``: the env's throttle action is ``accel / max_accel``.
        steer: ``f[..., n]`` steering angle (rad) during step ``t``, ``atan(wheelbase * k)``
            with ``|k| <= max_curvature`` (see :func:`path_controls_jax`); the env's steering
            action is ``steer / car.max_steer``.
        s: ``f[..., n]`` arc length (m) along the path at the end of step ``t``.
        pose: ``f[..., n, 3]`` the path's pose at ``s`` (the reference the car should be at).
        active: ``bool[..., n]`` the steps that move along the path (a prefix); later steps
            hold ``speed = 0``, the last steering angle, and the end pose.
        n_active: ``int32[...]`` number of active steps: the time to drive the path is
            ``n_active * dt`` seconds.
        feasible: ``bool[...]`` the whole path fits in ``n`` steps and its first gear run can be
            started from ``v0`` (the car is not moving against it faster than ``max_accel * dt``
            and can stop within the run).
    """

    speed: "jnp.ndarray"
    accel: "jnp.ndarray"
    steer: "jnp.ndarray"
    s: "jnp.ndarray"
    pose: "jnp.ndarray"
    active: "jnp.ndarray"
    n_active: "jnp.ndarray"
    feasible: "jnp.ndarray"


def _batched(single, arrays, core_ndims):
    """Calls ``single`` on arrays with the given core ranks, vmapped over their broadcast
    leading (batch) dimensions, and gives the outputs that batch shape."""
    import jax
    import jax.numpy as jnp

    batch = jnp.broadcast_shapes(*(a.shape[: a.ndim - d] for a, d in zip(arrays, core_ndims)))
    if not batch:
        return single(*arrays)
    flat = [jnp.broadcast_to(a, batch + a.shape[a.ndim - d:]).reshape((-1,) + a.shape[a.ndim - d:])
            for a, d in zip(arrays, core_ndims)]
    out = jax.vmap(single)(*flat)
    return jax.tree_util.tree_map(lambda o: o.reshape(batch + o.shape[1:]), out)


def _floats(*values):
    """The values as JAX arrays of one floating dtype (float32 unless one is float64)."""
    import jax.numpy as jnp

    arrays = [jnp.asarray(v) for v in values]
    dtype = jnp.result_type(jnp.float32, *(a.dtype for a in arrays))
    return [a.astype(dtype) for a in arrays]


def _unit_candidates_jax(x, y, phi, ops):
    """Every candidate of the fixed order for one normalised goal (JAX scalars):
    ``(feasible bool[44], unit segment lengths [44, 5])``, mapped back to the real words."""
    import jax.numpy as jnp

    stacked = _stacked_goals(x, y, phi, jnp)
    oks, rows = [], []
    for base in _BASES:
        variants = _VARIANTS[: base.n_variants]
        ok, segs = base.solve(*(a[: base.n_variants] for a in stacked), ops)
        seg = jnp.stack([jnp.broadcast_to(jnp.asarray(d, x.dtype), ok.shape) for d in segs], -1)
        seg = seg * jnp.asarray([[-1.0 if tf else 1.0] for _, tf, _ in variants], x.dtype)
        seg = jnp.where(np.array([[bw] for bw, _, _ in variants]), seg[:, ::-1], seg)
        rows.append(jnp.pad(seg, ((0, 0), (0, MAX_SEGMENTS - seg.shape[1]))))
        oks.append(ok)
    return jnp.concatenate(oks), jnp.concatenate(rows)


def _drop_zero_segments(types, segs):
    """Each row with its zero-length segments dropped and the rest moved up, padded with ``S``
    segments of length 0 (for comparisons)."""
    import jax.numpy as jnp

    moving = segs != 0.0
    slot = jnp.cumsum(moving, -1) - 1  # where each moving segment goes
    to = moving[..., None] & (slot[..., None] == jnp.arange(MAX_SEGMENTS))  # [..., from, to]
    return (jnp.where(to, types[..., None], 0).sum(-2),
            jnp.where(to, segs[..., None], 0.0).sum(-2))


def sorts_before(key):
    """``bool[n, n]``: ``[i, j]`` is whether ``key[j]`` comes before ``key[i]`` in ascending order,
    ties in index order (a stable sort's order), from a comparison of every pair: for a short
    ``key`` (JAX, ``f[n]``) far cheaper on a CPU than XLA's sort."""
    import jax.numpy as jnp

    index = jnp.arange(key.shape[-1])
    return (key[None, :] < key[:, None]) | ((key[None, :] == key[:, None]) & (index[None, :] < index[:, None]))


def stable_order(key):
    """``jnp.argsort(key, stable=True)`` of a short ``f[n]`` (JAX) without a sort: each element's
    rank is the number that come before it (:func:`sorts_before`)."""
    import jax.numpy as jnp

    rank = sorts_before(key).sum(-1)
    return jnp.argmax(rank[None, :] == jnp.arange(key.shape[-1])[:, None], axis=-1)


def _candidates_one(start, goal, radius, k: int) -> Candidates:
    import jax.numpy as jnp

    x, y, phi = _unit_goals(start, goal, radius, jnp)
    ok, seg = _unit_candidates_jax(x, y, phi, _jax_ops())
    # Rounding errors, not segments (e.g. the -1e-8 arcs of L0 S R0 in float32).
    seg = jnp.where(jnp.abs(seg) < 100.0 * jnp.finfo(seg.dtype).eps, 0.0, seg)
    total = jnp.abs(seg).sum(-1)
    ok = ok & jnp.isfinite(total)
    types = jnp.asarray(_CANDIDATE_TYPES)
    # Shortest first; equal lengths keep the fixed order (as shortest_path and all_paths). No
    # sort (slow on a CPU): the order is a comparison of every pair, and for k = 1 an argmin.
    key = jnp.where(ok, total, jnp.inf)
    if k == 1:  # the first in that order is never a repeat of an earlier one
        pick = jnp.argmin(key)[None]
        valid = ok[pick]
    else:
        before = sorts_before(key)
        # A candidate that repeats an earlier (shorter or equal) one, zero-length segments aside
        # (e.g. L0 S+ L0 and R0 S+ R0), is dropped.
        ct, cs = _drop_zero_segments(types, seg)
        same = (ct[:, None] == ct[None]).all(-1) & (jnp.abs(cs[:, None] - cs[None]) <= _DEDUP_TOL).all(-1)
        kept = ok & ~(same & before & ok[None, :]).any(-1)     # [i]; before[i, j]: j comes before i
        # The first k kept ones, in order (the rest: invalid).
        rank = jnp.sum(before & kept[None, :], -1)
        hit = kept[None, :] & (rank[None, :] == jnp.arange(k)[:, None])  # [k, N_CANDIDATES]
        pick = jnp.argmax(hit, -1)
        valid = hit.any(-1)
    return Candidates(
        types=jnp.where(valid[:, None], types[pick], SEG_S).astype(jnp.int32),
        lengths=jnp.where(valid[:, None], seg[pick] * radius, 0.0),
        length=jnp.where(valid, total[pick] * radius, jnp.inf),
        valid=valid,
    )


def candidate_paths_jax(start, goal, radius, k: int) -> Candidates:
    """The ``k`` shortest distinct Reeds-Shepp paths from ``start`` to ``goal``, in JAX.

    Pure, jittable (``k`` static) and vmappable; the batch dimensions of ``start``, ``goal`` and
    ``radius`` broadcast (so one call can take ``[N, 3]`` poses of ``N`` lots). All 44
    (formula, symmetry) candidates of :func:`all_paths` are evaluated with the same formula
    code, sorted by length (ties keep the fixed word order) and deduplicated, so without
    near-ties candidate 0 is :func:`shortest_path` and the ``k`` candidates are the first ``k``
    of :func:`all_paths` (which drops fewer duplicates: only identical words, where this also
    drops a repeat with zero-length segments of another type, e.g. ``R0 S+ R0`` after
    ``L0 S+ L0``). Segments shorter than ``100 eps`` of the radius (1.2e-5 radius in float32:
    rounding errors) are set to 0. In float32 a near-tie between two words may resolve to
    either of them.

    Args:
        start: pose ``f[..., 3]`` ``(x, y, yaw)``, metres / radians.
        goal: pose ``f[..., 3]``.
        radius: turning radius in metres, ``f[...]`` or a scalar (> 0, traced is fine).
        k: number of candidates, ``1 <= k <= 44`` (static).

    Returns:
        :class:`Candidates` with arrays ``types [..., k, 5]``, ``lengths [..., k, 5]``,
        ``length [..., k]`` and ``valid [..., k]``; a non-finite pose gives no valid candidate.
    """
    if not 1 <= k <= N_CANDIDATES:
        raise ValueError(f"k must be in [1, {N_CANDIDATES}], got {k}")
    start, goal, radius = _floats(start, goal, radius)
    return _batched(lambda a, b, r: _candidates_one(a, b, r, k), [start, goal, radius], [1, 1, 0])


def _advance(x, y, yaw, curvature, d):
    """The pose after driving signed arc length ``d`` at ``curvature`` (JAX; yaw unwrapped)."""
    import jax.numpy as jnp

    half_turn = 0.5 * curvature * d
    chord = d * jnp.sinc(half_turn / PI)  # 2 sin(k d / 2) / k on an arc, d on a straight
    heading = yaw + half_turn
    return x + chord * jnp.cos(heading), y + chord * jnp.sin(heading), yaw + curvature * d


def _segment_table(start, types, lengths, radius):
    """Per segment of one path: start pose ``[5, 3]`` (yaw unwrapped), curvature ``[5]``, driven
    length ``[5]`` (tiny segments 0) and gear ``[5]``; plus the end pose ``[3]``."""
    import jax.numpy as jnp

    curvature = types.astype(lengths.dtype) / radius
    lengths = jnp.where(jnp.abs(lengths) < _TINY_SEGMENT_JAX, 0.0, lengths)
    poses, pose = [], (start[0], start[1], start[2])
    for j in range(MAX_SEGMENTS):
        poses.append(jnp.stack(pose))
        pose = _advance(*pose, curvature[j], lengths[j])
    return jnp.stack(poses), curvature, jnp.abs(lengths), jnp.sign(lengths), jnp.stack(pose)


def _last_moving(absd):
    """Index of the last segment of non-zero length (0 when there is none)."""
    import jax.numpy as jnp

    idx = jnp.arange(MAX_SEGMENTS)
    return jnp.max(jnp.where(absd > 0.0, idx, 0))


def _wrap_jax(a):
    """Wraps angles to (-pi, pi]; angles already there are kept bit for bit."""
    import jax.numpy as jnp

    return jnp.where((a > -PI) & (a <= PI), a, PI - jnp.mod(PI - a, TWO_PI))


def _pick(values, j):
    """``values[j]`` for an int array ``j`` into a short 1-D table (one per segment): a chain
    of selects, 2-3 times faster than a gather under vmap on a CPU."""
    import jax.numpy as jnp

    out = jnp.broadcast_to(values[0], j.shape)
    for q in range(1, values.shape[0]):
        out = jnp.where(j == q, values[q], out)
    return out


def _on_path(table, j, local):
    """Poses at driven length ``local`` (m, >= 0) into segments ``j`` (int arrays)."""
    import jax.numpy as jnp

    seg_start, curvature, _, gear, _ = table
    x0, y0, yaw0 = (_pick(seg_start[:, c], j) for c in range(3))
    x, y, yaw = _advance(x0, y0, yaw0, _pick(curvature, j), _pick(gear, j) * local)
    return jnp.stack([x, y, yaw], -1)


def _motion(table, j, moving):
    """Gear (+1 / -1) and curvature of segments ``j``; the last moving segment's where not
    ``moving``; gear +1 and curvature 0 for a path of length 0."""
    import jax.numpy as jnp

    _, curvature, absd, gear, _ = table
    j = jnp.where(moving, j, _last_moving(absd))
    has_motion = (absd > 0.0).any()
    return (jnp.where(has_motion, _pick(gear, j), 1.0).astype(absd.dtype),
            jnp.where(has_motion, _pick(curvature, j), 0.0))


def _sample_one(start, types, lengths, radius, step, n: int) -> PathSamples:
    import jax.numpy as jnp

    table = _segment_table(start, types, lengths, radius)
    _, _, absd, _, end = table
    # Each segment in equal pieces of at most step (as sample_path); sample 0 is the start.
    pieces = jnp.where(absd > 0.0, jnp.maximum(1.0, jnp.ceil(absd / step - _PIECE_SLACK)), 0.0)
    pieces = pieces.astype(jnp.int32)
    stop = 1 + jnp.cumsum(pieces)  # one past each segment's last sample
    first = stop - pieces
    n_valid = stop[-1]
    m = jnp.arange(n)
    seg_of = lambda i: jnp.minimum((stop[None, :] <= i[:, None]).sum(-1), MAX_SEGMENTS - 1)  # noqa: E731
    j = seg_of(m)
    local = _pick(absd, j) * ((m - _pick(first, j) + 1) / jnp.maximum(_pick(pieces, j), 1)).astype(absd.dtype)
    pose = _on_path(table, j, jnp.where(m == 0, 0.0, local))
    pose = jnp.where((m >= n_valid - 1)[:, None], end, pose)  # the exact end, then padding
    pose = pose.at[0].set(start)
    cum = jnp.concatenate([jnp.zeros(1, absd.dtype), jnp.cumsum(absd)])
    s = jnp.where(m == 0, 0.0, jnp.where(m >= n_valid - 1, cum[-1], _pick(cum, j) + local))
    # The motion from sample i to i + 1 is on the segment of sample i + 1.
    gear, curvature = _motion(table, seg_of(m + 1), m + 1 < n_valid)
    return PathSamples(pose=pose.at[:, 2].set(_wrap_jax(pose[:, 2])), gear=gear,
                       curvature=curvature, s=s, mask=m < n_valid)


def sample_paths_jax(start, types, lengths, radius, step, n_samples: int) -> PathSamples:
    """Poses along paths, at most ``step`` metres of arc length apart (:func:`sample_path` in JAX).

    Pure, jittable (``n_samples`` static; ``step`` and ``radius`` may be traced) and vmappable.
    The samples are :func:`sample_path`'s: the start, then each segment cut into equal pieces
    no longer than ``step`` (``(1 + 1e-4) step`` at most, for rounding), so every segment end,
    each cusp included, is a sample and the last one is the path's end pose exactly (the pose
    reached by chaining the segments). Segments shorter than 1e-6 m get no samples. A path
    needs ``1 + sum(ceil(|lengths| / step))`` samples, at most ``ceil(length / step) + 5``
    (see :func:`n_samples_for`); a longer path is cut off (``mask`` all true, no end sample).

    Args:
        start: start poses ``f[..., 3]`` (m, rad).
        types: segment type codes ``int[..., 5]`` (``SEG_L``, ``SEG_S``, ``SEG_R``), e.g.
            :func:`candidate_paths_jax`'s ``types`` ``[..., k, 5]`` with ``start`` ``[..., 1, 3]``
            or ``[3]``; batch dimensions broadcast.
        lengths: signed segment lengths ``f[..., 5]`` in metres.
        radius: the turning radius (m) the path was built with.
        step: longest arc length between samples, metres (> 0).
        n_samples: samples per path (static).

    Returns:
        :class:`PathSamples` with ``pose [..., n, 3]``, ``gear``, ``curvature``, ``s``, ``mask``
        ``[..., n]`` (``n = n_samples``).
    """
    import jax.numpy as jnp

    if n_samples < 1:
        raise ValueError(f"n_samples must be at least 1, got {n_samples}")
    start, lengths, radius, step = _floats(start, lengths, radius, step)
    types = jnp.asarray(types, jnp.int32)
    return _batched(lambda a, t, d, r, h: _sample_one(a, t, d, r, h, n_samples),
                    [start, types, lengths, radius, step], [1, 1, 1, 0, 0])


def n_samples_for(max_length: float, step: float) -> int:
    """Enough ``n_samples`` for :func:`sample_paths_jax` to reach the end of any path up to
    ``max_length`` metres long (``ceil(max_length / step) + 5``)."""
    return int(math.ceil(max_length / step)) + MAX_SEGMENTS


def _segment_at(table, s):
    """The segment that holds arc length ``s`` (at a boundary, the one that starts there; the
    last one at or past the end)."""
    import jax.numpy as jnp

    cum = jnp.cumsum(table[2])
    return jnp.minimum((cum[None, :] <= s[..., None]).sum(-1), MAX_SEGMENTS - 1)


def _poses_at(table, s):
    """Poses ``[m, 3]`` at arc lengths ``s [m]`` (the end pose at or past the end; yaw
    unwrapped)."""
    import jax.numpy as jnp

    _, _, absd, _, end = table
    cum = jnp.concatenate([jnp.zeros(1, absd.dtype), jnp.cumsum(absd)])
    j = _segment_at(table, s)
    pose = _on_path(table, j, jnp.clip(s - _pick(cum, j), 0.0, _pick(absd, j)))
    return jnp.where((s >= cum[-1])[:, None], end, pose)


def _yaw_at(table, s):
    """The (unwrapped) yaw at arc lengths ``s [m]``: cheaper than :func:`_poses_at`."""
    import jax.numpy as jnp

    seg_start, curvature, absd, gear, end = table
    cum = jnp.concatenate([jnp.zeros(1, absd.dtype), jnp.cumsum(absd)])
    j = _segment_at(table, s)
    local = jnp.clip(s - _pick(cum, j), 0.0, _pick(absd, j))
    return jnp.where(s >= cum[-1], end[2], _pick(seg_start[:, 2], j) + _pick(curvature, j) * (_pick(gear, j) * local))


def _poses_one(start, types, lengths, radius, s):
    import jax.numpy as jnp

    table = _segment_table(start, types, lengths, radius)
    j = _segment_at(table, s)
    pose = _poses_at(table, s)
    gear, curvature = _motion(table, j, s < jnp.sum(table[2]))
    return pose.at[:, 2].set(_wrap_jax(pose[:, 2])), gear, curvature


def path_poses_jax(start, types, lengths, radius, s):
    """Poses at arc lengths ``s`` along paths (pure, jittable, vmappable).

    Args:
        start, types, lengths, radius: as :func:`sample_paths_jax`.
        s: arc lengths ``f[..., m]`` from the start, metres; values are clipped to
            ``[0, length]`` (at or past the end: the exact end pose).

    Returns:
        ``(pose f[..., m, 3], gear f[..., m], curvature f[..., m])``: the pose (yaw wrapped to
        (-pi, pi]), and the gear and steering curvature of the segment that holds ``s`` (the
        one starting there at a segment boundary; the last segment at the end).
    """
    import jax.numpy as jnp

    start, lengths, radius, s = _floats(start, lengths, radius, s)
    types = jnp.asarray(types, jnp.int32)
    return _batched(_poses_one, [start, types, lengths, radius, s], [1, 1, 1, 0, 1])


def _gear_runs(absd, gear):
    """The path's gear runs (maximal stretches driven in one gear; zero-length segments do not
    break a run): run of each segment ``int[5]``, run lengths ``[5]`` (m) and gears ``[5]``."""
    import jax.numpy as jnp

    runs, firsts = [], []
    count, previous = jnp.zeros((), jnp.int32), jnp.zeros((), absd.dtype)
    for j in range(MAX_SEGMENTS):
        moving = absd[j] > 0.0
        first = moving & (gear[j] != previous)  # the first segment of a run
        count = count + first
        runs.append(jnp.maximum(count - 1, 0))
        firsts.append(first)
        previous = jnp.where(moving, gear[j], previous)
    runs, firsts = jnp.stack(runs), jnp.stack(firsts)
    member = runs[None, :] == jnp.arange(MAX_SEGMENTS)[:, None]  # [run, segment]
    return (runs, jnp.where(member, absd, 0.0).sum(-1),
            jnp.where(member & firsts, gear, 0.0).sum(-1))


def _fastest_distance(n, u, a, v_max):
    """Sum over steps ``i = 1..n`` of ``max(0, min(v_max, u + a (i - 1/2), a (n + 1/2 - i)))``:
    the most distance / dt of a run of ``n`` steps entered at speed ``u`` (closed form)."""
    import jax.numpy as jnp

    n = n.astype(u.dtype)
    m = jnp.clip(jnp.floor(0.5 * (n + 1.0 - u / a)), 0.0, n)  # steps on the rising side
    p = jnp.maximum(jnp.ceil((v_max - u) / a + 0.5) - 1.0, 0.0)  # rising steps below v_max
    q = jnp.minimum(m, p)
    rising = q * u + 0.5 * a * q * q + (m - q) * v_max
    p0 = jnp.maximum(jnp.ceil(v_max / a + 0.5) - 1.0, 0.0)
    q0 = jnp.minimum(n - m, p0)
    falling = 0.5 * a * q0 * q0 + (n - m - q0) * v_max
    return rising + falling + jnp.maximum(0.0, -(u + 0.5 * a))


def _controls_one(start, types, lengths, radius, wheelbase, max_speed, max_accel, dt, v0,
                  max_curvature, overshoot, n: int) -> PathControls:
    import jax.numpy as jnp
    from jax import lax

    table = _segment_table(start, types, lengths, radius)
    _, _, absd, gear, _ = table
    cum = jnp.concatenate([jnp.zeros(1, absd.dtype), jnp.cumsum(absd)])
    _, run_len, run_gear = _gear_runs(absd, gear)
    run_start = jnp.cumsum(run_len) - run_len
    a = max_accel * dt  # the most the speed changes in one step
    # Speed along the first run's gear on entry (the car may already be moving).
    first_gear = jnp.where(run_gear[0] != 0.0, run_gear[0], 1.0)
    u = jnp.zeros(MAX_SEGMENTS, absd.dtype).at[0].set(jnp.minimum(v0 * first_gear, max_speed))
    # Fewest steps per run (binary search; the most distance grows with the steps).
    n_lo = jnp.maximum(1.0, jnp.ceil(u / a - 0.5)).astype(jnp.int32)
    need = run_len / dt

    def bisect(_, bounds):
        lo, hi = bounds
        mid = (lo + hi) // 2
        enough = (mid >= n_lo) & (_fastest_distance(mid, u, a, max_speed) >= need)
        return jnp.where(enough, lo, mid), jnp.where(enough, mid, hi)

    _, hi = lax.fori_loop(0, max(1, int(math.ceil(math.log2(n + 1)))), bisect,
                          (n_lo - 1, jnp.full(MAX_SEGMENTS, n, jnp.int32)))
    steps = jnp.where(run_len > 0.0, jnp.maximum(hi, n_lo), 0)
    fast = _fastest_distance(steps, u, a, max_speed)
    # The slowest profile: brake at max_accel from u (distance / dt).
    r = jnp.maximum(jnp.ceil(u / a) - 1.0, 0.0)
    slow = r * u - 0.5 * a * r * (r + 1.0)
    lam = jnp.clip((need - slow) / jnp.where(fast > slow, fast - slow, 1.0), 0.0, 1.0)
    feasible = ((u[0] >= -a) & (need[0] >= slow[0] - overshoot / dt - 1e-4 * (1.0 + need[0]))
                & (steps.sum() <= n) & (_fastest_distance(steps, u, a, max_speed) >= need - 1e-4).all())
    # Step t (1-based) of the path: which run, which step i of it, what speed.
    t = jnp.arange(1, n + 1)
    offset = jnp.cumsum(steps) - steps
    i = t[:, None] - offset[None, :]  # [n, runs]
    in_run = (i >= 1) & (i <= steps[None, :])
    fi = i.astype(absd.dtype)
    fastest = jnp.maximum(0.0, jnp.minimum(jnp.minimum(max_speed, u + a * (fi - 0.5)),
                                           a * (steps.astype(absd.dtype) + 0.5 - fi)))
    slowest = jnp.maximum(u - a * fi, 0.0)
    magnitude = jnp.where(in_run, lam * fastest + (1.0 - lam) * slowest, 0.0)
    speed = (magnitude * run_gear).sum(-1)
    active = in_run.any(-1)
    run_of = jnp.argmax(in_run, -1)
    # Arc length at the end of each step: each run's own running sum, its end exactly.
    travelled = jnp.cumsum(magnitude.sum(-1) * dt)
    before = _pick(jnp.concatenate([jnp.zeros(1, absd.dtype), travelled])[offset], run_of)
    last = jnp.where(in_run, i == steps[None, :], False).any(-1)
    begin, end = _pick(run_start, run_of), _pick(run_start + run_len, run_of)
    s = jnp.where(last, end, jnp.clip(begin + travelled - before, begin, end))
    s = jnp.where(active, s, cum[-1])
    s = jnp.minimum(s, cum[-1])
    # Steering: the heading after step t aims at the path's heading halfway through step t + 1
    # (the midpoint rule: the bicycle moves along its heading before the step), or at the path's
    # heading at s when the gear run ends there; the curvature is clipped to max_curvature.
    n_active = active.sum().astype(jnp.int32)
    s_prev = jnp.concatenate([jnp.zeros(1, s.dtype), s[:-1]])
    ds = s - s_prev
    step_gear = jnp.sign(speed)
    same_next = jnp.concatenate([(step_gear[1:] == step_gear[:-1]) & active[1:], jnp.zeros(1, bool)])
    ds_next = jnp.concatenate([ds[1:], jnp.zeros(1, ds.dtype)])
    heading = _yaw_at(table, jnp.where(same_next, s + 0.5 * ds_next, s))
    _, k_here = _motion(table, _segment_at(table, s_prev), s_prev < cum[-1])
    k_here = jnp.clip(k_here, -max_curvature, max_curvature)

    def turn(yaw, x):
        target, d, g, k0 = x
        moves = d > 0.0
        k = jnp.where(moves, (target - yaw) / jnp.where(moves, g * d, 1.0), k0)
        k = jnp.clip(k, -max_curvature, max_curvature)
        return yaw + g * d * k, k

    _, k_step = lax.scan(turn, start[2], (heading, ds, jnp.where(active, step_gear, 1.0), k_here))
    # After the end the steering holds: no jump while the car stands.
    k_step = jnp.where(active, k_step, k_step[jnp.maximum(n_active - 1, 0)])
    k_step = jnp.where(n_active > 0, k_step, k_here)
    pose = _poses_at(table, s)
    pose = pose.at[:, 2].set(_wrap_jax(pose[:, 2]))
    speed_prev = jnp.concatenate([jnp.reshape(v0, (1,)).astype(speed.dtype), speed[:-1]])
    return PathControls(speed=speed, accel=(speed - speed_prev) / dt, steer=jnp.arctan(wheelbase * k_step),
                        s=s, pose=pose, active=active, n_active=n_active, feasible=feasible)


def path_controls_jax(start, types, lengths, radius, wheelbase, max_speed, max_accel, dt,
                      n_steps: int, v0=0.0, max_curvature=None, overshoot=0.0) -> PathControls:
    """Speed and steering for each ``dt`` that drive paths with the env's kinematic bicycle.

    Pure, jittable (``n_steps`` static; every other argument may be traced) and vmappable.

    Speed: each gear run (the stretch between two cusps) gets the time-optimal speed profile
    under ``max_speed`` and ``max_accel`` (trapezoidal, in whole steps), scaled down to end
    exactly at the cusp: the speed changes by at most ``a = max_accel * dt`` a step, from
    ``v0`` (the first run) or rest, and is at most ``a / 2`` in a run's first step (from rest)
    and in its last, so a gear change ``+a/2 -> -a/2`` takes one step of ``max_accel`` and the
    car reaches the end at ``a / 2`` at most (0.1 m/s with the defaults, below
    ``strict_speed``).

    Steering: the bicycle (``jaxpark.vehicle.bicycle_step``) moves ``speed * dt`` along its
    heading *before* the step and then turns by ``speed * dt * tan(steer) / wheelbase``. So the
    steering of step ``t`` turns the heading to the path's heading halfway through step
    ``t + 1`` (the midpoint rule, second order in the step), or to the path's heading at the
    end of step ``t`` where a gear run ends there, with ``|curvature| <= max_curvature``. Driven
    open loop from ``start`` at ``v0``, the car then ends every gear run (and the path) on the
    path's yaw, and its position follows ``pose`` closely as long as the curvature is not
    clipped. A Reeds-Shepp arc at the car's own minimum radius has no curvature to spare, so
    there the car cuts the arc by about ``chord * speed * dt / (2 radius)``. Plan the path with
    a radius a little larger than ``car.min_turn_radius`` and pass the car's ``max_curvature``:
    from 300 random starts in a 20 m lot to a parking pose (default car, 2.5 m/s, 2 m/s^2,
    dt = 0.1 s), the end position is off by at most 0.21 m (median 8 cm) at the car's own
    radius, 4 cm at 1.05 times it and 1 cm at 1.1 times it (tests/test_reeds_shepp.py checks
    the first and the last bound); the yaw is off by less than 1e-4 rad in every case.

    At step ``t`` the env's action is ``(steer[t] / car.max_steer, accel[t] / max_accel)``;
    both lie in [-1, 1] (up to float rounding).

    Args:
        start: start poses ``f[..., 3]`` (m, rad).
        types, lengths, radius: the paths, as :func:`sample_paths_jax`.
        wheelbase: metres (``car.wheelbase``).
        max_speed: m/s (> 0).
        max_accel: m/s^2 (> 0).
        dt: seconds per step (> 0).
        n_steps: steps per path (static); a path that needs more is cut off (not ``feasible``).
        v0: the car's signed speed (m/s) when it starts on the path.
        max_curvature: the car's steering limit ``tan(car.max_steer) / wheelbase`` (1/m);
            ``None``: ``1 / radius``.
        overshoot: metres by which a car arriving at ``v0`` may run past the end of the first
            gear run when it brakes as hard as it can and still be ``feasible`` (its positions
            stop at the run's end); 0: it must stop within it.

    Returns:
        :class:`PathControls` with ``[..., n_steps]`` arrays (``pose [..., n_steps, 3]``) and
        ``n_active``, ``feasible`` of the batch shape.
    """
    import jax.numpy as jnp

    if n_steps < 1:
        raise ValueError(f"n_steps must be at least 1, got {n_steps}")
    if max_curvature is None:
        max_curvature = 1.0 / jnp.asarray(radius)
    start, lengths, radius, wheelbase, max_speed, max_accel, dt, v0, max_curvature, overshoot = _floats(
        start, lengths, radius, wheelbase, max_speed, max_accel, dt, v0, max_curvature, overshoot)
    types = jnp.asarray(types, jnp.int32)
    return _batched(lambda *args: _controls_one(*args, n_steps),
                    [start, types, lengths, radius, wheelbase, max_speed, max_accel, dt, v0, max_curvature, overshoot],
                    [1, 1, 1, 0, 0, 0, 0, 0, 0, 0, 0])
