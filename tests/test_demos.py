"""Demonstrations: the tracker against closed forms and against Hybrid A* plans, the demo set's
bookkeeping, demo starts, mixed batches, the BC and large-margin losses by hand, pretraining."""

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxpark
from jaxpark.agents import CurriculumConfig, DemoConfig, DQNConfig, SACConfig, TrainConfig
from jaxpark.agents import curriculum
from jaxpark.agents import demos as dm
from jaxpark.agents import dqn, sac
from jaxpark.agents import trainer as tr
from jaxpark.autoreset import autoreset_step
from jaxpark.env import EnvConfig, make_params
from jaxpark.planners.hybrid_astar import HybridAStarConfig, plan
from jaxpark.vehicle import VehicleState, bicycle_step

ENV = EnvConfig(n_rays=8, grid_size=1)
PARAMS = make_params(ENV)
CAR = PARAMS.car
DEMOS = DemoConfig(enabled=True, n_lots=3, pretrain_steps=20, batch_share=0.25)
TINY = TrainConfig(hidden=(16, 16), num_envs=4, batch_size=16, buffer_size=256, learning_starts=8, updates_per_step=1,
                   log_every=32, eval_every=32, eval_episodes=2, checkpoint_every=64, total_steps=64,
                   env=ENV, demos=DEMOS)


def _vehicle(x=5.0, y=5.0, yaw=0.3, v=0.0, steer=0.0):
    f = lambda a: jnp.asarray(a, jnp.float32)
    return VehicleState(x=f(x), y=f(y), yaw=f(yaw), v=f(v), steer=f(steer))


def test_tracker_reaches_a_straight_target_in_one_step():
    vehicle = _vehicle(v=1.0)
    # A target 0.12 m straight ahead: speed 1.2 m/s is within one step's acceleration (0.2 m/s).
    c, s = math.cos(0.3), math.sin(0.3)
    target = jnp.array([5.0 + 0.12 * c, 5.0 + 0.12 * s, 0.3, 0.0])
    action = dm.tracker_action(CAR, vehicle, target, target, 0.1, 2.5, 2.0)
    np.testing.assert_allclose(action, [0.0, 1.0], atol=1e-5)     # (1.2 - 1.0) / (2 * 0.1) = 1
    moved = bicycle_step(CAR, vehicle, action, 0.1, 2.5, 2.0)
    np.testing.assert_allclose([moved.x, moved.y], target[:2], atol=1e-5)


def test_held_tracker_action_reaches_a_straight_target_in_three_steps():
    """Held for k = 3 steps, a constant throttle u covers 3 v dt + u a dt^2 (1 + 2 + 3) metres."""
    vehicle = _vehicle(v=1.0)
    c, s = math.cos(0.3), math.sin(0.3)
    d = 3 * 1.0 * 0.1 + 0.5 * 2.0 * 0.01 * 6      # u = 0.5: 0.36 m
    target = jnp.array([5.0 + d * c, 5.0 + d * s, 0.3, 0.0])
    action = dm.tracker_action(CAR, vehicle, target, target, 0.1, 2.5, 2.0, repeat=3)
    np.testing.assert_allclose(action, [0.0, 0.5], atol=1e-5)
    moved = vehicle
    for _ in range(3):
        moved = bicycle_step(CAR, moved, action, 0.1, 2.5, 2.0)
    np.testing.assert_allclose([moved.x, moved.y], target[:2], atol=1e-5)


def test_tracker_follows_an_arc_chord_by_chord():
    """On an Euler arc the next heading is the chord direction: the tracker reproduces the very
    action that generated the reference."""
    vehicle = _vehicle(v=1.0)
    true = jnp.array([0.6, 0.0])            # steer 0.6 of max, constant speed
    a = bicycle_step(CAR, vehicle, true, 0.1, 2.5, 2.0)
    b = bicycle_step(CAR, a, true, 0.1, 2.5, 2.0)
    pose = lambda s: jnp.stack([s.x, s.y, s.yaw, s.steer])
    # The chord a -> b leaves along a's heading, which the tracker aims at as the mean of the two
    # reference headings: give it the pose one half-turn back so that mean equals a.yaw exactly.
    half = 0.5 * (b.yaw - a.yaw)
    target, after = pose(a), pose(a).at[2].add(2 * half)
    action = dm.tracker_action(CAR, vehicle, target, after, 0.1, 2.5, 2.0, lateral_gain=0.0)
    # A speed of 1 m/s keeps: throttle 0; the steering turns the car to a.yaw + half in one step.
    turned = bicycle_step(CAR, vehicle, action, 0.1, 2.5, 2.0)
    np.testing.assert_allclose(action[1], 0.0, atol=1e-4)
    np.testing.assert_allclose(turned.yaw, a.yaw + half, atol=1e-5)


