"""The environment: the public surface of DESIGN §7, vmapping, compile-once, and transition by
transition agreement with the NumPy reference (tests/reference.py)."""

import dataclasses
import math

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import casekit
import jaxpark
import reference as ref
from jaxpark.cases import pad_case

N = 1024          # lots in the vmapped batch
T = 60            # steps of the random-action episodes
INFO_KEYS = {"success", "loose_success", "collision", "terminated", "truncated", "steps", "lidar", "nan_actions",
             "dist", "yaw_error"}


def host(tree):
    """A numpy copy of a pytree (PRNG keys as their raw data)."""
    def conv(a):
        if isinstance(a, jax.Array) and jnp.issubdtype(a.dtype, jax.dtypes.prng_key):
            a = jax.random.key_data(a)
        return np.asarray(a)
    return jax.tree_util.tree_map(conv, tree)


def lot(tree, i):
    return jax.tree_util.tree_map(lambda a: a[i], tree)


@chex.assert_max_traces(n=1)
def pure_step(params, state, action):
    """The library's pure step; chex fails the test if it is ever traced a second time."""
    return jaxpark.step(params, state, action)


@pytest.fixture(scope="module")
def batch(perp_env):
    """1024 perpendicular lots reset with vmap, a jitted vmapped step, and a random-action run."""
    vreset = jax.jit(jax.vmap(jaxpark.reset, in_axes=(None, 0)))
    vstep = jax.jit(jax.vmap(pure_step, in_axes=(None, 0, 0)))
    states = vreset(perp_env.params, jax.random.split(jax.random.key(7), N))
    rng = np.random.default_rng(8)
    bias = np.c_[rng.uniform(-1, 1, N), rng.choice([-1.0, -0.4, 0.5, 1.0], N)]
    history, actions = [host(states)], []
    s = states
    for t in range(T):
        a = bias + rng.normal(0, 0.5, (N, 2))
        a[rng.uniform(size=N) < 0.05] *= 3.0          # out-of-range inputs are clipped
        a = a.astype(np.float32)
        s = vstep(perp_env.params, s, jnp.asarray(a))
        actions.append(a)
        history.append(host(s))
    return dict(vreset=vreset, vstep=vstep, states=states, history=history, actions=actions)


# ----------------------------------------------------------------------------------------------
# The public surface, exactly as DESIGN §7 writes it.

def test_public_surface(perp_env, tmp_path):
    env = jaxpark.make("perpendicular", lidar_noise=0.0)
    key = jax.random.key(0)
    state = env.reset(key)
    assert isinstance(state, jaxpark.State)
    D = env.obs_dim
    assert D == 9 + 64 + 16 * 16 == env.params.obs_dim
    assert state.obs.shape == (D,) and state.obs.dtype == jnp.float32
    assert state.reward.shape == () and state.reward.dtype == jnp.float32
    assert state.done.shape == () and state.done.dtype == jnp.bool_
    for k in ("x", "y", "yaw", "v"):
        assert getattr(state.vehicle, k).shape == ()
    assert INFO_KEYS <= set(state.info)
    assert state.info["lidar"].shape == (64,)
    lidar = np.asarray(state.info["lidar"])
    assert np.all(lidar > 0) and np.all(lidar <= 10.0) and lidar.max() > 2.0     # metres, not normalised
    np.testing.assert_allclose(np.asarray(state.obs[9:73]), lidar / 10.0, atol=1e-6)
    action = jnp.array([0.3, 0.5], jnp.float32)
    s1 = env.step(state, action)
    s2 = jax.jit(jaxpark.step)(env.params, state, action)   # the pure function (jitted; eager is slow)
    for a, b in zip(jax.tree_util.tree_leaves(host(s1)), jax.tree_util.tree_leaves(host(s2))):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    assert int(s1.info["steps"]) == 1 and float(s1.vehicle.v) == pytest.approx(0.1)
    assert s1.obs.shape == (D,)
    # reset is deterministic per key and differs between keys
    again = env.reset(key)
    np.testing.assert_array_equal(np.asarray(again.obs), np.asarray(state.obs))
    other = env.reset(jax.random.key(1))
    assert not np.allclose(np.asarray(other.case.spot), np.asarray(state.case.spot))
    # reset_to a case from load_cases
    path = casekit.write(tmp_path / "c.json", [casekit.case_dict()])
    case = jaxpark.load_cases(path)[0]
    s = env.reset_to(case, key)
    assert float(s.vehicle.x) == pytest.approx(4.0) and float(s.vehicle.y) == pytest.approx(8.0)
    assert float(s.vehicle.yaw) == 0.0 and float(s.vehicle.v) == 0.0
    assert s.obs.shape == (D,) and not bool(s.done) and int(s.info["steps"]) == 0
    assert env.params.n_rays == 64 and env.params.grid_size == 16


