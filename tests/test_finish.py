"""The Reeds-Shepp finish (jaxpark.finish): a clear shot is taken and parks strictly; a shot a
box, a thin pole or a pedestrian standing in the way blocks is not taken.

The lot: BASE_CASE's bay (spot at x = 10, facing +y, a neighbour at x = 7.5) and the car 6.7 m
in front of it, on the bay's axis and heading: the shortest path is a straight reverse into the
bay. The policy is a car that stands still, so whatever moves the car is the finish.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxpark
from jaxpark import decisions, finish, geometry, pedestrians

import casekit

START = {"x": 10.0, "y": 8.0, "yaw": 1.5708}
STAND_STILL = lambda s: jnp.zeros(2)


def _env(**kw):
    return jaxpark.make("perpendicular", lidar_noise=0.0, n_rays=8, grid_size=1, finish="reeds_shepp", **kw)


# Compiled once for every test (params are an argument, the lots have one capacity).
_plan = jax.jit(lambda params, s: finish.plan_finish(params, s, 2))
_run = jax.jit(lambda params, s: decisions.run_episode(params, STAND_STILL, s, 2, 300))
_detours = jax.jit(lambda pose, goal, radius: finish.detour_paths(pose, goal, radius, 1.0))   # 1 m detours


def _state(tmp_path, env, obstacles=None, moving=None):
    base = casekit.BASE_CASE["obstacles"]
    parked_car = {"x": 1.0, "y": 18.0, "yaw": 0.0, "length": 0.5, "width": 0.5}   # one slot of each kind
    resting = {"x": 1.0, "y": 12.0, "yaw": 0.0, "length": 0.5, "width": 0.5, "vx": 0.0, "vy": 0.0}
    case = casekit.load_one(tmp_path, casekit.case_dict(start=START, obstacles=list(base) + (obstacles or [parked_car]),
                                                        moving=moving or [resting]))
    return env.reset_to(case, jax.random.key(0))


def _episode(env, state):
    return _run(env.params, state)


def test_a_clear_shot_is_taken_and_parks_strictly(tmp_path):
    env = _env()
    state = _state(tmp_path, env)
    plan = _plan(env.params, state)
    assert bool(plan.found) and int(plan.candidate) == 0
    assert float(plan.length) == pytest.approx(8.0 - 1.265, abs=0.02)      # the straight reverse
    assert float(plan.actions[0, 1]) < 0.0 and abs(float(plan.actions[0, 0])) < 1e-3
    ep = _episode(env, state)
    info = ep.final.info
    assert bool(info["success"]) and not bool(info["collision"])
    assert int(info["steps"]) < 80                                          # ~7 m at up to 2.5 m/s
    # The same car without the finish stands still until the episode is truncated.
    still = _run(env.params.replace(finish=False), state)
    assert not bool(still.final.info["success"]) and int(still.final.info["steps"]) == 300


@pytest.mark.parametrize("size", [1.0, 0.2], ids=["box", "thin pole"])
def test_a_shot_through_an_obstacle_is_not_taken(tmp_path, size):
    """An obstacle between the car and the bay, a box or a pole thinner than the gap between
    two of the 8 LiDAR rays: the finish checks the lot's map, so the straight shot through it is
    never taken (a longer candidate around it may be), and the car never hits it."""
    env = _env()
    block = {"x": 10.0, "y": 5.8, "yaw": 0.0, "length": size, "width": size}
    state = _state(tmp_path, env, obstacles=[block])
    plan = _plan(env.params, state)
    assert int(plan.candidate) != 0 and (not bool(plan.found) or float(plan.length) > 6.8)
    ep = _episode(env, state)
    assert not bool(ep.final.info["collision"])


def test_a_pedestrian_in_the_way_stops_the_shot_and_one_that_yields_does_not(tmp_path):
    env = _env()
    # Standing on the bay's axis, between the car and the bay: every straight shot meets it.
    standing = {"x": 10.0, "y": 5.8, "yaw": 0.0, "length": 0.5, "width": 0.5, "vx": 0.0, "vy": 0.0}
    state = _state(tmp_path, env, moving=[standing])
    plan = _plan(env.params, state)
    assert int(plan.candidate) != 0 and (not bool(plan.found) or float(plan.length) > 6.8)
    ep = _episode(env, state)
    assert not bool(ep.final.info["collision"])
    # Walking along y = 5.8 toward the bay's axis, it would be there about when the car reversing
    # out of y = 8 is: the prediction has it stop for the car (pedestrians yield, DESIGN §5), so
    # the shot is taken, and the episode agrees: parked, no collision.
    walker = dict(standing, x=12.8, vx=-1.2)
    state = _state(tmp_path, env, moving=[walker])
    assert bool(_plan(env.params, state).found)
    ep = _episode(env, state)
    assert bool(ep.final.info["success"]) and not bool(ep.final.info["collision"])


def test_bad_finish_options_are_refused():
    for kw, word in ((dict(finish="rs"), "finish must be one of"), (dict(finish_reach=0.0), "finish_reach"),
                     (dict(finish_margin=-0.1), "finish_margin"), (dict(finish_candidates=0), "finish_candidates"),
                     (dict(finish_detour=-1.0), "finish_detour"), (dict(finish_detour=8.0), "finish_detour")):
        with pytest.raises(ValueError, match=word):
            jaxpark.make("perpendicular", **kw)


def test_the_decision_records_what_it_drove_and_the_replay_stores_it(tmp_path):
    """``info["action"]`` is the action the finish drove (the policy stood still); the trainer's
    replay stores it where the finish drove (SAC as it is, DQN as the nearest grid index) and the
    policy's own action elsewhere."""
    from jaxpark.agents import core, trainer
    from jaxpark.agents.config import DQNConfig, TrainConfig
    from jaxpark.agents.dqn import action_to_index

    env = _env()
    state = _state(tmp_path, env)
    plan = _plan(env.params, state)
    driven = jax.jit(lambda p, s: decisions.drive(p, s, jnp.zeros(2), 2))(env.params, state)
    assert bool(driven.info["finishing"])
    assert jnp.allclose(driven.info["action"], plan.actions[0]) and float(driven.info["action"][1]) < 0.0
    still = jax.jit(lambda p, s: decisions.drive(p, s, jnp.array([0.3, 0.0]), 2))(env.params.replace(finish=False),
                                                                                  state)
    assert not bool(still.info["finishing"]) and jnp.allclose(still.info["action"], jnp.array([0.3, 0.0]))

    finishing = jnp.array([True, False])
    executed = jnp.stack([plan.actions[0], plan.actions[0]])
    sac = core.make_algorithm(TrainConfig())
    own = jnp.array([[0.5, 0.5], [0.5, 0.5]])
    stored = trainer.executed_actions(sac, finishing, executed, own)
    assert jnp.allclose(stored[0], plan.actions[0]) and jnp.allclose(stored[1], own[1])
    dqn_cfg = TrainConfig(algo="dqn", sac=None, dqn=DQNConfig())
    dqn = core.make_algorithm(dqn_cfg)
    stored = trainer.executed_actions(dqn, finishing, executed, jnp.array([7, 7], jnp.int32))
    assert stored.dtype == jnp.int32
    assert int(stored[0]) == int(action_to_index(dqn_cfg.dqn, plan.actions[0])) and int(stored[1]) == 7


