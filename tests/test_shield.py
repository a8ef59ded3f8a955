"""The LiDAR safety shield (jaxpark.shield) and its wiring into the env and rollouts."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import casekit
import jaxpark
from jaxpark import shield
from jaxpark.decisions import make_rollout
from jaxpark.pedestrians import Pedestrians
from jaxpark.vehicle import VehicleState, bicycle_step, car_preset

CAR = car_preset("default")
LIMITS = dict(lidar_range=10.0, max_speed=2.5, max_accel=2.0, dt=0.1)


def test_arc_poses_match_the_bicycle_model():
    """The closed-form arc is where the rear axle goes under a held steering angle (the model's
    Euler steps converge to it; 1 ms steps here)."""
    for steer in (0.0, 0.3, -0.45):
        for v in (1.5, -1.0):
            st = VehicleState(*(jnp.float32(0.0),) * 5)
            st = st.replace(v=jnp.float32(v))
            action = jnp.array([steer / float(CAR.max_steer), 0.0])
            s = 0.0
            for _ in range(400):
                st = bicycle_step(CAR, st, action, 0.001, 2.5, 2.0)
                s += v * 0.001
            x, y, yaw = shield._arc_poses(math.tan(steer) / float(CAR.wheelbase), jnp.float32(s))
            np.testing.assert_allclose([x, y, yaw], [st.x, st.y, st.yaw], atol=3e-4)


def test_predicted_travel_is_the_held_steps_then_a_full_brake():
    dist, v_end = shield.predicted_travel(jnp.float32(1.0), 1.0, 2.5, 2.0, 0.1, repeat=2)
    # speeds 1.2 then 1.4 m/s over 0.1 s each, then 1.4**2 / (2 * 2) m of braking
    np.testing.assert_allclose(dist, [0.12, 0.26, 0.26 + 1.4 ** 2 / 4.0], atol=1e-6)
    assert float(v_end) == pytest.approx(1.4)
    dist, _ = shield.predicted_travel(jnp.float32(-2.5), -1.0, 2.5, 2.0, 0.1, repeat=1)   # clipped at -2.5
    np.testing.assert_allclose(dist, [-0.25, -0.25 - 2.5 ** 2 / 4.0], atol=1e-6)
    assert float(shield.brake_throttle(jnp.float32(0.1), 2.0, 0.1)) == pytest.approx(-0.5)
    assert float(shield.brake_throttle(jnp.float32(-2.0), 2.0, 0.1)) == 1.0
    # held for two steps: 0.3 m/s -> 0.15 -> 0, not 0.3 -> 0 -> -0.3
    assert float(shield.brake_throttle(jnp.float32(0.3), 2.0, 0.1, repeat=2)) == pytest.approx(-0.75)


def _ranges_with(n_rays, ray, distance):
    """All rays free (10 m) but ``ray``, which returns at ``distance`` metres."""
    return jnp.full((n_rays,), 10.0).at[ray].set(distance)


def test_brakes_before_a_return_ahead_and_lets_the_car_back_away():
    half = 0.5 * float(CAR.length)
    ahead = _ranges_with(32, 0, half + 1.0)              # an obstacle 1 m in front of the bumper
    go = jnp.array([0.0, 1.0])
    out, hit = shield.shield_action(CAR, jnp.float32(2.0), ahead, go, margin=0.03, **LIMITS)
    assert bool(hit) and float(out[0]) == 0.0 and float(out[1]) == -1.0      # 2 m/s needs 1 m to stop
    out, hit = shield.shield_action(CAR, jnp.float32(0.5), ahead, go, margin=0.03, **LIMITS)
    assert not bool(hit) and np.allclose(out, go)                             # slow enough to stop in time
    back = jnp.array([0.3, -1.0])
    out, hit = shield.shield_action(CAR, jnp.float32(-1.0), ahead, back, margin=0.03, **LIMITS)
    assert not bool(hit) and np.allclose(out, back)                           # backing away from it is fine
    # Standing 0.1 m in front of something behind: two steps of full reverse (0.06 m) and the
    # brake from 0.4 m/s (0.04 m) would touch it, so the throttle becomes 0; one step would not.
    behind = _ranges_with(32, 16, half + 0.1)
    reverse = jnp.array([0.0, -1.0])
    out, hit = shield.shield_action(CAR, jnp.float32(0.0), behind, reverse, margin=0.03, repeat=2, **LIMITS)
    assert bool(hit) and float(out[1]) == 0.0
    _, hit = shield.shield_action(CAR, jnp.float32(0.0), behind, reverse, margin=0.03, repeat=1, **LIMITS)
    assert not bool(hit)
    free = jnp.full((32,), 10.0)
    _, hit = shield.shield_action(CAR, jnp.float32(2.5), free, go, margin=0.03, **LIMITS)
    assert not bool(hit)                                                      # nothing seen, nothing to do


def test_a_close_neighbour_beside_the_car_does_not_block_driving_along_it():
    """Parking between neighbours: a return 5 cm beside the door stays 5 cm away when the car
    drives straight, so the shield lets it; steering into it is braked."""
    side = _ranges_with(32, 8, 0.5 * float(CAR.width) + 0.05)                 # ray 8 points left
    out, hit = shield.shield_action(CAR, jnp.float32(1.0), side, jnp.array([0.0, 0.5]), margin=0.03, **LIMITS)
    assert not bool(hit) and float(out[1]) == 0.5
    _, hit = shield.shield_action(CAR, jnp.float32(1.0), side, jnp.array([1.0, 0.5]), margin=0.03, **LIMITS)
    assert bool(hit)
    # a NaN steering survives for the simulator to count (braked or not)
    out, _ = shield.shield_action(CAR, jnp.float32(2.0), _ranges_with(32, 0, 2.8), jnp.array([jnp.nan, 1.0]),
                                  margin=0.03, **LIMITS)
    assert math.isnan(float(out[0])) and float(out[1]) == -1.0


def test_a_braked_car_cannot_swerve_into_what_it_is_stopping_for():
    """At 2 m/s, a return 0.46 m ahead of the bumper and 0.28 m right of the car's side: braking
    straight stops ~1 m on, clear of it; braking on full right lock swings the nose into it. The
    brake then keeps the current steering (straight), not the commanded one."""
    n = 360
    ranges = _ranges_with(n, n - 26, 2.5)                       # ray at -26 degrees, 2.5 m
    hard_right = jnp.array([-1.0, 1.0])
    kw = dict(margin=0.03, **LIMITS)
    out, hit = shield.shield_action(CAR, jnp.float32(2.0), ranges, hard_right, steer=jnp.float32(0.0), **kw)
    assert bool(hit) and np.allclose(out, [0.0, -1.0])
    out, _ = shield.shield_action(CAR, jnp.float32(2.0), ranges, hard_right, **kw)     # no current steer given
    assert np.allclose(out, [-1.0, -1.0])
    # A return straight ahead 1.2 m from the bumper: driving on at full throttle would reach it,
    # braking straight would not, so the commanded straight steering is kept (not the current lock).
    ahead = _ranges_with(n, 0, 0.5 * float(CAR.length) + 1.2)
    out, hit = shield.shield_action(CAR, jnp.float32(2.0), ahead, jnp.array([0.0, 1.0]), steer=jnp.float32(-1.0), **kw)
    assert bool(hit) and np.allclose(out, [0.0, -1.0])


def test_gap_widens_each_return_by_the_angle_to_its_neighbours():
    """A return ahead, 0.12 m beside the path a straight drive sweeps (ray 2, range 2.44 m):
    missed as a point, caught when it covers the half-angle to the next rays (2.44 m x
    sin(pi / 32) = 0.24 m)."""
    n = 32
    r = (0.5 * float(CAR.width) + 0.12) / math.sin(2 * 2 * math.pi / n)
    ranges = _ranges_with(n, 2, r)
    kw = dict(margin=0.0, **LIMITS)
    _, hit = shield.shield_action(CAR, jnp.float32(2.0), ranges, jnp.array([0.0, 0.0]), gap=0.0, **kw)
    assert not bool(hit)
    _, hit = shield.shield_action(CAR, jnp.float32(2.0), ranges, jnp.array([0.0, 0.0]), gap=1.0, **kw)
    assert bool(hit)


def _toward_wall_case():
    """Straight ahead from (4, 8) a box whose face is at x = 9 (as in test_env)."""
    return casekit.case_dict(name="wall", obstacles=[{"x": 9.5, "y": 8.0, "yaw": 0.0, "length": 1.0, "width": 1.0}],
                             moving=[])


def test_env_with_shield_stops_short_of_a_box_it_would_hit(tmp_path):
    case = casekit.load_one(tmp_path, _toward_wall_case())
    full = jnp.array([0.0, 1.0])
    for on in (False, True):
        env = jaxpark.make("perpendicular", lidar_noise=0.0, shield=on, reward={"shield": 0.5})
        s = env.reset_to(case, jax.random.key(0))
        step = jax.jit(env.step)
        shielded = 0
        for _ in range(80):
            s = step(s, full)
            shielded += int(s.info["shielded"])
            if bool(s.done):
                break
        if on:
            assert not bool(s.info["collision"]) and not bool(s.done) and shielded > 0
            front = float(CAR.footprint(s.vehicle.x, s.vehicle.y, s.vehicle.yaw)[0]) + 0.5 * float(CAR.length)
            assert 8.8 < front < 9.0 and abs(float(s.vehicle.v)) < 0.25          # stopped just short
        else:
            assert bool(s.info["collision"]) and shielded == 0


def test_shield_penalty_is_charged_once_per_braked_decision(tmp_path):
    from jaxpark.decisions import drive as advance_held
    case = casekit.load_one(tmp_path, _toward_wall_case())
    full = jnp.array([0.0, 1.0])
    on = jaxpark.make("perpendicular", lidar_noise=0.0, shield=True, reward={"shield": 0.5})
    off = jaxpark.make("perpendicular", lidar_noise=0.0)
    s = off.reset_to(case, jax.random.key(0))
    for _ in range(8):                          # 1.6 m/s, 1.26 m from the box: it cannot take 2 more
        s = off.step(s, full)                   # full-throttle steps and still stop in time
    held = advance_held(on.params, s, full, 2)
    assert bool(held.info["shielded"])
    # the same braked action without the shield: the rewards differ by exactly the penalty
    braked = jnp.array([0.0, float(shield.brake_throttle(s.vehicle.v, 2.0, 0.1, repeat=2))])
    plain = advance_held(off.params, s, braked, 2)
    assert float(held.reward) == pytest.approx(float(plain.reward) - 0.5, abs=1e-5)
    np.testing.assert_allclose(float(held.vehicle.v), float(plain.vehicle.v), atol=1e-6)


def test_rollout_drives_through_the_shield_like_the_env(tmp_path):
    """make_rollout with action_repeat 2 brakes where advance_held does, step for step."""
    from jaxpark.env import observe_state as _observed
    from jaxpark.decisions import drive as advance_held
    case = casekit.load_one(tmp_path, _toward_wall_case())
    env = jaxpark.make("perpendicular", lidar_noise=0.0, shield=True, max_steps=60)
    rows = make_rollout(env.params, lambda obs: jnp.array([0.0, 1.0]), action_repeat=2)(case, jax.random.key(3))
    assert not bool(rows["collision"]) and int(rows["steps"]) == 60
    decide = jax.jit(lambda s, i: _observed(env.params, advance_held(env.params, s, jnp.array([0.0, 1.0]), 2),
                                            jax.random.fold_in(s.key, i)))
    s = env.reset_to(case, jax.random.key(3))
    for i in range(30):
        s = decide(s, i)
        np.testing.assert_allclose(float(rows["x"][2 * (i + 1)]), float(s.vehicle.x), atol=1e-5)


def test_bad_shield_options_raise():
    for bad in (dict(shield_margin=-0.1), dict(shield_gap=-1.0), dict(shield_margin=float("nan"))):
        with pytest.raises(ValueError, match="shield_"):
            jaxpark.make("mixed", shield=True, **bad)


def test_shield_rays_feed_the_shield_a_denser_scan_and_the_policy_the_same_rays(tmp_path):
    case = casekit.load_one(tmp_path, _toward_wall_case())
    plain = jaxpark.make("perpendicular", lidar_noise=0.0, n_rays=8, grid_size=1, shield=True)
    dense = jaxpark.make("perpendicular", lidar_noise=0.0, n_rays=8, grid_size=1, shield=True, shield_rays=32)
    a, b = plain.reset_to(case, jax.random.key(0)), dense.reset_to(case, jax.random.key(0))
    assert dense.obs_dim == plain.obs_dim and b.info["lidar"].shape == (32,)
    np.testing.assert_allclose(np.asarray(b.obs), np.asarray(a.obs), atol=1e-6)
    np.testing.assert_allclose(np.asarray(b.info["lidar"][::4]), np.asarray(a.info["lidar"]), atol=1e-6)
    # without the shield, shield_rays changes nothing: the scan stays at n_rays
    off = jaxpark.make("perpendicular", n_rays=8, grid_size=1, shield_rays=32)
    assert off.reset_to(case, jax.random.key(0)).info["lidar"].shape == (8,)


def test_a_thin_pole_between_sparse_rays_is_caught_by_the_dense_scan(tmp_path):
    """A 0.2 m pole in front of the bumper's left corner, 1.3 m ahead: 8 rays miss it, 128 see it."""
    case = casekit.thin_pole_case(tmp_path)
    outcome = {}
    for rays in (0, 128):
        env = jaxpark.make("perpendicular", lidar_noise=0.0, n_rays=8, grid_size=1, shield=True, shield_rays=rays)
        if rays == 0:   # precondition: no sparse ray reaches the pole (each reads a wall, >= 3.9 m)
            assert float(jnp.min(env.reset_to(case, jax.random.key(0)).info["lidar"])) > 3.8
        outcome[rays] = casekit.collides_at_full_throttle(env, case)
    assert outcome == {0: True, 128: False}


