"""Case files (DESIGN §5): round trip, every malformed input refused with file + case + field."""

import json
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import casekit
import jaxpark
import reference as ref
from jaxpark import CaseError
from jaxpark.cases import unstack_cases


def _error(tmp_path, cases=None, raw=None, fmt=casekit.FORMAT, name="bad.json"):
    path = casekit.write(tmp_path / name, cases, fmt=fmt, raw=raw)
    with pytest.raises(CaseError) as e:
        jaxpark.load_cases(path)
    msg = str(e.value)
    assert str(path) in msg or name in msg, msg
    return msg


def _assert_names(msg, case, field):
    assert case in msg, f"case {case!r} not named in: {msg}"
    assert field in msg, f"field {field!r} not named in: {msg}"


def test_round_trip(tmp_path, sampled_lots):
    cases = [casekit.case_dict(), casekit.crowded_case("c2"),
             casekit.case_dict(name="tp", vehicle={"length": 4.689, "width": 1.942, "wheelbase": 2.8,
                                                   "rear_overhang": 0.929, "max_steer": 0.75},
                               spot={"x": 10.0, "y": 2.8, "yaw": 1.5708, "length": 5.2, "width": 2.3},
                               obstacles=[])]
    loaded = jaxpark.load_cases(casekit.write(tmp_path / "a.json", cases))
    assert [c.name for c in loaded] == ["perp-001", "c2", "tp"]
    assert all(c.scenario == "perpendicular" for c in loaded)
    jaxpark.save_cases(tmp_path / "b.json", loaded)
    with open(tmp_path / "b.json", encoding="utf-8") as f:
        data = json.load(f)
    assert data["format"] == "jaxpark-cases/1" and len(data["cases"]) == 3
    again = jaxpark.load_cases(tmp_path / "b.json")
    for a, b in zip(loaded, again):
        assert (a.name, a.scenario) == (b.name, b.scenario)
        for x, y in zip(jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b)):
            np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    # the JSON written is the documented one: only the real obstacles, with their fields
    c0 = data["cases"][0]
    assert c0["start"] == pytest.approx({"x": 4.0, "y": 8.0, "yaw": 0.0})
    assert len(c0["obstacles"]) == 1 and len(c0["moving"]) == 1
    assert set(c0["moving"][0]) >= {"x", "y", "yaw", "length", "width", "vx", "vy"}
    assert c0["moving"][0]["vx"] == pytest.approx(0.8)
    assert len(data["cases"][1]["obstacles"]) == 32 and len(data["cases"][1]["moving"]) == 8
    # values survive as given
    src = cases[0]
    c = loaded[0]
    np.testing.assert_allclose(np.asarray(c.spot), [src["spot"][k] for k in ("x", "y", "yaw", "length", "width")], rtol=1e-6)
    assert int(np.asarray(c.obstacle_mask).sum()) == 1 and int(np.asarray(c.moving_mask).sum()) == 1
    np.testing.assert_allclose(np.asarray(c.moving[0]), [12.0, 12.0, 0.0, 0.5, 0.5, 0.8, 0.0], rtol=1e-6)
    # sampled lots survive a round trip too
    batch = jax.tree_util.tree_map(lambda a: a[:4], sampled_lots("mixed")[0])
    sampled = unstack_cases(batch, scenario="mixed")
    jaxpark.save_cases(tmp_path / "s.json", sampled)
    back = jaxpark.load_cases(tmp_path / "s.json")
    for a, b in zip(sampled, back):
        m = np.asarray(a.obstacle_mask)
        np.testing.assert_allclose(np.asarray(b.obstacles)[np.asarray(b.obstacle_mask)], np.asarray(a.obstacles)[m], atol=1e-6)
        np.testing.assert_allclose(np.asarray(b.start), np.asarray(a.start), atol=1e-6)


def test_invalid_json(tmp_path):
    msg = _error(tmp_path, raw='{"format": "jaxpark-cases/1", "cases": [')
    assert "JSON" in msg
    # a file in Latin-1 (not UTF-8): refused as such, with the byte's position
    latin = tmp_path / "latin.json"
    text = json.dumps({"format": casekit.FORMAT, "cases": [casekit.case_dict(name="caf\u00e9")]}, ensure_ascii=False)
    latin.write_bytes(text.encode("latin-1"))
    with pytest.raises(CaseError) as e:
        jaxpark.load_cases(latin)
    msg = str(e.value)
    assert str(latin) in msg and "UTF-8" in msg and "0xe9" in msg, msg
    # the same text in UTF-8 loads, the name intact
    latin.write_bytes(text.encode("utf-8"))
    assert jaxpark.load_cases(latin)[0].name == "caf\u00e9"


def test_missing_file(tmp_path):
    with pytest.raises(CaseError, match="nope.json"):
        jaxpark.load_cases(tmp_path / "nope.json")


