"""The car: kinematic bicycle model (DESIGN §2) against its closed form and the NumPy reference."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxpark
import reference as ref
from jaxpark.vehicle import VehicleState, bicycle_step, car_preset, make_car, sanitize_action

DT, VMAX, AMAX = 0.1, 2.5, 2.0
N_DRIVE = 260


def _state(x=0.0, y=0.0, yaw=0.0, v=0.0, steer=0.0):
    f = lambda a: jnp.asarray(a, jnp.float32)
    return VehicleState(x=f(x), y=f(y), yaw=f(yaw), v=f(v), steer=f(steer))


@pytest.fixture(scope="module")
def drive():
    """A jitted scan: drive ``n`` steps under one constant (sanitised) action; returns the path."""
    car = car_preset("default")

    def run(state, action):
        def body(s, _):
            s = bicycle_step(car, s, sanitize_action(action)[0], DT, VMAX, AMAX)
            return s, jnp.stack([s.x, s.y, s.yaw, s.v, s.steer])
        return jax.lax.scan(body, state, None, length=N_DRIVE)[1]

    run = jax.jit(run)            # one compile for every test: always N_DRIVE steps, sliced after
    return lambda state, action, n: run(state, action)[:n]


@pytest.fixture(scope="module")
def one_step():
    car = car_preset("default")
    return jax.jit(lambda s, a: bicycle_step(car, s, sanitize_action(a)[0], DT, VMAX, AMAX))


def _fit_circle(x, y):
    """Algebraic (Kasa) least-squares circle fit: centre and radius."""
    A = np.c_[2 * x, 2 * y, np.ones_like(x)]
    b = x ** 2 + y ** 2
    (cx, cy, c), *_ = np.linalg.lstsq(A, b, rcond=None)
    return cx, cy, math.sqrt(c + cx ** 2 + cy ** 2)


@pytest.mark.parametrize("speed", [1.0, -1.0, 2.5])
def test_full_steer_circle_radius(drive, speed):
    """Full lock at constant speed: the rear axle goes round a circle of radius L / tan(30 deg)."""
    L = 2.30
    closed_form = L / math.tan(math.radians(30.0))
    dtheta = abs(speed) * DT / closed_form
    n = int(math.ceil(2 * math.pi / dtheta)) + 2
    path = np.asarray(drive(_state(x=5.0, y=5.0, yaw=0.3, v=speed), jnp.array([1.0, 0.0]), n), np.float64)
    x, y, yaw, v, steer = path.T
    np.testing.assert_allclose(v, speed, atol=1e-6)          # zero throttle keeps the speed
    np.testing.assert_allclose(steer, math.radians(30.0), atol=1e-6)
    # Every step turns by |v| dt tan(30 deg) / L (the new steer and speed act at once), so it
    # really went round once: n steps of dtheta, more than a full turn.
    dyaw = np.angle(np.exp(1j * np.diff(np.r_[0.3, yaw])))
    np.testing.assert_allclose(dyaw, math.copysign(dtheta, speed), atol=2e-6)
    assert n * dtheta > 2 * math.pi
    cx, cy, r = _fit_circle(x, y)
    # Euler steps of length |v| dt turning by dtheta put the points on the circle through the
    # chord polygon: radius |v| dt / (2 sin(dtheta / 2)) = closed_form * (1 + O(dtheta^2)).
    np.testing.assert_allclose(r, closed_form, rtol=2e-3)
    np.testing.assert_allclose(r, abs(speed) * DT / (2 * math.sin(dtheta / 2)), rtol=2e-4)
    np.testing.assert_allclose(np.hypot(x - cx, y - cy), r, atol=2e-3)
    assert float(car_preset("default").min_turn_radius) == pytest.approx(closed_form, rel=1e-6)
    # (Left lock forward turns counter-clockwise, yaw increasing; in reverse the other way: the
    # sign of dyaw above.)
    # The centre of the turn is on the left of the start heading when driving forward.
    left = np.array([-math.sin(0.3), math.cos(0.3)])
    assert np.dot([cx - 5.0, cy - 5.0], left) == pytest.approx(closed_form, rel=2e-3)


def test_straight_line_forward_and_reverse(drive):
    yaw = 0.7
    for v0 in (1.5, -1.2):
        path = np.asarray(drive(_state(x=2.0, y=3.0, yaw=yaw, v=v0), jnp.array([0.0, 0.0]), 50), np.float64)
        x, y, h, v, _ = path.T
        t = DT * np.arange(1, 51)
        np.testing.assert_allclose(x, 2.0 + v0 * t * math.cos(yaw), atol=1e-4)
        np.testing.assert_allclose(y, 3.0 + v0 * t * math.sin(yaw), atol=1e-4)
        np.testing.assert_allclose(h, yaw, atol=1e-6)
        np.testing.assert_allclose(v, v0, atol=1e-6)


def test_reverse_from_rest_drives_backwards(drive):
    """A negative throttle from rest accelerates backwards to -max_speed and drives in reverse."""
    path = np.asarray(drive(_state(x=10.0, y=10.0, yaw=0.0), jnp.array([0.0, -1.0]), 30), np.float64)
    x, y, _, v, _ = path.T
    np.testing.assert_allclose(v[:12], np.maximum(-AMAX * DT * np.arange(1, 13), -VMAX), atol=1e-5)
    np.testing.assert_allclose(v[12:], -VMAX, atol=1e-6)
    assert np.all(np.diff(x) < 0) and np.allclose(y, 10.0)


def test_brake_then_reverse(drive):
    """Negative input brakes first (speed falls through zero), then drives in reverse."""
    path = np.asarray(drive(_state(v=1.0), jnp.array([0.0, -0.5]), 20), np.float64)
    v = path[:, 3]
    np.testing.assert_allclose(v, np.clip(1.0 - 0.5 * AMAX * DT * np.arange(1, 21), -VMAX, VMAX), atol=1e-5)


def test_speed_clipped_forward(drive):
    path = np.asarray(drive(_state(v=2.4), jnp.array([0.0, 1.0]), 5), np.float64)
    np.testing.assert_allclose(path[:, 3], VMAX, atol=1e-6)


def test_step_matches_reference_and_documented_order(one_step):
    """New speed first, then move along the *old* heading (vehicle.bicycle_step docstring)."""
    s = one_step(_state(x=1.0, y=2.0, yaw=0.4, v=0.0), jnp.array([0.5, 1.0]))
    # v = 0.2 after the step; the car moved 0.02 m along yaw = 0.4 and then turned.
    assert float(s.v) == pytest.approx(0.2, abs=1e-6)
    assert float(s.x) == pytest.approx(1.0 + 0.02 * math.cos(0.4), abs=1e-6)
    assert float(s.y) == pytest.approx(2.0 + 0.02 * math.sin(0.4), abs=1e-6)
    assert float(s.yaw) == pytest.approx(0.4 + 0.2 / 2.3 * math.tan(math.radians(15)) * DT, abs=1e-6)
    rng = np.random.default_rng(0)
    batched = jax.jit(jax.vmap(lambda st, a: bicycle_step(car_preset("default"), st, sanitize_action(a)[0], DT, VMAX, AMAX)))
    n = 2000
    init = np.c_[rng.uniform(0, 20, (n, 2)), rng.uniform(-math.pi, math.pi, n), rng.uniform(-2.5, 2.5, n)]
    acts = rng.uniform(-1.5, 1.5, (n, 2))
    out = batched(VehicleState(*(jnp.asarray(init[:, i], jnp.float32) for i in range(4)), steer=jnp.zeros(n)),
                  jnp.asarray(acts, jnp.float32))
    init32 = init.astype(np.float32).astype(np.float64)
    acts32 = acts.astype(np.float32).astype(np.float64)
    for i in range(0, n, 7):
        want = ref.bicycle_step(ref.DEFAULT_CAR, *init32[i], acts32[i])
        got = [float(a[i]) for a in (out.x, out.y, out.yaw, out.v, out.steer)]
        assert abs(ref.angle_diff(got[2], want[2])) < 1e-5
        np.testing.assert_allclose([got[0], got[1], got[3], got[4]], [want[0], want[1], want[3], want[4]], atol=1e-5)


def test_action_mapping_and_clipping(one_step):
    s0 = _state(v=1.0)
    for a, steer, v in [((1.0, 0.0), 30.0, 1.0), ((-1.0, 0.0), -30.0, 1.0), ((0.5, 0.5), 15.0, 1.1),
                        ((3.0, 7.0), 30.0, 1.2), ((-9.0, -4.0), -30.0, 0.8), ((0.0, -1.0), 0.0, 0.8)]:
        s = one_step(s0, jnp.array(a, jnp.float32))
        assert float(s.steer) == pytest.approx(math.radians(steer), abs=1e-6), a
        assert float(s.v) == pytest.approx(v, abs=1e-6), a


def test_zero_throttle_keeps_speed(one_step):
    for v0 in (-2.5, -0.7, 0.0, 0.3, 2.5):
        s = one_step(_state(v=v0, yaw=1.0), jnp.array([0.8, 0.0]))
        assert float(s.v) == pytest.approx(v0, abs=1e-7)


def test_nan_actions_sanitised():
    a, had = sanitize_action(jnp.array([jnp.nan, 0.5]))
    np.testing.assert_array_equal(np.asarray(a), [0.0, 0.5])
    assert bool(had)
    a, had = sanitize_action(jnp.array([0.2, 5.0]))
    np.testing.assert_allclose(np.asarray(a), [0.2, 1.0])
    assert not bool(had)
    a, had = sanitize_action(jnp.array([jnp.nan, jnp.nan]))
    np.testing.assert_array_equal(np.asarray(a), [0.0, 0.0])
    assert bool(had)


def test_nan_actions_in_env_count_and_act_as_zero(tmp_path, perp_env):
    """NaN components act as 0 and info["nan_actions"] counts the steps that had any."""
    import casekit
    case = casekit.load_one(tmp_path, casekit.case_dict())
    s = perp_env.reset_to(case, jax.random.key(0))
    s = perp_env.step(s, jnp.array([0.0, 1.0]))                    # v = 0.2
    assert int(s.info["nan_actions"]) == 0
    a = perp_env.step(s, jnp.array([jnp.nan, 1.0]))
    b = perp_env.step(s, jnp.array([0.0, 1.0]))
    assert int(a.info["nan_actions"]) == 1 and int(b.info["nan_actions"]) == 0
    for k in ("x", "y", "yaw", "v", "steer"):
        assert float(getattr(a.vehicle, k)) == float(getattr(b.vehicle, k))
    c = perp_env.step(a, jnp.array([0.3, jnp.nan]))
    assert int(c.info["nan_actions"]) == 2
    assert float(c.vehicle.v) == pytest.approx(float(a.vehicle.v))      # NaN throttle = 0: speed kept
    assert np.all(np.isfinite(np.asarray(c.obs)))
    d = perp_env.step(c, jnp.array([jnp.nan, jnp.nan]))
    assert int(d.info["nan_actions"]) == 3 and np.isfinite(float(d.reward))


def test_presets():
    car = car_preset("default")
    assert float(car.length) == pytest.approx(3.57)
    assert float(car.width) == pytest.approx(1.63)
    assert float(car.wheelbase) == pytest.approx(2.30)
    assert float(car.rear_overhang) == pytest.approx(0.55)
    assert float(car.front_overhang) == pytest.approx(0.72, abs=1e-6)
    assert float(car.max_steer) == pytest.approx(math.radians(30.0))
    assert float(car.min_turn_radius) == pytest.approx(4.0, abs=0.05)    # "about 4.0 m"
    # The car really fits the 4 x 2 spot: its footprint centred in it, aligned, lies inside it
    # with (4 - 3.57) / 2 m to spare at each end and (2 - 1.63) / 2 m at each side, and no more.
    spot = jnp.array([10.0, 2.5, math.pi / 2, 4.0, 2.0], jnp.float32)
    rx, ry = car.rear_axle_from_center(jnp.float32(10.0), jnp.float32(2.5), jnp.float32(math.pi / 2))
    for shift, fits in ((0.0, True), (0.2, True), (0.23, False)):
        foot = car.footprint(rx, ry + jnp.float32(shift), jnp.float32(math.pi / 2))
        assert bool(jaxpark.geometry.box_inside_box(foot, spot)) is fits, shift
    tp = car_preset("tpcap")
    assert float(tp.wheelbase) == pytest.approx(2.8)
    assert float(tp.front_overhang) == pytest.approx(0.96, abs=1e-5)
    assert float(tp.rear_overhang) == pytest.approx(0.929)
    assert float(tp.width) == pytest.approx(1.942)
    assert float(tp.max_steer) == pytest.approx(0.75)
    assert float(tp.length) == pytest.approx(2.8 + 0.96 + 0.929, abs=1e-5)
    with pytest.raises(ValueError):
        car_preset("bus")
    assert jaxpark.car_preset is car_preset


def test_footprint_matches_design():
    """Footprint from -rear_overhang to wheelbase + front_overhang along the body axis."""
    for name, rc in (("default", ref.DEFAULT_CAR), ("tpcap", ref.TPCAP_CAR)):
        car = car_preset(name)
        for pose in [(0.0, 0.0, 0.0), (5.0, 3.0, 1.2), (-2.0, 7.0, -2.9)]:
            box = np.asarray(car.footprint(*[jnp.float32(p) for p in pose]), np.float64)
            np.testing.assert_allclose(box, rc.footprint(*pose), atol=1e-5)
            got = np.asarray(jaxpark.geometry.box_corners(jnp.asarray(box, jnp.float32)), np.float64)
            np.testing.assert_allclose(got, rc.body_corners(*pose), atol=1e-5)


def test_make_car_validation():
    with pytest.raises(ValueError, match="shorter than wheelbase"):
        make_car(3.0, 1.6, 2.8, 0.5, 0.5)          # length < wheelbase + rear overhang
    with pytest.raises(ValueError, match="width=-1.6"):
        make_car(3.5, -1.6, 2.3, 0.5, 0.5)
    with pytest.raises(ValueError, match="max_steer"):
        make_car(3.5, 1.6, 2.3, 0.5, 1.7)          # steer beyond pi / 2
    car = make_car(3.5, 1.6, 2.3, 0.5, 0.5)        # a valid one: front overhang is the rest
    assert float(car.front_overhang) == pytest.approx(0.7, abs=1e-6)
