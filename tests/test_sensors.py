"""Sensors: LiDAR and occupancy grid against the NumPy reference; noise; what they see."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import casekit
import reference as ref
from jaxpark import sensors

N_RAYS, RANGE, B = 64, 10.0, 12
LOT = np.array([20.0, 20.0])


def _scene(rng, n_boxes=B):
    boxes = np.c_[rng.uniform(1, 19, (n_boxes, 2)), rng.uniform(-math.pi, math.pi, n_boxes),
                  rng.uniform(0.3, 4.5, n_boxes), rng.uniform(0.3, 2.0, n_boxes)]
    mask = rng.uniform(size=n_boxes) < 0.8
    return boxes.astype(np.float32), mask


@pytest.fixture(scope="module")
def lidar_many():
    """LiDAR vmapped over poses (one scene per pose)."""
    def one(x, y, yaw, boxes, mask, noise, key):
        return sensors.lidar(x, y, yaw, boxes, mask, jnp.asarray(LOT, jnp.float32), N_RAYS, RANGE, noise, key)
    return jax.jit(jax.vmap(one, in_axes=(0, 0, 0, 0, 0, None, 0)))


@pytest.fixture(scope="module")
def grid_many():
    def one(x, y, yaw, boxes, mask):
        return sensors.occupancy_grid(x, y, yaw, boxes, mask, jnp.asarray(LOT, jnp.float32), 16, 1.0)
    return jax.jit(jax.vmap(one))


@pytest.fixture(scope="module")
def scenes():
    rng = np.random.default_rng(11)
    n = 400
    boxes, masks = zip(*(_scene(rng) for _ in range(n)))
    boxes, masks = np.stack(boxes), np.stack(masks)
    poses = np.c_[rng.uniform(0.5, 19.5, (n, 2)), rng.uniform(-math.pi, math.pi, n)].astype(np.float32)
    keys = jax.random.split(jax.random.key(5), n)
    return poses, boxes, masks, keys


def _call(fn, poses, boxes, masks, noise, keys):
    f = lambda a: jnp.asarray(a)
    return np.asarray(fn(f(poses[:, 0]), f(poses[:, 1]), f(poses[:, 2]), f(boxes), f(masks), jnp.float32(noise), keys),
                      np.float64)


def _grazing(ox, oy, yaw, boxes, mask, tol=1e-3):
    """Rays that pass within ``tol`` of a box corner (their hit may flip in float32)."""
    ang = yaw + 2 * np.pi * np.arange(N_RAYS) / N_RAYS
    d = np.c_[np.cos(ang), np.sin(ang)]
    corners = ref.box_corners(boxes[mask].astype(np.float64)).reshape(-1, 2) - [ox, oy]
    if not len(corners):
        return np.zeros(N_RAYS, bool)
    along = d @ corners.T
    perp = np.abs(d[:, 0:1] * corners[None, :, 1] - d[:, 1:2] * corners[None, :, 0])
    return np.any((perp < tol) & (along > 0), axis=1)


def test_lidar_matches_reference(lidar_many, scenes):
    poses, boxes, masks, keys = scenes
    got = _call(lidar_many, poses, boxes, masks, 0.0, keys)
    assert got.shape == (len(poses), N_RAYS)
    n_checked = n_hits = 0
    for i in range(len(poses)):
        p = poses[i].astype(np.float64)
        want = ref.lidar(p[0], p[1], p[2], boxes[i].astype(np.float64), masks[i], LOT, N_RAYS, RANGE)
        ok = ~_grazing(p[0], p[1], p[2], boxes[i], masks[i])
        np.testing.assert_allclose(got[i][ok], want[ok], atol=1e-4, err_msg=f"pose {i}: {p}")
        n_checked += ok.sum()
        n_hits += (want[ok] < RANGE).sum()
    assert n_checked > 0.95 * len(poses) * N_RAYS
    assert 0.3 * n_checked < n_hits < n_checked            # real hits and real misses


def test_lidar_rays_that_hit_nothing_read_the_range(lidar_many, scenes):
    """In a big empty lot every ray that doesn't reach a wall reads exactly the range."""
    poses, boxes, masks, keys = scenes
    fn = jax.jit(jax.vmap(lambda x, y, yaw, key: sensors.lidar(x, y, yaw, jnp.zeros((1, 5)), jnp.zeros((1,), bool),
                                                                jnp.array([100.0, 100.0]), N_RAYS, RANGE, 0.05, key)))
    got = np.asarray(fn(jnp.asarray(poses[:, 0] + 40), jnp.asarray(poses[:, 1] + 40), jnp.asarray(poses[:, 2]), keys))
    np.testing.assert_array_equal(got, RANGE)