@pytest.fixture(scope="module")
def built():
    return dm.build_demos(PARAMS, DEMOS)


def test_demonstrations_are_planned_under_a_node_budget():
    """No clock limits the demonstration planner: only the node budget, so the same config plans
    the same references on any machine (here: twice in a row, bit for bit)."""
    planner = dm.planner_config(dataclasses.replace(DEMOS, max_expansions=5000, curvature_scale=0.8))
    assert planner.time_limit_s == 0.0 and planner.max_expansions == 5000 and planner.curvature_scale == 0.8
    first = dm.plan_references(PARAMS, 2, seed=7, planner=planner)
    again = dm.plan_references(PARAMS, 2, seed=7, planner=planner)
    for a, b in zip(first[:3], again[:3]):
        assert all(jax.tree_util.tree_leaves(jax.tree_util.tree_map(np.array_equal, a, b)))
    assert first[3]["planned"] == 2


def test_tracked_hybrid_astar_plans_park_in_the_env(built):
    demos, stats = built
    assert stats["planned"] == stats["parked"] == DEMOS.n_lots
    assert stats["transitions"] == int(demos.buffer.size) == int(jnp.sum(demos.count))
    # Each lot's rows are contiguous, start at the lot's start pose and the last one terminates.
    data = demos.buffer.data
    for j in range(DEMOS.n_lots):
        first, count = int(demos.first[j]), int(demos.count[j])
        np.testing.assert_allclose(demos.pose[first, :3], demos.cases.start[j], atol=1e-6)
        np.testing.assert_allclose(demos.pose[first, 3:], 0.0)
        assert bool(data["terminated"][first + count - 1]) and not bool(jnp.any(data["terminated"][first:first + count - 1]))
        assert float(data["reward"][first + count - 1]) > 5.0   # the success bonus