STATIC_PARAMS = {"scenario", "n_rays", "grid_size", "max_obstacles", "max_moving", "max_polygons", "max_vertices",
                 "shield", "scan_rays", "shield_scan", "shield_substitute", "shield_map", "shield_recover",
                 "guide", "guide_cells", "guide_lazy", "lidar_reduce", "rs_shaping", "track_moving", "finish", "finish_reach", "finish_candidates",
                 "finish_detour", "finish_steps", "brake_steps"}


def test_params_leaves_are_the_array_fields_and_static_fields_shape_the_treedef():
    """EnvParams is a flax struct dataclass: its leaves are exactly those of its array fields;
    the shape-determining fields are static (``pytree_node=False``): not leaves, but part of the
    treedef, so changing one is a new structure (a new compile), not a new value."""
    params = jaxpark.make("perpendicular", lidar_noise=0.0).params
    assert isinstance(params, jaxpark.EnvParams) and dataclasses.is_dataclass(params)
    fields = dataclasses.fields(params)
    static = {f.name for f in fields if not f.metadata.get("pytree_node", True)}
    assert static == STATIC_PARAMS
    leaves = jax.tree_util.tree_leaves(params)
    array_fields = [f.name for f in fields if f.name not in static]
    assert len(leaves) == sum(len(jax.tree_util.tree_leaves(getattr(params, name))) for name in array_fields)
    assert all(isinstance(l, (jax.Array, np.ndarray, np.generic)) for l in leaves)
    treedef = jax.tree_util.tree_structure(params)
    changed = {"scenario": "parallel", "n_rays": 32, "grid_size": 8, "shield": True, "lidar_reduce": "min",
               "track_moving": 2, "max_obstacles": 20, "finish": True}
    for name, value in changed.items():
        other = params.replace(**{name: value})
        assert jax.tree_util.tree_structure(other) != treedef, name
        assert len(jax.tree_util.tree_leaves(other)) == len(leaves), name
    # an array field changes a leaf, not the structure
    noisy = params.replace(lidar_noise=jnp.float32(0.3))
    assert jax.tree_util.tree_structure(noisy) == treedef


def test_reset_to_obs_head_matches_reference(perp_env, tmp_path):
    case = casekit.load_one(tmp_path, casekit.case_dict())
    s = perp_env.reset_to(case, jax.random.key(3))
    rc, p = ref.ref_case(case), ref.RefParams()
    np.testing.assert_allclose(np.asarray(s.obs[:9]), ref.obs_head(p, rc, 4.0, 8.0, 0.0, 0.0, 0.0), atol=1e-5)
    lidar, grid = ref.sensors(p, rc, 4.0, 8.0, 0.0, rc.moving)
    np.testing.assert_allclose(np.asarray(s.info["lidar"]), lidar, atol=1e-4)
    np.testing.assert_array_equal(np.asarray(s.obs[73:]).reshape(16, 16), grid)


# ----------------------------------------------------------------------------------------------
# vmap, compile once, static shapes.

def test_vmap_over_1024_lots(batch, perp_env):
    states = batch["states"]
    assert states.obs.shape == (N, perp_env.obs_dim)
    assert states.vehicle.x.shape == (N,) and states.done.shape == (N,)
    spots = np.asarray(states.case.spot)
    assert len(np.unique(spots.round(4), axis=0)) > N * 0.99        # every lot is its own
    out = batch["vstep"](perp_env.params, states, jnp.zeros((N, 2)))
    assert out.obs.shape == (N, perp_env.obs_dim)
    np.testing.assert_array_equal(np.asarray(out.info["steps"]), 1)