def test_shield_rays_must_be_a_multiple_of_n_rays():
    for bad in (-8, 40):
        with pytest.raises(ValueError, match="shield_rays"):
            jaxpark.make("mixed", n_rays=32, shield=True, shield_rays=bad)


def test_nearest_substitute_is_the_closest_safe_action_by_brute_force():
    """A return 2 cm beside the left door (within the 3 cm margin): turning left into it is
    blocked. The brake shield stops the car; the nearest-action shield gives the grid action
    nearest to the command whose own sweep is clear, found here by checking each one."""
    side = _ranges_with(32, 8, 0.5 * float(CAR.width) + 0.02)                 # ray 8 points left
    kw = dict(margin=0.03, repeat=3, **LIMITS)
    for v, command in ((0.0, [1.0, 1.0]), (1.0, [0.8, 0.5]), (0.0, [-1.0, -1.0]), (-1.0, [-1.0, 1.0])):
        command = jnp.array(command)
        braked, hit = shield.shield_action(CAR, jnp.float32(v), side, command, **kw)
        assert bool(hit)
        out, hit_n = shield.shield_action(CAR, jnp.float32(v), side, command, substitute="nearest", **kw)
        assert bool(hit_n)
        grid = np.asarray(shield.substitute_grid())
        assert grid.shape == (len(shield.SUBSTITUTE_STEERS) * len(shield.SUBSTITUTE_THROTTLES), 2)
        safe = [a for a in grid if not bool(shield.sweep_hits(CAR, jnp.float32(v), side, a[0], a[1], **kw))]
        want = min(safe, key=lambda a: float(np.sum((a - np.asarray(command)) ** 2)))
        np.testing.assert_allclose(out, want, atol=1e-6)
        assert not np.allclose(out, braked)                                   # it steers away instead
        assert not bool(shield.sweep_hits(CAR, jnp.float32(v), side, out[0], out[1], **kw))


