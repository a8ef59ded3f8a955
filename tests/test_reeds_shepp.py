"""Tests for jaxpark.reeds_shepp: the NumPy paths against OMPL (when installed), the JAX
paths against the NumPy ones."""

import functools
import math

import numpy as np
import pytest

from jaxpark import reeds_shepp as rs

RADII = (1.0, 4.0)


def _random_pairs(n, seed, span=15.0):
    rng = np.random.default_rng(seed)
    starts = np.c_[rng.uniform(-span, span, (n, 2)), rng.uniform(-np.pi, np.pi, n)]
    goals = np.c_[rng.uniform(-span, span, (n, 2)), rng.uniform(-np.pi, np.pi, n)]
    return starts, goals


def _angle_diff(a, b):
    return (np.asarray(a) - np.asarray(b) + np.pi) % (2 * np.pi) - np.pi


# ------------------------------------------------------------------------------------------
# Against OMPL
# ------------------------------------------------------------------------------------------
@pytest.mark.parametrize("radius", RADII)
def test_shortest_length_matches_ompl(radius):
    # Like pytest.importorskip("ompl"), but also skips on a broken install (any ImportError).
    try:
        from ompl import base as ob
    except ImportError as err:
        pytest.skip(f"OMPL's Python bindings are not available: {err}")

    starts, goals = _random_pairs(2000, seed=int(radius * 10))
    # A few special pairs too: identical, straight ahead, straight back, in place turns.
    special_s = np.array([[1.0, 2.0, 0.3], [0, 0, 0], [0, 0, 0], [0, 0, 0], [0, 0, 0]])
    special_g = np.array([[1.0, 2.0, 0.3], [5, 0, 0], [-5, 0, 0], [0, 0, np.pi], [0, 0, 1e-3]])
    starts, goals = np.r_[starts, special_s], np.r_[goals, special_g]

    space = ob.ReedsSheppStateSpace(radius)
    a, b = space.allocState(), space.allocState()
    expected = np.empty(len(starts))
    for i, (s, g) in enumerate(zip(starts, goals)):
        a.setXY(s[0], s[1]), a.setYaw(s[2])
        b.setXY(g[0], g[1]), b.setYaw(g[2])
        expected[i] = space.distance(a, b)

    got = rs.shortest_length(starts, goals, radius)
    np.testing.assert_allclose(got, expected, rtol=1e-6, atol=1e-6)


# ------------------------------------------------------------------------------------------
# Sampled paths
# ------------------------------------------------------------------------------------------
def _check_samples(start, goal, path, radius, step):
    x, y, yaw, direction, curvature = rs.sample_path(start, path, radius, step)
    m = len(x)
    # The start, then each segment (1e-10 m or longer) cut into equal pieces of at most step.
    pieces = [max(1, math.ceil(abs(d) / step - 1e-9)) for d in path.lengths if abs(d) >= 1e-10]
    assert m == 1 + sum(pieces) and all(a.shape == (m,) for a in (y, yaw, direction, curvature))
    np.testing.assert_allclose([x[0], y[0]], start[:2], atol=1e-12)
    assert abs(_angle_diff(yaw[0], start[2])) < 1e-12
    # Ends at the goal.
    assert math.hypot(x[-1] - goal[0], y[-1] - goal[1]) < 1e-6
    assert abs(_angle_diff(yaw[-1], goal[2])) < 1e-6
    assert np.all(np.abs(yaw) <= np.pi + 1e-12)
    # Each sample's gear and curvature are those of the segment it drives next (the last
    # sample repeats the last segment's).
    if m == 1:  # no motion
        assert direction.tolist() == [1.0] and curvature.tolist() == [0.0]
        return
    moving = [(t, d) for t, d in zip(path.types, path.lengths) if abs(d) >= 1e-10]
    want_k = np.repeat([{"L": 1.0, "S": 0.0, "R": -1.0}[t] / radius for t, _ in moving], pieces)
    want_gear = np.repeat([math.copysign(1.0, d) for _, d in moving], pieces)
    np.testing.assert_array_equal(direction, np.r_[want_gear, want_gear[-1]])
    np.testing.assert_allclose(curvature, np.r_[want_k, want_k[-1]], rtol=1e-12)
    dx, dy = np.diff(x), np.diff(y)
    dyaw = _angle_diff(yaw[1:], yaw[:-1])
    chord = np.hypot(dx, dy)
    k, gear = curvature[:-1], direction[:-1]
    # Continuous: consecutive samples at most one step of arc apart.
    assert np.all(chord <= step + 1e-9)
    assert np.all(np.abs(dyaw) <= np.abs(k) * step + 1e-9)
    # No sideways slip: the chord of an arc (or a line) lies along the mean heading, and it
    # points forwards when driving forwards, backwards when reversing.
    mid = yaw[:-1] + 0.5 * dyaw
    along = dx * np.cos(mid) + dy * np.sin(mid)
    across = -dx * np.sin(mid) + dy * np.cos(mid)
    assert np.all(np.abs(across) < 1e-9)
    assert np.all(along * gear > 0.0)
    # On the arc of the stated curvature: yaw turns by k * (signed arc length), and the chord
    # is 2 R sin(|dyaw| / 2).
    arc_len = np.where(k == 0.0, chord, np.abs(dyaw) * radius)
    np.testing.assert_allclose(dyaw, k * gear * arc_len, atol=1e-9)
    on_arc = k != 0.0
    np.testing.assert_allclose(
        chord[on_arc], 2 * radius * np.sin(np.abs(dyaw[on_arc]) / 2), atol=1e-9)
    # The samples' arc lengths add up to the path length.
    assert abs(arc_len.sum() - path.length) < 1e-6


@pytest.mark.parametrize("radius", RADII)
def test_sampled_shortest_paths_are_drivable_and_reach_goal(radius):
    starts, goals = _random_pairs(150, seed=7 + int(radius))
    for s, g in zip(starts, goals):
        path = rs.shortest_path(s, g, radius)
        _check_samples(s, g, path, radius, step=0.2)


def test_every_candidate_reaches_goal():
    radius = 4.0
    starts, goals = _random_pairs(40, seed=11, span=8.0)
    words = set()
    for s, g in zip(starts, goals):
        paths = rs.all_paths(s, g, radius)
        lengths = [p.length for p in paths]
        assert lengths == sorted(lengths)
        assert abs(paths[0].length - rs.shortest_path(s, g, radius).length) < 1e-9
        for p in paths:
            end = rs.path_end(s, p, radius)
            assert math.hypot(end[0] - g[0], end[1] - g[1]) < 1e-6
            assert abs(_angle_diff(end[2], g[2])) < 1e-6
            words.add(p.word)
        _check_samples(s, g, paths[-1], radius, step=0.5)
    assert len(words) > 20  # many different words are exercised