def test_training_with_the_finish_stores_the_finish_s_actions():
    """Curriculum starts 1 m out of the spot: the finish drives most lots at once, and the rows the
    trainer collects hold its actions there (not the uniform random ones the agent drew)."""
    import dataclasses

    from jaxpark.agents import core, trainer
    from jaxpark.agents.config import CurriculumConfig, TrainConfig
    from jaxpark.env import EnvConfig, make_params

    cfg = TrainConfig(hidden=(8,), num_envs=8, batch_size=8, buffer_size=64, learning_starts=1000,
                      env=EnvConfig(n_rays=8, grid_size=1, lidar_noise=0.0, finish="reeds_shepp"),
                      curriculum=CurriculumConfig(walk_min=1.0, walk_max=1.0, p_generator_min=0.0, p_generator_max=0.0))
    algo, params = core.make_algorithm(cfg), make_params(cfg.env)
    ts = trainer.init_state(cfg, algo, params, jax.random.PRNGKey(0))
    step = jax.jit(lambda ts, k: trainer.collect(cfg, algo, params, ts, k))
    ts, _ = step(ts, jax.random.PRNGKey(1))               # every lot starts (the restart is not stored)
    nxt, rows = step(ts, jax.random.PRNGKey(2))
    fin = nxt.env_states.info["finishing"]
    assert int(fin.sum()) >= 4
    assert jnp.allclose(rows["action"][fin], nxt.env_states.info["action"][fin])
    uniform, _ = algo.explore(ts.agent, ts.env_states.obs, jax.random.PRNGKey(2), jnp.array(True))
    assert jnp.allclose(rows["action"][~fin], uniform[~fin])
    assert not jnp.allclose(rows["action"][fin], uniform[fin])
    # Without the finish the rows keep the agent's actions.
    off = dataclasses.replace(cfg, env=dataclasses.replace(cfg.env, finish="none"))
    p_off = make_params(off.env)
    _, rows_off = jax.jit(lambda ts, k: trainer.collect(off, algo, p_off, ts, k))(ts, jax.random.PRNGKey(2))
    assert jnp.allclose(rows_off["action"], uniform)