def test_nearest_substitute_leaves_clear_actions_alone_and_falls_back_to_the_brake():
    kw = dict(margin=0.03, repeat=3, **LIMITS)
    free = jnp.full((32,), 10.0)
    go = jnp.array([0.2, 1.0])
    out, hit = shield.shield_action(CAR, jnp.float32(2.0), free, go, substitute="nearest", **kw)
    assert not bool(hit) and np.allclose(out, go)
    # Boxed in: returns 3 cm from every side; no grid action is clear, so the brake is taken.
    half_l, half_w = 0.5 * float(CAR.length), 0.5 * float(CAR.width)
    angles = np.asarray(jaxpark.sensors.ray_angles(32))
    ranges = jnp.asarray(np.minimum(half_l / np.maximum(np.abs(np.cos(angles)), 1e-9),
                                    half_w / np.maximum(np.abs(np.sin(angles)), 1e-9)) + 0.03, jnp.float32)
    braked, _ = shield.shield_action(CAR, jnp.float32(0.0), ranges, go, **kw)
    out, hit = shield.shield_action(CAR, jnp.float32(0.0), ranges, go, substitute="nearest", **kw)
    assert bool(hit) and np.allclose(out, braked)
    with pytest.raises(ValueError, match="substitute"):
        shield.shield_action(CAR, jnp.float32(0.0), ranges, go, substitute="swerve", **kw)