def test_sample_spacing_and_cusps():
    radius = 2.0
    path = rs.ReedsSheppPath.from_segments("LSR", [1.0, -2.5, 0.7])
    x, y, yaw, direction, curvature = rs.sample_path((0.0, 0.0, 0.0), path, radius, step=0.3)
    # 1.0 -> 4 pieces, 2.5 -> 9 pieces, 0.7 -> 3 pieces, plus the start.
    assert len(x) == 1 + 4 + 9 + 3
    np.testing.assert_array_equal(direction, [1] * 4 + [-1] * 9 + [1] * 4)
    np.testing.assert_array_equal(curvature, [0.5] * 4 + [0.0] * 9 + [-0.5] * 4)
    assert path.gear_shifts == 2 and path.word == "L+S-R+"
    # The poses: the first cusp after a 0.5 rad left arc of radius 2, the second 2.5 m straight
    # back from it, and the end 0.35 rad to the right of that.
    cusp1 = (2 * math.sin(0.5), 2 * (1 - math.cos(0.5)), 0.5)
    cusp2 = (cusp1[0] - 2.5 * math.cos(0.5), cusp1[1] - 2.5 * math.sin(0.5), 0.5)
    end = rs.path_end((0.0, 0.0, 0.0), path, radius)
    np.testing.assert_allclose(np.c_[x, y, yaw][[4, 13, 16]], [cusp1, cusp2, end], atol=1e-12)
    np.testing.assert_allclose(end[2], 0.5 - 0.35, atol=1e-12)
    np.testing.assert_allclose(np.c_[x, y][1], (2 * math.sin(0.125), 2 * (1 - math.cos(0.125))), atol=1e-12)


# ------------------------------------------------------------------------------------------
# Special cases and consistency
# ------------------------------------------------------------------------------------------
def test_zero_length_path():
    pose = (3.0, -2.0, 1.2)
    path = rs.shortest_path(pose, pose, 4.0)
    assert path.length == 0.0
    assert float(rs.shortest_length(pose, pose, 4.0)) == 0.0
    x, y, yaw, direction, curvature = rs.sample_path(pose, path, 4.0, 0.1)
    assert len(x) == 1 and (x[0], y[0]) == pose[:2] and abs(yaw[0] - pose[2]) < 1e-12


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_straight_forward_and_backward(sign):
    yaw = 0.7
    start = (1.0, 2.0, yaw)
    goal = (1.0 + sign * 5 * math.cos(yaw), 2.0 + sign * 5 * math.sin(yaw), yaw)
    path = rs.shortest_path(start, goal, 4.0)
    assert abs(path.length - 5.0) < 1e-9
    moving = [(t, d) for t, d in zip(path.types, path.lengths) if abs(d) > 1e-9]
    assert len(moving) == 1 and moving[0][0] == "S" and abs(moving[0][1] - sign * 5) < 1e-9
    _check_samples(start, goal, path, 4.0, 0.25)


@pytest.mark.parametrize("turn, gear", [("L", 1), ("L", -1), ("R", 1), ("R", -1)])
def test_pure_quarter_turn(turn, gear):
    radius, a = 3.0, math.pi / 2
    k = 1.0 if turn == "L" else -1.0
    d = gear * radius * a  # signed arc length
    goal = (radius * math.sin(d * k / radius) / k, radius * (1 - math.cos(d * k / radius)) / k,
            d * k / radius)
    path = rs.shortest_path((0.0, 0.0, 0.0), goal, radius)
    assert abs(path.length - radius * a) < 1e-9
    moving = [(t, d) for t, d in zip(path.types, path.lengths) if abs(d) > 1e-9]
    assert moving == [(turn, pytest.approx(d))]
    _check_samples((0.0, 0.0, 0.0), goal, path, radius, 0.1)


def test_vectorised_equals_scalar():
    radius = 2.5
    starts, goals = _random_pairs(300, seed=3, span=10.0)
    scalar = np.array([rs.shortest_path(s, g, radius).length for s, g in zip(starts, goals)])
    np.testing.assert_allclose(rs.shortest_length(starts, goals, radius), scalar,
                               rtol=1e-9, atol=1e-9)
    # More than one block of CHUNK pairs, and the small-batch (scalar) branch.
    many_s, many_g = _random_pairs(2 * rs.CHUNK + 17, seed=4)
    many = rs.shortest_length(many_s, many_g, radius)
    for i in (0, 1, rs.CHUNK, len(many) - 1):
        assert abs(many[i] - rs.shortest_path(many_s[i], many_g[i], radius).length) < 1e-9
    np.testing.assert_allclose(rs.shortest_length(many_s[:2], many_g[:2], radius), many[:2],
                               rtol=1e-12)


def test_shortest_length_shapes_and_broadcasting():
    starts, goals = _random_pairs(12, seed=5)
    lengths = rs.shortest_length(starts, goals, 4.0)
    assert lengths.shape == (12,) and lengths.dtype == np.float64
    assert rs.shortest_length(starts[0], goals[0], 4.0).shape == ()
    one_goal = rs.shortest_length(starts, goals[0], 4.0)
    np.testing.assert_allclose(one_goal, [rs.shortest_path(s, goals[0], 4.0).length
                                          for s in starts], rtol=1e-12)
    grid = rs.shortest_length(starts.reshape(3, 4, 3), goals.reshape(3, 4, 3), 4.0)
    np.testing.assert_allclose(grid.ravel(), lengths, rtol=1e-12)


def test_symmetry_and_rigid_invariance():
    radius = 4.0
    starts, goals = _random_pairs(200, seed=9)
    forward = rs.shortest_length(starts, goals, radius)
    np.testing.assert_allclose(rs.shortest_length(goals, starts, radius), forward, rtol=1e-9)
    # Move both poses by the same rigid motion.
    a, t = 0.8, np.array([3.0, -7.0])
    rot = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
    move = lambda p: np.c_[p[:, :2] @ rot.T + t, p[:, 2] + a]  # noqa: E731
    np.testing.assert_allclose(rs.shortest_length(move(starts), move(goals), radius), forward,
                               rtol=1e-9, atol=1e-9)
    # Lengths scale with the radius.
    scale = lambda p: np.c_[2 * p[:, :2], p[:, 2]]  # noqa: E731
    np.testing.assert_allclose(rs.shortest_length(scale(starts), scale(goals), 2 * radius),
                               2 * forward, rtol=1e-9)


