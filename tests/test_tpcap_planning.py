"""Hybrid A* on TPCAP cases (issue 23): polygon obstacles, lots larger than 20 m, the TPCAP rule.

The planner solves small TPCAP cases validly (``jaxpark.tpcap.tpcap_success``); its polygon
collision checks agree with ``jaxpark.geometry.box_polygon_overlap`` on random poses; a narrow
parallel slot needs the tight-spot mode; a case walled off by a polygon is reported as a failure,
not a crash; ``python -m jaxpark.plan`` writes TPCAP trajectories in the file's own frame
(Case13 sits near 1e9 m); and benchmarks/tpcap.py checks every case by the TPCAP rule. Plans use the node budget only (no clock), so they do not depend on
how busy the machine is.
"""

import json
import math
import os

import numpy as np
import pytest

from jaxpark import geometry, plan
from jaxpark.cases import polygon_arrays
from jaxpark.planners import hybrid_astar as ha
from jaxpark.planners.hybrid_astar.collision import box_polygons_overlap_np
from jaxpark.planners.hybrid_astar.problem import Problem
from jaxpark.tpcap import goal_pose, load_tpcap, read_tpcap, tpcap_success

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
TPCAP_DIR = next((d for d in (os.path.join(ROOT, "data", "tpcap"), os.path.join(os.path.dirname(ROOT), "shared", "tpcap"))
                  if os.path.isdir(d)), None)
pytestmark = pytest.mark.skipif(TPCAP_DIR is None, reason="the TPCAP case files are not here")
CFG = ha.node_budget_config(max_expansions=6000)


def _case(n):
    return load_tpcap(os.path.join(TPCAP_DIR, f"Case{n}.csv"))


def _reference_hits(case, x, y, w, margin=0.0):
    """The simulator's geometry: the footprint (grown by ``margin``) outside the lot or overlapping
    a polygon, in float64 NumPy."""
    feet = np.asarray(case.car.footprint(x, y, w), np.float64)
    feet[..., 3:] += 2.0 * margin
    polys = np.asarray(case.polygons, np.float64)[np.asarray(case.polygon_mask)]
    lot = np.asarray(case.lot, np.float64)
    inside = np.asarray(geometry.box_polygon_overlap(feet[:, None], polys[None]))
    return np.asarray(geometry.box_outside_lot(feet, lot[0], lot[1])) | inside.any(axis=1), inside


@pytest.mark.parametrize("n", [5, 17, 19])
def test_polygon_collision_checks_match_the_geometry(n):
    """Case5: 53 quadrilaterals; Case17: 7-vertex polygons; Case19: big non-convex borders that can
    hold the whole car (the point-in-polygon raster). Random poses over the whole area, margin 0,
    all obstacles and culled to a neighbourhood; a margin only adds hits, exactly those of the
    grown footprint."""
    case = _case(n)
    W, H = (float(v) for v in np.asarray(case.lot))
    rng = np.random.default_rng(n)
    x, y, w = rng.uniform(-1.0, W + 1.0, 3000), rng.uniform(-1.0, H + 1.0, 3000), rng.uniform(-math.pi, math.pi, 3000)
    ref, per_polygon = _reference_hits(case, x, y, w)
    assert 0.3 < ref.mean() < 0.99
    prob = Problem(case, ha.HybridAStarConfig(margin=0.0, tight_margin=0.0))
    assert np.array_equal(prob.collides(x, y, w), ref)
    # The planner's own polygon test, polygon by polygon.
    feet = np.asarray(case.car.footprint(x, y, w), np.float64)
    polys = np.asarray(case.polygons, np.float64)[np.asarray(case.polygon_mask)]
    assert np.array_equal(box_polygons_overlap_np(feet, polys), per_polygon)
    # Culled to what a footprint centre within 0.3 m of its own centre can touch: the same.
    cx, cy = x + prob.center_offset * np.cos(w), y + prob.center_offset * np.sin(w)
    near = [bool(prob.collides(x[k:k + 1], y[k:k + 1], w[k:k + 1], 0.3, (cx[k], cy[k]))[0]) for k in range(400)]
    assert np.array_equal(near, ref[:400])
    # With a margin: exactly the footprint grown by it.
    wide = Problem(case, ha.HybridAStarConfig(margin=0.05, tight_margin=0.02)).collides(x, y, w)
    assert np.array_equal(wide, _reference_hits(case, x, y, w, 0.05)[0]) and wide.sum() > ref.sum()


@pytest.mark.parametrize("n", [2, 14, 17])
def test_hybrid_astar_solves_small_tpcap_cases(n):
    case = _case(n)
    traj = ha.plan(case, CFG)
    verdict = tpcap_success(case, traj)
    assert traj.success and verdict["success"], (traj.info.get("failure"), verdict["problems"])
    assert verdict["valid"] and verdict["goal_error_m"] < 1e-6 and verdict["goal_error_deg"] < 1e-6
    assert traj.info["polygons"] == int(np.asarray(case.polygon_mask).sum()) and traj.info["sweep_covered"] in (True, False)
    assert np.allclose(traj.info["goal"], goal_pose(case))
    assert ha.plan(case, CFG).x.tolist() == traj.x.tolist()  # the node budget: reproducible


