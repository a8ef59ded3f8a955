"""Tests for the Hybrid A* baseline (jaxpark.planners.hybrid_astar) and the jaxpark.plan CLI."""

import json
import math
import os
import subprocess
import sys
import types

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxpark
import jaxpark.cases
import jaxpark.config
from jaxpark import geometry
from jaxpark.planners import hybrid_astar as ha
from jaxpark.planners.hybrid_astar import search as ha_search
from jaxpark.planners.hybrid_astar.arcs import ArcPath
from jaxpark.planners.hybrid_astar.problem import Problem
from jaxpark.planners.hybrid_astar.profile import timed_trajectory

sys.path.insert(0, os.path.dirname(__file__))
import casekit  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
# A generous CPU budget, so that a loaded test machine does not change the outcome.
CFG = ha.HybridAStarConfig(time_limit_s=5.0)


_overlap = jax.jit(geometry.boxes_overlap)


def _random_boxes(rng, n, span=3.0):
    return np.stack([rng.uniform(-span, span, n), rng.uniform(-span, span, n), rng.uniform(-np.pi, np.pi, n),
                     rng.uniform(0.2, 5.0, n), rng.uniform(0.2, 3.0, n)], -1).astype(np.float32)


LOTS = {"perpendicular": 3, "parallel": 3, "mixed": 3}


@pytest.fixture(scope="module")
def lots():
    out = {}
    for name, n in LOTS.items():
        cases = jaxpark.sample_cases(name, n, seed=11)
        out[name] = [c.replace(moving_mask=c.moving_mask & False) for c in cases] if name == "mixed" else cases
    return out


# ---------------------------------------------------------------------------------------------
# Separating-axis tests against jaxpark.geometry.

def test_numpy_sat_agrees_with_geometry():
    rng = np.random.default_rng(0)
    a, b = _random_boxes(rng, 20000), _random_boxes(rng, 20000)
    ours = ha.boxes_overlap_np(a.astype(np.float64), b.astype(np.float64))
    ref = np.asarray(_overlap(a, b))
    assert 0.2 < ref.mean() < 0.8  # both outcomes well represented
    assert np.count_nonzero(ours != ref) == 0
    # Broadcasting [P, 1] x [1, N] as the planner uses it.
    ours = ha.boxes_overlap_np(a[:50, None].astype(np.float64), b[None, :40].astype(np.float64))
    ref = np.asarray(_overlap(a[:50, None], b[None, :40]))
    assert ours.shape == (50, 40) and np.array_equal(ours, ref)


def test_numpy_box_outside_lot_agrees_with_geometry():
    rng = np.random.default_rng(1)
    boxes = _random_boxes(rng, 5000, span=10.0)
    boxes[:, :2] += 10.0
    ours = ha.box_outside_lot_np(boxes.astype(np.float64), 20.0, 20.0)
    ref = np.asarray(jax.jit(geometry.box_outside_lot)(boxes, 20.0, 20.0))
    assert 0.1 < ref.mean() < 0.9 and np.array_equal(ours, ref)


def test_planner_collision_check_is_the_simulators_footprint_test(lots):
    """The planner's vectorised check (margin 0) = footprint vs obstacles and walls in geometry."""
    case = lots["mixed"][0]
    prob = Problem(case, ha.HybridAStarConfig(margin=0.0))
    rng = np.random.default_rng(2)
    x, y, w = rng.uniform(0.0, 20.0, 4000), rng.uniform(0.0, 20.0, 4000), rng.uniform(-np.pi, np.pi, 4000)
    ours = prob.collides(x, y, w)

    @jax.jit
    def simulator_hits(x, y, w):
        feet = case.car.footprint(x, y, w)
        hit = geometry.box_outside_lot(feet, case.lot[0], case.lot[1])
        return hit | jnp.any(geometry.boxes_overlap(feet[:, None], case.obstacles[None]) & case.obstacle_mask, axis=1)

    hit = np.asarray(simulator_hits(*(jnp.asarray(v, jnp.float32) for v in (x, y, w))))
    # float32 (simulator) against float64 (planner): allow the odd exact tie, nothing more.
    assert 0.2 < hit.mean() < 0.9
    assert np.count_nonzero(ours != hit) <= 2
    # Inflating can only add collisions.
    wide = Problem(case, ha.HybridAStarConfig(margin=0.2)).collides(x, y, w)
    assert np.all(wide >= ours) and wide.sum() > ours.sum()