def test_path_lengths_add_up():
    starts, goals = _random_pairs(50, seed=13)
    for s, g in zip(starts, goals):
        p = rs.shortest_path(s, g, 4.0)
        assert set(p.types) <= {"L", "S", "R"} and len(p.types) == len(p.lengths) <= 5
        assert abs(p.length - sum(abs(d) for d in p.lengths)) < 1e-12
        assert p.length >= math.hypot(g[0] - s[0], g[1] - s[1]) - 1e-9


def test_non_finite_poses_give_inf():
    bad = np.array([0.0, np.nan, 0.0])
    assert np.isinf(rs.shortest_length(bad, (1.0, 1.0, 1.0), 4.0))  # one-by-one branch
    assert np.all(np.isinf(rs.shortest_length(np.tile(bad, (10, 1)), (1.0, 1.0, 1.0), 4.0)))
    with pytest.raises(ValueError, match="no Reeds-Shepp path"):
        rs.shortest_path(bad, (1.0, 1.0, 1.0), 4.0)
    assert rs.all_paths(bad, (1.0, 1.0, 1.0), 4.0) == []


def test_invalid_arguments():
    with pytest.raises(ValueError, match="radius must be positive"):
        rs.shortest_path((0, 0, 0), (1, 1, 0), 0.0)
    with pytest.raises(ValueError, match="radius must be positive"):
        rs.shortest_length((0, 0, 0), (1, 1, 0), -1.0)
    with pytest.raises(ValueError, match=r"poses must have shape \[\.\.\., 3\]"):
        rs.shortest_length(np.zeros((3, 2)), np.zeros((3, 2)), 1.0)
    with pytest.raises(ValueError, match="step must be positive"):
        rs.sample_path((0, 0, 0), rs.shortest_path((0, 0, 0), (1, 1, 0), 1.0), 1.0, 0.0)


def test_jax_shortest_length_matches_numpy_and_jits_and_vmaps():
    import jax
    import jax.numpy as jnp

    starts, goals = _random_pairs(3000, 11)
    near = goals[:1000] + np.random.default_rng(12).normal(0.0, [0.3, 0.3, 0.2], (1000, 3))
    starts = np.concatenate([starts, near, [[1.0, 2.0, 0.3]]])
    goals = np.concatenate([goals, goals[:1000], [[1.0, 2.0, 0.3]]])  # the last pair: no motion
    want = rs.shortest_length(starts, goals, 4.5)
    got = jax.jit(rs.shortest_length_jax)(jnp.asarray(starts, jnp.float32), jnp.asarray(goals, jnp.float32), 4.5)
    assert got.shape == want.shape and got.dtype == jnp.float32
    np.testing.assert_allclose(np.asarray(got), want, rtol=1e-4, atol=1e-4)
    assert float(got[-1]) == 0.0
    one = jax.jit(jax.vmap(rs.shortest_length_jax, in_axes=(0, None, None)))(
        jnp.asarray(starts[:5], jnp.float32), jnp.asarray(goals[0], jnp.float32), 2.0)
    np.testing.assert_allclose(np.asarray(one), rs.shortest_length(starts[:5], goals[0], 2.0), rtol=1e-4, atol=1e-4)


# ------------------------------------------------------------------------------------------
# Paths in JAX (candidate_paths_jax, sample_paths_jax, path_poses_jax, path_controls_jax),
# against the NumPy paths above. JAX compile time dominates on a small CPU, so every pose pair
# goes through one compiled planner (candidates + samples) and every path to be driven through
# one compiled driver (controls + the env's bicycle).
# ------------------------------------------------------------------------------------------
K = 4  # candidates per pair
STEP = 0.25  # m between samples
N_SAMPLES = rs.n_samples_for(80.0, STEP)
LOT = 20.0  # m: poses of a 20 m lot, in float32
N_PAIRS = 500
N_NEAR = 64  # starts around a parking pose, each planned at two radii
TIE = 1e-4  # relative gap below which two NumPy candidates count as a near-tie
V_MAX, A_MAX, DT, N_STEPS = 2.5, 2.0, 0.1, 160  # the env's defaults (m/s, m/s^2, s)
SPOT = np.array([10.0, 10.0, math.pi / 2])
_CODE = {"L": rs.SEG_L, "S": rs.SEG_S, "R": rs.SEG_R}


def _f32(*arrays):
    import jax.numpy as jnp

    return [jnp.asarray(a, jnp.float32) for a in arrays]


def _lot_pairs(n, seed):
    """Pose pairs in a 20 m lot, each with its own turning radius."""
    rng = np.random.default_rng(seed)
    starts = np.c_[rng.uniform(0.0, LOT, (n, 2)), rng.uniform(-np.pi, np.pi, n)]
    goals = np.c_[rng.uniform(0.0, LOT, (n, 2)), rng.uniform(-np.pi, np.pi, n)]
    return starts, goals, rng.choice([1.5, 4.0, 5.0], n)


def _special_pairs():
    """{name: (start, goal, radius)}: straight ahead / back, pure quarter turns, no motion, and
    non-finite poses, in lot coordinates."""
    out = {}
    yaw = 0.7
    start = np.array([3.0, 4.0, yaw])
    for sign in (1, -1):
        out[f"straight{sign:+d}"] = start, start + [sign * 12 * math.cos(yaw), sign * 12 * math.sin(yaw), 0.0], 4.0
    radius = 3.0
    for turn, k in (("L", 1.0), ("R", -1.0)):
        for gear in (1, -1):
            a = gear * math.pi / 2 * k  # the turn
            start = np.array([15.0, 12.0, 0.0])
            out[f"{turn}{gear:+d}"] = (start, start + [radius * math.sin(a) / k, radius * (1 - math.cos(a)) / k, a],
                                       radius)
    out["still"] = np.array([13.0, 7.0, -2.0]), np.array([13.0, 7.0, -2.0]), 4.0
    out["nan"] = np.array([np.nan, 1.0, 0.0]), np.zeros(3), 4.0
    out["inf"] = np.array([1.0, 2.0, np.inf]), np.zeros(3), 4.0
    return out


def _near_spot(n, seed):
    rng = np.random.default_rng(seed)
    return np.c_[rng.uniform(4.0, 16.0, (n, 2)), rng.uniform(-np.pi, np.pi, n)]