def test_env_shield_substitute_is_wired_and_validated(tmp_path):
    """A stopped car whose left door is 2 cm from a box, told to turn left: with the brake it
    stays put, with the nearest safe action it drives off without touching the box."""
    centre = 4.0 + 0.5 * float(CAR.length) - float(CAR.rear_overhang)
    case = casekit.load_one(tmp_path, casekit.case_dict(
        name="door", moving=[], obstacles=[{"x": centre, "y": 8.0 + 0.5 * float(CAR.width) + 0.02 + 0.5,
                                            "yaw": 0.0, "length": 3.0, "width": 1.0}]))
    moved = {}
    for how in ("brake", "nearest"):
        env = jaxpark.make("perpendicular", lidar_noise=0.0, shield=True, shield_substitute=how)
        s = env.reset_to(case, jax.random.key(0))
        for _ in range(20):
            s = env.step(s, jnp.array([1.0, 1.0]))
            assert not bool(s.info["collision"])
        moved[how] = math.hypot(float(s.vehicle.x) - 4.0, float(s.vehicle.y) - 8.0)
    assert moved["brake"] < 0.05 < 0.5 < moved["nearest"]
    with pytest.raises(ValueError, match="shield_substitute"):
        jaxpark.make("mixed", shield=True, shield_substitute="swerve")