def test_wrong_format_tag(tmp_path):
    msg = _error(tmp_path, [casekit.case_dict()], fmt="jaxpark-cases/9")
    assert "format" in msg and "jaxpark-cases/9" in msg
    msg = _error(tmp_path, raw=json.dumps({"cases": [casekit.case_dict()]}))
    assert "format" in msg
    msg = _error(tmp_path, raw=json.dumps([casekit.case_dict()]))
    assert "format" in msg


def test_cases_not_a_list(tmp_path):
    for bad in ({"a": 1}, "perp-001", None, 3, []):
        msg = _error(tmp_path, raw=json.dumps({"format": casekit.FORMAT, "cases": bad}))
        assert "cases" in msg
    msg = _error(tmp_path, raw=json.dumps({"format": casekit.FORMAT, "cases": [casekit.case_dict(), 7]}))
    _assert_names(msg, "#1", "must be an object")
    for key in ("obstacles", "moving"):
        msg = _error(tmp_path, [casekit.case_dict(name="lst", **{key: {"x": 1.0}})])
        _assert_names(msg, "lst", key)
        msg = _error(tmp_path, [casekit.case_dict(name="lst2", **{key: [3.0]})])
        _assert_names(msg, "lst2", f"{key}[0]")


@pytest.mark.parametrize("path,field", [
    (("start", "x"), "start.x"), (("start", "yaw"), "start.yaw"), (("spot", "width"), "spot.width"),
    (("lot", "height"), "lot.height"), (("obstacles", 0, "length"), "obstacles[0].length"),
    (("moving", 0, "vy"), "moving[0].vy"), (("start",), "start"), (("spot",), "spot"), (("lot",), "lot"),
])
def test_missing_field(tmp_path, path, field):
    case = casekit.case_dict(name="m1")
    parent = case
    for k in path[:-1]:
        parent = parent[k]
    del parent[path[-1]]
    _assert_names(_error(tmp_path, [case]), "m1", field)


@pytest.mark.parametrize("value", ["12", None, True, [1.0], {"v": 1}])
@pytest.mark.parametrize("path,field", [(("start", "y"), "start.y"), (("spot", "yaw"), "spot.yaw"),
                                        (("moving", 0, "vx"), "moving[0].vx"),
                                        (("vehicle", "wheelbase"), "vehicle.wheelbase")])
def test_non_numeric_field(tmp_path, value, path, field):
    case = casekit.case_dict(name="nn")
    parent = case
    for k in path[:-1]:
        parent = parent[k]
    parent[path[-1]] = value
    _assert_names(_error(tmp_path, [case]), "nn", field)


@pytest.mark.parametrize("token", ["NaN", "Infinity", "-Infinity"])
@pytest.mark.parametrize("field", ["start.x", "obstacles[0].y", "spot.length", "vehicle.length", "lot.width",
                                   "moving[0].vy"])
def test_non_finite_field(tmp_path, token, field):
    """NaN / Infinity as JSON tokens (Python's json reads them) are refused."""
    case = casekit.case_dict(name="nf")
    marker = 123456.789
    head, key = field.rsplit(".", 1)
    parent = case
    for part in head.replace("]", "").replace("[", ".").split("."):
        parent = parent[int(part)] if part.isdigit() else parent[part]
    parent[key] = marker
    raw = json.dumps({"format": casekit.FORMAT, "cases": [case]}).replace("123456.789", token)
    msg = _error(tmp_path, raw=raw)
    _assert_names(msg, "nf", field)


@pytest.mark.parametrize("field,value", [("spot.length", -4.0), ("spot.width", 0.0), ("obstacles[0].width", -1.7),
                                         ("moving[0].length", -0.5), ("lot.width", -20.0),
                                         ("vehicle.width", -1.63), ("vehicle.max_steer", 0.0)])
def test_negative_or_zero_size(tmp_path, field, value):
    case = casekit.case_dict(name="neg")
    head, key = field.rsplit(".", 1)
    parent = case
    for part in head.replace("]", "").replace("[", ".").split("."):
        parent = parent[int(part)] if part.isdigit() else parent[part]
    parent[key] = value
    _assert_names(_error(tmp_path, [case]), "neg", field)


def _assert_moving_refused(tmp_path, name, field, x, y, size, vx):
    """A case with one moving box at ``(x, y)`` at t = 0 is refused naming ``field``."""
    moving = [{"x": x, "y": y, "yaw": 0.0, "length": size, "width": size, "vx": vx, "vy": 0.0}]
    _assert_names(_error(tmp_path, [casekit.case_dict(name=name, moving=moving)]), name, field)