@functools.lru_cache(maxsize=None)
def _planner():
    """Candidates, samples and shortest lengths of a batch of pose pairs, compiled once (and
    traced once: the chex counter belongs to this one function)."""
    import chex
    import jax

    @jax.jit
    @chex.assert_max_traces(n=1)
    def plan(start, goal, radius):
        cand = rs.candidate_paths_jax(start, goal, radius, K)
        samples = rs.sample_paths_jax(start[:, None], cand.types, cand.lengths, radius[:, None], STEP, N_SAMPLES)
        return cand, samples, rs.shortest_length_jax(start, goal, radius)

    return plan


def _padded(path):
    """A NumPy path's type codes and signed lengths as 5-vectors."""
    pad = rs.MAX_SEGMENTS - len(path.types)
    return ([_CODE[t] for t in path.types] + [rs.SEG_S] * pad), list(path.lengths) + [0.0] * pad


def _as_path(types, lengths):
    """A JAX path (one row) as a NumPy ReedsSheppPath, in float64."""
    inv = {v: k for k, v in _CODE.items()}
    return rs.ReedsSheppPath.from_segments([inv[int(t)] for t in types], np.asarray(lengths, np.float64))


def _clear_prefix(paths, k):
    """How many of the first k NumPy candidates are unambiguous: the count before the first
    near-tie (a tie may sort either way in float32, or be a duplicate the JAX list drops)."""
    lengths = np.array([p.length for p in paths[: k + 1]])
    gaps = np.diff(lengths) / np.maximum(1.0, lengths[1:])
    ties = np.nonzero(gaps < TIE)[0]
    return min(k, len(paths)) if len(ties) == 0 else int(ties[0])


@pytest.fixture(scope="module")
def planned():
    """All pose pairs of these tests (N_PAIRS random lot pairs, the special pairs, N_NEAR starts
    to SPOT at 1.0 and 1.1 times the car's minimum radius) through one compiled planner."""
    import jax

    from jaxpark.vehicle import car_preset

    starts, goals, radii = _lot_pairs(N_PAIRS, seed=21)
    special = _special_pairs()
    rows = {"lot": np.arange(N_PAIRS)}
    rows["special"] = dict(zip(special, N_PAIRS + np.arange(len(special))))
    near = _near_spot(N_NEAR, seed=5)
    r_car = float(car_preset("default").min_turn_radius)
    n0 = N_PAIRS + len(special)
    rows["near"] = {1.0: n0 + np.arange(N_NEAR), 1.1: n0 + N_NEAR + np.arange(N_NEAR)}
    starts = np.concatenate([starts, [v[0] for v in special.values()], near, near])
    goals = np.concatenate([goals, [v[1] for v in special.values()], np.tile(SPOT, (2 * N_NEAR, 1))])
    radii = np.concatenate([radii, [v[2] for v in special.values()], np.repeat([r_car, 1.1 * r_car], N_NEAR)])
    plan = _planner()
    cand, samples, shortest = jax.tree_util.tree_map(np.asarray, plan(*_f32(starts, goals, radii)))
    return dict(plan=plan, starts=starts, goals=goals, radii=radii, cand=cand, samples=samples, rows=rows,
                shortest=shortest,
                numpy_paths=[rs.all_paths(*pair) for pair in zip(starts[:N_PAIRS], goals[:N_PAIRS], radii[:N_PAIRS])])


def test_jax_candidates_match_numpy_paths(planned):
    lot = planned["rows"]["lot"]
    starts, goals, radii = planned["starts"][lot], planned["goals"][lot], planned["radii"][lot]
    cand = type(planned["cand"])(*(a[lot] for a in planned["cand"]))
    numpy_paths = planned["numpy_paths"]
    assert cand.types.shape == (N_PAIRS, K, 5) and cand.types.dtype == np.int32
    assert cand.lengths.shape == (N_PAIRS, K, 5) and cand.lengths.dtype == np.float32
    assert cand.length.shape == cand.valid.shape == (N_PAIRS, K) and cand.valid.dtype == bool
    # Candidate 0 is the shortest path for every pair (a near-tie has the same length).
    assert cand.valid[:, 0].all()
    want = np.empty(N_PAIRS)
    for r in np.unique(radii):
        want[radii == r] = rs.shortest_length(starts[radii == r], goals[radii == r], r)
    np.testing.assert_allclose(want, [p[0].length for p in numpy_paths], rtol=1e-9)
    np.testing.assert_allclose(cand.length[:, 0], want, rtol=1e-4)
    # shortest_length_jax agrees, on every pair of the module (lot, special, near the spot).
    np.testing.assert_allclose(planned["shortest"][lot], want, rtol=1e-4)
    np.testing.assert_allclose(planned["shortest"], planned["cand"].length[:, 0], rtol=1e-5)
    checked = whole = 0
    for i, paths in enumerate(numpy_paths):
        clear = _clear_prefix(paths, K)
        if clear >= 1:  # the shortest is unique: shortest_path's word and segment lengths
            shortest = rs.shortest_path(starts[i], goals[i], radii[i])
            assert (shortest.types, shortest.lengths) == (paths[0].types, paths[0].lengths)
        for j in range(clear):  # the first k of all_paths, in order
            types, lengths = _padded(paths[j])
            assert cand.valid[i, j]
            np.testing.assert_array_equal(cand.types[i, j], types, err_msg=f"pair {i}, candidate {j}")
            np.testing.assert_allclose(cand.lengths[i, j], lengths, atol=2e-4, err_msg=f"pair {i}, candidate {j}")
            assert abs(cand.length[i, j] - paths[j].length) <= 1e-4 * max(1.0, paths[j].length)
        checked += clear >= 1
        if clear == min(K, len(paths)):  # no near-tie at all: exactly that many valid ones
            whole += 1
            assert cand.valid[i].sum() == min(K, len(paths))
            assert np.isinf(cand.length[i, ~cand.valid[i]]).all()
            assert (cand.lengths[i, ~cand.valid[i]] == 0).all() and (cand.types[i, ~cand.valid[i]] == rs.SEG_S).all()
    assert checked >= 0.8 * N_PAIRS and whole >= 0.5 * N_PAIRS  # the skips leave most pairs tested
    # Shortest first; each valid candidate's length is the sum of its segments; all distinct.
    length = np.where(cand.valid, cand.length, np.inf)
    assert (np.diff(length, axis=1) >= 0).all()
    np.testing.assert_allclose(cand.length[cand.valid], np.abs(cand.lengths[cand.valid]).sum(-1), rtol=1e-6)
    for i in range(N_PAIRS):
        valid = cand.valid[i]
        distinct = {(tuple(t), tuple(np.round(d, 3))) for t, d in zip(cand.types[i][valid], cand.lengths[i][valid])}
        assert len(distinct) == valid.sum()
    assert cand.valid.sum() >= 0.95 * N_PAIRS * K


