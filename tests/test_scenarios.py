"""Scenario generators (DESIGN §3): 10 000 lots each, all valid, checked with one vmap."""

import math

import jax
import numpy as np
import pytest

import jaxpark
import reference as ref
from jaxpark.scenarios import CAPACITY, SCENARIOS

CAR_LENGTH = 3.57


def _first_bad(valid):
    for k, v in valid.items():
        bad = np.flatnonzero(~np.asarray(v))
        if bad.size:
            return f"{bad.size} lots fail {k}, e.g. lot {bad[0]}"
    return None


@pytest.mark.parametrize("name", SCENARIOS)
def test_every_sampled_lot_is_valid(sampled_lots, name):
    cases, valid, _, _ = sampled_lots(name)
    assert cases.start.shape == (10_000, 3)
    assert cases.obstacles.shape[1:] == (CAPACITY[name][0], 5)
    assert _first_bad(valid) is None, _first_bad(valid)
    # the spot is the paper's 4 x 2 rectangle and the car fits it
    np.testing.assert_allclose(cases.spot[:, 3:], np.broadcast_to([4.0, 2.0], cases.spot[:, 3:].shape))
    assert np.all(np.isfinite(cases.start)) and np.all(np.isfinite(cases.obstacles))
    # lots are not empty: the neighbours are there most of the time, and their number varies
    n_obstacles = cases.obstacle_mask.sum(axis=1)
    assert n_obstacles.mean() > 3 and len(np.unique(n_obstacles)) >= 5
    # masked-out slots are not counted: every real box lies inside the lot
    corners = ref.box_corners(cases.obstacles.astype(np.float64))[cases.obstacle_mask]
    assert corners.min() >= -1e-4 and corners.max() <= 20.0 + 1e-4
    # spots on every side of the lot (random rotation / mirroring)
    assert len(np.unique(np.round(np.mod(cases.spot[:, 2], 2 * np.pi) / (np.pi / 2)) % 4)) == 4


def test_spot_and_start_independent_check_on_a_sample(sampled_lots):
    """The float64 reference agrees with the vectorised check on a few hundred lots."""
    for name in SCENARIOS:
        cases, _, _, _ = sampled_lots(name)
        for i in range(0, 10_000, 50):
            rc = ref.ref_case(jax.tree_util.tree_map(lambda a: a[i], cases))
            corners = rc.car.body_corners(*rc.start)
            assert ref.wall_margin(corners[None], 20.0, 20.0) >= -1e-5, (name, i)
            foot = rc.car.footprint(*rc.start)
            if len(rc.obstacles):
                assert ref.overlap_depth(foot[None], rc.obstacles).max() <= 1e-5, (name, i)
                assert ref.overlap_depth(rc.spot[None], rc.obstacles).max() <= 1e-5, (name, i)
            if len(rc.moving):
                assert ref.overlap_depth(foot[None], rc.moving[:, :5]).max() <= 1e-5, (name, i)


def test_perpendicular_neighbours_in_adjacent_bays(sampled_lots):
    """DESIGN §3 (and the scenarios docstring): neighbour cars in the bays next to the spot,
    parallel to it, with a 2.2-2.8 m gap between their facing sides around the 2 m spot."""
    cases, _, _, _ = sampled_lots("perpendicular")
    spot = cases.spot.astype(np.float64)
    boxes = cases.obstacles.astype(np.float64)
    c, s = np.cos(spot[:, 2])[:, None, None], np.sin(spot[:, 2])[:, None, None]
    corners = ref.box_corners(boxes)                              # [N, B, 4, 2]
    rx, ry = corners[..., 0] - spot[:, None, None, 0], corners[..., 1] - spot[:, None, None, 1]
    u, w = rx * c + ry * s, -rx * s + ry * c                      # along / across the spot
    cu, cw = u.mean(-1), w.mean(-1)
    turn = np.abs(np.angle(np.exp(2j * (boxes[..., 2] - spot[:, None, 2])))) / 2   # mod pi
    row = cases.obstacle_mask & (np.abs(cu) < 1.5)                # the spot's own row of bays
    assert np.all(turn[row] <= np.radians(2.0) + 1e-4)            # parked parallel to the spot
    left = np.where(row & (cw > 0), w.min(-1), np.inf).min(-1)    # facing side of the nearest
    right = np.where(row & (cw < 0), -w.max(-1), np.inf).min(-1)
    assert np.all(np.minimum(left, right) >= 1.0 - 1e-4)          # none reaches into the spot
    # The adjacent bay's car faces the spot within 1.5 m; the next bay's is a whole bay further
    # (2.5 m or more), so "adjacent" is unambiguous.
    near_l, near_r = left < 2.0, right < 2.0
    assert not np.any((left >= 1.6) & (left < 3.4)) and not np.any((right >= 1.6) & (right < 3.4))
    assert (near_l | near_r).mean() > 0.9                         # a neighbour next to nearly every spot
    both = near_l & near_r
    assert both.mean() > 0.6
    gap = (left + right)[both]
    # 2.2-2.8 m between the facing sides of straight-parked neighbours; each may be turned by
    # up to 2 degrees, which brings a corner in by half its length times sin(2 deg).
    length = np.where(row, boxes[..., 3], 0.0).max(-1)[both]
    slack = length * math.sin(math.radians(2.0)) + 1e-4
    assert np.all(gap >= 2.2 - slack) and np.all(gap <= 2.8 + 1e-4), (gap.min(), gap.max())
    assert gap.min() < 2.3 and gap.max() > 2.7                    # the whole range is drawn