@pytest.mark.parametrize("repeat,tolerance", [(1, 0.02), (2, 0.15)])
def test_tracker_stays_on_the_planned_path(repeat, tolerance):
    """The tracked plan parks; the decision poses stay on the reference samples they were taken
    at: within 2 cm stepping every ``dt``; with each action held two steps within 15 cm, the
    worst at a gear change (measured 4-13 cm there, 1-3 cm elsewhere), where a held throttle
    cannot stop exactly on the cusp."""
    case = jaxpark.make("perpendicular", n_rays=8, grid_size=1).sample_lot(jax.random.PRNGKey(3))
    traj = plan(case, dm.planner_config())
    assert traj.success
    ref = jnp.asarray(np.stack([traj.x, traj.y, traj.yaw, traj.steer], 1), jnp.float32)
    rows, success = dm.track(PARAMS, case, ref, len(traj), jax.random.PRNGKey(0), repeat * (len(traj) // repeat + 10),
                             repeat=repeat)
    assert bool(success)
    n = int(jnp.sum(rows["valid"]))
    assert n <= len(traj) // repeat + 2
    at = np.minimum(np.arange(n) * repeat, len(traj) - 1)
    dev = np.hypot(rows["pose"][:n, 0] - traj.x[at], rows["pose"][:n, 1] - traj.y[at])
    assert dev.max() < tolerance, dev.max()


def test_save_and_load_demos_round_trip(built, tmp_path):
    demos, _ = built
    dm.save_demos(tmp_path / "d.npz", demos)
    back = dm.load_demos(tmp_path / "d.npz")
    assert jax.tree_util.tree_structure(back) == jax.tree_util.tree_structure(demos)
    for a, b in zip(jax.tree_util.tree_leaves(back), jax.tree_util.tree_leaves(demos)):
        np.testing.assert_array_equal(a, b)
    np.savez(tmp_path / "bad.npz", pose=np.zeros(3))
    with pytest.raises(ValueError, match="bad.npz.*missing"):
        dm.load_demos(tmp_path / "bad.npz")


def test_demo_start_levels(built):
    demos, _ = built
    keys = jax.random.split(jax.random.PRNGKey(0), 64)
    case0, pose0 = jax.vmap(dm.demo_start, in_axes=(None, 0, None))(demos, keys, 0.0)
    last = demos.first + demos.count - 1
    spots = np.asarray(demos.cases.spot)
    lots = [int(np.argmin(np.abs(spots - np.asarray(c)).sum(axis=1))) for c in case0.spot]
    for p, j in zip(pose0, lots):   # level 0: the last state before parking, on that lot
        np.testing.assert_allclose(p, demos.pose[last[j]], atol=1e-6)
    _, pose1 = jax.vmap(dm.demo_start, in_axes=(None, 0, None))(demos, keys, 1.0)
    rows = [int(np.argmin(np.abs(np.asarray(demos.pose) - np.asarray(p)).sum(axis=1))) for p in pose1]
    assert len(set(rows)) > 10      # level 1: anywhere along the demonstrations


def test_mixed_batch_and_bc_weight(built):
    demos, _ = built
    from jaxpark.agents import replay as rb
    example = jax.tree_util.tree_map(lambda a: a[0], demos.buffer.data)
    buffer = rb.add(rb.init(example, 64), jax.tree_util.tree_map(lambda a: a[:10], demos.buffer.data))
    cfg = dataclasses.replace(TINY, demos=dataclasses.replace(DEMOS, bc_weight=2.0, bc_weight_end=0.0, bc_decay_steps=100))
    batch = tr.mixed_batch(cfg, buffer, demos, jax.random.PRNGKey(0), jnp.asarray(50))
    assert batch["obs"].shape == (16, PARAMS.obs_dim) and int(jnp.sum(batch["demo"])) == tr.demo_rows(cfg) == 4
    assert bool(jnp.all(batch["demo"][-4:])) and not bool(jnp.any(batch["demo"][:-4]))
    assert float(batch["bc_weight"]) == pytest.approx(1.0)
    assert float(tr.bc_weight(cfg, jnp.asarray(500))) == pytest.approx(0.0)
    # n-step replay rows: the demonstration rows stay one-step (discount gamma).
    n_cfg = dataclasses.replace(cfg, n_step=3, num_envs=2)
    n_batch = tr.mixed_batch(n_cfg, buffer, demos, jax.random.PRNGKey(0), jnp.asarray(50))
    demo = np.asarray(n_batch["demo"])
    np.testing.assert_allclose(np.asarray(n_batch["discount"])[demo], cfg.gamma)
    assert "discount" not in batch


def test_sac_bc_term_by_hand():
    d = PARAMS.obs_dim
    agent = sac.make_sac(TINY).init(jax.random.PRNGKey(1), d).replace(log_alpha=jnp.log(0.1))
    k = jax.random.split(jax.random.PRNGKey(2), 3)
    batch = {"obs": jax.random.normal(k[0], (4, d)), "action": jax.random.uniform(k[1], (4, 2), minval=-1, maxval=1),
             "reward": jnp.ones(4), "next_obs": jax.random.normal(k[2], (4, d)), "terminated": jnp.zeros(4, bool),
             "valid": jnp.ones(4, bool)}
    demo = {**batch, "demo": jnp.array([False, False, True, True]), "bc_weight": jnp.asarray(3.0)}
    key = jax.random.PRNGKey(5)
    actor_loss = jax.jit(lambda b: sac.losses(TINY, agent, b, key)[1](agent.actor)[0])
    actor, _ = sac.networks(TINY)
    mean = jnp.tanh(actor.apply(agent.actor, batch["obs"])[0])
    bc = jnp.mean(jnp.sum((mean[2:] - batch["action"][2:]) ** 2, axis=-1))
    np.testing.assert_allclose(actor_loss(demo), actor_loss(batch) + 3.0 * bc, rtol=1e-5)


def test_margin_loss_by_hand():
    q = jnp.array([[1.0, 2.0, 0.5], [3.0, 0.0, 0.0]])
    # row 0, expert 0: max(1, 2.8, 1.3) - 1 = 1.8; row 1, expert 0: max(3, 0.8, 0.8) - 3 = 0
    np.testing.assert_allclose(dqn.margin_loss(q, jnp.array([0, 0]), 0.8), [1.8, 0.0], rtol=1e-6)


def test_dqn_demo_actions_snap_to_the_grid():
    quantize, store = dqn.demo_actions(DQNConfig())
    a = jnp.array([[0.3, 0.6], [-0.9, -0.2]])
    np.testing.assert_allclose(quantize(a), [[0.5, 1.0], [-1.0, 0.0]])
    np.testing.assert_array_equal(store(quantize(a)), store(a))


@pytest.mark.parametrize("algo", ["sac", "dqn"])
def test_pretraining_imitates_and_training_runs(algo, built):
    demos_cfg = dataclasses.replace(DEMOS, pretrain_steps=300, bc_weight=5.0)
    if algo == "sac":
        cfg = dataclasses.replace(TINY, demos=demos_cfg, sac=SACConfig(actor_lr=3e-3))
    else:
        cfg = dataclasses.replace(TINY, algo="dqn", sac=None, demos=demos_cfg, dqn=DQNConfig(lr=3e-3))
    trainer = tr.make_trainer(cfg, donate=False)
    with pytest.raises(ValueError, match="demonstrations"):
        trainer.init(jax.random.PRNGKey(0))                  # demos enabled: the trainer needs them
    demos, _ = dm.plan_demos(cfg) if algo == "dqn" else built   # DQN's are tracked on its grid
    ts = trainer.init(jax.random.PRNGKey(0), demos)
    obs = demos.buffer.data["obs"].astype(jnp.float32)
    target = demos.buffer.data["action"]
    if algo == "dqn":
        assert target.dtype == jnp.int32                     # stored as grid indices
        target = dqn.index_to_action(cfg.dqn, target)
    err = lambda ts: float(jnp.mean(jnp.abs(trainer.algo.policy(trainer.algo.export(ts.agent), obs) - target)))
    before = err(ts)
    ts, metrics = trainer.pretrain(ts, cfg.demos.pretrain_steps)
    assert err(ts) < 0.7 * before, (before, err(ts))
    ts, metrics = trainer.train_chunk(ts, trainer.iters_per_chunk)
    assert all(np.isfinite(float(v)) for v in metrics.values())
    assert int(ts.step) == cfg.log_every


def test_curvature_scale_is_validated():
    case = jaxpark.make("perpendicular").sample_lot(jax.random.PRNGKey(0))
    with pytest.raises(ValueError, match="curvature_scale"):
        plan(case, HybridAStarConfig(curvature_scale=1.5))


def test_collection_restarts_from_demonstration_states(built):
    """A lot that resets under the curriculum with demonstrations starts at a demonstration
    state, speed and steering included (p_generator 0: always a curriculum start), tagged."""
    demos, _ = built
    cur = CurriculumConfig(p_generator_min=0.0, p_generator_max=0.0)
    state = jaxpark.reset(PARAMS, jax.random.PRNGKey(0))
    state = state.replace(done=jnp.ones((), bool), case=jax.tree_util.tree_map(lambda a: a[0], demos.cases))
    step = jax.jit(lambda s: autoreset_step(PARAMS, s, jnp.zeros(2), 1, curriculum.reset_fn(cur, 0.0, demos)))
    nxt, tag = step(state)
    assert bool(tag) and not bool(nxt.done)
    v = nxt.vehicle
    pose = np.array([v.x, v.y, v.yaw, v.v, v.steer])
    last = np.asarray(demos.first + demos.count - 1)
    assert np.min(np.abs(np.asarray(demos.pose)[last] - pose).sum(axis=1)) < 1e-5