def test_a_narrow_parallel_slot_needs_the_tight_mode():
    """Case7: a parallel slot about 0.5 m longer than the car, 0.17 m from the curb: getting in
    takes dozens of small moves, with less margin than the default and finer cells than the grid."""
    case = _case(7)
    traj = ha.plan(case, CFG)
    verdict = tpcap_success(case, traj)
    assert verdict["success"], (traj.info.get("failure"), verdict["problems"])
    assert traj.info["tight_expansions"] > 0 and traj.info["gear_shifts"] >= 10
    without = ha.plan(case, ha.node_budget_config(max_expansions=3000, tight_margin=0.0))
    assert not without.success and "expansion limit" in without.info["failure"]


def _walled_file(tmp_path):
    """Case2 with a polygon wall across the whole area between the start and the goal."""
    start, goal, polygons = read_tpcap(os.path.join(TPCAP_DIR, "Case2.csv"))
    case = _case(2)
    ox, oy = case.origin
    W = float(np.asarray(case.lot)[0])
    wall = np.array([[ox - 1.0, oy + 14.5], [ox + W + 1.0, oy + 14.5], [ox + W + 1.0, oy + 15.0], [ox - 1.0, oy + 15.0]])
    polygons = polygons + [wall]
    values = list(start) + list(goal) + [len(polygons)] + [len(p) for p in polygons]
    values += [v for p in polygons for v in p.reshape(-1)]
    path = tmp_path / "Walled.csv"
    path.write_text(",".join(repr(float(v)) for v in values) + "\n")
    return path


def test_a_walled_off_case_is_a_failure_not_a_crash(tmp_path):
    path = _walled_file(tmp_path)
    case = load_tpcap(path)
    traj = ha.plan(case, CFG)
    assert not traj.success and "unreachable" in traj.info["failure"]
    assert not tpcap_success(case, traj)["success"]
    out = tmp_path / "out"
    assert plan.main(["--method", "hybrid_astar", "--cases", str(path), "--out", str(out), "--no-progress",
                      "--set", "time_limit_s=0"]) == 0
    rec = json.loads((out / "summary.json").read_text())["cases"]["Walled"]
    assert rec["tpcap_success"] is False and not rec["planner_success"] and rec["tpcap_problems"]


def test_plan_writes_tpcap_trajectories_in_the_files_frame(tmp_path):
    """Case13's coordinates are near 1e9 m: the CSV is shifted back to them (the first row is the
    file's start), several files plan in one call, and the summary has the TPCAP fields."""
    files = [os.path.join(TPCAP_DIR, f"Case{n}.csv") for n in (13, 17)]
    out = tmp_path / "out"
    assert plan.main(["--method", "hybrid_astar", "--cases", *files, "--out", str(out), "--no-progress",
                      "--set", "time_limit_s=0"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary["cases"]) == {"Case13", "Case17"} and summary["tpcap_success"] == 1.0
    start, goal, _ = read_tpcap(files[0])
    rows = np.loadtxt(out / "Case13.csv", delimiter=",", skiprows=1)
    assert abs(start[0]) > 1e9 and np.allclose(rows[0, 1:4], start, rtol=1e-6, atol=0)
    assert np.allclose(rows[-1, 1:3], goal[:2], rtol=1e-9, atol=0)
    assert abs(math.remainder(rows[-1, 3] - goal[2], 2 * math.pi)) < math.radians(2.0)
    for name, rec in summary["cases"].items():
        assert rec["tpcap_success"] and rec["goal_error_m"] < 0.1 and rec["goal_error_deg"] < 2.0
        assert {"time_s", "length_m", "gear_shifts", "origin"} <= set(rec) and rec["csv"] == f"{name}.csv"
    assert summary["cases"]["Case13"]["origin"] == pytest.approx(list(_case(13).origin), rel=0, abs=1e-6)


def test_the_tpcap_benchmark_checks_every_case(tmp_path):
    """benchmarks/tpcap.py on a folder of two cases: the table, the JSON and the TPCAP verdicts."""
    import importlib.util
    import shutil

    spec = importlib.util.spec_from_file_location("tpcap_bench", os.path.join(ROOT, "benchmarks", "tpcap.py"))
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    folder = tmp_path / "cases"
    folder.mkdir()
    for n in (17, 2):
        shutil.copy(os.path.join(TPCAP_DIR, f"Case{n}.csv"), folder / f"Case{n}.csv")
    shutil.copy(_walled_file(tmp_path), folder / "Case30.csv")
    out = tmp_path / "tpcap.json"
    assert bench.main(["--cases-dir", str(folder), "--json", str(out), "--no-progress", "--set", "time_limit_s=0"]) == 0
    result = json.loads(out.read_text())
    assert [r["name"] for r in result["cases"]] == ["Case2", "Case17", "Case30"]
    assert [r["success"] for r in result["cases"]] == [True, True, False]
    assert result["summary"]["solved"] == 2 and result["summary"]["failures"][0]["name"] == "Case30"
    assert result["config"]["heuristic_weight"] == 4.0 and result["config"]["time_limit_s"] == 0.0   # the defaults