# ---------------------------------------------------------------------------------------------
# Planning sampled lots.

@pytest.fixture(scope="module")
def plans(lots):
    return {name: [(c, ha.plan(c, CFG)) for c in cases] for name, cases in lots.items()}


@pytest.mark.parametrize("scenario", list(LOTS))
def test_plan_parks_sampled_lots(plans, scenario):
    for case, traj in plans[scenario]:
        check = jaxpark.check_trajectory(case, traj)
        assert traj.success, (case.name, traj.info.get("failure"))
        assert check.ok, (case.name, check.problems)
        assert check.strict and check.collision_free and check.drivable
        assert traj.method == "hybrid_astar" and traj.time_s > 0
        info = traj.info
        assert "failure" not in info and info["moving_obstacles"] == "none"
        assert info["solved_by"] in ("direct shot", "forward tree", "backward tree")
        # A direct shot expands nothing; a tree expands at least one node, within the budget
        # (checked once per round of one expansion in each of the two trees).
        if info["solved_by"] == "direct shot":
            assert info["expansions"] == 0 and info["nodes"] == 1
        else:
            assert 1 <= info["expansions"] <= CFG.max_expansions + 1 and info["nodes"] >= 3  # 2 roots + 1
        sx, sy, syaw = (float(v) for v in np.asarray(case.start, np.float64))
        assert (traj.x[0], traj.y[0]) == (sx, sy) and abs(traj.yaw[0] - syaw) < 1e-12
        assert info["max_curvature"] <= info["curvature_limit"]
        assert info["sweep_covered"]
        assert abs(info["path_length_m"] - check.length_m) < 1e-3 * max(1.0, check.length_m)
        assert info["gear_shifts"] == check.gear_shifts
        # Ends at the exact centred pose, at rest.
        gx, gy, gyaw = info["goal"]
        assert math.hypot(traj.x[-1] - gx, traj.y[-1] - gy) < 1e-6 and abs(math.remainder(traj.yaw[-1] - gyaw, 2 * math.pi)) < 1e-6
        assert traj.v[-1] == 0.0


def test_speed_profile_limits_and_stops_at_gear_switches(plans):
    dt, vmax, amax = CFG.dt, CFG.max_speed, CFG.max_accel
    switches = 0
    for case, traj in [p for ps in plans.values() for p in ps]:
        assert np.allclose(np.diff(traj.t), dt)
        assert traj.v[0] == 0.0 and traj.v[-1] == 0.0
        assert np.all(np.abs(traj.v) <= vmax + 1e-9)
        assert np.all(np.abs(np.diff(traj.v)) <= amax * dt + 1e-6)
        # v is the signed displacement along the heading per step (the bicycle model's new speed).
        ds = np.hypot(np.diff(traj.x), np.diff(traj.y))
        assert np.allclose(np.abs(traj.v[1:]) * dt, ds, rtol=1e-3, atol=1e-9)  # chord vs arc
        moving = np.flatnonzero(np.abs(traj.v) > 0)
        signs = np.sign(traj.v[moving])
        for k in np.flatnonzero(np.diff(signs)):
            switches += 1
            a, b = moving[k], moving[k + 1]
            assert b - a >= 2 and np.all(traj.v[a + 1:b] == 0.0), "no stop at a gear switch"
            assert abs(traj.v[a]) <= amax * dt and abs(traj.v[b]) <= amax * dt
    assert switches >= 3  # parallel parking always switches gear


