"""Dense LiDAR scans and how the observation reduces them (EnvConfig.lidar_rays / lidar_reduce)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import casekit
import jaxpark
from jaxpark.env import reduce_scan

def _reference_reduce(ranges: np.ndarray, n: int, how: str) -> np.ndarray:
    """Observed ray i from a scan of k * n rays, written out ray by ray."""
    k = len(ranges) // n
    if how == "subsample":
        return np.array([ranges[i * k] for i in range(n)])
    return np.array([min(ranges[(i * k + j) % len(ranges)] for j in range(-(k // 2), (k - 1) // 2 + 1))
                     for i in range(n)])


@pytest.mark.parametrize("k", [1, 2, 3, 4, 8])
@pytest.mark.parametrize("how", ["subsample", "min"])
def test_reduce_scan_matches_a_ray_by_ray_reference(k, how):
    n = 8
    ranges = np.random.default_rng(k).uniform(0.1, 10.0, n * k).astype(np.float32)
    got = np.asarray(reduce_scan(jnp.asarray(ranges), n, how))
    np.testing.assert_array_equal(got, _reference_reduce(ranges, n, how))
    # batched scans reduce row by row
    batch = np.stack([ranges, ranges[::-1]])
    np.testing.assert_array_equal(np.asarray(reduce_scan(jnp.asarray(batch), n, how))[1],
                                  _reference_reduce(ranges[::-1], n, how))


def test_min_reduction_shows_a_pole_between_the_observed_rays(tmp_path):
    case = casekit.thin_pole_case(tmp_path)
    common = dict(lidar_noise=0.0, n_rays=8, grid_size=1)
    sparse = jaxpark.make("perpendicular", **common)
    sub = jaxpark.make("perpendicular", lidar_rays=128, **common)
    near = jaxpark.make("perpendicular", lidar_rays=128, lidar_reduce="min", **common)
    head, rays = 9, slice(9, 17)
    a, b, c = (env.reset_to(case, jax.random.key(0)) for env in (sparse, sub, near))
    assert sparse.obs_dim == sub.obs_dim == near.obs_dim == 18
    assert b.info["lidar"].shape == c.info["lidar"].shape == (128,)
    # subsampling keeps the sparse directions exactly; none sees the pole (all read >= 3.8 m)
    np.testing.assert_allclose(np.asarray(b.obs), np.asarray(a.obs), atol=1e-6)
    assert float(jnp.min(a.obs[rays])) * 10.0 > 3.8
    # the sector minimum does: the front-left ray reads the pole, 1.3-1.6 m from the car's centre
    # plus the front overhang, and no observed ray reads farther than the subsampled one
    seen = np.asarray(c.obs[rays]) * 10.0
    assert seen.min() < 4.0 and seen.argmin() in (0, 1)
    assert np.all(seen <= np.asarray(b.obs[rays]) * 10.0 + 1e-5)
    np.testing.assert_allclose(np.asarray(c.obs[:head]), np.asarray(a.obs[:head]), atol=1e-6)


def test_lidar_rays_alone_makes_a_dense_scan_and_the_larger_of_two_wins(tmp_path):
    case = casekit.thin_pole_case(tmp_path)
    common = dict(n_rays=8, grid_size=1, lidar_noise=0.0)
    dense = jaxpark.make("perpendicular", lidar_rays=32, **common).reset_to(case, jax.random.key(0))
    sparse = jaxpark.make("perpendicular", **common).reset_to(case, jax.random.key(0))
    scan, rays = np.asarray(dense.info["lidar"]), np.asarray(sparse.info["lidar"])
    assert scan.shape == (32,) and rays.shape == (8,)
    # every 4th ray of the dense scan is the 8-ray scan's ray, exactly (the same directions)
    np.testing.assert_array_equal(scan[::4], rays)
    np.testing.assert_array_equal(np.asarray(dense.obs), np.asarray(sparse.obs))   # subsample is the default
    assert len(np.unique(scan)) > 8 and np.any(scan[1::4] != scan[::4])            # the others are rays of their own
    both = jaxpark.make("perpendicular", n_rays=8, grid_size=1, lidar_rays=16, shield=True, shield_rays=64)
    assert both.params.scan_rays == 64


def test_the_shield_checks_its_own_rays_of_a_denser_scan(tmp_path):
    """Full throttle at the pole: a shield on 8 of 128 rays misses it, one on all 128 stops."""
    case = casekit.thin_pole_case(tmp_path)
    outcome = {}
    for shield_rays in (0, 128):
        env = jaxpark.make("perpendicular", lidar_noise=0.0, n_rays=8, grid_size=1, lidar_rays=128,
                           lidar_reduce="min", shield=True, shield_rays=shield_rays)
        assert env.params.scan_rays == 128 and env.params.shield_scan == max(8, shield_rays)
        outcome[shield_rays] = casekit.collides_at_full_throttle(env, case)
    assert outcome == {0: True, 128: False}


@pytest.mark.parametrize("bad, match", [
    (dict(lidar_rays=-8), "lidar_rays"),
    (dict(lidar_rays=40), "lidar_rays"),
    (dict(lidar_reduce="mean"), "lidar_reduce must be one of subsample, min"),
    (dict(lidar_rays=96, shield=True, shield_rays=64), "multiple of shield_rays"),
])
def test_bad_dense_scan_options_raise(bad, match):
    with pytest.raises(ValueError, match=match):
        jaxpark.make("mixed", n_rays=32, **bad)