def test_start_overlapping_an_obstacle(tmp_path):
    case = casekit.case_dict(name="ov", obstacles=[{"x": 5.0, "y": 8.5, "yaw": 0.3, "length": 1.0, "width": 1.0}])
    _assert_names(_error(tmp_path, [case]), "ov", "start")
    # a moving box on the start footprint at t = 0 too
    _assert_moving_refused(tmp_path, "ovm", "start", x=4.0, y=8.0, size=0.5, vx=1.0)
    # just clear (1 mm) is fine; 1 mm into the nose is not
    rc = ref.DEFAULT_CAR
    front = 4.0 + rc.wheelbase + rc.front_overhang
    ok = casekit.case_dict(name="ok", obstacles=[{"x": front + 0.501, "y": 8.0, "yaw": 0.0, "length": 1.0, "width": 1.0}])
    loaded = casekit.load_one(tmp_path, ok)
    np.testing.assert_allclose(np.asarray(loaded.obstacles)[np.asarray(loaded.obstacle_mask)],
                               [[front + 0.501, 8.0, 0.0, 1.0, 1.0]], rtol=1e-6)
    touching = casekit.case_dict(name="touch", obstacles=[{"x": front + 0.499, "y": 8.0, "yaw": 0.0, "length": 1.0, "width": 1.0}])
    msg = _error(tmp_path, [touching])
    _assert_names(msg, "touch", "start")
    assert "obstacles[0]" in msg


@pytest.mark.parametrize("start", [{"x": 0.3, "y": 8.0, "yaw": 0.0},          # rear overhang through the left wall
                                   {"x": 18.0, "y": 8.0, "yaw": 0.0},         # nose through the right wall
                                   {"x": 10.0, "y": 19.5, "yaw": 0.0},        # side through the top wall
                                   {"x": 10.0, "y": 1.0, "yaw": -1.0},
                                   {"x": -5.0, "y": 8.0, "yaw": 0.0}])
def test_start_through_a_wall(tmp_path, start):
    _assert_names(_error(tmp_path, [casekit.case_dict(name="wall", start=start)]), "wall", "start")


def test_occupied_spot(tmp_path):
    case = casekit.case_dict(name="occ", obstacles=[{"x": 10.2, "y": 3.0, "yaw": 0.0, "length": 0.5, "width": 0.5}])
    _assert_names(_error(tmp_path, [case]), "occ", "spot")
    _assert_moving_refused(tmp_path, "occm", "spot", x=10.0, y=2.5, size=0.4, vx=0.5)
    case = casekit.case_dict(name="out", spot={"x": 10.0, "y": 1.0, "yaw": 1.5708, "length": 4.0, "width": 2.0})
    _assert_names(_error(tmp_path, [case]), "out", "spot")


def test_car_that_does_not_fit_the_spot(tmp_path):
    big = {"length": 4.689, "width": 1.942, "wheelbase": 2.8, "rear_overhang": 0.929, "max_steer": 0.75}
    _assert_names(_error(tmp_path, [casekit.case_dict(name="big", vehicle=big)]), "big", "spot")
    narrow = casekit.case_dict(name="narrow", spot={"x": 10.0, "y": 2.5, "yaw": 1.5708, "length": 4.0, "width": 1.6})
    _assert_names(_error(tmp_path, [narrow]), "narrow", "spot")


def test_duplicate_names(tmp_path):
    msg = _error(tmp_path, [casekit.case_dict(name="twin"), casekit.case_dict(name="other"),
                            casekit.case_dict(name="twin")])
    _assert_names(msg, "twin", "name")
    assert "#2" in msg and "duplicates case #0" in msg          # the second one, naming the first
    assert "other" not in msg


def test_bad_name_and_scenario(tmp_path):
    _assert_names(_error(tmp_path, [casekit.case_dict(name="")]), "#0", "name")
    _assert_names(_error(tmp_path, [casekit.case_dict(name=None)]), "#0", "name")
    _assert_names(_error(tmp_path, [casekit.case_dict(name="sc", scenario=None)]), "sc", "scenario")


def test_error_names_the_failing_case_not_the_first(tmp_path):
    bad = casekit.case_dict(name="third")
    bad["start"]["x"] = "four"
    msg = _error(tmp_path, [casekit.case_dict(name="first"), casekit.case_dict(name="second"), bad])
    _assert_names(msg, "third", "start.x")
    assert "first" not in msg


def test_missing_vehicle_means_default_car(tmp_path):
    c = casekit.load_one(tmp_path, casekit.case_dict(name="nocar", vehicle=None))
    default = jaxpark.car_preset("default")
    for k in ("length", "width", "wheelbase", "rear_overhang", "max_steer", "front_overhang"):
        assert float(getattr(c.car, k)) == pytest.approx(float(getattr(default, k)), abs=1e-6), k
    assert float(c.car.front_overhang) == pytest.approx(0.72, abs=1e-6)


