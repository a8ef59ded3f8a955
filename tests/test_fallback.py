"""The hybrid planner (``jaxpark.planners.dispatch.fallback_planner``): a learned policy first,
Hybrid A* on the cases it does not park, in ``plan``, ``evaluate`` and the planner API.

The composition is tested on scripted planners (which cases reach the fallback, in what order,
with what time); the commands on a stand-in policy (tests/casekit.py) that never parks, so every
case falls back and must come out as Hybrid A* plans it, checked.
"""

import json

import jax.numpy as jnp
import numpy as np
import pytest

import jaxpark
from jaxpark import evaluate, plan
from jaxpark.planners.dispatch import DITHER_SHIFTS, Planner, fallback_planner, make_planner

import casekit


def _traj(case_index: int, success: bool, time_s: float, method: str, shifts: int = 0, info=()) -> jaxpark.Trajectory:
    """A trajectory of case ``case_index`` that reverses ``shifts`` times (0.1 m back and forth)."""
    x = case_index + 0.1 * (np.arange(shifts + 2) % 2)
    z = np.zeros_like(x)
    return jaxpark.Trajectory(t=np.arange(x.size) * 0.1, x=x, y=z, yaw=z, v=z, steer=z, success=success,
                              time_s=time_s, method=method, info={"who": method, **dict(info)})


def _scripted(method: str, outcomes: dict, seen: list, compile_s: float) -> Planner:
    """A planner whose trajectory for case ``c`` (an int here) is ``_traj(c, *outcomes[c])``
    (``outcomes[c]``: ``success`` or ``(success, shifts[, info])``)."""
    def run(planner, cases):
        for c in cases:
            seen.append(c)
            planner.compile_s = compile_s
            o = outcomes[c] if isinstance(outcomes[c], tuple) else (outcomes[c],)
            yield _traj(c, o[0], 0.01 * (c + 1), method, *o[1:])
    return Planner(method=method, config={"k": method}, run=run)


def test_fallback_plans_only_the_cases_the_first_planner_does_not_park():
    first_seen, second_seen = [], []
    first = _scripted("sac", {0: True, 1: False, 2: True, 3: False}, first_seen, compile_s=2.0)
    second = _scripted("hybrid_astar", {1: True, 3: False}, second_seen, compile_s=0.5)
    hybrid = fallback_planner(first, second)
    assert hybrid.method == "sac+hybrid_astar"
    assert hybrid.config == {"sac": {"k": "sac"}, "fallback": {"hybrid_astar": {"k": "hybrid_astar"}},
                             "dither_shifts": DITHER_SHIFTS}
    out = list(hybrid.plan([0, 1, 2, 3]))
    assert first_seen == [0, 1, 2, 3] and second_seen == [1, 3]      # each failure once, in order
    assert [t.method for t in out] == ["sac", "hybrid_astar", "sac", "hybrid_astar"]
    assert [t.success for t in out] == [True, True, True, False]     # a failed fallback stays failed
    assert [t.info["fallback"] for t in out] == [False, True, False, True]
    assert [t.info["fallback_reason"] for t in out] == ["first", "failed", "first", "failed"]
    assert [t.x[0] for t in out] == [0, 1, 2, 3]                     # each case's own trajectory
    # time: the first planner's, plus the fallback's where it ran
    assert [t.time_s for t in out] == pytest.approx([0.01, 0.02 + 0.02, 0.03, 0.04 + 0.04])
    assert [t.info["first_time_s"] for t in out] == pytest.approx([0.01, 0.02, 0.03, 0.04])
    assert all(t.info["first_method"] == "sac" for t in out)
    assert out[1].info["who"] == "hybrid_astar" and out[0].info["who"] == "sac"
    assert hybrid.compile_s == pytest.approx(2.5)


def test_a_plan_that_dithers_into_the_spot_is_planned_again_and_the_steadier_kept():
    """Parked with more than ``DITHER_SHIFTS`` gear shifts: the fallback plans the case too, and
    its plan is taken only if it parks, with fewer shifts, clear of the predicted pedestrians."""
    k = DITHER_SHIFTS
    first_seen, second_seen = [], []
    first = _scripted("sac", {0: (True, k), 1: (True, k + 1), 2: (True, k + 4), 3: (True, k + 4), 4: (True, k + 4)},
                      first_seen, compile_s=0.0)
    second = _scripted("hybrid_astar", {1: (True, 2), 2: (True, k + 5), 3: (False, 1),
                                        4: (True, 1, {"clear_of_moving": False})}, second_seen, compile_s=0.0)
    out = list(fallback_planner(first, second).plan([0, 1, 2, 3, 4]))
    assert second_seen == [1, 2, 3, 4]                                # case 0 is within the limit
    assert [t.info["fallback_reason"] for t in out] == ["first", "dithered", "kept", "kept", "kept"]
    assert [t.method for t in out] == ["sac", "hybrid_astar", "sac", "sac", "sac"]
    assert [t.info["fallback"] for t in out] == [False, True, False, False, False]
    assert [jaxpark.trajectory.path_stats(t)[1] for t in out] == [k, 2, k + 4, k + 4, k + 4]
    # a second planner that ran costs its time, whichever plan is kept
    assert [t.time_s for t in out] == pytest.approx([0.01, 0.04, 0.06, 0.08, 0.10])
    # without the rule, only failures fall back
    second_seen.clear()
    assert all(t.method == "sac" for t in fallback_planner(first, second, dither_shifts=None).plan([0, 1, 2, 3, 4]))
    assert second_seen == []


def test_make_planner_refuses_a_bad_fallback():
    with pytest.raises(ValueError, match="unknown fallback 'dijkstra'; choose one of hybrid_astar"):
        make_planner("sac", policy="anything", fallback="dijkstra")
    with pytest.raises(ValueError, match="only for the learned methods"):
        make_planner("hybrid_astar", fallback="hybrid_astar")