def test_one_candidate_and_fewer_candidates_are_the_first_of_more(planned):
    """Asked for fewer candidates (k = 1 takes an argmin, no pairwise order), every pair gets
    exactly the first ones of the K candidates, bit for bit."""
    import jax

    starts, goals, radii = _f32(planned["starts"], planned["goals"], planned["radii"])
    for k in (1, 2):
        fewer = jax.tree_util.tree_map(np.asarray, jax.jit(lambda a, b, r: rs.candidate_paths_jax(a, b, r, k))(
            starts, goals, radii))
        for name, got, want in zip(fewer._fields, fewer, planned["cand"]):
            np.testing.assert_array_equal(got, want[:, :k], err_msg=f"k={k}, {name}")


def test_stable_order_is_a_stable_argsort():
    """The pairwise order (:func:`rs.stable_order`) is ``argsort(stable=True)``, ties and inf included."""
    import jax
    import jax.numpy as jnp

    rng = np.random.default_rng(3)
    keys = rng.integers(0, 4, size=(200, 6)).astype(np.float32)
    keys[rng.random(keys.shape) < 0.2] = np.inf
    got = np.asarray(jax.jit(jax.vmap(rs.stable_order))(jnp.asarray(keys)))
    np.testing.assert_array_equal(got, np.argsort(keys, axis=-1, kind="stable"))


def test_jax_candidates_reach_the_goal(planned):
    """Every valid candidate, driven in float64 by path_end and in float32 by the JAX sampler,
    ends on the goal; the samples then repeat the end pose exactly."""
    cand, samples, starts, goals, radii = (planned[k] for k in ("cand", "samples", "starts", "goals", "radii"))
    last = samples.mask.sum(-1) - 1
    assert (last[cand.valid] < N_SAMPLES - 1).all()  # every path ends within the samples
    end = np.take_along_axis(samples.pose, last[..., None, None], axis=2)[..., 0, :]
    for i, j in zip(*np.nonzero(cand.valid)):
        path = _as_path(cand.types[i, j], cand.lengths[i, j])
        want = rs.path_end(starts[i], path, radii[i])
        assert math.hypot(want[0] - goals[i, 0], want[1] - goals[i, 1]) < 1e-4, (i, j, path.word)
        assert abs(_angle_diff(want[2], goals[i, 2])) < 1e-4
        assert math.hypot(end[i, j, 0] - want[0], end[i, j, 1] - want[1]) < 1e-4
        assert abs(_angle_diff(end[i, j, 2], want[2])) < 1e-4
        tail = samples.pose[i, j, last[i, j]:]
        np.testing.assert_array_equal(tail, np.broadcast_to(end[i, j], tail.shape))
        assert samples.mask[i, j, : last[i, j] + 1].all() and not samples.mask[i, j, last[i, j] + 1:].any()
    # Sample 0 is the start, bit for bit.
    ok = cand.valid.any(-1)
    np.testing.assert_array_equal(samples.pose[ok, :, 0],
                                  np.broadcast_to(np.float32(starts[ok])[:, None], (ok.sum(), K, 3)))


def test_jax_samples_equal_sample_path(planned):
    cand, samples, starts, radii = (planned[k] for k in ("cand", "samples", "starts", "radii"))
    rows = np.r_[np.arange(150), N_PAIRS:len(starts)]  # 150 lot pairs and all the others
    compared = 0
    for i, j in zip(*np.nonzero(cand.valid[rows])):
        i = rows[i]
        path = _as_path(cand.types[i, j], cand.lengths[i, j])
        x, y, yaw, direction, curvature = rs.sample_path(starts[i], path, radii[i], STEP)
        # A segment within 1e-3 steps of a whole number of steps may be cut in one piece more
        # or less in float32; those paths are left out.
        ratio = np.abs([d for d in path.lengths if abs(d) >= 1e-6]) / STEP
        if np.any(np.abs(ratio - np.round(ratio)) < 1e-3):
            continue
        m = int(samples.mask[i, j].sum())
        assert m == len(x)
        np.testing.assert_allclose(samples.pose[i, j, :m, :2], np.c_[x, y], atol=1e-4)
        assert np.abs(_angle_diff(samples.pose[i, j, :m, 2], yaw)).max() < 1e-4
        np.testing.assert_array_equal(samples.gear[i, j, :m], direction)
        np.testing.assert_allclose(samples.curvature[i, j, :m], curvature, rtol=1e-6)
        # Past the end the motion values repeat the last segment's.
        assert (samples.gear[i, j, m:] == direction[-1]).all()
        assert (samples.curvature[i, j, m:] == samples.curvature[i, j, m - 1]).all()
        # Arc length of each sample: the segments cut into equal pieces.
        pieces = [abs(d) * np.arange(1, n + 1) / n for d in path.lengths if abs(d) >= 1e-6
                  for n in [max(1, math.ceil(abs(d) / STEP - 1e-9))]]
        offsets = np.cumsum([0.0] + [p[-1] for p in pieces])
        s = np.concatenate([[0.0]] + [p + off for p, off in zip(pieces, offsets)])
        np.testing.assert_allclose(samples.s[i, j, :m], s, atol=1e-4)
        np.testing.assert_allclose(samples.s[i, j, m:], path.length, rtol=1e-6)
        compared += 1
    assert compared >= 0.9 * cand.valid[rows].sum()