def test_compiles_once_and_shapes_are_static(batch, perp_env):
    """pure_step is wrapped in chex.assert_max_traces(n=1): new states (including auto-resets and
    a different noise level) must not retrace it."""
    vstep = batch["vstep"]
    s = batch["states"]
    struct0 = jax.tree_util.tree_structure(s)
    shapes0 = [(a.shape, a.dtype) for a in jax.tree_util.tree_leaves(s)]
    noisy = jaxpark.make("perpendicular", lidar_noise=0.3, max_steps=7).params
    resets = 0
    for i in range(12):
        prev = s
        s = vstep(noisy if i % 2 else perp_env.params, s, jnp.full((N, 2), 0.1 * i - 0.5, jnp.float32))
        assert jax.tree_util.tree_structure(s) == struct0
        assert [(a.shape, a.dtype) for a in jax.tree_util.tree_leaves(s)] == shapes0
        was_done, steps_before = np.asarray(prev.done), np.asarray(prev.info["steps"])
        steps = np.asarray(s.info["steps"])
        if i == 7:
            # step 8 runs under max_steps = 7: every lot that got that far is truncated (or ended)
            reached = steps_before == 7
            assert reached.sum() > N // 4
            assert np.asarray(s.done)[reached].all()
            assert (np.asarray(s.info["truncated"]) | np.asarray(s.info["terminated"]))[reached].all()
        # auto-reset out of every done state: a fresh lot, steps 0, reward 0, not done
        assert np.all(steps[was_done] == 0) and np.all(np.asarray(s.reward)[was_done] == 0.0)
        assert not np.asarray(s.done)[was_done].any()
        spots_before, spots = np.asarray(prev.case.spot)[was_done], np.asarray(s.case.spot)[was_done]
        assert np.all(np.any(np.abs(spots - spots_before) > 1e-6, axis=-1))
        assert np.all(steps[~was_done] == steps_before[~was_done] + 1)
        resets += int(was_done.sum())
    assert resets > N // 4                        # the max_steps = 7 truncations came back as resets
    # one compiled function for all of it: the fixture's 60 steps, both params, new states
    assert vstep._cache_size() == 1


def test_vmap_over_params(batch, perp_env):
    """Two different lidar_noise values stacked as a batch of params."""
    noisy = jaxpark.make("perpendicular", lidar_noise=0.5).params
    both = jax.tree_util.tree_map(lambda a, b: jnp.stack([a, b]), perp_env.params, noisy)
    assert both.lidar_noise.shape == (2,)
    two = lot(batch["states"], slice(0, 2))
    vp = jax.jit(jax.vmap(jaxpark.step, in_axes=(0, 0, 0)))
    out = vp(both, two, jnp.zeros((2, 2)))
    clean = batch["vstep"](perp_env.params, batch["states"], jnp.zeros((N, 2)))
    np.testing.assert_allclose(np.asarray(out.info["lidar"][0]), np.asarray(clean.info["lidar"][0]), atol=1e-5)
    l1, c1 = np.asarray(out.info["lidar"][1]), np.asarray(clean.info["lidar"][1])
    hits = c1 < 9.0
    assert hits.sum() > 5
    d = (l1 - c1)[hits]
    assert 0.2 < d.std() < 1.0                         # std 0.5 noise on lot 1 only
    np.testing.assert_array_equal(l1[~(c1 < 10.0)], 10.0)
    np.testing.assert_allclose(np.asarray(out.vehicle.x), np.asarray(clean.vehicle.x[:2]), atol=1e-6)


# ----------------------------------------------------------------------------------------------
# Transition by transition against the reference.

