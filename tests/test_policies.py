"""Every shipped policy loads and parks on its scenario's 20 case files exactly as recorded.

The recorded numbers are the README's "strict on 20 case files" column (``python -m
jaxpark.evaluate --policy policies/X --cases cases/S.json``, seed 12345): a change to the
simulator, the decision loop, the shield or the policy loader that moves a single case shows
here. A policy's weights are an argument of its rollout, so policies of one network deployed in
one env config share a compiled program (the suite's compilation cache serves one of
`sac_perpendicular` and `sac_parallel` the program of the other, and each `dqn_*` that of its
`ddqn_*`): 10-30 s to compile a rollout, 2-8 s to trace and load one. That each policy also acts bit for bit as before is
tests/test_policy_actions.py.
"""

import os

import pytest

from jaxpark.cases import load_cases
from jaxpark.evaluate import evaluate
from jaxpark.policies import load_policy

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

#: policy -> (scenario, strict cases of 20), as recorded in README.md / docs/results.md.
RECORDED = {
    "sac_perpendicular": ("perpendicular", 20),
    "sac_parallel": ("parallel", 20),
    "sac_mixed": ("mixed", 19),
    "dqn_perpendicular": ("perpendicular", 18),
    "dqn_parallel": ("parallel", 14),
    "dqn_mixed": ("mixed", 10),
    "ddqn_perpendicular": ("perpendicular", 20),
    "ddqn_parallel": ("parallel", 13),
    "ddqn_mixed": ("mixed", 7),
    "sac_tpcap": ("tpcap", 18),
}


def test_every_shipped_policy_has_a_recorded_parking_count():
    shipped = sorted(d for d in os.listdir(os.path.join(ROOT, "policies"))
                     if os.path.isfile(os.path.join(ROOT, "policies", d, "policy.json")))
    assert shipped == sorted(RECORDED)


@pytest.mark.parametrize("name", sorted(RECORDED))
def test_shipped_policy_parks_the_case_files_as_recorded(name):
    scenario, strict = RECORDED[name]
    policy = load_policy(os.path.join(ROOT, "policies", name))
    assert policy.env_config.scenario == scenario
    cases = load_cases(os.path.join(ROOT, "cases", f"{scenario}.json"))
    result = evaluate(policy, cases, seed=12345, batch=len(cases))
    parked = sum(c["strict"] for c in result["per_case"])
    assert (result["n"], parked) == (20, strict), [c["name"] for c in result["per_case"] if not c["strict"]]


@pytest.mark.parametrize("name", ["sac_perpendicular", "sac_parallel", "sac_mixed"])
def test_shipped_sac_policies_deploy_with_the_map_shield_and_the_detour(name):
    """Trained without them, deployed with them (their configs' ``deploy_env``, docs/results.md
    §12-13): the numbers above and in the README are of the shield that also reads the lot's map
    and of the finish that may detour."""
    policy = load_policy(os.path.join(ROOT, "policies", name))
    back_off = ("shield_recover=4", "guide=2") if name == "sac_mixed" else ()
    assert policy.deploy_env == policy.train_config.deploy_env == ("shield_map=true", "finish_detour=1.0", *back_off)
    assert policy.env_config.shield_map and not policy.train_config.env.shield_map
    assert policy.env_config.finish_detour == 1.0 and policy.train_config.env.finish_detour == 0.0
    assert policy.env_config.shield_recover == (4 if back_off else 0) and policy.train_config.env.shield_recover == 0
    assert policy.env_config.guide == (2 if back_off else 0) and policy.train_config.env.guide == 0