def test_jax_samples_are_drivable(planned):
    cand, samples, radii = planned["cand"], planned["samples"], planned["radii"]
    on = samples.mask[..., 1:] & cand.valid[..., None]  # sample i + 1 is on the path
    pose = samples.pose.astype(np.float64)
    dx, dy = np.diff(pose[..., 0]), np.diff(pose[..., 1])
    dyaw = _angle_diff(pose[..., 1:, 2], pose[..., :-1, 2])
    ds = np.diff(samples.s.astype(np.float64))
    k, gear = samples.curvature[..., :-1].astype(np.float64), samples.gear[..., :-1]
    r = radii[:, None, None]
    assert set(np.unique(samples.gear)) <= {-1.0, 1.0}
    # Curvature 0 or +-1 / radius (no more), and the gear of the segment driven.
    kappa = samples.curvature[cand.valid]
    inverse_radius = np.broadcast_to(1 / r, samples.curvature.shape)[cand.valid]
    np.testing.assert_allclose(np.abs(kappa)[kappa != 0], inverse_radius[kappa != 0], rtol=1e-6)
    chord = np.hypot(dx, dy)
    mid = pose[..., :-1, 2] + 0.5 * dyaw
    along = dx * np.cos(mid) + dy * np.sin(mid)
    across = -dx * np.sin(mid) + dy * np.cos(mid)
    # At most one step of arc apart, along the heading (forwards or backwards as the gear
    # says), turning by curvature * signed arc length, on an arc of that curvature.
    assert (ds[on] > 0).all() and (ds[on] <= STEP * (1 + 1e-4) + 1e-5).all()
    assert (chord[on] <= ds[on] + 1e-5).all()
    assert np.abs(across[on]).max() < 2e-5
    assert (along[on] * gear[on] > 0).all()
    np.testing.assert_allclose(dyaw[on], (k * gear * ds)[on], atol=2e-5)
    np.testing.assert_allclose(chord[on], np.where(k == 0, ds, 2 * r * np.sin(np.abs(dyaw) / 2))[on], atol=2e-5)
    # The pieces add up to the path length.
    np.testing.assert_allclose(np.where(on, ds, 0.0).sum(-1)[cand.valid], cand.length[cand.valid], rtol=1e-5, atol=1e-5)


def test_jax_paths_compile_once(planned):
    """Shapes do not depend on the poses: the planner (wrapped in chex.assert_max_traces(n=1))
    is not traced again for new poses, radii, no-motion or non-finite pairs."""
    rng = np.random.default_rng(3)
    order = rng.permutation(len(planned["starts"]))
    starts, goals = planned["starts"][order] + rng.normal(0.0, 1.0, (len(order), 3)), planned["goals"][order]
    starts[0] = goals[0]
    cand, samples, _ = planned["plan"](*_f32(starts, goals, planned["radii"][order] * 0.9))
    assert cand.types.shape == planned["cand"].types.shape and samples.pose.shape == planned["samples"].pose.shape
    assert float(cand.length[0, 0]) == 0.0
    finite = np.isfinite(starts).all(-1) & np.isfinite(goals).all(-1)
    assert (np.asarray(cand.valid[:, 0]) == finite).all()


def _special(planned, name):
    i = planned["rows"]["special"][name]
    cand = type(planned["cand"])(*(a[i] for a in planned["cand"]))
    samples = type(planned["samples"])(*(a[i, 0] for a in planned["samples"]))
    moving = [(t, d) for t, d in zip(cand.types[0], cand.lengths[0].astype(np.float64)) if abs(d) > 1e-4]
    start, goal, radius = _special_pairs()[name]
    if not np.isfinite(np.r_[start, goal]).all():
        return cand, samples, moving, None
    want = rs.shortest_path(start, goal, radius)
    return cand, samples, moving, [(_CODE[t], d) for t, d in zip(want.types, want.lengths) if abs(d) > 1e-4]


@pytest.mark.parametrize("sign", [1, -1])
def test_jax_straight_goal_in_float32(planned, sign):
    """Straight ahead / back in a 20 m lot: one S segment (the +-1e-8 arcs that float32
    rounding leaves in L0 S R0 and the like are set to 0), listed once."""
    cand, samples, got, want = _special(planned, f"straight{sign:+d}")
    assert got == [(rs.SEG_S, pytest.approx(sign * 12.0, abs=1e-4))] and len(want) == 1 and want[0][0] == rs.SEG_S
    assert ((cand.lengths[0] == 0) | (np.abs(cand.lengths[0]) > 11.9)).all()
    assert abs(float(cand.length[0]) - 12.0) < 1e-4
    assert sum(abs(v - 12.0) < 1e-3 for v in cand.length[cand.valid]) == 1  # L0 S L0 = R0 S R0 = ...
    assert samples.mask.sum() == 1 + 48 and (samples.curvature == 0).all() and (samples.gear == sign).all()
    assert planned["shortest"][planned["rows"]["special"][f"straight{sign:+d}"]] == pytest.approx(12.0, abs=1e-4)


@pytest.mark.parametrize("turn, gear", [("L", 1), ("L", -1), ("R", 1), ("R", -1)])
def test_jax_pure_quarter_turn(planned, turn, gear):
    radius = 3.0
    _, samples, got, want = _special(planned, f"{turn}{gear:+d}")
    d = gear * radius * math.pi / 2
    assert got == [(_CODE[turn], pytest.approx(d, abs=1e-4))] and len(want) == 1
    m = int(samples.mask.sum())
    assert m == 1 + math.ceil(abs(d) / STEP - 1e-9)
    np.testing.assert_allclose(samples.pose[m - 1, :2], _special_pairs()[f"{turn}{gear:+d}"][1][:2], atol=1e-4)
    assert set(samples.gear) == {gear} and set(samples.curvature) == {np.float32(_CODE[turn] / np.float32(radius))}


def test_jax_zero_length_and_non_finite(planned):
    import jax.numpy as jnp

    cand, samples, got, _ = _special(planned, "still")
    # Every word of length 0 is the same path: one valid candidate, then longer ones.
    assert cand.valid[0] and cand.length[0] == 0.0 and (cand.lengths[0] == 0).all() and got == []
    assert (cand.length[1:][cand.valid[1:]] > 1.0).all()
    assert samples.mask.tolist() == [True] + [False] * (N_SAMPLES - 1)
    np.testing.assert_array_equal(samples.pose, np.broadcast_to(np.float32([13.0, 7.0, -2.0]), (N_SAMPLES, 3)))
    assert (samples.gear == 1).all() and (samples.curvature == 0).all() and (samples.s == 0).all()
    for name in ("nan", "inf"):
        cand, _, _, _ = _special(planned, name)
        assert not cand.valid.any() and np.isinf(cand.length).all() and (cand.lengths == 0).all()
        assert np.isinf(planned["shortest"][planned["rows"]["special"][name]])
    with pytest.raises(ValueError, match="k must be in"):
        rs.candidate_paths_jax(jnp.zeros(3), jnp.ones(3), 4.0, 0)
    with pytest.raises(ValueError, match="k must be in"):
        rs.candidate_paths_jax(jnp.zeros(3), jnp.ones(3), 4.0, rs.N_CANDIDATES + 1)
    with pytest.raises(ValueError, match="n_samples"):
        rs.sample_paths_jax(jnp.zeros(3), jnp.zeros(5, jnp.int32), jnp.zeros(5), 4.0, 0.1, 0)
    with pytest.raises(ValueError, match="n_steps"):
        rs.path_controls_jax(jnp.zeros(3), jnp.zeros(5, jnp.int32), jnp.zeros(5), 4.0, 2.3, 2.5, 2.0, 0.1, 0)