def test_profile_hits_every_steering_reversal_with_a_sample():
    """A sample interval must not straddle a left-to-right change (it would slip sideways)."""
    k = 1.0 / 4.0
    path = ArcPath((1.0, 2.0, 0.3), [k, -k, k, 0.0, -k, 0.0, k, k / 2, -k, 0.0, k],
                    [2.0, 0.37, 1.3, 0.5, 0.9, 0.03, 1.1, -0.4, -0.9, -0.07, -0.05])
    t, x, y, yaw, v, steer = timed_trajectory(path, 2.3, CFG)
    dx, dy = np.diff(x), np.diff(y)
    dyaw = np.angle(np.exp(1j * np.diff(yaw)))
    mid = yaw[:-1] + 0.5 * dyaw
    ds = dx * np.cos(mid) + dy * np.sin(mid)
    lateral = -dx * np.sin(mid) + dy * np.cos(mid)
    assert np.all(np.abs(lateral) - np.abs(ds) * np.abs(np.sin(0.5 * dyaw)) <= 1e-9)
    assert np.all(np.abs(dyaw) <= k * np.abs(ds) * (1 + 1e-3) + 1e-12)
    end = path.piece_starts()[-1]
    assert np.allclose([x[-1], y[-1]], end[:2]) and abs(np.angle(np.exp(1j * (yaw[-1] - end[2])))) < 1e-9
    assert np.all(np.abs(v) <= CFG.max_speed + 1e-9) and np.all(np.abs(np.diff(v)) <= CFG.max_accel * CFG.dt + 1e-6)


# ---------------------------------------------------------------------------------------------
# Cases it cannot solve.

def _with_boxes(case, boxes):
    """``case`` with extra static boxes ``[(x, y, yaw, length, width), ...]`` (capacity grown)."""
    n, m = case.capacity[:2]
    case = jaxpark.cases.pad_case(case, n + len(boxes), m)
    obstacles = np.asarray(case.obstacles).copy()
    mask = np.asarray(case.obstacle_mask).copy()
    obstacles[n:] = boxes
    mask[n:] = True
    return case.replace(obstacles=jnp.asarray(obstacles), obstacle_mask=jnp.asarray(mask))


def _spot_frame(case):
    x, y, yaw, length, width = (float(v) for v in np.asarray(case.spot))
    c, s = math.cos(yaw), math.sin(yaw)
    return (lambda along, across: (x + along * c - across * s, y + along * s + across * c)), yaw, length, width


def test_walled_in_spot_fails_quickly(lots):
    """Four thin walls around the spot (outside it, so the case stays valid)."""
    case = lots["perpendicular"][0]
    at, yaw, length, width = _spot_frame(case)
    gap, t = 0.05, 0.3
    walls = [(*at(sign * (0.5 * length + gap + 0.5 * t), 0.0), yaw, t, width + 1.0) for sign in (1, -1)]
    walls += [(*at(0.0, sign * (0.5 * width + gap + 0.5 * t)), yaw, length + 1.0, t) for sign in (1, -1)]
    case = _with_boxes(case, walls)
    assert jaxpark.cases.case_problems(case) == []  # a valid case: start and spot are free
    traj = ha.plan(case, ha.HybridAStarConfig(time_limit_s=0.5))
    assert not traj.success and "unreachable" in traj.info["failure"]
    assert traj.info["cpu_s"] < 0.5
    check = jaxpark.check_trajectory(case, traj)
    assert not check.ok and check.collision_free and check.drivable  # a partial, valid trajectory


def _narrowed_spot(case):
    """Walls along the spot's long sides and posts at its ends that leave 1.5 m (the car is
    1.63 m wide): the 2-D grid cannot rule that out, so the search runs until its budget is spent."""
    at, yaw, length, width = _spot_frame(case)
    gap, t = 0.05, 0.3
    boxes = [(*at(0.0, b * (0.5 * width + gap + 0.5 * t)), yaw, length + 1.0, t) for b in (1, -1)]
    boxes += [(*at(a * (0.5 * length + 0.3), b * 1.0), yaw, 0.5, 0.5) for a in (1, -1) for b in (1, -1)]
    case = _with_boxes(case, boxes)
    assert jaxpark.cases.case_problems(case) == []
    return case


def test_narrowed_spot_stops_at_the_time_limit(lots):
    """With a clock limit the search stops there and returns its best partial trajectory,
    without raising."""
    case = _narrowed_spot(lots["perpendicular"][1])
    limit = 0.4
    traj = ha.plan(case, ha.HybridAStarConfig(time_limit_s=limit))
    assert not traj.success and traj.info["failure"] == f"time limit ({limit} s of cpu time) reached"
    assert 0 < traj.info["expansions"] < ha.HybridAStarConfig().max_expansions
    assert limit <= traj.info["cpu_s"] < limit + 0.3
    assert traj.x[0] == pytest.approx(float(case.start[0])) and traj.v[-1] == 0.0
    assert jaxpark.check_trajectory(case, traj).collision_free


