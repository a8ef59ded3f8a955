"""The shipped policies: every policies/* loads under the nested training config and acts bit for
bit as it did before the config migration (recorded in tests/data/policy_actions.json)."""

import json
import os

import jax.numpy as jnp
import numpy as np
import pytest

from jaxpark.policies import load_policy

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
RECORDED = json.load(open(os.path.join(os.path.dirname(__file__), "data", "policy_actions.json")))
NAMES = sorted(os.listdir(os.path.join(ROOT, "policies")))


def test_every_shipped_policy_is_recorded():
    assert NAMES == sorted(k for k in RECORDED if not k.startswith("_"))


@pytest.mark.parametrize("name", NAMES)
def test_shipped_policy_acts_as_recorded(name):
    policy = load_policy(os.path.join(ROOT, "policies", name))
    algo, scenario = name.split("_")
    assert policy.method == policy.train_config.algo == algo and policy.env_config.scenario == scenario
    # the nested schema: the policy's own algorithm group, none of the other's
    assert (policy.train_config.sac is None) == (algo != "sac") and (policy.train_config.dqn is None) == (algo == "sac")
    want = RECORDED[name]
    obs = jnp.linspace(-1, 1, policy.obs_dim)
    got = np.asarray(policy.act(obs), np.float32).view(np.uint32)
    np.testing.assert_array_equal(got, np.asarray(want["linspace"], np.uint32))
    rows = np.random.default_rng(0).uniform(-1, 1, size=(16, policy.obs_dim)).astype(np.float32)
    got = np.asarray(policy.act(jnp.asarray(rows)), np.float32).view(np.uint32)
    np.testing.assert_array_equal(got, np.asarray(want["uniform16"], np.uint32))