# ---------------------------------------------------------------------------------------------
# The map check (EnvConfig.shield_map): the same sweep against the lot's static map.

BLIND = jnp.full((32,), 10.0)          # a LiDAR that sees nothing: only the map can trigger
NO_POLYGONS = (jnp.zeros((0, 4, 2)), jnp.zeros((0,), bool))


def _map(boxes=(), polygons=None):
    boxes = jnp.asarray(boxes, jnp.float32).reshape(-1, 5)
    polys = NO_POLYGONS if polygons is None else (jnp.asarray(polygons, jnp.float32),
                                                  jnp.ones((len(polygons),), bool))
    return shield.StaticMap(jnp.array([20.0, 20.0]), boxes, jnp.ones((boxes.shape[0],), bool), *polys)


def _map_action(static_map, v, action, pose=(4.0, 8.0, 0.0), margin=0.06, **kw):
    return shield.shield_action(CAR, jnp.float32(v), BLIND, jnp.asarray(action, jnp.float32), margin=margin,
                                pose=jnp.asarray(pose, jnp.float32), static_map=static_map, **LIMITS, **kw)


def test_the_map_brakes_for_a_box_or_polygon_the_lidar_does_not_see():
    front = 4.0 + float(CAR.length) - float(CAR.rear_overhang)         # the bumper's x at pose (4, 8, 0)
    box = [front + 1.0 + 0.25, 8.0, 0.0, 0.5, 0.5]                     # its near face 1 m ahead
    triangle = [[front + 1.0, 8.0], [front + 1.6, 7.6], [front + 1.6, 8.4]]
    for static_map in (_map([box]), _map(polygons=[triangle + [triangle[-1]]])):
        _, hit = shield.shield_action(CAR, jnp.float32(2.0), BLIND, jnp.array([0.0, 1.0]), margin=0.06, **LIMITS)
        assert not bool(hit)                                             # the LiDAR alone lets it go
        out, hit = _map_action(static_map, 2.0, [0.0, 1.0])              # 2 m/s needs 1 m to stop
        assert bool(hit) and float(out[1]) == -1.0
        _, hit = _map_action(static_map, 0.5, [0.0, 1.0])                # slow enough to stop in time
        assert not bool(hit)
    # the lot's walls are on the map: 0.5 m behind the rear bumper, reversing at 1.5 m/s
    _, hit = _map_action(_map(), -1.5, [0.0, -1.0], pose=(float(CAR.rear_overhang) + 0.5, 8.0, 0.0))
    assert bool(hit)
    with pytest.raises(ValueError, match="pose"):
        shield.shield_action(CAR, jnp.float32(0.0), BLIND, jnp.zeros(2), margin=0.06, static_map=_map(), **LIMITS)


