"""benchmarks/plan_time.py: the Table II benchmark on a tiny case file.

The file holds the same hand-made lot (tests/casekit.py) twice under two names, so that the
second case of each method reuses the first one's compiled checks (check_trajectory compiles its
eager JAX ops per trajectory length): the suite must stay fast on a loaded 2-core machine.

The learned method runs a stand-in policy (a constant action, cheap sensors) swapped in for
``jaxpark.policies`` through ``sys.modules``, so the test needs no trained policy; Hybrid A* runs
when ``jaxpark.planners.hybrid_astar`` imports.
"""

import importlib.util
import json
import os
import sys
import types

import jax.numpy as jnp
import pytest
import yaml

import jaxpark
from casekit import case_dict, write

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _load_plan_time():
    spec = importlib.util.spec_from_file_location("plan_time", os.path.join(ROOT, "benchmarks", "plan_time.py"))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


class StandInPolicy:
    def __init__(self, method):
        self.method = method
        self.env_config = jaxpark.EnvConfig(scenario="perpendicular", n_rays=8, grid_size=2, lidar_noise=0.0, max_steps=200)
        self.action_repeat = 2

    def act(self, obs):
        return jnp.array([0.3, 0.5]) + 0.0 * obs[:2]

    def with_env(self, overrides):
        """As jaxpark.policies.Policy.with_env, for the ``finish=...`` the benchmark sets."""
        import dataclasses
        out = StandInPolicy(self.method)
        out.env_config = dataclasses.replace(self.env_config, **{k: yaml.safe_load(v) for k, v in
                                                                 (o.split("=", 1) for o in overrides)})
        return out


def _has_hybrid_astar():
    try:
        importlib.import_module("jaxpark.planners.hybrid_astar")
        return True
    except ImportError:
        return False


def test_plan_time_json_and_markdown(tmp_path, monkeypatch, capsys):
    plan_time = _load_plan_time()
    cases_path = tmp_path / "cases.json"
    write(cases_path, [case_dict(name="perp-a", moving=[]), case_dict(name="perp-b", moving=[])])
    standin = types.ModuleType("jaxpark.policies")
    standin.load_policy = lambda d: StandInPolicy(os.path.basename(os.fspath(d)).split("_")[0])
    monkeypatch.setitem(sys.modules, "jaxpark.policies", standin)
    policies = tmp_path / "policies"
    (policies / "sac_perpendicular").mkdir(parents=True)  # dqn has none: skipped with a warning
    methods = (["hybrid_astar", "sac+fallback"] if _has_hybrid_astar() else []) + ["sac", "dqn"]
    out_json, out_md = tmp_path / "out" / "plan_time.json", tmp_path / "out" / "table2.md"
    with pytest.warns(UserWarning, match="skipping dqn"):
        plan_time.main(["--cases", str(cases_path), "--methods", ",".join(methods), "--policies-dir", str(policies),
                        "--max-steps", "20", "--batched", "--json", str(out_json), "--markdown", str(out_md),
                        "--hybrid-set", "time_limit_s=0"])     # node budget only: the same plan on any machine
    data = json.loads(out_json.read_text())
    assert set(data) >= {"methods", "machine"}
    assert {"cpu", "cores", "jax"} <= set(data["machine"])
    assert "dqn" not in data["methods"] and "dqn" in data["skipped"]
    expected = {"sac"} | ({"hybrid_astar", "sac+fallback"} if "hybrid_astar" in methods else set())
    assert set(data["methods"]) == expected
    for method in expected:
        r = data["methods"][method]["perpendicular"]
        assert {"n", "median_s", "p95_s", "strict_success", "loose_success"} <= set(r)
        assert r["n"] == 2 and len(r["per_case"]) == 2
        assert [c["name"] for c in r["per_case"]] == ["perp-a", "perp-b"]
        assert r["loose_success"] >= r["strict_success"]
        for c in r["per_case"]:
            assert c["loose"] or not c["strict"]
        assert 0.0 < r["median_s"] <= r["p95_s"]
        for key in ("collision_rate", "mean_length_m", "mean_gear_shifts", "mean_final_position_error_m",
                    "mean_final_yaw_error_deg"):
            assert key in r
    if "hybrid_astar" in expected:         # the easy hand-made lot: Hybrid A* parks it, strictly
        ha = data["methods"]["hybrid_astar"]["perpendicular"]
        assert ha["strict_success"] == 1.0 and ha["loose_success"] == 1.0 and ha["collision_rate"] == 0.0
        assert all(c["strict"] and c["drivable"] and not c["collision"] for c in ha["per_case"])
        # the hybrid planner: the constant action never parks, so Hybrid A* plans both cases
        hybrid = data["methods"]["sac+fallback"]["perpendicular"]
        assert hybrid["fallback_cases"] == 2 and hybrid["strict_success"] == 1.0 and "batched" not in hybrid
        for c, h in zip(hybrid["per_case"], ha["per_case"]):
            assert c["fallback"] and c["time_s"] > c["first_time_s"] > 0
            assert (c["samples"], c["gear_shifts"]) == (h["samples"], h["gear_shifts"])   # Hybrid A*'s plan
    sac = data["methods"]["sac"]["perpendicular"]
    assert sac["compile_s"] > 0
    batched = sac["batched"]
    assert batched["n"] == 2 and batched["wall_s"] > 0
    assert batched["cases_per_s"] == pytest.approx(2 / batched["wall_s"], rel=1e-9)
    assert sac["strict_success"] == 0.0 and sac["loose_success"] == 0.0  # a constant action does not park
    assert batched["env_strict_success"] == 0.0
    # 20 steps of a constant action, two per decision: every case runs the full 20 steps
    assert all(c["samples"] == 21 and not c["collision"] for c in sac["per_case"])
    md = out_md.read_text()
    assert md.count("| method |") >= 2 and "perpendicular" in md and data["machine"]["cpu"] in md
    printed = capsys.readouterr().out
    assert "Table II" in printed and "sac" in printed


def test_plan_time_rejects_unknown_method(tmp_path):
    plan_time = _load_plan_time()
    with pytest.raises(SystemExit) as e:
        plan_time.main(["--methods", "ppo", "--n", "1"])
    assert e.value.code == 2


def test_plan_time_set_deploys_the_learned_policies_in_a_changed_env(monkeypatch, capsys):
    plan_time = _load_plan_time()
    seen = []

    class Recording(StandInPolicy):
        def with_env(self, overrides):
            seen.append(list(overrides))
            return self

    standin = types.ModuleType("jaxpark.policies")
    standin.load_policy = lambda d: Recording("sac")
    monkeypatch.setitem(sys.modules, "jaxpark.policies", standin)
    plan_time.load_learned("policies/sac_mixed", "sac", None, True, ["shield_map=true"])
    plan_time.load_learned("policies/sac_mixed", "sac", None, False)
    assert seen == [["shield_map=true", "finish=reeds_shepp"], ["finish=none", "guide=0"]]
    # a bad override is refused before anything runs, naming the key
    for bad, words in ((["--set", "bogus=1"], "unknown key 'bogus'"), (["--set", "shield_map"], "key=value"),
                       (["--set", "shield_margin=-1"], "shield_margin must be >= 0")):
        with pytest.raises(SystemExit) as e:
            plan_time.main(["--methods", "sac", "--n", "1", *bad])
        assert e.value.code == 2 and words in capsys.readouterr().err