def _compare(p, prev, action, nxt, where, check_sensors):
    """Checks one running-episode transition; returns (collided, success-ish flags)."""
    case = ref.ref_case(prev.case)
    v = prev.vehicle
    moving = np.asarray(prev.moving, np.float64)[np.asarray(prev.case.moving_mask, bool)]
    want = ref.transition(p, case, (float(v.x), float(v.y), float(v.yaw), float(v.v)), moving,
                          int(prev.info["steps"]), np.asarray(action, np.float64))
    g = nxt.vehicle
    np.testing.assert_allclose([float(g.x), float(g.y), float(g.v), float(g.steer)],
                               [want["x"], want["y"], want["v"], want["steer"]], atol=2e-5, err_msg=where)
    assert abs(ref.angle_diff(float(g.yaw), want["yaw"])) < 2e-5, where
    mm = np.asarray(nxt.case.moving_mask, bool)
    np.testing.assert_allclose(np.asarray(nxt.moving, np.float64)[mm], want["moving"], atol=2e-5, err_msg=where)
    assert int(nxt.info["steps"]) == want["steps"], where
    np.testing.assert_allclose(float(nxt.info["dist"]), want["dist"], atol=2e-5, err_msg=where)
    np.testing.assert_allclose(float(nxt.info["rs_dist"]), want["rs_dist"], rtol=1e-4, atol=1e-4, err_msg=where)
    assert abs(float(nxt.info["yaw_error"]) - want["yaw_error"]) < 2e-5, where
    if want["collision_margin"] > 1e-4:
        assert bool(nxt.info["collision"]) == want["collision"], (where, want["collision_margin"])
    if want["success_margin"] > 1e-5 and want["collision_margin"] > 1e-4:
        assert bool(nxt.info["success"]) == want["strict"], where
        assert bool(nxt.info["loose_success"]) == want["loose"], where
        assert bool(nxt.info["terminated"]) == want["terminated"], where
        assert bool(nxt.info["truncated"]) == want["truncated"], where
        assert bool(nxt.done) == want["done"], where
        np.testing.assert_allclose(float(nxt.reward), want["reward"], atol=1e-4, err_msg=where)
    head = ref.obs_head(p, case, float(g.x), float(g.y), float(g.yaw), float(g.v), float(g.steer))
    np.testing.assert_allclose(np.asarray(nxt.obs[:9], np.float64), head, atol=2e-5, err_msg=where)
    if check_sensors:
        moving = np.asarray(nxt.moving, np.float64)[mm]
        lidar, grid = ref.sensors(p, case, float(g.x), float(g.y), float(g.yaw), moving)
        got = np.asarray(nxt.info["lidar"], np.float64)
        # (a ray grazing a box corner may flip between hit and miss in float32: allow two)
        assert np.sum(np.abs(got - lidar) > 1e-3) <= 2, (where, got, lidar)
        np.testing.assert_allclose(np.asarray(nxt.obs[9:73], np.float64), got / 10.0, atol=1e-6)
        assert np.sum(np.asarray(nxt.obs[73:]).reshape(16, 16) != grid) <= 2, where
    return want


def test_transitions_match_reference(batch, perp_env):
    p = dataclasses.replace(ref.RefParams(), max_steps=int(perp_env.params.max_steps))
    hist, acts = batch["history"], batch["actions"]
    # lots chosen so that collisions and resets are in the sample
    collided = np.any(np.stack([h.info["collision"] for h in hist]), axis=0)
    lots = np.r_[np.flatnonzero(collided)[:32], np.flatnonzero(~collided)[:8]]
    assert collided.sum() > 50                 # random driving does hit things
    n_coll = n_reset = n_checked = 0
    for i in lots:
        for t in range(T):
            prev, nxt = lot(hist[t], i), lot(hist[t + 1], i)
            where = f"lot {i}, step {t}"
            if bool(prev.done):
                # auto-reset: a fresh lot, not done, steps 0, reward 0, at its start pose
                n_reset += 1
                assert not bool(nxt.done) and int(nxt.info["steps"]) == 0 and float(nxt.reward) == 0.0, where
                assert not np.allclose(np.asarray(nxt.case.spot), np.asarray(prev.case.spot)), where
                np.testing.assert_allclose([float(nxt.vehicle.x), float(nxt.vehicle.y), float(nxt.vehicle.yaw)],
                                           np.asarray(nxt.case.start), atol=1e-6)
                assert float(nxt.vehicle.v) == 0.0
                continue
            want = _compare(p, prev, acts[t][i], nxt, where, check_sensors=(t % 8 == 0 or bool(nxt.done)))
            n_coll += want["collision"]
            n_checked += 1
    assert n_checked > 1500 and n_coll > 25 and n_reset > 20, (n_checked, n_coll, n_reset)