def test_the_map_lets_a_car_inside_the_margin_drive_along_but_not_into_it():
    """A neighbour 3 cm beside the left door (inside the 6 cm margin): driving straight along
    at 1 m/s is allowed, turning into it is not; a car 10 cm away may not come within 6 cm."""
    def neighbour(gap):
        centre = 4.0 + 0.5 * float(CAR.length) - float(CAR.rear_overhang)
        return _map([[centre, 8.0 + 0.5 * float(CAR.width) + gap + 0.5, 0.0, 3.0, 1.0]])
    _, hit = _map_action(neighbour(0.03), 1.0, [0.0, 0.5], repeat=3)
    assert not bool(hit)
    _, hit = _map_action(neighbour(0.03), 1.0, [1.0, 0.5], repeat=3)                # steering left: into it
    assert bool(hit)
    _, hit = _map_action(neighbour(0.10), 1.0, [0.0, 0.5], repeat=3)
    assert not bool(hit)
    _, hit = _map_action(neighbour(0.10), 1.0, [1.0, 0.5], repeat=3)                # left would bring it within 6 cm
    assert bool(hit)
    # the nearest substitute of the blocked left turn is a clear action, and drives along it
    out, hit = _map_action(neighbour(0.03), 1.0, [1.0, 0.5], repeat=3, substitute="nearest")
    assert bool(hit) and not bool(_map_action(neighbour(0.03), 1.0, out, repeat=3)[1])


def test_whatever_the_map_lets_through_does_not_hit_the_map():
    """Soundness against an independent NumPy model: random boxes around the car, random speeds
    and actions; every action the map check clears, held for the decision's 3 steps and then
    braked to a stop (tests/reference.py's bicycle model), keeps the footprint off every box."""
    import reference as ref

    rng = np.random.default_rng(7)
    rc = ref.ref_car(CAR)
    decide = jax.jit(lambda m, v, a: _map_action(m, v, a, repeat=3)[1])
    cleared = 0
    for trial in range(300):
        boxes = np.stack([rng.uniform(-2.0, 7.0, 4) + 4.0, rng.uniform(-3.0, 3.0, 4) + 8.0, rng.uniform(-np.pi, np.pi, 4),
                          rng.uniform(0.2, 2.0, 4), rng.uniform(0.2, 2.0, 4)], -1)
        start = rc.footprint(4.0, 8.0, 0.0)
        boxes = boxes[[not ref.boxes_overlap(start, b) for b in boxes]]
        v = float(rng.uniform(-2.5, 2.5))
        action = rng.uniform(-1.0, 1.0, 2)
        if bool(decide(_map(boxes), v, action)):
            continue
        cleared += 1
        x, y, yaw = 4.0, 8.0, 0.0
        for k in range(40):           # 3 held steps, then the brake until the car stands
            a = action if k < 3 else np.array([action[0], float(shield.brake_throttle(jnp.float32(v), 2.0, 0.1))])
            x, y, yaw, v, _ = ref.bicycle_step(rc, x, y, yaw, v, a)
            foot = rc.footprint(x, y, yaw)
            assert not any(ref.boxes_overlap(foot, b) for b in boxes), (trial, k)
            if k >= 3 and abs(v) < 1e-6:
                break
    assert cleared > 100          # the check is not vacuous: most random actions are cleared