def _curb_gaps(cases):
    """Free length along the curb between the spot's nearest neighbours (facing ends).

    Works in the spot frame: boxes whose centre lies within 1.2 m of the spot's axis line are the
    curb row; the gap ahead is the smallest along-coordinate of their corners beyond the spot
    centre, the gap behind likewise; returns (ahead, behind) distances from the spot centre.
    """
    spot = cases.spot.astype(np.float64)
    boxes = cases.obstacles.astype(np.float64)
    mask = cases.obstacle_mask
    c, s = np.cos(spot[:, 2])[:, None, None], np.sin(spot[:, 2])[:, None, None]
    corners = ref.box_corners(boxes)                              # [N, B, 4, 2]
    rx, ry = corners[..., 0] - spot[:, None, None, 0], corners[..., 1] - spot[:, None, None, 1]
    u, w = rx * c + ry * s, -rx * s + ry * c
    cu = u.mean(-1)
    cw = w.mean(-1)
    row = mask & (np.abs(cw) < 1.2)
    ahead = np.where(row & (cu > 0), u.min(-1), np.inf).min(-1)
    behind = np.where(row & (cu < 0), -u.max(-1), np.inf).min(-1)
    return ahead, behind


def _parallel_gaps(sampled_lots):
    cases, _, _, _ = sampled_lots("parallel")
    ahead, behind = _curb_gaps(cases)
    both = np.isfinite(ahead) & np.isfinite(behind)
    assert both.mean() > 0.5
    ahead, behind = ahead[both], behind[both]
    gap = (ahead + behind) / CAR_LENGTH
    # nearest neighbours sit symmetrically around the spot; a missing one makes a larger gap,
    # so the lower bound holds for every lot and the upper bound where both are the nearest
    nearest = np.abs(ahead - behind) < 0.5
    assert nearest.mean() > 0.5
    return gap, nearest, ahead, behind


def test_parallel_gap_at_most_1_6_car_lengths(sampled_lots):
    gap, nearest, ahead, behind = _parallel_gaps(sampled_lots)
    assert gap[nearest].max() <= 1.6, f"largest gap {gap[nearest].max():.4f} car lengths"
    # the gap really spans the range (not a constant)
    assert gap[nearest].min() < 1.40 and gap[nearest].max() > 1.55
    # the neighbours leave the spot itself free along the curb
    assert np.all(ahead >= 2.0 - 1e-4) and np.all(behind >= 2.0 - 1e-4)


def test_parallel_gap_at_least_1_35_car_lengths(sampled_lots):
    """DESIGN §3: the gap between the facing ends of the neighbours is >= 1.35 car lengths,
    measured on the neighbours' real (slightly rotated) footprints."""
    gap, _, _, _ = _parallel_gaps(sampled_lots)
    short = gap < 1.35
    assert not short.any(), (f"{short.sum()} of {gap.size} lots have a gap below 1.35 car lengths; smallest "
                             f"{gap.min():.4f} car lengths ({gap.min() * CAR_LENGTH:.3f} m < {1.35 * CAR_LENGTH:.3f} m)")


def test_moving_obstacles_only_in_mixed(sampled_lots):
    for name in ("perpendicular", "parallel"):
        cases, _, _, _ = sampled_lots(name)
        assert not np.any(cases.moving_mask), name
    cases, _, _, _ = sampled_lots("mixed")
    mm = cases.moving_mask
    assert 0.05 < mm.any(axis=1).mean() < 0.9            # "now and then"
    speed = np.hypot(cases.moving[..., 5], cases.moving[..., 6])[mm]
    assert speed.min() >= 0.4 - 1e-5 and speed.max() <= 1.2 + 1e-5
    assert speed.min() < 0.5 and speed.max() > 1.1
    size = cases.moving[..., 3:5][mm]
    assert size.min() >= 0.3 and size.max() <= 1.0          # pedestrian-sized


def test_mixed_has_pillars_and_varied_starts(sampled_lots):
    cases, _, _, _ = sampled_lots("mixed")
    small = (cases.obstacles[..., 3] < 0.9) & cases.obstacle_mask
    assert small.any(axis=1).mean() > 0.5                   # pillars / cones
    yaw = cases.start[:, 2]
    assert np.histogram(yaw, bins=8, range=(-math.pi, math.pi))[0].min() > 500


def test_determinism_per_key(sampled_lots):
    for name in SCENARIOS:
        cases, _, again, keys = sampled_lots(name)
        for a, b in zip(jax.tree_util.tree_leaves(cases), jax.tree_util.tree_leaves(again)):
            np.testing.assert_array_equal(a, b)
        assert len(np.unique(cases.start.round(5), axis=0)) == 10_000
        # a different key gives a different lot
        assert not np.allclose(cases.spot[0], cases.spot[1])
    # sample_cases(name, n, seed) names the cases and draws them from split(key(seed), n)
    a = jaxpark.sample_cases("parallel", 3, seed=4)
    assert [c.name for c in a] == ["para-000", "para-001", "para-002"]
    assert all(c.scenario == "parallel" for c in a)
    assert len({tuple(np.asarray(c.spot).round(5)) for c in a}) == 3