POSE_ROWS = 4 * N_NEAR  # the near-spot paths driven below


@functools.lru_cache(maxsize=None)
def _jitted_poses():
    import jax

    return jax.jit(rs.path_poses_jax)


def _path_poses(start, types, lengths, radius, s):
    """path_poses_jax on ``[B <= POSE_ROWS]`` paths and ``s [B, m <= N_STEPS]``, padded to one
    compiled shape for the module (eager JAX calls would compile op by op)."""
    b, m = np.shape(s)

    def pad(a, fill=0.0):
        a = np.asarray(a)
        return np.concatenate([a, np.full((POSE_ROWS - b,) + a.shape[1:], fill, a.dtype)])

    s = np.pad(np.asarray(s, np.float64), ((0, 0), (0, N_STEPS - m)))
    out = _jitted_poses()(*_f32(pad(start)), pad(np.asarray(types, np.int32), 0),
                          *_f32(pad(lengths), pad(radius, 1.0), pad(s)))
    return [np.asarray(v)[:b, :m] for v in out]


def test_jax_path_poses_at_arc_lengths():
    """path_poses_jax at any arc length equals the NumPy end pose of the path cut there."""
    radius = 2.0
    start = np.array([4.0, 15.0, 2.5])
    types, lengths = [rs.SEG_L, rs.SEG_S, rs.SEG_R, rs.SEG_L, rs.SEG_S], [1.3, -2.2, -0.9, 0.0, 3.1]
    s = np.array([-1.0, 0.0, 0.4, 1.3, 1.31, 2.0, 3.5, 4.4, 5.0, 7.5, 7.6, 50.0])
    pose, gear, curvature = (v[0] for v in _path_poses([start], [types], [lengths], [radius], [s]))
    cum = np.cumsum(np.abs(lengths))
    for p, g, kappa, si in zip(pose, gear, curvature, np.clip(s, 0.0, cum[-1])):
        cut, left = [], si
        for d in lengths:
            cut.append(math.copysign(min(abs(d), left), d))
            left -= abs(cut[-1])
        want = rs.path_end(start, rs.ReedsSheppPath.from_segments("LSRLS", cut), radius)
        assert math.hypot(p[0] - want[0], p[1] - want[1]) < 1e-5 and abs(_angle_diff(p[2], want[2])) < 1e-5
        j = min(int(np.sum(cum <= si)), 4)  # the segment that starts at si (the last at the end)
        assert g == math.copysign(1.0, lengths[j]) and kappa == pytest.approx(types[j] / radius)


# --- Driving a path step by dt ------------------------------------------------------------
_SPEED_PATH = [6.0, 2.0, -3.0, 0.0, 0.0]  # S+ L+ S- (types below): two gear runs, 8 m and 3 m
_SPEED_CASES = {  # name: (segment lengths, v0)
    "rest": (_SPEED_PATH, 0.0), "rolling": (_SPEED_PATH, 1.0), "flat out": (_SPEED_PATH, V_MAX),
    "running start": (_SPEED_PATH, 2.0), "just against": (_SPEED_PATH, -A_MAX * DT),
    "against": (_SPEED_PATH, -2 * A_MAX * DT), "no room to stop": ([0.3, 0.0, -1.0, 0.0, 0.0], V_MAX),
    "too long": ([50.0, 0.0, 0.0, 0.0, 0.0], 0.0), "nothing": ([0.0] * 5, 0.0),
}


@pytest.fixture(scope="module")
def driven(planned):
    """Candidates 0 and 1 of the near-spot pairs (planned at 1.0 and 1.1 times the car's
    radius, steering limited to the car's) and the _SPEED_CASES paths (radius 4 m, wheelbase
    2.3 m): controls, and the env's bicycle driven by them open loop from v0. One compile."""
    import jax
    import jax.numpy as jnp

    from jaxpark.vehicle import VehicleState, bicycle_step, car_preset

    car = car_preset("default")
    cand, starts, radii = planned["cand"], planned["starts"], planned["radii"]
    near = np.concatenate(list(planned["rows"]["near"].values()))
    n_near = 2 * len(near)
    types = np.concatenate([cand.types[near, :2].reshape(-1, 5),
                            np.tile([rs.SEG_S, rs.SEG_L, rs.SEG_S, rs.SEG_S, rs.SEG_S], (len(_SPEED_CASES), 1))])
    lengths = np.concatenate([cand.lengths[near, :2].reshape(-1, 5), [c[0] for c in _SPEED_CASES.values()]])
    start = np.concatenate([np.repeat(starts[near], 2, 0), np.zeros((len(_SPEED_CASES), 3))])
    radius = np.r_[np.repeat(radii[near], 2), np.full(len(_SPEED_CASES), 4.0)]
    k_max = np.r_[np.full(n_near, 1 / float(car.min_turn_radius)), np.full(len(_SPEED_CASES), 0.25)]
    v0 = np.r_[np.zeros(n_near), [c[1] for c in _SPEED_CASES.values()]]

    @jax.jit
    def drive(start, types, lengths, radius, v0, k_max):
        ctl = rs.path_controls_jax(start, types, lengths, radius, car.wheelbase, V_MAX, A_MAX, DT, N_STEPS,
                                   v0=v0, max_curvature=k_max)

        def one(start, steer, accel, v0):
            def body(state, u):
                state = bicycle_step(car, state, jnp.stack([u[0] / car.max_steer, u[1] / A_MAX]), DT, V_MAX, A_MAX)
                return state, jnp.stack([state.x, state.y, state.yaw, state.v])

            state = VehicleState(start[0], start[1], start[2], v0, jnp.zeros((), jnp.float32))
            return jax.lax.scan(body, state, jnp.stack([steer, accel], -1))[1]

        return ctl, jax.vmap(one)(start, ctl.steer, ctl.accel, v0)

    out = drive(_f32(start)[0], jnp.asarray(types, jnp.int32), *_f32(lengths, radius, v0, k_max))
    ctl, traj = jax.tree_util.tree_map(np.asarray, out)
    near_rows = {scale: 2 * len(idx) * n + np.arange(2 * len(idx))
                 for n, (scale, idx) in enumerate(planned["rows"]["near"].items())}
    rows = {"near": near_rows,
            "speed": dict(zip(_SPEED_CASES, n_near + np.arange(len(_SPEED_CASES))))}
    valid = np.r_[cand.valid[near, :2].reshape(-1), np.ones(len(_SPEED_CASES), bool)]
    return dict(car=car, ctl=ctl, traj=traj, rows=rows, start=start, types=types, lengths=lengths,
                radius=radius, valid=valid, v0=v0)