def test_front_overhang_consistency(tmp_path):
    veh = {"length": 3.57, "width": 1.63, "wheelbase": 2.30, "rear_overhang": 0.55, "max_steer": 0.5236}
    c = casekit.load_one(tmp_path, casekit.case_dict(name="fo", vehicle={**veh, "front_overhang": 0.72}))
    assert float(c.car.front_overhang) == pytest.approx(0.72, abs=1e-6)
    msg = _error(tmp_path, [casekit.case_dict(name="fo2", vehicle={**veh, "front_overhang": 0.9})])
    _assert_names(msg, "fo2", "front_overhang")
    # wheelbase + rear overhang longer than the car: front overhang would be negative
    msg = _error(tmp_path, [casekit.case_dict(name="fo3", vehicle={**veh, "wheelbase": 3.2})])
    _assert_names(msg, "fo3", "vehicle")
    # the loaded car's footprint spans -rear .. wheelbase + front (DESIGN §1)
    box = np.asarray(jax.device_get(c.car).footprint(np.float32(4.0), np.float32(8.0), np.float32(0.0)))
    assert box[0] - box[3] / 2 == pytest.approx(4.0 - 0.55, abs=1e-5)
    assert box[0] + box[3] / 2 == pytest.approx(4.0 + 2.30 + 0.72, abs=1e-5)


def test_crowded_case_loads_and_runs(tmp_path, perp_env):
    """32 static and 8 moving boxes: loads, resets, steps; the sensors see them."""
    case = casekit.load_one(tmp_path, casekit.crowded_case())
    assert int(np.asarray(case.obstacle_mask).sum()) == 32 and int(np.asarray(case.moving_mask).sum()) == 8
    s = perp_env.reset_to(case, jax.random.key(0))
    assert s.obs.shape == (perp_env.obs_dim,)
    # all 32 + 8 boxes reach the state (padding, if any, masked out)
    np.testing.assert_allclose(np.asarray(s.case.obstacles)[np.asarray(s.case.obstacle_mask)],
                               np.asarray(case.obstacles), atol=1e-6)
    assert int(np.asarray(s.case.moving_mask).sum()) == 8
    for _ in range(5):
        s = perp_env.step(s, jnp.array([0.2, 0.5]))
    assert int(s.info["steps"]) == 5 and not bool(s.info["collision"])
    moving = np.asarray(s.moving)[np.asarray(s.case.moving_mask)]
    moved = moving[:, :2] - np.asarray(case.moving)[:, :2]
    np.testing.assert_allclose(moved, np.asarray(case.moving)[:, 5:7] * 0.5, atol=1e-5)
    # the sensors see them: LiDAR and grid equal the float64 reference at the state's pose
    R = perp_env.params.n_rays
    v = s.vehicle
    rc = ref.ref_case(case)
    lidar, grid = ref.sensors(ref.RefParams(), rc, float(v.x), float(v.y), float(v.yaw), moving.astype(np.float64))
    np.testing.assert_allclose(np.asarray(s.info["lidar"], np.float64), lidar, atol=1e-4)
    got = np.asarray(s.obs[9 + R:]).reshape(grid.shape)
    assert np.sum(got != grid) <= 2, np.argwhere(got != grid)   # cell centres on a box edge may flip
    # ... and the boxes are what makes the difference: without them the reference sees less
    bare = ref.ref_case(case.replace(obstacle_mask=np.zeros(32, bool)))
    lidar0, grid0 = ref.sensors(ref.RefParams(), bare, float(v.x), float(v.y), float(v.yaw), np.zeros((0, 7)))
    assert np.sum(np.abs(lidar - lidar0) > 0.1) >= 8 and np.sum(grid != grid0) >= 4
    # more boxes than the default capacity pad the whole file to the larger size
    many = casekit.crowded_case("many")
    many["obstacles"].append({"x": 18.5, "y": 10.5, "yaw": 0.0, "length": 0.5, "width": 0.5})
    loaded = jaxpark.load_cases(casekit.write(tmp_path / "many.json", [casekit.case_dict(name="small"), many]))
    assert loaded[0].obstacles.shape == loaded[1].obstacles.shape == (33, 5)
    assert int(np.asarray(loaded[1].obstacle_mask).sum()) == 33 and int(np.asarray(loaded[0].obstacle_mask).sum()) == 1


def test_stack_cases(tmp_path):
    cases = jaxpark.load_cases(casekit.write(tmp_path / "two.json", [casekit.case_dict(name="a"),
                                                                      casekit.crowded_case("b")]))
    batch = jaxpark.stack_cases(cases)
    assert batch.start.shape == (2, 3) and batch.obstacles.shape == (2, 32, 5) and batch.moving.shape == (2, 8, 7)