def test_env_shield_map_is_wired_and_validated(tmp_path):
    """The thin pole that 8 LiDAR rays miss (see above) stops a car whose shield reads the map."""
    case = casekit.thin_pole_case(tmp_path)
    kw = dict(lidar_noise=0.0, n_rays=8, grid_size=1, shield=True)
    assert casekit.collides_at_full_throttle(jaxpark.make("perpendicular", **kw), case)
    assert not casekit.collides_at_full_throttle(jaxpark.make("perpendicular", shield_map=True, **kw), case)
    with pytest.raises(ValueError, match="shield_map needs shield: true"):
        jaxpark.make("perpendicular", shield_map=True)


# ---------------------------------------------------------------------------------------------
# The map's pedestrians: the lot's moving obstacles, predicted as the finish predicts them.

def _walkers(rows, static_map=None):
    """Pedestrians ``(x, y, vx, vy)`` of 0.5 m x 0.5 m, all active, in ``static_map`` (default: an
    empty 20 m x 20 m lot), for the shield's prediction."""
    static_map = _map() if static_map is None else static_map
    moving = jnp.asarray([[x, y, 0.0, 0.5, 0.5, vx, vy] for x, y, vx, vy in rows], jnp.float32).reshape(-1, 7)
    static = (static_map.boxes, static_map.box_mask, static_map.polygons, static_map.polygon_mask)
    return Pedestrians(moving, jnp.ones((moving.shape[0],), bool), static_map.lot, static)


def test_timed_travel_is_every_step_of_the_held_action_then_of_the_brake():
    assert shield.brake_steps_for(2.5, 2.0, 0.1) == 14 == jaxpark.make("mixed").params.brake_steps
    s, n = shield._timed_travel(jnp.float32(1.0), 1.0, 2.5, 2.0, 0.1, repeat=2, n_brake=14)
    # 1.2 and 1.4 m/s held, then 1.2, 1.0, ..., 0.2 m/s braking, 0 after: 2 + 7 steps until it stands
    speeds = np.concatenate([[1.2, 1.4], np.arange(1.2, 0.0, -0.2), np.zeros(8)])
    np.testing.assert_allclose(s, np.cumsum(speeds) * 0.1, atol=1e-5)
    assert int(n) == 2 + 7 and s.shape == (16,)
    s, n = shield._timed_travel(jnp.float32(-0.3), 0.0, 2.5, 2.0, 0.1, repeat=3, n_brake=14)
    np.testing.assert_allclose(s[:4], [-0.03, -0.06, -0.09, -0.1], atol=1e-6)
    assert int(n) == 3 + 2


def test_the_map_brakes_for_a_pedestrian_walking_into_the_cars_way():
    """At 2 m/s with the LiDAR blind, a pedestrian 0.5 m to the right of the car's way and 2 m
    ahead of the bumper walks into it at 1 m/s: the prediction brakes; walking away, or
    standing, or behind a car driving forward, it lets the car go. A static map alone does not
    see pedestrians, and pedestrians come only with it."""
    front = 4.0 + float(CAR.length) - float(CAR.rear_overhang)
    side = 8.0 - 0.5 * float(CAR.width) - 0.5 - 0.25
    go = [0.0, 1.0]
    out, hit = _map_action(_map(), 2.0, go, repeat=3, pedestrians=_walkers([(front + 2.0, side, 0.0, 1.0)]))
    assert bool(hit) and float(out[1]) < 0.0
    assert not bool(_map_action(_map(), 2.0, go, repeat=3)[1])
    for rows in ([(front + 2.0, side, 0.0, -1.0)], [(front + 2.0, side, 0.0, 0.0)], [(2.0, 8.0, 0.0, 0.0)]):
        assert not bool(_map_action(_map(), 2.0, go, repeat=3, pedestrians=_walkers(rows))[1]), rows
    # reversing towards the same crossing, mirrored behind the car
    back = 4.0 - float(CAR.rear_overhang)
    _, hit = _map_action(_map(), -2.0, [0.0, -1.0], repeat=3, pedestrians=_walkers([(back - 2.0, side, 0.0, 1.0)]))
    assert bool(hit)
    with pytest.raises(ValueError, match="pedestrians come with the static_map"):
        shield.shield_action(CAR, jnp.float32(0.0), BLIND, jnp.zeros(2), margin=0.06, pose=jnp.zeros(3),
                             pedestrians=_walkers([(2.0, 8.0, 0.0, 0.0)]), **LIMITS)