def test_reeds_shepp_progress_reward_matches_reference():
    """With ``reward.rs_progress`` the reward gains w * (rs_before - rs) per step, ``rs`` the
    shortest Reeds-Shepp length to the parked rear-axle pose (NumPy reference); off, rs_dist is 0."""
    env = jaxpark.make("mixed", lidar_noise=0.0, n_rays=16, grid_size=1,
                       reward={"progress": 0.0, "rs_progress": 1.0})
    p = dataclasses.replace(ref.RefParams(), w_progress=0.0, w_rs_progress=1.0)
    states = jax.vmap(env.reset)(jax.random.split(jax.random.key(3), 6))
    step = jax.jit(jax.vmap(env.step))
    rng = np.random.default_rng(4)
    checked = 0
    for t in range(25):
        actions = rng.uniform(-1, 1, (6, 2)).astype(np.float32)
        nxt = step(states, jnp.asarray(actions))
        for i in range(6):
            prev = lot(host(states), i)
            if t == 0:
                rc = ref.ref_case(prev.case)
                want0 = ref.rs_to_spot(rc.car, *np.asarray(prev.case.start, np.float64), rc.spot)
                assert float(prev.info["rs_dist"]) == pytest.approx(want0, rel=1e-4, abs=1e-4)
            if not bool(prev.done):
                _compare(p, prev, actions[i], lot(host(nxt), i), f"lot {i}, step {t}", check_sensors=False)
                checked += 1
        states = nxt
    assert checked > 100
    # the shaping term is off by default, and rs_dist then reads 0
    plain = jaxpark.make("mixed", n_rays=16, grid_size=1)
    assert float(plain.reset(jax.random.key(3)).info["rs_dist"]) == 0.0


def test_transitions_with_moving_obstacles_match_reference(perp_env, sampled_lots, tmp_path):
    """Mixed lots with pedestrians (and a hand-made case bouncing boxes off the walls), driven one
    step at a time through env.step."""
    cases, _, _, _ = sampled_lots("mixed")
    with_moving = np.flatnonzero(np.asarray(cases.moving_mask).any(axis=1))[:4]
    assert len(with_moving) == 4
    bouncy = casekit.case_dict(
        name="bouncy", start={"x": 6.0, "y": 9.0, "yaw": 0.3},
        moving=[{"x": 0.4, "y": 10.0, "yaw": 0.2, "length": 0.5, "width": 0.5, "vx": -1.2, "vy": 0.0},
                {"x": 19.7, "y": 19.8, "yaw": 0.0, "length": 0.4, "width": 0.4, "vx": 1.0, "vy": 1.1},
                {"x": 15.0, "y": 0.3, "yaw": 1.0, "length": 0.6, "width": 0.4, "vx": 0.0, "vy": -0.9},
                {"x": 13.0, "y": 13.0, "yaw": 0.0, "length": 0.5, "width": 0.5, "vx": 0.7, "vy": -0.4}])
    episodes = [pad_case(lot(cases, int(i)), 32, 8) for i in with_moving]
    episodes.append(casekit.load_one(tmp_path, bouncy))
    p = ref.RefParams()
    rng = np.random.default_rng(9)
    flips = 0
    for k, case in enumerate(episodes):
        s = perp_env.reset_to(case, jax.random.key(k))
        throttle = rng.choice([-0.6, 0.6])
        for t in range(35):
            a = np.array([rng.uniform(-1, 1), throttle + rng.normal(0, 0.3)], np.float32)
            nxt = perp_env.step(s, jnp.asarray(a))
            hp, hn = host(s), host(nxt)
            _compare(p, hp, a, hn, f"episode {k} step {t}", check_sensors=(t % 5 == 0))
            flips += int(np.sum(np.sign(hn.moving[:, 5:7]) != np.sign(hp.moving[:, 5:7])))
            if bool(hn.done):
                break
            s = nxt
    assert flips >= 3          # reflections off the walls happened and matched


# ----------------------------------------------------------------------------------------------
# Termination, truncation, success, auto-reset.

def _wall_case():
    """Driving straight ahead from (4, 8) hits a box whose face is at x = 9."""
    return casekit.case_dict(name="wall", obstacles=[{"x": 9.5, "y": 8.0, "yaw": 0.0, "length": 1.0, "width": 1.0}],
                             moving=[])


