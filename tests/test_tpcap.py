"""TPCAP CSV cases: loading all 20 public cases, re-centring, the errors of malformed files, and
what success means on them."""

from __future__ import annotations

import math
import os

import jax
import numpy as np
import pytest

import jaxpark
from jaxpark import geometry, tpcap
from jaxpark.cases import CaseError, load_cases, polygon_vertices
from jaxpark.trajectory import Trajectory

TPCAP_DIR = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "data", "tpcap")
CASES = [os.path.join(TPCAP_DIR, f"Case{i}.csv") for i in range(1, 21)]


def raw_row(path):
    with open(path) as f:
        return [float(v) for v in f.read().replace("\n", ",").split(",") if v.strip()]


@pytest.mark.parametrize("path", CASES, ids=lambda p: os.path.basename(p))
def test_every_public_case_loads_recentred_in_float64(path):
    case = load_cases(path)[0]
    row = raw_row(path)
    name = os.path.splitext(os.path.basename(path))[0]
    assert case.name == name and case.scenario == "tpcap"
    assert float(case.car.wheelbase) == pytest.approx(2.8) and float(case.car.max_steer) == pytest.approx(0.75)
    # The lot is TPCAP's area: 8 m around start and goal, its lower-left corner the origin.
    x0, y0, xf, yf = row[0], row[1], row[3], row[4]
    assert case.origin == (min(x0, xf) - 8.0, min(y0, yf) - 8.0)
    np.testing.assert_allclose(np.asarray(case.lot), [abs(xf - x0) + 16, abs(yf - y0) + 16], rtol=1e-6)
    # Start and goal in the case frame, re-centred in float64 (float32 could not hold 1e9 m).
    assert float(case.start[0]) == pytest.approx(x0 - case.origin[0], abs=1e-4)
    assert float(case.start[1]) == pytest.approx(y0 - case.origin[1], abs=1e-4)
    goal = tpcap.goal_pose(case)
    assert goal[0] + case.origin[0] == pytest.approx(xf, abs=1e-4)
    assert goal[1] + case.origin[1] == pytest.approx(yf, abs=1e-4)
    assert abs(geometry.wrap_angle(goal[2] - row[5])) < 1e-6
    # Every obstacle, vertex by vertex (repeated vertices dropped), in the file's frame.
    n = int(row[6])
    counts = [int(c) for c in row[7:7 + n]]
    assert int(np.asarray(case.polygon_mask).sum()) == n
    at = 7 + n
    for j, c in enumerate(counts):
        pts = np.asarray(row[at:at + 2 * c]).reshape(c, 2)
        at += 2 * c
        got = polygon_vertices(np.asarray(case.polygons[j], np.float64)) + np.asarray(case.origin)
        expected = geometry.drop_repeated_vertices(pts)
        np.testing.assert_allclose(got, expected, atol=2e-3 if abs(pts).max() > 1e6 else 1e-5)
    # Start and goal are collision-free; the env starts on the case.
    env = jaxpark.make("perpendicular", car="tpcap", lidar_noise=0.0)
    state = env.reset_to(case, jax.random.key(0))
    assert not bool(jaxpark.env.in_collision(case.car, state.vehicle, state.case, state.moving))
    assert np.all(np.asarray(state.info["lidar"]) > 0)


def write_csv(tmp_path, values, name="Bad.csv"):
    path = tmp_path / name
    path.write_text(",".join(str(v) for v in values))
    return path


GOOD = [1.0, 1.0, 0.0, 10.0, 1.0, 0.0, 1, 4, 5.5, 0.5, 6.5, 0.5, 6.5, 1.5, 5.5, 1.5]


@pytest.mark.parametrize("values, field, words", [
    ([1.0, 2.0, 0.0], "goal.x", "is missing"),
    (GOOD[:6] + ["two"] + GOOD[7:], "obstacles", "must be a number"),
    (GOOD[:6] + [1.5] + GOOD[7:], "obstacles", "whole number"),
    (GOOD[:6] + [-1] + GOOD[7:], "obstacles", "whole number"),
    (GOOD[:7] + [2] + GOOD[8:], "vertex_counts[0]", "from 3 to 16"),
    (GOOD[:7] + [17] + GOOD[8:], "vertex_counts[0]", "from 3 to 16"),
    (GOOD[:-1], "vertices", "need 8 coordinates, the file has 7"),
    (GOOD[:8] + [5.5, 0.5, 6.5, 1.5, 6.5, 0.5, 5.5, 1.5], "obstacles[0].vertices", "not a simple polygon"),
    (GOOD[:3] + ["nan"] + GOOD[4:], "goal.x", "must be finite"),
    ([4.0] + GOOD[1:], "start", "overlaps polygons[0]"),
    (GOOD[:3] + [5.0] + GOOD[4:], "goal", "the car at the goal pose overlaps polygons[0]"),
])
def test_malformed_tpcap_files_name_file_case_and_field(tmp_path, values, field, words):
    path = write_csv(tmp_path, values)
    with pytest.raises(CaseError) as e:
        load_cases(path)
    msg = str(e.value)
    assert str(path) in msg and "'Bad'" in msg and f"field '{field}'" in msg and words in msg, msg