def _near_spot_states(env, n, seed=0):
    """Lots of ``env`` with the car put 1-6 m from its parked pose (random bearing, heading
    within 0.3 rad of the spot's): where the finish searches."""
    import numpy as np

    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        s = env.reset(jax.random.key(seed * 1000 + i))
        goal = np.asarray(finish.parked_pose(s.case.car, s.case.spot))
        d, a = rng.uniform(1.0, 6.0), rng.uniform(-np.pi, np.pi)
        v = s.vehicle.replace(x=jnp.float32(goal[0] + d * np.cos(a)), y=jnp.float32(goal[1] + d * np.sin(a)),
                              yaw=jnp.float32(goal[2] + rng.uniform(-0.3, 0.3)))
        out.append(s.replace(vehicle=v))
    return out


def test_the_moving_check_stops_early_and_agrees_with_a_sweep_of_every_step():
    """``Pedestrians.meet`` loops over the path's own steps and stops at the first meeting; a
    reference sweeps all ``finish_steps`` with ``lax.scan`` and the plain pedestrian model (no
    cached trig) and counts meetings on the active steps only. They agree on every lot, clear
    or not (in every other lot a pedestrian is put halfway along the path)."""
    from jaxpark import reeds_shepp
    from jaxpark.pedestrians import move_obstacles

    env = jaxpark.make("mixed", lidar_noise=0.0, n_rays=8, grid_size=1, finish="reeds_shepp")
    p = env.params

    def reference(s, feet, active):
        static = s.case.static_obstacles()

        def step(m, foot):
            m = move_obstacles(m, s.case.lot, p.dt, static, foot)
            return m, m[:, :5]

        _, boxes = jax.lax.scan(step, s.moving, feet)
        boxes = boxes.at[..., 3:5].add(2.0 * finish.PEDESTRIAN_MARGIN)
        hit = jnp.any(geometry_overlap(feet[:, None, :], boxes) & s.case.moving_mask, axis=-1)
        return ~jnp.any(hit & active)

    from jaxpark.geometry import boxes_overlap as geometry_overlap

    @jax.jit
    def both(s, block):
        car = s.case.car
        pose = jnp.stack([s.vehicle.x, s.vehicle.y, s.vehicle.yaw])
        goal = finish.parked_pose(car, s.case.spot)
        radius = car.min_turn_radius * finish.RADIUS_SCALE
        cand = reeds_shepp.candidate_paths_jax(pose, goal, radius, 1)
        plan = reeds_shepp.path_controls_jax(pose, cand.types[0], cand.lengths[0], radius, car.wheelbase,
                                             p.max_speed, p.max_accel, p.dt, p.finish_steps, v0=s.vehicle.v,
                                             max_curvature=jnp.tan(car.max_steer) / car.wheelbase)
        feet = car.footprint(plan.pose[:, 0], plan.pose[:, 1], plan.pose[:, 2])
        # Every other lot: the first pedestrian starts, walking slowly, where the path is halfway.
        halfway = feet[jnp.maximum(plan.n_active // 2, 0), :2]
        placed = s.moving.at[0, 0:2].set(halfway).at[0, 5:7].set(jnp.array([0.2, -0.1]))
        s = s.replace(moving=jnp.where(block, placed, s.moving),
                      case=s.case.replace(moving_mask=s.case.moving_mask.at[0].set(block | s.case.moving_mask[0])))
        n = s.case.obstacles.shape[0]
        walkers = pedestrians.Pedestrians(s.moving, s.case.moving_mask, s.case.lot, s.case.static_obstacles(),
                                          (s.box_trig[:, :n], s.box_trig[:, n:]))
        fast = ~walkers.meet(feet, plan.n_active, p.dt, finish.PEDESTRIAN_MARGIN)
        prefix = jnp.all(plan.active == (jnp.arange(plan.active.shape[0]) < plan.n_active))
        return fast, reference(s, feet, plan.active), prefix

    verdicts = []
    for i, s in enumerate(_near_spot_states(env, 48, seed=3)):
        fast, ref, prefix = both(s, i % 2 == 1)
        assert bool(prefix), "a path's active steps are not a prefix"
        assert bool(fast) == bool(ref)
        verdicts.append(bool(fast))
    assert 5 <= sum(verdicts) <= 43


def test_planning_one_lot_takes_real_branches_and_gives_what_the_batch_gives():
    """``rollout_cases`` runs a batch of one lot without ``vmap`` (so the finish's search and the
    shield are skipped where they do not apply); its rows equal those of the same case planned
    in a vmapped batch beside another (floats up to rounding: XLA fuses the two programs
    differently)."""
    import numpy as np

    env = jaxpark.make("mixed", lidar_noise=0.0, n_rays=8, grid_size=1, finish="reeds_shepp", shield=True)
    cases = jaxpark.sample_cases("mixed", 2, 5)
    towards_spot = lambda obs: jnp.array([0.0, -0.3])
    one = [rows for _, _, rows in decisions.rollout_cases(env.params, towards_spot, cases[:1], 2, 0, batch=1)]
    two = [rows for _, _, rows in decisions.rollout_cases(env.params, towards_spot, cases, 2, 0, batch=2)]
    assert len(one) == 1 and len(two) == 2
    for key, value in one[0].items():
        if key != "time_s":
            np.testing.assert_allclose(value, two[0][key], rtol=0, atol=1e-4, err_msg=key)


def _corners_in_spot_frame(car, pose, spot):
    """NumPy: the footprint's four corners ``[4, 2]`` at rear-axle ``pose`` in ``spot``'s frame."""
    x, y, yaw = (float(v) for v in pose)
    off = float(car.center_offset)
    cx, cy = x + off * np.cos(yaw), y + off * np.sin(yaw)
    hl, hw = 0.5 * float(car.length), 0.5 * float(car.width)
    local = np.array([[hl, hw], [hl, -hw], [-hl, -hw], [-hl, hw]])
    rot = np.array([[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]])
    world = local @ rot.T + [cx, cy]
    s = np.asarray(spot, np.float64)
    back = np.array([[np.cos(s[2]), np.sin(s[2])], [-np.sin(s[2]), np.cos(s[2])]])
    return (world - s[:2]) @ back.T


def test_the_nearest_parked_pose_is_strictly_parked_on_the_car_s_own_line():
    """Checked against the corners computed in NumPy: from any pose the nearest strictly parked
    pose has every corner ``TRACKING_SLACK`` inside the spot and at most ``YAW_SHARE`` of the
    strict heading error, centred along the spot's axis; a car with room to spare keeps its
    sideways offset and heading (it only drives along its own line)."""
    car = jaxpark.make_params(jaxpark.EnvConfig()).car
    spot = jnp.array([7.0, 4.0, 0.7, 4.0, 2.0], jnp.float32)
    strict_yaw = np.radians(5.0)
    nearest = jax.jit(jax.vmap(lambda p: finish.nearest_parked_pose(car, spot, p, strict_yaw)))
    rng = np.random.default_rng(0)
    centred = np.asarray(finish.parked_pose(car, spot))
    poses = centred + rng.normal(size=(200, 3)) * [1.0, 1.0, 0.3]
    out = np.asarray(nearest(jnp.asarray(poses, jnp.float32)))
    for p in out:
        corners = _corners_in_spot_frame(car, p, spot)
        assert np.all(np.abs(corners[:, 0]) <= 2.0 - finish.TRACKING_SLACK + 1e-4)
        assert np.all(np.abs(corners[:, 1]) <= 1.0 - finish.TRACKING_SLACK + 1e-4)
        assert abs(float(corners[:, 0].mean())) < 1e-4                   # centred along the axis
        assert abs(float(geometry.wrap_angle(p[2] - 0.7))) <= finish.YAW_SHARE * strict_yaw + 1e-5
    # 30 cm along the axis, 4 cm to the side, 1 degree off: only the 30 cm are driven.
    along, side = np.array([np.cos(0.7), np.sin(0.7)]), np.array([-np.sin(0.7), np.cos(0.7)])
    pose = centred + np.r_[0.3 * along + 0.04 * side, np.radians(1.0)]
    got = np.asarray(nearest(jnp.asarray(pose[None], jnp.float32)))[0]
    moved = got[:2] - pose[:2]
    centre = pose[:2] + float(car.center_offset) * np.array([np.cos(pose[2]), np.sin(pose[2])]) - [7.0, 4.0]
    assert float(moved @ side) == pytest.approx(0.0, abs=1e-5) and float(moved @ along) == pytest.approx(-(centre @ along), abs=1e-5)
    assert float(got[2]) == pytest.approx(float(pose[2]), abs=1e-6)


def test_a_car_just_short_of_a_tight_bay_drives_straight_to_the_nearest_parked_pose(tmp_path):
    """The car 0.5 m short of the bay and 12 cm to the side, neighbours 5 cm outside the bay's
    lines: every path to the centred pose swings a corner into a neighbour, so the finish takes
    a path to the nearest strictly parked pose (a candidate after the ``finish_candidates``
    centred ones), a straight reverse of 0.5 m, and parks strictly."""
    env = _env()
    left = {"x": 8.95 - 0.85, "y": 2.5, "yaw": 1.5708, "length": 3.6, "width": 1.7}
    right = {"x": 11.05 + 0.85, "y": 2.5, "yaw": 1.5708, "length": 3.6, "width": 1.7}
    off = 0.5 * 3.57 - 0.55
    start = {"x": 10.12, "y": 3.0 - off, "yaw": 1.5708}
    case = casekit.load_one(tmp_path, casekit.case_dict(start=start, obstacles=[left, right], moving=[
        {"x": 1.0, "y": 12.0, "yaw": 0.0, "length": 0.5, "width": 0.5, "vx": 0.0, "vy": 0.0}]))
    state = env.reset_to(case, jax.random.key(0))
    plan = _plan(env.params, state)
    assert bool(plan.found) and int(plan.candidate) >= int(env.config.finish_candidates)
    assert float(plan.length) == pytest.approx(0.5, abs=0.01)
    ep = _episode(env, state)
    assert bool(ep.final.info["success"]) and not bool(ep.final.info["collision"])
    # Farther out than NEAREST_REACH only the centred candidates are tried (none may be clear).
    far = dict(start, y=start["y"] + finish.NEAREST_REACH + 0.2)
    case = casekit.load_one(tmp_path, casekit.case_dict(start=far, obstacles=[left, right], moving=[
        {"x": 1.0, "y": 12.0, "yaw": 0.0, "length": 0.5, "width": 0.5, "vx": 0.0, "vy": 0.0}]), name="far.json")
    assert int(_plan(env.params, env.reset_to(case, jax.random.key(0))).candidate) < int(env.config.finish_candidates)


def test_detour_paths_drive_the_detour_first_and_end_at_the_goal():
    """Against the NumPy Reeds-Shepp code (tested against OMPL): each valid detour candidate is
    one of the six detours (1 m forward or back, left, straight or right) then a Reeds-Shepp
    path from its end whose length is one of the shortest from there; its segments chained end
    exactly at the goal; the candidates come shortest first."""
    from jaxpark import reeds_shepp

    rng = np.random.default_rng(4)
    radius = 4.0
    for _ in range(20):
        start = rng.uniform([-6, -6, -np.pi], [6, 6, np.pi])
        goal = np.array([0.0, 0.0, rng.uniform(-np.pi, np.pi)])
        c = _detours(jnp.asarray(start, jnp.float32), jnp.asarray(goal, jnp.float32), jnp.float32(radius))
        assert c.types.shape == (6 * finish.DETOUR_CANDIDATES, 5) and bool(c.valid.any())
        length = np.asarray(c.length)
        assert np.all(np.diff(length[np.isfinite(length)]) >= 0.0)
        firsts = set()
        for q in np.flatnonzero(np.asarray(c.valid)):
            types, lengths = np.asarray(c.types[q]), np.asarray(c.lengths[q], np.float64)
            assert abs(abs(lengths[0]) - 1.0) < 1e-6
            firsts.add((int(types[0]), float(np.sign(lengths[0]))))
            path = reeds_shepp.ReedsSheppPath.from_segments(["LSR"[1 - t] for t in types], lengths)
            end = reeds_shepp.path_end(start, path, radius)
            np.testing.assert_allclose(end[:2], goal[:2], atol=2e-3)
            assert abs(float(geometry.wrap_angle(end[2] - goal[2]))) < 1e-3
            assert float(c.length[q]) == pytest.approx(np.abs(lengths).sum(), abs=1e-3)
            detour = reeds_shepp.ReedsSheppPath.from_segments(["LSR"[1 - int(types[0])]], lengths[:1])
            after = reeds_shepp.path_end(start, detour, radius)
            shortest = reeds_shepp.shortest_path(after, goal, radius).length
            assert float(c.length[q]) >= 1.0 + shortest - 1e-3
        assert len(firsts) >= 2


def test_a_blocked_car_takes_a_detour_only_when_no_direct_path_is_clear():
    """Cars 1-6 m from their parked pose in mixed lots: with ``finish_detour`` the plan is the
    one without it wherever a direct path is clear; where none is, it is a detour (a candidate
    after the direct ones) in some lots, and every detour taken is clear of the lot's map (an
    independent NumPy check of its samples)."""
    from jaxpark import reeds_shepp
    import reference as ref

    env = jaxpark.make("mixed", lidar_noise=0.0, n_rays=8, grid_size=1, finish="reeds_shepp")
    plain, detoured = env.params, env.params.replace(finish_detour=1.0)
    n_direct = plain.finish_candidates + finish.NEAREST_CANDIDATES
    taken = 0
    for s in _near_spot_states(env, 60, seed=9):
        a, b = _plan(plain, s), _plan(detoured, s)
        if bool(a.found):
            assert int(b.candidate) == int(a.candidate)
            np.testing.assert_allclose(b.actions, a.actions, atol=1e-6)
            continue
        if not bool(b.found) or int(b.candidate) < n_direct:
            continue
        taken += 1
        car, pose = s.case.car, jnp.stack([s.vehicle.x, s.vehicle.y, s.vehicle.yaw])
        radius = car.min_turn_radius * finish.RADIUS_SCALE
        c = _detours(pose, finish.parked_pose(car, s.case.spot), radius)
        q = int(b.candidate) - n_direct
        assert float(c.length[q]) == pytest.approx(float(b.length), abs=1e-4)
        types, lengths = np.asarray(c.types[q]), np.asarray(c.lengths[q], np.float64)
        path = reeds_shepp.ReedsSheppPath.from_segments(["LSR"[1 - t] for t in types], lengths)
        rc, boxes = ref.ref_car(car), np.asarray(s.case.obstacles)[np.asarray(s.case.obstacle_mask)]
        xs, ys, yaws, _, _ = reeds_shepp.sample_path(np.asarray(pose, np.float64), path, float(radius), 0.05)
        for x, y, yaw in zip(xs, ys, yaws):
            foot = rc.footprint(x, y, yaw)
            assert not any(ref.boxes_overlap(foot, box) for box in boxes)
            assert not ref.box_outside_lot(foot, 20.0, 20.0)
    assert taken >= 1


def test_driven_poses_are_the_bicycle_s_steps_and_the_checker_s_substeps():
    """Against the NumPy bicycle (tests/reference.py) stepped one ``dt`` at a time and the
    checker's interpolation (``trajectory.substep_poses``): every ``DRIVEN_SUBSTEPS``-th driven
    pose is the car's pose after that many env steps under the actions that give the speeds and
    steering angles asked for, and the poses between are the ones ``check_trajectory`` checks."""
    import inspect

    import reference as ref
    from jaxpark.trajectory import Trajectory, check_trajectory, substep_poses
    from jaxpark.vehicle import car_preset

    assert finish.DRIVEN_SUBSTEPS == inspect.signature(check_trajectory).parameters["substeps"].default
    car, rc = car_preset("default"), ref.ref_car(car_preset("default"))
    dt, max_accel, n = 0.1, 2.0, 40
    drive = jax.jit(lambda pose, speed, steer: finish.driven_poses(car, pose, speed, steer, dt))
    rng = np.random.default_rng(5)
    for _ in range(5):
        x, y, yaw, v0 = rng.uniform([2, 2, -np.pi, -2.5], [18, 18, np.pi, 2.5])
        # A speed profile the env can drive (|dv| <= max_accel dt, |v| <= max_speed), through a
        # gear change, and steering anywhere in the car's range.
        speed = np.clip(v0 + np.cumsum(rng.uniform(-1, 1, n) * max_accel * dt), -2.5, 2.5)
        steer = rng.uniform(-1, 1, n) * float(car.max_steer)
        got = np.asarray(drive(jnp.asarray([x, y, yaw], jnp.float32), jnp.asarray(speed, jnp.float32),
                               jnp.asarray(steer, jnp.float32)))
        assert got.shape == (n * finish.DRIVEN_SUBSTEPS + 1, 3)
        poses, v = [(x, y, yaw)], v0
        for t in range(n):
            action = (steer[t] / float(car.max_steer), (speed[t] - v) / (max_accel * dt))
            px, py, pyaw, v, _ = ref.bicycle_step(rc, *poses[-1], v, action, dt=dt, max_accel=max_accel)
            poses.append((px, py, pyaw))
        poses = np.asarray(poses)
        np.testing.assert_allclose(got[::finish.DRIVEN_SUBSTEPS, :2], poses[:, :2], atol=1e-4)
        assert np.abs(geometry.wrap_angle(got[::finish.DRIVEN_SUBSTEPS, 2] - poses[:, 2])).max() < 1e-4
        traj = Trajectory(t=np.arange(n + 1) * dt, x=poses[:, 0], y=poses[:, 1], yaw=poses[:, 2],
                          v=np.zeros(n + 1), steer=np.zeros(n + 1), success=False, collision=False, method="test")
        xs, ys, yaws, _ = substep_poses(traj, finish.DRIVEN_SUBSTEPS)
        np.testing.assert_allclose(got[:, 0], xs, atol=1e-4)
        np.testing.assert_allclose(got[:, 1], ys, atol=1e-4)
        assert np.abs(geometry.wrap_angle(got[:, 2] - yaws)).max() < 1e-4


def test_a_finish_whose_driven_steps_would_touch_an_obstacle_is_not_taken(tmp_path):
    """The path is checked with ``finish_margin`` every 0.1 m, and the steps the car will drive
    once more with ``DRIVEN_MARGIN`` (a car that joins an arc at speed cuts it by centimetres).
    With ``finish_margin = 0``, a post 5 mm beside the straight reverse lets the path through,
    the driven steps do not: no finish. 2 cm beside it, both are clear and the car parks."""
    env = _env(finish_margin=0.0)
    half = 0.5 * float(env.params.car.width)
    for gap, taken in ((0.005, False), (0.02, True)):
        post = {"x": 10.0 + half + gap + 0.1, "y": 5.5, "yaw": 0.0, "length": 0.2, "width": 0.6}
        state = _state(tmp_path, env, obstacles=[post])
        plan = _plan(env.params, state)
        assert bool(plan.found) is taken, gap
        if taken:
            assert int(plan.candidate) == 0
            ep = _episode(env, state)
            assert bool(ep.final.info["success"]) and not bool(ep.final.info["collision"])