def _act(obs):
    """Creeps forward, steering on two LiDAR rays: it never parks in 40 steps."""
    rays = obs[9:17]
    return jnp.stack([jnp.tanh(4.0 * (rays[1] - rays[7])), 0.3 + 0.0 * rays[0]])


@pytest.fixture
def stand_in(tmp_path, monkeypatch):
    config = jaxpark.EnvConfig(scenario="perpendicular", n_rays=8, grid_size=2, lidar_noise=0.0, max_steps=40)
    casekit.install_stand_in_policies(monkeypatch, lambda path: casekit.StandInPolicy(path, config, _act))
    directory = tmp_path / "policy"
    directory.mkdir()
    return directory


def test_plan_and_evaluate_fall_back_on_hybrid_astar(tmp_path, stand_in):
    cases = jaxpark.sample_cases("perpendicular", 3, seed=5)
    cases_file = tmp_path / "cases.json"
    jaxpark.save_cases(cases_file, cases)
    out = tmp_path / "plan"
    assert plan.main(["--method", "sac", "--policy", str(stand_in), "--fallback", "hybrid_astar", "--cases",
                      str(cases_file), "--out", str(out), "--no-progress"]) == 0
    planned = json.loads((out / "summary.json").read_text())
    assert planned["method"] == "sac+hybrid_astar" and planned["fallback_cases"] == 3
    assert planned["strict_success"] == 1.0                      # Hybrid A* parks every perpendicular lot
    for case in cases:
        record = planned["cases"][case.name]
        assert record["info"]["fallback"] and record["info"]["first_method"] == "sac"
        assert record["time_s"] > record["info"]["first_time_s"] > 0
        written = jaxpark.Trajectory.load(out / record["csv"])  # the search's path, checked on its case
        assert jaxpark.check_trajectory(case, written).strict

    assert evaluate.main(["--policy", str(stand_in), "--cases", str(cases_file), "--fallback", "hybrid_astar",
                          "--json", str(tmp_path / "e.json")]) == 0
    evaluated = json.loads((tmp_path / "e.json").read_text())
    assert evaluated["fallback"] == "hybrid_astar" and evaluated["fallback_cases"] == 3
    assert evaluated["policy_strict_success"] == 0.0 and evaluated["strict_success"] == 1.0
    assert evaluated["fallback_ms_per_case"] > 0
    for entry in evaluated["per_case"]:
        p = planned["cases"][entry["name"]]
        assert entry["fallback"] and not entry["policy_strict"] and entry["strict"]
        assert entry["steps"] == p["samples"] - 1 and entry["gear_shifts"] == p["gear_shifts"]   # the same plan
    assert evaluated["checked"] and evaluated["timeout_rate"] == 0.0 and evaluated["fallback_unparked_rate"] == 0.0
    assert evaluated["fallback_config"]["wait_for_moving_s"] == 10.0        # configs/hybrid_astar.yaml
    assert all(entry["fallback_s"] > 0 for entry in evaluated["per_case"])
    # without --fallback the same policy parks none of them
    assert evaluate.main(["--policy", str(stand_in), "--cases", str(cases_file), "--json", str(tmp_path / "p.json")]) == 0
    alone = json.loads((tmp_path / "p.json").read_text())
    assert alone["strict_success"] == 0.0 and "fallback" not in alone and "fallback" not in alone["per_case"][0]


def test_plan_refuses_a_fallback_for_hybrid_astar(tmp_path, capsys):
    cases_file = casekit.write(tmp_path / "cases.json", [casekit.case_dict()])
    with pytest.raises(SystemExit) as e:
        plan.main(["--method", "hybrid_astar", "--fallback", "hybrid_astar", "--cases", str(cases_file),
                   "--out", str(tmp_path / "o")])
    assert e.value.code == 2 and "--fallback is only for the learned methods" in capsys.readouterr().err
    with pytest.raises(SystemExit) as e:
        plan.main(["--method", "sac", "--policy", "p", "--fallback", "dijkstra", "--cases", str(cases_file),
                   "--out", str(tmp_path / "o")])
    assert e.value.code == 2 and "invalid choice: 'dijkstra'" in capsys.readouterr().err


def test_evaluate_fresh_lots_with_a_fallback_checks_every_trajectory(tmp_path, stand_in, capsys):
    """``--scenario`` with ``--fallback``: every trajectory is checked (``--check`` implied), and
    each case ends as exactly one of strict, collision, timeout or an unparked fallback."""
    out = tmp_path / "e.json"
    assert evaluate.main(["--policy", str(stand_in), "--scenario", "perpendicular", "--episodes", "2",
                          "--fallback", "hybrid_astar", "--json", str(out)]) == 0
    result = json.loads(out.read_text())
    assert result["checked"] and result["fallback_cases"] == 2 and result["policy_strict_success"] == 0.0
    assert all("sim_strict" in c and c["fallback"] for c in result["per_case"])
    shares = result["strict_success"] + result["collision_rate"] + result["timeout_rate"] + result["fallback_unparked_rate"]
    assert shares == pytest.approx(1.0)
    # the fallback's config is its own option, refused without it, and a bad one is named
    assert evaluate.main(["--policy", str(stand_in), "--scenario", "perpendicular", "--hybrid-config", "x.yaml"]) == 2
    assert "--hybrid-config is the config of --fallback hybrid_astar" in capsys.readouterr().err
    assert evaluate.main(["--policy", str(stand_in), "--scenario", "perpendicular", "--fallback", "hybrid_astar",
                          "--hybrid-config", str(tmp_path / "nope.yaml")]) == 2
    assert "nope.yaml" in capsys.readouterr().err