def test_unreadable_tpcap_files(tmp_path):
    with pytest.raises(CaseError, match="no such case file"):
        load_cases(tmp_path / "Nope.csv")
    (tmp_path / "Dir.csv").mkdir()
    with pytest.raises(CaseError, match="is a directory"):
        load_cases(tmp_path / "Dir.csv")
    (tmp_path / "Bin.csv").write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(CaseError, match="not valid UTF-8 TPCAP CSV"):
        load_cases(tmp_path / "Bin.csv")
    (tmp_path / "Empty.csv").write_text("")
    with pytest.raises(CaseError, match="start.x"):
        load_cases(tmp_path / "Empty.csv")


def _straight_case(tmp_path):
    """Start 5 m behind the goal on the same heading, one box far off to the side."""
    return load_cases(write_csv(tmp_path, [1.0, 1.0, 0.0, 6.0, 1.0, 0.0, 1, 4, 4, 7, 6, 7, 6, 8, 4, 8], "Line.csv"))[0]


def test_tpcap_success_on_a_straight_drive_and_its_failures(tmp_path):
    case = _straight_case(tmp_path)
    start, goal = np.asarray(case.start, np.float64), tpcap.goal_pose(case)
    n = 51
    s = np.linspace(0.0, 5.0, n)
    v = np.gradient(s, 0.1)
    v[-1] = 0.0
    traj = Trajectory(t=np.arange(n) * 0.1, x=start[0] + s, y=np.full(n, start[1]), yaw=np.zeros(n), v=v,
                      steer=np.zeros(n))
    report = tpcap.tpcap_success(case, traj)
    assert report["success"] and report["goal_error_m"] < 1e-6, report
    short = Trajectory(t=traj.t[:-2], x=traj.x[:-2], y=traj.y[:-2], yaw=traj.yaw[:-2], v=np.zeros(n - 2),
                       steer=traj.steer[:-2])
    report = tpcap.tpcap_success(case, short)
    assert not report["success"] and any("from the goal" in p for p in report["problems"])
    moving = Trajectory(t=traj.t, x=traj.x, y=traj.y, yaw=traj.yaw, v=np.full(n, 1.0), steer=traj.steer)
    assert any("stopped" in p for p in tpcap.tpcap_success(case, moving)["problems"])
    # Driving sideways into the box: a contact the check reports.
    y = start[1] + np.linspace(0.0, 6.0, n)
    side = Trajectory(t=traj.t, x=np.full(n, start[0] + 5.0), y=y, yaw=np.full(n, math.pi / 2), v=np.zeros(n),
                      steer=np.zeros(n))
    assert not tpcap.tpcap_success(case, side)["valid"]


def test_shifted_trajectory_is_in_the_files_frame():
    case = load_cases(CASES[12])[0]    # Case13, near 1e9 m
    start = np.asarray(case.start, np.float64)
    traj = Trajectory(t=[0.0, 0.1], x=[start[0]] * 2, y=[start[1]] * 2, yaw=[start[2]] * 2, v=[0, 0], steer=[0, 0])
    row = raw_row(CASES[12])
    back = traj.shifted(case.origin)
    assert back.x[0] == pytest.approx(row[0], abs=1e-4) and back.y[0] == pytest.approx(row[1], abs=1e-4)
    assert abs(back.x[0]) > 1e9


def test_tpcap_cases_are_told_from_random_tpcap_lots(tmp_path):
    """The TPCAP rule judges a case whose spot is the goal footprint grown by 0.10 m, also after
    a JSON round trip; a random ``tpcap`` lot (a marked bay or gap) is judged by the strict rule."""
    from jaxpark.cases import save_cases
    from jaxpark.scenarios import sample_cases
    case = load_cases(CASES[0])[0]
    assert tpcap.is_tpcap_case(case)
    save_cases(tmp_path / "c.json", [case])
    assert tpcap.is_tpcap_case(load_cases(tmp_path / "c.json")[0])
    lot = sample_cases("tpcap", 1, seed=0, car=case.car, lot=(28.0, 28.0))[0]
    assert lot.scenario == "tpcap" and not tpcap.is_tpcap_case(lot)
    assert not tpcap.is_tpcap_case(case.replace(scenario="perpendicular"))
