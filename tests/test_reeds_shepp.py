"""Tests for jaxpark.reeds_shepp (NumPy only; OMPL as the reference when installed)."""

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
    assert set(np.unique(direction)) <= {-1.0, 1.0}
    assert np.all(np.isclose(np.abs(curvature), 0.0) | np.isclose(np.abs(curvature), 1 / radius))
    if m == 1:
        return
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
    with pytest.raises(ValueError):
        rs.shortest_path(bad, (1.0, 1.0, 1.0), 4.0)


def test_invalid_arguments():
    with pytest.raises(ValueError):
        rs.shortest_path((0, 0, 0), (1, 1, 0), 0.0)
    with pytest.raises(ValueError):
        rs.shortest_length(np.zeros((3, 2)), np.zeros((3, 2)), 1.0)
    with pytest.raises(ValueError):
        rs.sample_path((0, 0, 0), rs.shortest_path((0, 0, 0), (1, 1, 0), 1.0), 1.0, 0.0)


def test_jax_shortest_length_matches_numpy_and_jits_and_vmaps():
    import jax
    import jax.numpy as jnp

    starts, goals = _random_pairs(3000, 11)
    near = goals[:1000] + np.random.default_rng(12).normal(0.0, [0.3, 0.3, 0.2], (1000, 3))
    starts = np.concatenate([starts, near])
    goals = np.concatenate([goals, goals[:1000]])
    want = rs.shortest_length(starts, goals, 4.5)
    got = jax.jit(rs.shortest_length_jax)(jnp.asarray(starts, jnp.float32), jnp.asarray(goals, jnp.float32), 4.5)
    assert got.shape == want.shape and got.dtype == jnp.float32
    np.testing.assert_allclose(np.asarray(got), want, rtol=1e-3, atol=1e-4)
    one = jax.vmap(rs.shortest_length_jax, in_axes=(0, None, None))(jnp.asarray(starts[:5], jnp.float32),
                                                                  jnp.asarray(goals[0], jnp.float32), 2.0)
    np.testing.assert_allclose(np.asarray(one), rs.shortest_length(starts[:5], goals[0], 2.0), rtol=1e-3, atol=1e-4)
    assert float(rs.shortest_length_jax(jnp.zeros(3), jnp.zeros(3), 4.5)) == pytest.approx(0.0, abs=1e-6)