def test_termination_on_collision(perp_env, tmp_path):
    case = casekit.load_one(tmp_path, _wall_case())
    rc, p = ref.ref_case(case), ref.RefParams()
    s = perp_env.reset_to(case, jax.random.key(0))
    x, y, yaw, v = 4.0, 8.0, 0.0, 0.0
    for t in range(1, 60):
        want = ref.transition(p, rc, (x, y, yaw, v), rc.moving, t - 1, np.array([0.0, 1.0]))
        x, y, yaw, v = want["x"], want["y"], want["yaw"], want["v"]
        s = perp_env.step(s, jnp.array([0.0, 1.0]))
        assert bool(s.info["collision"]) == want["collision"], t
        if want["collision"]:
            break
    assert bool(s.done) and bool(s.info["terminated"]) and not bool(s.info["truncated"])
    assert not bool(s.info["success"])
    assert float(s.reward) == pytest.approx(want["reward"], abs=1e-4) and float(s.reward) < -9.0
    # the footprint front passed x = 9 on this step
    assert x + 3.02 > 9.0 > x - 0.25 + 3.02
    collision_step = t
    # terminated and truncated kept apart when the collision falls on the last allowed step
    short = jaxpark.make("perpendicular", lidar_noise=0.0, max_steps=collision_step)
    s = short.reset_to(case, jax.random.key(0))
    for _ in range(collision_step):
        s = short.step(s, jnp.array([0.0, 1.0]))
    assert bool(s.info["terminated"]) and not bool(s.info["truncated"]) and bool(s.done)


def test_truncation_at_max_steps(tmp_path):
    env = jaxpark.make("perpendicular", lidar_noise=0.0, max_steps=5)
    case = casekit.load_one(tmp_path, casekit.case_dict())
    s = env.reset_to(case, jax.random.key(0))
    for t in range(1, 6):
        s = env.step(s, jnp.zeros(2))
        assert int(s.info["steps"]) == t
        assert bool(s.done) == (t == 5)
        assert bool(s.info["truncated"]) == (t == 5)
        assert not bool(s.info["terminated"]) and not bool(s.info["collision"])
    # auto-reset: the next step starts a fresh lot
    r = env.step(s, jnp.array([1.0, 1.0]))
    assert not bool(r.done) and int(r.info["steps"]) == 0 and not bool(r.info["truncated"])
    assert float(r.reward) == 0.0 and float(r.vehicle.v) == 0.0
    assert not np.allclose(np.asarray(r.case.spot), np.asarray(s.case.spot))
    np.testing.assert_allclose(np.asarray(r.case.start), [float(r.vehicle.x), float(r.vehicle.y), float(r.vehicle.yaw)])
    # the fresh lot is one of the env's scenario, with the env's car, and its obs is its own
    rc = ref.ref_case(r.case)
    head = ref.obs_head(ref.RefParams(), rc, *np.asarray(r.case.start, np.float64), 0.0, 0.0)
    np.testing.assert_allclose(np.asarray(r.obs[:9]), head, atol=2e-5)
    r2 = env.step(r, jnp.array([0.0, 1.0]))
    assert int(r2.info["steps"]) == 1 and not bool(r2.done)


def test_strict_success_when_placed_parked(perp_env, tmp_path):
    spot = casekit.BASE_CASE["spot"]
    case = casekit.load_one(tmp_path, casekit.case_dict(name="parked", start=casekit.parked_start(spot)))
    s = perp_env.reset_to(case, jax.random.key(0))
    assert float(s.info["dist"]) < 1e-5
    s1 = perp_env.step(s, jnp.zeros(2))
    assert bool(s1.info["success"]) and bool(s1.info["loose_success"])
    assert bool(s1.info["terminated"]) and not bool(s1.info["truncated"]) and bool(s1.done)
    rc, p = ref.ref_case(case), ref.RefParams()
    want = ref.transition(p, rc, (*np.asarray(case.start, np.float64), 0.0), rc.moving, 0, np.zeros(2))
    assert want["strict"]
    assert float(s1.reward) == pytest.approx(want["reward"], abs=1e-5)
    assert float(s1.reward) > 9.0                          # the success bonus
    # auto-reset after success: a different lot
    s2 = perp_env.step(s1, jnp.zeros(2))
    assert not bool(s2.done) and int(s2.info["steps"]) == 0
    assert not np.allclose(np.asarray(s2.case.spot), np.asarray(s1.case.spot))
    # 6 degrees off: the footprint still fits the spot, but not strict; loose (<= 10 deg) holds
    yaw = spot["yaw"] + math.radians(6.0)
    off = 0.5 * 3.57 - 0.55
    tilted = {"x": spot["x"] - off * math.cos(yaw), "y": spot["y"] - off * math.sin(yaw), "yaw": yaw}
    case = casekit.load_one(tmp_path, casekit.case_dict(name="tilted", start=tilted))
    s = perp_env.step(perp_env.reset_to(case, jax.random.key(0)), jnp.zeros(2))
    assert not bool(s.info["success"]) and bool(s.info["loose_success"]) and not bool(s.done)


