"""``python -m jaxpark.evaluate --cases F`` and ``python -m jaxpark.plan --cases F`` agree case for
case on the same policy and seed (issue 18), and the seed matters, so the agreement is not an
accident of noise-free sensors.

The policy is a stand-in placed in ``sys.modules['jaxpark.policies']`` (both commands find
``load_policy`` there), so no shipped policy has to load: a small deterministic function of the
observation that steers and brakes on its LiDAR rays, with sensor noise on, so a wrong noise key
changes what it does.
"""

import json

import jax.numpy as jnp
import numpy as np
import pytest

import jaxpark
from jaxpark import evaluate, plan

import casekit

SEED = 12345          # the default --seed of both commands


def _act(obs):
    """Steers and brakes on the LiDAR rays, so a wrong noise key changes what it does."""
    rays, target = obs[9:17], obs[0:2]
    steer = jnp.tanh(6.0 * (rays[1] - rays[7]) + 2.0 * (rays[2] - rays[6]) + 1.5 * target[1])
    throttle = jnp.tanh(1.5 + 4.0 * (rays[1] - rays[7]) - 2.0 * obs[4])
    return jnp.stack([steer, throttle])


def StandInPolicy(path):
    config = jaxpark.EnvConfig(scenario="perpendicular", n_rays=8, grid_size=2, lidar_noise=0.3, max_steps=60)
    return casekit.StandInPolicy(path, config, _act)


@pytest.fixture
def stand_in(tmp_path, monkeypatch):
    directory = tmp_path / "policy"
    directory.mkdir()
    casekit.install_stand_in_policies(monkeypatch, StandInPolicy)
    return directory


def _plan(directory, cases_file, out, *extra):
    assert plan.main(["--method", "sac", "--policy", str(directory), "--cases", str(cases_file), "--out", str(out),
                      "--no-progress", *extra]) == 0
    return json.loads((out / "summary.json").read_text())


def test_evaluate_and_plan_agree_case_for_case(tmp_path, stand_in):
    """Six sampled lots, each twice under two names: case ``i`` is driven with the noise key
    ``split(PRNGKey(seed), 12)[i]``, so a lot's twin sees other noise. Both commands run with
    their default ``--seed``; each compiles its rollout once."""
    lots = jaxpark.sample_cases("perpendicular", 6, seed=5)
    cases = lots + [c.replace(name=c.name + "-again") for c in lots]
    cases_file = tmp_path / "cases.json"
    jaxpark.save_cases(cases_file, cases)
    names = [c.name for c in cases]
    assert len(set(names)) == 12

    assert evaluate.main(["--policy", str(stand_in), "--cases", str(cases_file), "--json", str(tmp_path / "e.json")]) == 0
    evaluated = json.loads((tmp_path / "e.json").read_text())
    planned = _plan(stand_in, cases_file, tmp_path / "plan")
    assert [c["name"] for c in evaluated["per_case"]] == names and set(planned["cases"]) == set(names)
    for e in evaluated["per_case"]:
        p = planned["cases"][e["name"]]
        where = e["name"]
        assert (e["strict"], e["loose"], e["collision"]) == (p["strict"], p["loose"], p["collision"]), where
        assert e["steps"] == p["samples"] - 1, where                  # the same episode, step for step
        assert e["gear_shifts"] == p["gear_shifts"], where
        assert e["length_m"] == pytest.approx(p["length_m"], abs=1e-3), where
    for key in ("strict_success", "loose_success", "collision_rate"):
        assert evaluated[key] == planned[key], key
    # the policy does different things on different lots: some end in a collision, some run out of time
    assert 0 < sum(e["collision"] for e in evaluated["per_case"]) < 12
    assert len({e["steps"] for e in evaluated["per_case"]}) >= 3

    # Other noise keys give other trajectories and outcomes, so the agreement above would catch
    # plan and evaluate drawing different keys: the same lot under its twin's key drives otherwise.
    by_name = {e["name"]: e for e in evaluated["per_case"]}
    csv = lambda name: (tmp_path / "plan" / planned["cases"][name]["csv"]).read_text()
    assert any(csv(c.name) != csv(c.name + "-again") for c in lots)
    outcome = lambda e: (e["steps"], e["collision"], round(e["length_m"], 2))
    assert any(outcome(by_name[c.name]) != outcome(by_name[c.name + "-again"]) for c in lots)


def test_another_seed_gives_other_observations(stand_in):
    """The keys of the seed are the ones that reach the sensors: the first observation of a lot
    under ``case_keys(seed)`` and under ``case_keys(seed + 1)`` differ (noise is on), and only in
    the LiDAR rays."""
    from jaxpark.decisions import case_keys

    policy = StandInPolicy(stand_in)
    params = policy.env_params()
    case = jaxpark.sample_cases("perpendicular", 1, seed=5)[0].strip()
    a = np.asarray(jaxpark.reset_to(params, case, case_keys(SEED, 12)[0]).obs)
    b = np.asarray(jaxpark.reset_to(params, case, case_keys(SEED + 1, 12)[0]).obs)
    again = np.asarray(jaxpark.reset_to(params, case, case_keys(SEED, 12)[0]).obs)
    np.testing.assert_array_equal(a, again)
    assert np.any(a[9:17] != b[9:17])
    np.testing.assert_array_equal(a[:9], b[:9])
    assert np.any(np.asarray(policy.act(jnp.asarray(a))) != np.asarray(policy.act(jnp.asarray(b))))