def test_path_controls_respect_the_car_and_follow_the_path(driven):
    ctl, car, a = driven["ctl"], driven["car"], A_MAX * DT
    rows = np.concatenate(list(driven["rows"]["near"].values()))
    valid = driven["valid"][rows]
    length = np.abs(driven["lengths"][rows]).sum(-1)
    c = type(ctl)(*(v[rows] for v in ctl))
    assert c.speed.shape == c.steer.shape == c.s.shape == (len(rows), N_STEPS)
    assert c.pose.shape == (len(rows), N_STEPS, 3)
    assert c.feasible[valid].all()
    assert np.abs(c.speed).max() <= V_MAX * (1 + 1e-6)
    assert np.abs(c.accel).max() <= A_MAX * (1 + 1e-4)
    assert np.abs(c.steer).max() <= float(car.max_steer) * (1 + 1e-6)
    # The active steps are a prefix; they cover the path, by speed * dt a step.
    assert (c.active == (np.arange(N_STEPS) < c.n_active[:, None])).all()
    np.testing.assert_allclose(c.s[:, -1], length, rtol=1e-6)
    ds = np.diff(np.concatenate([np.zeros((len(rows), 1)), c.s], -1))
    np.testing.assert_allclose(ds, np.abs(c.speed) * DT, atol=2e-5)
    held = np.take_along_axis(c.steer, np.maximum(c.n_active - 1, 0)[:, None], 1)  # the last active steering
    assert (c.speed[~c.active] == 0).all()
    assert (np.broadcast_to(held, c.steer.shape)[~c.active] == c.steer[~c.active]).all()
    # Each step drives in the path's gear there, and ends at the path's pose.
    args = [driven[k][rows] for k in ("start", "types", "lengths", "radius")]
    _, gear, _ = _path_poses(*args, c.s - 0.5 * ds)
    assert (np.sign(c.speed) == gear)[c.active].all()
    pose, _, _ = _path_poses(*args, c.s)
    np.testing.assert_allclose(c.pose, pose, atol=1e-5)
    for i in np.nonzero(valid)[0]:
        speed = c.speed[i, : c.n_active[i]]
        # Gear changes at (near) rest: |speed| <= a / 2 on both sides; the end at a / 2.
        cusp = np.nonzero(np.sign(speed[1:]) != np.sign(speed[:-1]))[0]
        assert (np.abs(speed[cusp]) <= a / 2 + 1e-5).all() and (np.abs(speed[cusp + 1]) <= a / 2 + 1e-5).all()
        assert abs(speed[-1]) <= a / 2 + 1e-5
        # Time-optimal per gear run: within two steps of the continuous bang-bang bound.
        for run in np.split(np.abs(speed), cusp + 1):
            dist = run.sum() * DT
            t_min = dist / V_MAX + V_MAX / A_MAX if dist >= V_MAX**2 / A_MAX else 2 * math.sqrt(dist / A_MAX)
            assert len(run) * DT <= t_min + 2 * DT + 1e-6


def test_path_controls_drive_the_bicycle_to_the_goal(driven):
    """The env's bicycle, driven open loop by the controls, ends on the goal at standstill
    speed, on the goal's yaw; its position within the documented drift (under 1 cm when the
    path is planned 10 % wider than the car turns, up to ~0.2 m at the car's own radius)."""
    for scale, bound in ((1.0, 0.25), (1.1, 0.012)):
        rows = driven["rows"]["near"][scale]
        valid = driven["valid"][rows]
        ctl, traj = (type(driven["ctl"])(*(v[rows] for v in driven["ctl"])), driven["traj"][rows])
        end = traj[np.arange(len(rows)), ctl.n_active - 1]
        err = np.hypot(end[:, 0] - SPOT[0], end[:, 1] - SPOT[1])[valid]
        assert err.max() < bound, (scale, err.max())
        assert np.abs(_angle_diff(end[:, 2], SPOT[2]))[valid].max() < 1e-4
        assert np.abs(end[:, 3][valid]).max() <= A_MAX * DT / 2 + 1e-5
        # Along the way it stays as near the reference pose of each step.
        gap = np.hypot(traj[..., 0] - ctl.pose[..., 0], traj[..., 1] - ctl.pose[..., 1]).max(-1)[valid]
        assert gap.max() < bound
        if scale == 1.1:
            assert np.median(err) < 0.005


def test_path_controls_start_from_speed(driven):
    ctl, v0s = driven["ctl"], driven["v0"]
    a = A_MAX * DT
    row = driven["rows"]["speed"]
    for name in ("rest", "rolling", "flat out", "running start", "just against"):
        i = row[name]
        speed, v0 = ctl.speed[i], v0s[i]
        assert ctl.feasible[i] and abs(speed[0] - v0) <= a * (1 + 1e-5)
        np.testing.assert_allclose(ctl.accel[i], np.diff(np.r_[v0, speed]) / DT, atol=1e-4)
        assert np.abs(ctl.accel[i]).max() <= A_MAX * (1 + 1e-4)
        assert ctl.s[i, -1] == pytest.approx(11.0, abs=1e-5)
        # The bicycle starting at v0 ends on the path's end.
        end = driven["traj"][i, ctl.n_active[i] - 1]
        want = rs.path_end((0.0, 0.0, 0.0), _as_path(driven["types"][i], driven["lengths"][i]), 4.0)
        assert math.hypot(end[0] - want[0], end[1] - want[1]) < 0.1 and abs(_angle_diff(end[2], want[2])) < 1e-4
    assert ctl.n_active[row["running start"]] < ctl.n_active[row["rest"]]  # a running start saves time
    assert not ctl.feasible[row["against"]]  # moving the wrong way: it would leave the path
    assert not ctl.feasible[row["no room to stop"]]  # 0.3 m from 2.5 m/s
    assert not ctl.feasible[row["too long"]]  # 50 m take more than N_STEPS * DT = 16 s
    i = row["nothing"]
    assert ctl.n_active[i] == 0 and ctl.feasible[i] and not ctl.speed[i].any() and (ctl.pose[i] == 0).all()