# ---------------------------------------------------------------------------------------------
# The node budget: no clock, so a plan depends only on the case and the config.

def _same_plan(a, b):
    """Equal trajectories and search statistics (everything but the timings)."""
    timing = ("cpu_s", "setup_s")
    return (all(np.array_equal(getattr(a, f), getattr(b, f)) for f in ("t", "x", "y", "yaw", "v", "steer"))
            and a.success == b.success and a.collision == b.collision
            and {k: v for k, v in a.info.items() if k not in timing} == {k: v for k, v in b.info.items() if k not in timing})


def test_node_budget_config():
    cfg = ha.node_budget_config(curvature_scale=0.9, max_expansions=5000)
    assert cfg == ha.HybridAStarConfig(curvature_scale=0.9, max_expansions=5000, time_limit_s=0.0)
    assert ha.node_budget_config() == ha.HybridAStarConfig(time_limit_s=0.0)
    with pytest.raises(TypeError):
        ha.node_budget_config(time_limit_s=1.0)
    assert ha.load_hybrid_astar_config(ha.DEFAULT_CONFIG_PATH, ["time_limit_s=0"]) == ha.node_budget_config()
    with pytest.raises(ValueError, match="time_limit_s"):
        ha.plan(jaxpark.cases.case_from_json(casekit.case_dict()), ha.HybridAStarConfig(time_limit_s=-1.0))


def test_node_budget_plans_are_reproducible_and_ignore_the_clock(lots, monkeypatch):
    """time_limit_s = 0: the same case plans to the same trajectory twice, and on a machine whose
    CPU clock runs 100 s per reading (a very slow one) too; the default clock limit would stop it."""
    case = lots["mixed"][1]
    cfg = ha.node_budget_config()
    first, second = ha.plan(case, cfg), ha.plan(case, cfg)
    assert first.success and first.info["expansions"] > 10  # a real search, not a direct shot
    assert _same_plan(first, second)
    ticks = iter(range(10 ** 9))
    monkeypatch.setattr(ha_search.time, "process_time", lambda: 100.0 * next(ticks))
    assert _same_plan(ha.plan(case, cfg), first)
    clocked = ha.plan(case, ha.HybridAStarConfig())
    assert not clocked.success and clocked.info["failure"] == "time limit (1.0 s of cpu time) reached"


def test_node_budget_stops_the_search(lots):
    """A tiny max_expansions on a case the search cannot solve: unsuccessful, with the reason,
    after exactly that many expansions (give or take the second tree's turn), reproducibly."""
    case = _narrowed_spot(lots["perpendicular"][1])
    cfg = ha.node_budget_config(max_expansions=50)
    traj = ha.plan(case, cfg)
    assert not traj.success and traj.info["failure"] == "expansion limit (50) reached"
    assert 50 <= traj.info["expansions"] <= 51
    check = jaxpark.check_trajectory(case, traj)
    assert not check.ok and check.collision_free and check.drivable  # a partial, valid trajectory
    assert _same_plan(ha.plan(case, cfg), traj)