_lidar1 = jax.jit(sensors.lidar, static_argnums=(6,))
_grid1 = jax.jit(sensors.occupancy_grid, static_argnums=(6,))


def test_lidar_ray_directions():
    """Ray i points at yaw + 2 pi i / n: a wall 3 m ahead is read by ray 0, 3 m to the left by n/4."""
    key = jax.random.key(0)
    lot = jnp.array([20.0, 20.0])
    yaw = 0.4
    r = np.asarray(_lidar1(jnp.float32(10.0), jnp.float32(10.0), jnp.float32(yaw), jnp.zeros((1, 5)),
                                 jnp.zeros((1,), bool), lot, N_RAYS, 20.0, 0.0, key), np.float64)
    want = ref.lidar(10.0, 10.0, yaw, np.zeros((0, 5)), np.zeros(0, bool), np.array([20.0, 20.0]), N_RAYS, 20.0)
    np.testing.assert_allclose(r, want, atol=1e-4)
    box = lambda x, y: jnp.array([[x, y, 0.0, 1.0, 1.0]], jnp.float32)
    one = jnp.ones((1,), bool)
    r = np.asarray(_lidar1(jnp.float32(5.0), jnp.float32(5.0), jnp.float32(0.0), box(8.5, 5.0), one, lot,
                                 N_RAYS, RANGE, 0.0, key))
    assert r[0] == pytest.approx(3.0, abs=1e-5)
    r = np.asarray(_lidar1(jnp.float32(5.0), jnp.float32(5.0), jnp.float32(0.0), box(5.0, 8.5), one, lot,
                                 N_RAYS, RANGE, 0.0, key))
    assert r[N_RAYS // 4] == pytest.approx(3.0, abs=1e-5)
    assert r[3 * N_RAYS // 4] == pytest.approx(5.0, abs=1e-5)      # the wall behind, to the right


def test_lidar_noise_statistics(lidar_many, scenes):
    poses, boxes, masks, keys = scenes
    clean = _call(lidar_many, poses, boxes, masks, 0.0, keys)
    noisy = _call(lidar_many, poses, boxes, masks, 0.05, keys)
    miss = clean >= RANGE
    assert miss.sum() > 1000
    np.testing.assert_array_equal(noisy[miss], RANGE)             # no noise on misses
    mid = (clean > 0.5) & (clean < RANGE - 0.5)                    # away from the clipping
    diff = (noisy - clean)[mid]
    assert diff.size > 5000
    assert abs(diff.mean()) < 0.003
    assert diff.std() == pytest.approx(0.05, rel=0.05)
    assert np.all(noisy >= 0) and np.all(noisy <= RANGE)
    # the same key gives the same noise; another key independent noise of the same law
    again = _call(lidar_many, poses, boxes, masks, 0.05, keys)
    np.testing.assert_array_equal(noisy, again)
    other_keys = jax.random.split(jax.random.key(6), len(poses))
    other = _call(lidar_many, poses, boxes, masks, 0.05, other_keys)
    np.testing.assert_array_equal(other[miss], RANGE)
    diff2 = (other - clean)[mid]
    assert np.mean(diff2 != diff) > 0.99
    assert diff2.std() == pytest.approx(0.05, rel=0.05)
    assert abs(np.corrcoef(diff, diff2)[0, 1]) < 0.05
    # and the noise of neighbouring rays of one scan is independent too
    per_scan = np.where(mid, noisy - clean, np.nan)
    a, b = per_scan[:, :-1].ravel(), per_scan[:, 1:].ravel()
    both = np.isfinite(a) & np.isfinite(b)
    assert abs(np.corrcoef(a[both], b[both])[0, 1]) < 0.05


def test_occupancy_grid_matches_reference(grid_many, scenes):
    poses, boxes, masks, _ = scenes
    f = jnp.asarray
    got = np.asarray(grid_many(f(poses[:, 0]), f(poses[:, 1]), f(poses[:, 2]), f(boxes), f(masks)))
    assert got.shape == (len(poses), 16, 16)
    assert set(np.unique(got)) <= {0.0, 1.0}
    bad = 0
    for i in range(len(poses)):
        p = poses[i].astype(np.float64)
        want = ref.occupancy_grid(p[0], p[1], p[2], boxes[i].astype(np.float64), masks[i], LOT, 16, 1.0)
        bad += int(np.sum(want != got[i]))
    # cell centres lying within float32 rounding of a box edge may flip; allow a handful
    assert bad <= 5, bad
    assert 0.1 < got.mean() < 0.9


def test_occupancy_grid_orientation():
    """Cell ``(i, j)`` is ``i`` forward, ``j`` left, centres at ``(k - 7.5)`` m: a 1.5 m box 5 m
    straight ahead fills exactly rows 12-13 of the centre columns 7-8; one 4 m to the left exactly
    columns 11-12 of the centre rows. (1.5 m boxes keep every cell centre clear of their edges.)"""
    lot = jnp.array([40.0, 40.0])
    one = jnp.ones((1,), bool)
    yaw = 0.7

    def grid_with(fwd, left):
        x = 20.0 + fwd * math.cos(yaw) - left * math.sin(yaw)
        y = 20.0 + fwd * math.sin(yaw) + left * math.cos(yaw)
        box = jnp.array([[x, y, yaw, 1.5, 1.5]], jnp.float32)
        return np.asarray(_grid1(jnp.float32(20.0), jnp.float32(20.0), jnp.float32(yaw), box, one, lot, 16, 1.0))

    want = np.zeros((16, 16))
    want[12:14, 7:9] = 1.0
    np.testing.assert_array_equal(grid_with(5.0, 0.0), want)
    want = np.zeros((16, 16))
    want[7:9, 11:13] = 1.0
    np.testing.assert_array_equal(grid_with(0.0, 4.0), want)
    want = np.zeros((16, 16))
    want[7:9, 3:5] = 1.0                                           # 4 m to the right
    np.testing.assert_array_equal(grid_with(0.0, -4.0), want)
    # Outside the lot counts as occupied: at (3, 3) facing +x in a 20 m lot, cell centres at
    # 3 + k - 7.5 m are outside exactly for k <= 4 (behind, i) and k <= 4 (to the right, j).
    grid = np.asarray(_grid1(jnp.float32(3.0), jnp.float32(3.0), jnp.float32(0.0), jnp.zeros((1, 5)), ~one,
                             jnp.array([20.0, 20.0]), 16, 1.0))
    i, j = np.meshgrid(np.arange(16), np.arange(16), indexing="ij")
    np.testing.assert_array_equal(grid, ((i <= 4) | (j <= 4)).astype(np.float32))


# ----------------------------------------------------------------------------------------------
# Through the environment: walls, static and moving boxes are all seen.

def test_env_sensors_see_walls_static_and_moving(tmp_path, perp_env):
    spot = {"x": 10.0, "y": 2.5, "yaw": 1.5708, "length": 4.0, "width": 2.0}
    # Car at rear axle (4, 8) heading +x: footprint centre (4.635, 8). A moving box straight
    # ahead, a static box straight behind, the left wall far.
    cx = 4.0 + 0.5 * 3.57 - 0.55
    case = casekit.case_dict(
        start={"x": 4.0, "y": 8.0, "yaw": 0.0}, spot=spot,
        obstacles=[{"x": cx - 5.0, "y": 8.0, "yaw": 0.0, "length": 1.0, "width": 1.0}],
        moving=[{"x": cx + 4.5, "y": 8.0, "yaw": 0.0, "length": 1.0, "width": 1.0, "vx": 0.0, "vy": 0.5}])
    case = casekit.load_one(tmp_path, case)
    s = perp_env.reset_to(case, jax.random.key(0))
    lidar = np.asarray(s.info["lidar"], np.float64)
    R = perp_env.params.n_rays
    assert lidar[0] == pytest.approx(4.0, abs=1e-4)            # moving box ahead, its face at 4 m
    assert lidar[R // 2] == pytest.approx(4.5, abs=1e-4)       # static box behind (cx - 4.5)
    assert lidar[3 * R // 4] == pytest.approx(8.0, abs=1e-4)   # bottom wall on the right
    assert lidar[R // 4] == pytest.approx(10.0)                 # top wall 12 m away: out of range
    np.testing.assert_allclose(np.asarray(s.obs[9:9 + R]), lidar / 10.0, atol=1e-6)
    grid = np.asarray(s.obs[9 + R:]).reshape(16, 16)
    want = ref.sensors(ref.RefParams(), ref.ref_case(case), 4.0, 8.0, 0.0, ref.ref_case(case).moving)[1]
    np.testing.assert_array_equal(grid, want)
    assert grid[8 + 4, 7] == 1.0 or grid[8 + 4, 8] == 1.0    # the moving box, 4.5 m ahead
    # The moving box walks away (vy = 0.5): after a few steps ray 0 no longer sees it.
    for _ in range(25):
        s = perp_env.step(s, jnp.zeros(2))
    lidar2 = np.asarray(s.info["lidar"], np.float64)
    assert lidar2[0] > 9.0
    m = ref.move_obstacles(ref.ref_case(case).moving, LOT)
    for _ in range(24):
        m = ref.move_obstacles(m, LOT)
    want = ref.sensors(ref.RefParams(), ref.ref_case(case), 4.0, 8.0, 0.0, m)[0]
    np.testing.assert_allclose(lidar2, want, atol=1e-4)
