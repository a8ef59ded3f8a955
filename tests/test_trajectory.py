"""Trajectories (DESIGN §6): files, rollouts, and check_trajectory's drivability / collision /
parking verdicts."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import casekit
import jaxpark
import reference as ref
from jaxpark.cases import pad_case
from jaxpark.decisions import make_rollout, rollout
from jaxpark.pedestrians import YIELD_MARGIN
from jaxpark.trajectory import Trajectory, check_trajectory, moving_obstacle_track

DT = 0.1
CONST = (0.6, 0.05)


def _traj(x, y, yaw, v=None, steer=None, dt=DT, **kw):
    n = len(x)
    v = np.zeros(n) if v is None else v
    steer = np.zeros(n) if steer is None else steer
    return Trajectory(t=np.arange(n) * dt, x=x, y=y, yaw=yaw, v=v, steer=steer, **kw)


@pytest.fixture(scope="module")
def runner(perp_env):
    policy = lambda obs: jnp.asarray(CONST, jnp.float32)
    return make_rollout(perp_env.params, policy, 80)


@pytest.fixture(scope="module")
def base_case(tmp_path_factory):
    return casekit.load_one(tmp_path_factory.mktemp("cases"), casekit.case_dict(name="base", moving=[]))


def test_csv_header_and_round_trip(tmp_path):
    rng = np.random.default_rng(0)
    n = 37
    tr = _traj(rng.uniform(0, 20, n), rng.uniform(0, 20, n), rng.uniform(-3, 3, n), rng.uniform(-2.5, 2.5, n),
               rng.uniform(-0.5, 0.5, n), success=True, collision=False, time_s=0.25, method="hybrid_astar",
               info={"note": "x", "arr": np.arange(3)})
    tr.save_csv(tmp_path / "t.csv")
    with open(tmp_path / "t.csv", encoding="utf-8") as f:
        lines = f.read().splitlines()
    assert lines[0] == "t,x,y,yaw,v,steer"
    assert len(lines) == n + 1 and all(len(l.split(",")) == 6 for l in lines[1:])
    back = Trajectory.load(tmp_path / "t.csv")
    for k in ("t", "x", "y", "yaw", "v", "steer"):
        np.testing.assert_allclose(getattr(back, k), getattr(tr, k), atol=1e-6)
    tr.save_json(tmp_path / "t.json")
    back = Trajectory.load(tmp_path / "t.json")
    for k in ("t", "x", "y", "yaw", "v", "steer"):
        np.testing.assert_array_equal(getattr(back, k), getattr(tr, k))
    assert back.success is True and back.collision is False and back.method == "hybrid_astar"
    assert back.time_s == 0.25 and back.info["arr"] == [0, 1, 2]
    # a CSV with the wrong header is refused
    (tmp_path / "bad.csv").write_text("time,x,y,yaw,v,steer\n0,0,0,0,0,0\n")
    with pytest.raises(ValueError, match="header"):
        Trajectory.load(tmp_path / "bad.csv")
    with pytest.raises(ValueError):
        Trajectory(t=[0, 1], x=[0], y=[0, 1], yaw=[0, 1], v=[0, 1], steer=[0, 1])


def _manual(env, case, n):
    s = env.reset_to(case, jax.random.key(0))
    poses = [[float(s.vehicle.x), float(s.vehicle.y), float(s.vehicle.yaw), float(s.vehicle.v)]]
    for _ in range(n):
        s = env.step(s, jnp.asarray(CONST, jnp.float32))
        poses.append([float(s.vehicle.x), float(s.vehicle.y), float(s.vehicle.yaw), float(s.vehicle.v)])
        if bool(s.done):
            break
    return np.asarray(poses), s


def test_rollout_of_constant_policy_matches_manual_stepping(perp_env, runner, base_case):
    tr = rollout(perp_env.params, lambda o: jnp.asarray(CONST), base_case, jax.random.key(0), method="const",
                 runner=runner)
    assert tr.method == "const" and len(tr) == 81
    np.testing.assert_allclose(tr.t, np.arange(81) * DT, atol=1e-9)
    poses, last = _manual(perp_env, base_case, 80)
    assert len(poses) == len(tr)
    np.testing.assert_allclose(np.c_[tr.x, tr.y, tr.yaw, tr.v], poses, atol=1e-5)
    assert tr.success == bool(last.info["success"]) and tr.collision == bool(last.info["collision"])
    # and the reference bicycle model agrees on the whole path (open loop, float64)
    x, y, yaw, v = 4.0, 8.0, 0.0, 0.0
    for k in range(1, len(tr)):
        x, y, yaw, v, steer = ref.bicycle_step(ref.DEFAULT_CAR, x, y, yaw, v, np.asarray(CONST, np.float32))
        assert abs(tr.x[k] - x) < 1e-3 and abs(tr.y[k] - y) < 1e-3 and abs(ref.angle_diff(tr.yaw[k], yaw)) < 1e-4
        assert tr.steer[k] == pytest.approx(steer, abs=1e-6)


def test_check_accepts_simulator_rollouts(perp_env, runner, base_case):
    tr = rollout(perp_env.params, None, base_case, runner=runner)
    chk = check_trajectory(base_case, tr)
    assert chk.drivable and chk.collision_free, chk.problems
    assert not chk.strict and not chk.ok
    assert chk.max_curvature <= chk.curvature_limit * 1.001
    assert chk.curvature_limit == pytest.approx(math.tan(math.radians(30)) / 2.3, rel=1e-5)
    assert chk.length_m == pytest.approx(np.sum(np.abs(tr.v[1:])) * DT, rel=1e-3)
    assert chk.gear_shifts == 0


def test_check_accepts_rollouts_on_sampled_lots(perp_env, runner, sampled_lots):
    """Rollouts on random lots (some end in a collision, the env's own verdict): check_trajectory
    must call them drivable, and its collision verdict must agree with the simulator's; where the
    simulator stopped on a collision, the check finds it in the last sample interval."""
    batch = sampled_lots("perpendicular")[0]
    collided = []
    for i in range(3):
        c = pad_case(jax.tree_util.tree_map(lambda a: jnp.asarray(a[i]), batch), 32, 8).replace(name=f"perp-{i}")
        tr = rollout(perp_env.params, None, c, runner=runner)
        chk = check_trajectory(c, tr)
        assert chk.drivable, (c.name, chk.problems)
        assert chk.collision_free is (not tr.collision), (c.name, chk.problems)
        collided.append(tr.collision)
        if tr.collision:
            assert len(tr) < 81                                   # the episode ended there
            hit = [p for p in chk.problems if p.startswith("collides with")]
            t_hit = float(hits_time(hit[0]))
            assert tr.t[-2] - 1e-6 < t_hit <= tr.t[-1] + 1e-6, (c.name, hit, tr.t[-2:])
        else:
            assert len(tr) == 81
    assert any(collided) and not all(collided)                    # both verdicts are exercised


def hits_time(problem):
    """The time ``t`` of a check problem ``"collides with ... at t = T s"``."""
    return problem.split("t = ")[1].split(" s")[0]


@pytest.mark.parametrize("yaw0,throttle", [(3.0, 0.01), (3.0, -0.01), (1.5708, 0.01)])
def test_check_accepts_low_speed_full_lock_rollout(perp_env, tmp_path, yaw0, throttle):
    """Creeping away from rest at full steering lock is perfectly drivable; the samples are the
    simulator's own (float32) poses, stepped through env.step."""
    case = casekit.load_one(tmp_path, casekit.case_dict(name="creep", moving=[],
                                                        start={"x": 12.0, "y": 10.0, "yaw": yaw0}))
    s = perp_env.reset_to(case, jax.random.key(0))
    rows = [[float(s.vehicle.x), float(s.vehicle.y), float(s.vehicle.yaw), 0.0, 0.0]]
    for _ in range(40):              # 41 samples, like the other hand-made trajectories
        s = perp_env.step(s, jnp.array([1.0, throttle], jnp.float32))
        rows.append([float(getattr(s.vehicle, k)) for k in ("x", "y", "yaw", "v", "steer")])
    assert not bool(s.done)
    r = np.asarray(rows)
    chk = check_trajectory(case, _traj(r[:, 0], r[:, 1], r[:, 2], r[:, 3], r[:, 4]))
    assert chk.collision_free
    assert chk.drivable, chk.problems


def test_check_reports_strict_on_parked_rollout(perp_env, runner, tmp_path):
    """From the centred parked pose the constant policy creeps (0.01 m/s): strict on step 1."""
    spot = casekit.BASE_CASE["spot"]
    case = casekit.load_one(tmp_path, casekit.case_dict(name="parked", start=casekit.parked_start(spot)))
    tr = rollout(perp_env.params, None, case, runner=runner)
    assert tr.success and len(tr) == 2
    chk = check_trajectory(case, tr)
    assert chk.strict and chk.loose and chk.collision_free, chk.problems
    assert chk.drivable, chk.problems
    assert chk.ok


def _reverse_into_spot(end_offset=0.0, d=5.0, T=8.0):
    """A kinematically exact reverse, straight down into the base case's spot (yaw 1.5708)."""
    spot = casekit.BASE_CASE["spot"]
    park = casekit.parked_start(spot)
    yaw = spot["yaw"]
    t = np.arange(0, T + 1e-9, DT)
    s = (d - end_offset) * (1 - np.cos(np.pi * t / T)) / 2           # distance reversed
    v = -(d - end_offset) * np.pi / (2 * T) * np.sin(np.pi * t / T)
    x0 = park["x"] + d * math.cos(yaw)
    y0 = park["y"] + d * math.sin(yaw)
    start = {"x": x0, "y": y0, "yaw": yaw}
    return start, _traj(x0 - s * math.cos(yaw), y0 - s * math.sin(yaw), np.full(t.size, yaw), v)


def test_check_reports_strict_and_loose_at_the_end(tmp_path):
    start, tr = _reverse_into_spot()
    case = casekit.load_one(tmp_path, casekit.case_dict(name="rev", start=start))
    chk = check_trajectory(case, tr)
    assert chk.ok and chk.drivable and chk.collision_free and chk.strict and chk.loose, chk.problems
    assert chk.final_position_error < 1e-3 and abs(chk.final_yaw_error) < 1e-4
    assert chk.length_m == pytest.approx(5.0, rel=1e-3) and chk.gear_shifts == 0
    # 0.4 m short: the nose sticks out of the spot (not strict) but the centre is within 0.5 m
    start, tr = _reverse_into_spot(end_offset=0.4)
    chk = check_trajectory(case, tr)
    assert chk.drivable and chk.collision_free and not chk.strict and chk.loose
    assert chk.final_position_error == pytest.approx(0.4, abs=1e-3)
    rc = ref.ref_case(case)
    assert ref.strict_and_loose(ref.RefParams(), rc.car, tr.x[-1], tr.y[-1], tr.yaw[-1], tr.v[-1], rc.spot) == (False, True)
    # still rolling at the end: not strict
    start, tr = _reverse_into_spot()
    tr.v[-1] = -0.5
    assert not check_trajectory(case, tr).strict


def test_check_rejects_sideways_slip(base_case):
    n = 41
    x = 4.0 + 0.1 * np.arange(n)
    y = np.full(n, 8.0)
    y[15:] += 0.03                                      # a 3 cm sideways jump between samples 14 and 15
    chk = check_trajectory(base_case, _traj(x, y, np.zeros(n), np.full(n, 1.0)))
    assert not chk.drivable and not chk.ok
    assert any("sideways" in p for p in chk.problems), chk.problems
    # the same path without the jump is fine
    chk = check_trajectory(base_case, _traj(x, np.full(n, 8.0), np.zeros(n), np.full(n, 1.0)))
    assert chk.drivable, chk.problems


def test_check_rejects_excessive_curvature(base_case):
    """A circle of radius 2.5 m (the car's minimum is ~3.98 m), headings tangent: no slip."""
    for radius, ok in ((2.5, False), (4.2, True)):
        n = 41
        theta = np.arange(n) * (1.0 * DT / radius)
        cx, cy = 4.0, 8.0 + radius
        x, y = cx + radius * np.sin(theta), cy - radius * np.cos(theta)
        chk = check_trajectory(base_case, _traj(x, y, theta, np.full(n, 1.0)))
        assert chk.drivable is ok, (radius, chk.problems)
        if not ok:
            assert any("curvature" in p for p in chk.problems), chk.problems
            assert not any("sideways" in p for p in chk.problems), chk.problems
            assert chk.max_curvature == pytest.approx(1 / radius, rel=1e-2)


def test_check_rejects_turning_in_place_and_crawling_too_sharply(base_case):
    n = 41
    yaw = np.r_[np.zeros(20), np.full(21, 0.2)]                # heading jumps with the car standing still
    chk = check_trajectory(base_case, _traj(np.full(n, 4.0), np.full(n, 8.0), yaw))
    assert not chk.drivable, chk.problems
    # crawling 2 cm per sample while turning at twice the car's limit curvature
    k = 2 * math.tan(math.radians(30)) / 2.3
    theta = np.arange(n) * 0.02 * k
    x, y = 4.0 + np.sin(theta) / k, 8.0 + (1 - np.cos(theta)) / k
    chk = check_trajectory(base_case, _traj(x, y, theta, np.full(n, 0.2)))
    assert not chk.drivable and any("curvature" in p for p in chk.problems), chk.problems


def test_check_catches_an_obstacle_between_samples(tmp_path):
    """Samples 2 s apart at 2.5 m/s: the footprints at the samples miss a thin wall that the car
    drives through between them; the sub-step interpolation must find it."""
    wall = {"x": 7.7, "y": 8.0, "yaw": 0.0, "length": 0.1, "width": 1.0}
    case = casekit.load_one(tmp_path, casekit.case_dict(name="thin", obstacles=[wall], moving=[]))
    n = 3
    x = 4.0 + 5.0 * np.arange(n)
    tr = _traj(x, np.full(n, 8.0), np.zeros(n), np.full(n, 2.5), dt=2.0)
    # the reference confirms: no sample footprint touches the wall
    feet = ref.DEFAULT_CAR.footprint(x, np.full(n, 8.0), np.zeros(n))
    assert not np.any(ref.boxes_overlap(feet, np.array([[7.7, 8.0, 0.0, 0.1, 1.0]])))
    chk = check_trajectory(case, tr)
    assert not chk.collision_free and not chk.ok
    assert any("static obstacle" in p for p in chk.problems), chk.problems
    # without the wall the same trajectory is collision-free
    free = casekit.load_one(tmp_path, casekit.case_dict(name="free", obstacles=[], moving=[]))
    assert check_trajectory(free, tr).collision_free


def test_a_pedestrian_yields_to_a_waiting_car_and_a_driving_car_still_hits_it(tmp_path):
    """A box walks at the nose of a car that waits at the start: it stops short of the car (the
    pedestrian yields, DESIGN §5) where the reference law stops it; the check finds no collision.
    A car that then drives on into the waiting box collides, at the time the reference says."""
    ped = {"x": 9.0, "y": 8.0, "yaw": 0.0, "length": 0.5, "width": 0.5, "vx": -1.0, "vy": 0.0}
    case = casekit.load_one(tmp_path, casekit.case_dict(name="ped", moving=[ped]))
    n = 41
    tr = _traj(np.full(n, 4.0), np.full(n, 8.0), np.zeros(n))
    assert check_trajectory(case, tr).collision_free
    poses = np.stack([tr.x, tr.y, tr.yaw], axis=1)
    track = moving_obstacle_track(case, n, DT, poses)
    front = 4.0 + 2.30 + 0.72                                    # the car's nose, x = 7.02
    gap = track[-1, 0, 0] - 0.25 - front
    assert YIELD_MARGIN <= gap <= YIELD_MARGIN + 0.1 + 1e-5, gap   # waits a step short of the margin
    foot = ref.DEFAULT_CAR.footprint(4.0, 8.0, 0.0)
    m = np.array([[9.0, 8.0, 0.0, 0.5, 0.5, -1.0, 0.0]])
    static = ref.ref_case(case).obstacles
    for _ in range(n - 1):
        m = ref.move_obstacles(m, np.array([20.0, 20.0]), DT, static, foot)
    np.testing.assert_allclose(track[-1, 0, :2], m[0, :2], atol=1e-4)
    # Driving on at 1 m/s into the waiting box: a collision once the nose reaches it.
    x = np.concatenate([np.full(n, 4.0), 4.0 + 0.1 * np.arange(1, 11)])
    drive = _traj(x, np.full(len(x), 8.0), np.zeros(len(x)), v=np.r_[np.zeros(n), np.ones(10)])
    chk = check_trajectory(case, drive)
    hits = [p for p in chk.problems if "moving obstacle" in p]
    assert hits and not chk.collision_free, chk.problems
    t_hit = float(hits_time(hits[0]))
    assert (n - 1) * DT < t_hit <= (n - 1) * DT + (gap + 0.1) / 1.0 + DT, (t_hit, gap)
    # The same wait, the box walking away: it never comes back.
    away = casekit.load_one(tmp_path, casekit.case_dict(name="away", moving=[{**ped, "vx": 1.0}]))
    assert check_trajectory(away, tr).collision_free


def test_check_rejects_a_wrong_start_and_non_finite(base_case):
    n = 41
    tr = _traj(np.full(n, 5.0), np.full(n, 8.0), np.zeros(n))
    chk = check_trajectory(base_case, tr)
    assert not chk.drivable and any("start" in p for p in chk.problems)
    assert chk.problems[0].startswith("does not start at the case's start pose")
    # a NaN sample (or an empty trajectory) is refused outright, with the reason
    for tr in (_traj(np.r_[4.0, np.nan, 4.0], np.full(3, 8.0), np.zeros(3)), _traj([], [], [], [])):
        chk = check_trajectory(base_case, tr)
        assert not (chk.ok or chk.drivable or chk.collision_free or chk.strict or chk.loose)
        assert chk.problems == ["trajectory is empty or not finite"]


def test_rollout_with_action_repeat_holds_each_decision(perp_env, base_case):
    """``action_repeat=3``: the policy decides every third step, every step is recorded, and the
    trajectory is the one of single steps with each action held for three of them."""
    policy = lambda obs: jnp.stack([jnp.tanh(obs[0] + obs[1]), 0.3 + 0.0 * obs[2]])
    tr = rollout(perp_env.params, policy, base_case, jax.random.key(0), runner=make_rollout(perp_env.params, policy, 40, action_repeat=3))
    s = perp_env.reset_to(base_case, jax.random.key(0))
    poses = [[float(s.vehicle.x), float(s.vehicle.y), float(s.vehicle.yaw)]]
    action = None
    for k in range(40):
        if k % 3 == 0:
            action = policy(s.obs)
        s = perp_env.step(s, action)
        poses.append([float(s.vehicle.x), float(s.vehicle.y), float(s.vehicle.yaw)])
    assert len(tr) == 41
    # Observations differ only in the LiDAR noise key, which perp_env (noise 0) does not use.
    np.testing.assert_allclose(np.c_[tr.x, tr.y, tr.yaw], poses, atol=1e-4)
    chk = check_trajectory(base_case, tr)
    assert chk.drivable and chk.collision_free, chk.problems
    with pytest.raises(ValueError, match="action_repeat"):
        make_rollout(perp_env.params, policy, 40, action_repeat=0)


def test_path_quality_by_closed_form():
    """Forward 2 m, back 1 m, forward 0.5 m at 1 m/s (dt = 0.1): 3.5 m, two gear shifts, 3.5 s;
    the steering steps from 0 to 0.2 rad in one sample: 2 rad/s. The summary splits successes
    from failures."""
    from jaxpark.trajectory import path_quality, quality_summary
    ds = np.r_[np.full(20, 0.1), np.full(10, -0.1), np.full(5, 0.1)]
    x = np.r_[0.0, np.cumsum(ds)]
    steer = np.zeros(len(x))
    steer[10:] = 0.2
    q = path_quality(_traj(x, np.zeros(len(x)), np.zeros(len(x)), steer=steer))
    assert q == {"length_m": 3.5, "gear_shifts": 2, "duration_s": 3.5, "max_steer_rate": 2.0}
    rows = [dict(q, strict=True), dict(q, strict=True, gear_shifts=4), dict(q, strict=False, gear_shifts=30)]
    summary = quality_summary(rows)
    assert summary["all"]["n"] == 3 and summary["success"]["n"] == 2 and summary["failure"]["n"] == 1
    assert summary["success"]["gear_shifts"] == {"median": 3.0, "p95": 3.9, "mean": 3.0}
    assert summary["failure"]["gear_shifts"]["median"] == 30.0
    assert quality_summary([dict(q, strict=True)])["failure"] == {"n": 0, **{k: None for k in q}}


def test_moving_hits_leave_out_only_pedestrians_that_cannot_come_near(monkeypatch):
    """``moving_hits`` skips the pedestrians too far to reach the car at its walking speed; on
    sampled mixed lots (cars driving straight from their start at a pedestrian or away) that changes
    nothing against predicting every pedestrian, some are skipped, and some lots have hits."""
    from jaxpark import trajectory as tr

    cases = [c for c in jaxpark.sample_cases("mixed", 40, seed=3) if bool(np.any(np.asarray(c.moving_mask)))]
    every = lambda case, feet, pose_time, dt, margin: np.asarray(case.moving_mask, bool)
    skipped = hit = 0
    for i, case in enumerate(cases[:8]):
        x0, y0, _ = (float(v) for v in np.asarray(case.start))
        target = np.asarray(case.moving)[int(np.argmax(np.asarray(case.moving_mask)))]
        yaw0 = math.atan2(target[1] - y0, target[0] - x0) + (math.pi if i % 2 else 0.0)   # or away from it
        t = np.arange(80) * 0.1
        s = t * 1.5                                                      # 1.5 m/s for 8 s
        traj = Trajectory(t=t, x=x0 + s * math.cos(yaw0), y=y0 + s * math.sin(yaw0), yaw=np.full_like(t, yaw0),
                          v=np.full_like(t, 1.5), steer=np.zeros_like(t))
        fast = tr.moving_hits(case, traj, margin=0.05)
        xs, ys, yaws, pose_time = tr.substep_poses(traj)
        near = tr._may_come_near(case, case.car.footprint(xs, ys, yaws), pose_time, traj.dt, 0.05)
        skipped += int(np.asarray(case.moving_mask).sum() - near.sum())
        with monkeypatch.context() as m:
            m.setattr(tr, "_may_come_near", every)
            np.testing.assert_array_equal(fast, tr.moving_hits(case, traj, margin=0.05))
        hit += bool(fast.any())
    assert skipped > 0 and hit > 0, (skipped, hit)


def test_the_prefilter_keeps_every_box_a_checked_pose_touches():
    """Standing boxes scattered along a coarsely sampled drive (2.5 s and 6.25 m between
    samples, farther than the car is long): every box that a footprint of the check's sub-step
    poses overlaps, or comes within the yield margin of, is kept by the prefilter of
    ``moving_hits`` (one that measured from the samples alone would drop some)."""
    from jaxpark import trajectory as tr

    rng = np.random.default_rng(0)
    t = np.arange(5) * 2.5
    traj = Trajectory(t=t, x=3.0 + 2.5 * t, y=np.full_like(t, 10.0), yaw=np.zeros_like(t), v=np.full_like(t, 2.5),
                      steer=np.zeros_like(t))
    touched = 0
    for trial in range(20):
        boxes = [{"x": float(x), "y": float(y), "yaw": 0.0, "length": 0.4, "width": 0.4, "vx": 0.0, "vy": 0.0}
                 for x, y in zip(rng.uniform(6.5, 16.0, 8), rng.uniform(8.2, 11.8, 8))]
        case = jaxpark.cases.case_from_json(casekit.case_dict(start={"x": 3.0, "y": 10.0, "yaw": 0.0}, moving=boxes))
        xs, ys, yaws, pose_time = tr.substep_poses(traj)
        feet = np.asarray(case.car.footprint(xs, ys, yaws))
        grown = feet + np.asarray([0, 0, 0, 2 * YIELD_MARGIN, 2 * YIELD_MARGIN])
        near = np.any(np.asarray(jaxpark.geometry.boxes_overlap(grown[:, None], np.asarray(case.moving)[None, :, :5])),
                      axis=0) & np.asarray(case.moving_mask)
        kept = tr._may_come_near(case, feet, pose_time, traj.dt, 0.0)
        assert np.all(kept[near]), (trial, np.flatnonzero(near & ~kept))
        touched += int(near.sum())
    assert touched > 50