def test_rolling_too_fast_is_not_strict(perp_env, tmp_path):
    spot = casekit.BASE_CASE["spot"]
    start = casekit.parked_start(spot)
    start["y"] -= 0.2
    case = casekit.load_one(tmp_path, casekit.case_dict(name="fast", start=start))
    s = perp_env.reset_to(case, jax.random.key(0))
    s = s.replace(vehicle=s.vehicle.replace(v=jnp.float32(0.3)))
    s = perp_env.step(s, jnp.zeros(2))                     # keeps 0.3 m/s, ends 0.17 m off: inside the spot
    v = jax.device_get(s.vehicle)
    car, spot = jax.device_get(case.car), np.asarray(case.spot)
    assert bool(jaxpark.geometry.box_inside_box(car.footprint(np.float32(v.x), np.float32(v.y), np.float32(v.yaw)), spot))
    assert not bool(s.info["success"]) and bool(s.info["loose_success"]) and not bool(s.done)


def test_bad_make_options_raise():
    with pytest.raises(ValueError, match="diagonal"):
        jaxpark.make("diagonal")
    with pytest.raises(TypeError, match="lidar_nosie"):
        jaxpark.make("perpendicular", lidar_nosie=0.0)
    for bad, match in ((dict(dt=0.0), "dt must be a positive number"), (dict(dt=-0.1), "dt must be a positive"),
                       (dict(dt=float("nan")), "dt must be a positive"), (dict(max_speed=-1.0), "max_speed must be"),
                       (dict(n_rays=0), "n_rays must be at least 1"), (dict(grid_size=0), "grid_size must be at least 1"),
                       (dict(max_steps=0), "max_steps must be at least 1"), (dict(lidar_noise=-0.01), "lidar_noise must be >= 0"),
                       (dict(lidar_range=0.0), "lidar_range must be a positive"), (dict(car="bus"), "car preset 'bus'"),
                       (dict(lidar_noise=float("inf")), "lidar_noise must be >= 0, got inf")):
        with pytest.raises(ValueError, match=match):
            jaxpark.make("parallel", **bad)
    with pytest.raises(TypeError, match="bogus"):
        jaxpark.make("mixed", reward={"bogus": 1.0})
    env = jaxpark.make("mixed", reward={"success": 3.0}, n_rays=32)
    assert float(env.params.reward.success) == 3.0 and env.params.n_rays == 32 and env.obs_dim == 9 + 32 + 256


def test_drive_is_repeated_steps_with_summed_reward(tmp_path):
    """``rollout.drive(k)`` = ``k`` single steps under the same action (rewards summed), stopping
    at the step that ends the episode."""
    from jaxpark.env import advance as _advance
    from jaxpark.decisions import drive as advance_held
    env = jaxpark.make("perpendicular", lidar_noise=0.0, max_steps=7)
    case = casekit.load_one(tmp_path, casekit.case_dict(moving=[]))
    s0 = env.reset_to(case, jax.random.key(0))
    action = jnp.array([0.4, 0.8])
    held = jax.jit(advance_held, static_argnums=3)
    s, total = s0, 0.0
    for k in range(1, 4):
        s = _advance(env.params, s, action)
        total += float(s.reward)
    h = held(env.params, s0, action, 3)
    np.testing.assert_allclose([h.vehicle.x, h.vehicle.y, h.vehicle.yaw, h.vehicle.v],
                               [s.vehicle.x, s.vehicle.y, s.vehicle.yaw, s.vehicle.v], atol=1e-6)
    assert float(h.reward) == pytest.approx(total, abs=1e-5) and int(h.info["steps"]) == 3
    # Truncation at max_steps = 7 falls inside the second block of 5: it stops there.
    h = held(env.params, held(env.params, s0, action, 5), action, 5)
    assert int(h.info["steps"]) == 7 and bool(h.done) and bool(h.info["truncated"])
    one = held(env.params, s0, action, 1)
    assert int(one.info["steps"]) == 1