def test_planner_modules_import_no_jax():
    """The planner is NumPy on the host: with jaxpark's package __init__ and jaxpark.trajectory
    (which pull in the env) stubbed out, importing it loads neither JAX nor the env."""
    code = (
        "import sys, types\n"
        f"pkg = types.ModuleType('jaxpark'); pkg.__path__ = [{os.path.join(ROOT, 'jaxpark')!r}]\n"
        "traj = types.ModuleType('jaxpark.trajectory'); traj.Trajectory = object\n"
        "sys.modules.update({'jaxpark': pkg, 'jaxpark.trajectory': traj})\n"
        "import jaxpark.planners.hybrid_astar as ha\n"
        "assert ha.plan and ha.node_budget_config\n"
        "bad = sorted(m for m in sys.modules if m.split('.')[0] in ('jax', 'jaxlib', 'flax') or m == 'jaxpark.env')\n"
        "print(bad)\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "[]"


def test_moving_obstacles_are_seen_at_t0():
    case = jaxpark.cases.case_from_json(casekit.case_dict())
    traj = ha.plan(case, CFG)
    assert "t = 0" in traj.info["moving_obstacles"]


def test_the_plan_waits_for_a_pedestrian_who_would_walk_into_it():
    """tests/data/pedestrian_crossing.json (a mixed lot of seed 12345): planned around the
    pedestrian where it stands at t = 0, the path meets it 3 s in; held 2.5 s at its start, the
    same path is clear of it as the check moves it."""
    case = jaxpark.load_cases(os.path.join(ROOT, "tests", "data", "pedestrian_crossing.json"))[0]
    eager = ha.plan(case, ha.node_budget_config(wait_for_moving_s=0.0))
    check = jaxpark.check_trajectory(case, eager)
    assert not check.collision_free and "moving obstacle" in check.problems[0]
    assert eager.info["waited_s"] == 0.0 and eager.info["clear_of_moving"] is None

    waits = ha.plan(case, ha.node_budget_config())
    assert jaxpark.check_trajectory(case, waits).ok
    assert waits.success and waits.info["clear_of_moving"] is True
    assert waits.info["waited_s"] == pytest.approx(2.5)
    k = len(waits) - len(eager)
    assert k == 25 and np.allclose(waits.t, np.arange(len(waits)) * 0.1)
    assert np.all(waits.v[:k] == 0) and np.all(waits.x[:k] == eager.x[0]) and np.all(waits.yaw[:k] == eager.yaw[0])
    for column in ("x", "y", "yaw", "v", "steer"):                  # then the same path, 2.5 s later
        np.testing.assert_array_equal(getattr(waits, column)[k:], getattr(eager, column))
    # a shorter wait is not clear: the one taken is the first 0.5 s step that is
    from jaxpark.planners.hybrid_astar.waiting import delayed
    from jaxpark.trajectory import moving_hits
    assert moving_hits(case, delayed(eager, 20)).any() and not moving_hits(case, delayed(eager, 25)).any()
    # a limit below the wait it needs: the plan as it was, flagged
    short = ha.plan(case, ha.node_budget_config(wait_for_moving_s=2.0))
    assert short.info["clear_of_moving"] is False and short.info["waited_s"] == 0.0 and len(short) == len(eager)


def test_a_lot_without_pedestrians_is_not_waited_for(lots):
    traj = ha.plan(lots["perpendicular"][0], CFG)
    assert traj.info["waited_s"] == 0.0 and traj.info["clear_of_moving"] is None and traj.info["moving_obstacles"] == "none"


def test_bad_wait_for_moving_is_refused():
    case = jaxpark.cases.case_from_json(casekit.case_dict())
    for bad in (-1.0, 500.0, float("nan")):
        with pytest.raises(ValueError, match="wait_for_moving_s must be in \\[0, 120\\] s"):
            ha.plan(case, ha.HybridAStarConfig(wait_for_moving_s=bad))


def test_config_yaml_matches_defaults_and_overrides():
    cfg = ha.load_hybrid_astar_config(os.path.join(ROOT, "configs", "hybrid_astar.yaml"))
    assert cfg == ha.HybridAStarConfig()
    text = open(os.path.join(ROOT, "configs", "hybrid_astar.yaml"), encoding="utf-8").read()
    for line in text.splitlines():
        if line and not line.startswith((" ", "#")):
            assert "#" in line, f"uncommented key: {line}"
    cfg = ha.load_hybrid_astar_config(None, ["margin=0.1", "direction=forward"])
    assert cfg.margin == 0.1 and cfg.direction == "forward"
    with pytest.raises(jaxpark.config.ConfigError):
        ha.load_hybrid_astar_config(None, ["no_such_key=1"])
    with pytest.raises(ValueError):
        ha.plan(jaxpark.cases.case_from_json(casekit.case_dict()), ha.HybridAStarConfig(direction="sideways"))


# ---------------------------------------------------------------------------------------------
# The command line.

SUMMARY_CASE_KEYS = {"strict", "loose", "collision", "time_s", "length_m", "gear_shifts"}


def _tiny_case_file(path, lots):
    cases = [lots["perpendicular"][0], lots["parallel"][0]]
    cases = [c.replace(name=f"tiny/{i}" if i else "tiny-0") for i, c in enumerate(cases)]
    jaxpark.save_cases(path, cases)
    return [c.name for c in cases]


def test_plan_cli_writes_csvs_and_summary(tmp_path, lots):
    cases_file = tmp_path / "cases.json"
    names = _tiny_case_file(cases_file, lots)
    out = tmp_path / "out"
    proc = subprocess.run([sys.executable, "-m", "jaxpark.plan", "--method", "hybrid_astar", "--cases", str(cases_file),
                           "--out", str(out), "--set", "time_limit_s=5"], capture_output=True, text=True, cwd=ROOT,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["method"] == "hybrid_astar" and isinstance(summary["compile_s"], float)
    assert set(summary["cases"]) == set(names)
    for name, rec in summary["cases"].items():
        assert SUMMARY_CASE_KEYS <= set(rec)
        assert rec["strict"] and rec["loose"] and not rec["collision"]
        traj = jaxpark.Trajectory.load(out / rec["csv"])
        assert len(traj) > 10 and traj.dt == pytest.approx(0.1)
    assert (out / "tiny-0.csv").exists() and (out / "tiny_1.csv").exists()  # '/' made safe


def test_plan_cli_help(capsys):
    from jaxpark.plan import main

    with pytest.raises(SystemExit) as e:
        main(["--help"])
    out = capsys.readouterr().out
    assert e.value.code == 0 and "--method" in out and "summary.json" in out and "--policy" in out


def test_plan_cli_bad_case_file(tmp_path, capsys):
    from jaxpark.plan import main

    bad = casekit.write(tmp_path / "bad.json", [casekit.case_dict(start={"x": 4.0, "y": "eight", "yaw": 0.0})])
    assert main(["--method", "hybrid_astar", "--cases", str(bad), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "bad.json" in err and "start.y" in err and "perp-001" in err
    assert main(["--method", "hybrid_astar", "--cases", str(tmp_path / "missing.json"), "--out", str(tmp_path / "o")]) == 2
    assert "no such case file" in capsys.readouterr().err
    with pytest.raises(SystemExit) as e:
        main(["--method", "sac", "--cases", str(bad), "--out", str(tmp_path / "o")])
    assert e.value.code == 2 and "--policy" in capsys.readouterr().err
    assert main(["--method", "hybrid_astar", "--cases", str(bad), "--out", str(tmp_path / "o"), "--set", "nope=1"]) == 2


def test_plan_cli_learned_method_with_a_stand_in_policy(tmp_path, lots, monkeypatch, capsys):
    """The sac/dqn/ddqn path: load_policy -> the decision loop, compiled once, then timed per case.
    The policy is a stand-in module in sys.modules (the planner finds jaxpark.policies there), so
    no shipped policy has to load."""
    from jaxpark.plan import main

    stand_in = types.SimpleNamespace(method="sac", env_config=jaxpark.EnvConfig(n_rays=8, grid_size=4, max_steps=15),
                                     act=lambda obs: jnp.zeros(2, jnp.float32), action_repeat=2)
    policies = types.ModuleType("jaxpark.policies")
    policies.load_policy = lambda d: stand_in
    monkeypatch.setitem(sys.modules, "jaxpark.policies", policies)
    cases_file = tmp_path / "cases.json"
    names = _tiny_case_file(cases_file, lots)
    out = tmp_path / "out"
    assert main(["--method", "sac", "--policy", str(tmp_path), "--cases", str(cases_file), "--out", str(out),
                 "--no-progress"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["method"] == "sac" and summary["compile_s"] > 0
    assert set(summary["cases"]) == set(names)
    for rec in summary["cases"].values():
        assert SUMMARY_CASE_KEYS <= set(rec) and not rec["strict"]
        traj = jaxpark.Trajectory.load(out / rec["csv"])
        assert len(traj) == 16  # the start + max_steps (two-step decisions stop at the odd 15th step)
    # An unloadable policy or a missing directory is a clear error that names it, not a traceback.
    capsys.readouterr()
    monkeypatch.setattr(policies, "load_policy", lambda d: (_ for _ in ()).throw(ValueError("not a policy")))
    assert main(["--method", "dqn", "--policy", str(tmp_path), "--cases", str(cases_file), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err == f"error: cannot load the policy in {tmp_path}: not a policy"
    missing = tmp_path / "no-such-policy"
    assert main(["--method", "sac", "--policy", str(missing), "--cases", str(cases_file), "--out", str(out)]) == 2
    assert capsys.readouterr().err.strip() == f"error: no policy directory {str(missing)!r}"