def test_whatever_the_map_lets_through_meets_no_pedestrian():
    """Soundness against the independent NumPy models (tests/reference.py): random pedestrians
    around the car, walking at up to 1.2 m/s, random speeds and actions; every action the map
    check clears, held for the decision's 3 steps and braked to a stop, with the pedestrians
    moving (and yielding) as the reference moves them, keeps the footprint off every one."""
    import reference as ref

    rng = np.random.default_rng(11)
    rc = ref.ref_car(CAR)
    decide = jax.jit(lambda walkers, v, a: _map_action(_map(), v, a, repeat=3, pedestrians=walkers)[1])
    cleared = blocked = 0
    for trial in range(300):
        speed, heading = rng.uniform(0.4, 1.2, 3), rng.uniform(-np.pi, np.pi, 3)
        rows = np.stack([rng.uniform(-3.0, 10.0, 3) + 4.0, rng.uniform(-4.0, 4.0, 3) + 8.0,
                         speed * np.cos(heading), speed * np.sin(heading)], -1)
        start = rc.footprint(4.0, 8.0, 0.0)
        rows = rows[[not ref.boxes_overlap(start + np.array([0, 0, 0, 0.6, 0.6]), [r[0], r[1], 0.0, 0.5, 0.5])
                     for r in rows]]
        v = float(rng.uniform(-2.5, 2.5))
        action = rng.uniform(-1.0, 1.0, 2)
        if bool(decide(_walkers(rows), v, action)):
            blocked += 1
            continue
        cleared += 1
        moving = np.array([[r[0], r[1], 0.0, 0.5, 0.5, r[2], r[3]] for r in rows]).reshape(-1, 7)
        x, y, yaw = 4.0, 8.0, 0.0
        for k in range(40):           # 3 held steps, then the brake until the car stands
            a = action if k < 3 else np.array([action[0], float(shield.brake_throttle(jnp.float32(v), 2.0, 0.1))])
            x, y, yaw, v, _ = ref.bicycle_step(rc, x, y, yaw, v, a)
            foot = rc.footprint(x, y, yaw)
            moving = ref.move_obstacles(moving, (20.0, 20.0), 0.1, None, foot)
            assert not any(ref.boxes_overlap(foot, m[:5]) for m in moving), (trial, k)
            if k >= 3 and abs(v) < 1e-6:
                break
    assert cleared > 100 and blocked > 10       # neither vacuous nor blocking everything


def test_env_shield_map_stops_for_a_pedestrian_that_a_dense_lidar_shield_runs_into(tmp_path):
    """A pedestrian 1 m to the right of the car's way, 2 m ahead of the bumper, walks across it at
    1 m/s while the car drives ahead at full throttle: a LiDAR shield over 64 rays sees it where
    it is and brakes too late; with the map's prediction the car stops (and the pedestrian,
    heading for the standing car, waits)."""
    v, start = casekit.BASE_CASE["vehicle"], casekit.BASE_CASE["start"]
    front = start["x"] + v["length"] - v["rear_overhang"]
    walker = {"x": front + 2.0, "y": start["y"] - 0.5 * v["width"] - 1.0 - 0.25, "yaw": 0.0, "length": 0.5,
              "width": 0.5, "vx": 0.0, "vy": 1.0}
    case = casekit.load_one(tmp_path, casekit.case_dict(name="crossing", obstacles=[], moving=[walker]))
    kw = dict(lidar_noise=0.0, n_rays=8, grid_size=1, shield=True)
    assert casekit.collides_at_full_throttle(jaxpark.make("mixed", shield_rays=64, **kw), case)
    assert not casekit.collides_at_full_throttle(jaxpark.make("mixed", shield_map=True, **kw), case)
