"""The shipped configs/*.yaml: every one resolves and builds a trainer, and each resolved recipe
equals the flat config of the same name before the nested groups (tests/data/configs_before.json)
on every key that still exists."""

import glob
import json
import os

import pytest

from jaxpark.agents import TrainConfig, steps_per_iteration
from jaxpark.agents.trainer import make_trainer
from jaxpark.config import load_config, to_dict

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
FILES = sorted(p for p in glob.glob(os.path.join(ROOT, "configs", "*.yaml")) if not p.endswith("hybrid_astar.yaml"))
BEFORE = json.load(open(os.path.join(os.path.dirname(__file__), "data", "configs_before.json")))

#: The flat keys that moved into an algorithm's group, and the ones removed (no shipped config
#: used another value, no measurement backs them).
SAC_KEYS = ("actor_lr", "critic_lr", "alpha_lr", "init_alpha", "target_entropy", "tau", "policy_avg")
REMOVED = ("time_limit_s", "curriculum.level_init", "dqn.double", "dqn.eps_schedule", "dqn.target_update", "dqn.loss")
#: Configs retrained since the restructure, and the keys their new recipe changed (issue 19: the
#: Reeds-Shepp finish in the loop, under the 128-ray shield or with the occupancy grid; results §12).
FINISH_AND_SHIELD = {"env.finish": "reeds_shepp", "env.lidar_rays": 128, "env.lidar_reduce": "min", "env.shield": True,
                     "env.shield_rays": 128, "env.shield_margin": 0.06, "env.shield_substitute": "nearest",
                     "env.reward.shield": 0.1}
GRID = {"env.grid_size": 8, "env.grid_cell": 1.5}
#: And deployed with the shield's map check and the finish's detour (trained without them; results §12, §13);
#: sac_mixed also with the shield's back-off (results §12, session 20).
MAP = {"deploy_env": ["shield_map=true", "finish_detour=1.0"]}
RETRAINED = {"sac_perpendicular": {"total_steps": 3080192, **FINISH_AND_SHIELD, **GRID, **MAP},
             "sac_parallel": {"total_steps": 3162112, **FINISH_AND_SHIELD, **GRID, **MAP},
             "sac_mixed": {"total_steps": 2758080, "env.finish": "reeds_shepp", **GRID,
                           "deploy_env": [*MAP["deploy_env"], "shield_recover=4", "guide=2"]}}


def _flat(d, prefix=""):
    out = {}
    for k, v in d.items():
        out.update(_flat(v, f"{prefix}{k}.") if isinstance(v, dict) else {prefix + k: v})
    return out


def _new_key(algo: str, key: str):
    """Where a flat key of the old schema lives now (None: it is gone from this algorithm's config)."""
    if key in REMOVED:
        return None
    if key in SAC_KEYS:
        return f"sac.{key}" if algo == "sac" else None
    if key == "demos.margin":
        return "dqn.margin" if algo != "sac" else None
    if key.startswith("dqn.") and algo == "sac":
        return None
    return key


@pytest.mark.parametrize("path", FILES, ids=os.path.basename)
def test_config_resolves_and_builds(path):
    cfg = load_config(TrainConfig, path)
    trainer = make_trainer(cfg)        # builds the algorithm and the jitted pieces, runs nothing
    assert trainer.algo.name == cfg.algo and trainer.iters_per_chunk == cfg.log_every // steps_per_iteration(cfg)
    group = "sac" if cfg.algo == "sac" else "dqn"
    other = "dqn" if group == "sac" else "sac"
    assert getattr(cfg, other) is None and other not in to_dict(cfg)
    with open(path, encoding="utf-8") as f:
        assert f"\n{other}:" not in f.read()


@pytest.mark.parametrize("name", sorted(k for k in BEFORE if not k.startswith("_")))
def test_config_equals_its_recipe_before_the_groups(name):
    old = BEFORE[name]
    new = _flat(json.loads(json.dumps(to_dict(load_config(TrainConfig, os.path.join(ROOT, "configs", f"{name}.yaml"))))))
    moved = {_new_key(old["algo"], k): v for k, v in old.items() if _new_key(old["algo"], k) is not None}
    retrained = RETRAINED.get(name, {})
    moved = {**moved, **retrained}
    assert {k: new.get(k, "<missing>") for k in moved} == moved
    # The new keys: the planner's node budget, the Reeds-Shepp finish (off: "none" unless
    # retrained with it), the shield's map check (off unless retrained with it), the env the
    # policy is deployed in (as trained, unless retrained or redeployed), and the devices the run
    # is split over (all: the same run on any number), and the shield's back-off (off in
    # training; sac_mixed deploys with it).
    assert set(new) - set(moved) == {"demos.max_expansions", "env.finish_reach", "env.finish_margin",
                                     "env.finish_candidates", "env.finish_detour", "env.shield_recover", "env.guide",
                                     "devices"} | (
                                         {"env.finish", "env.shield_map", "deploy_env"} - set(retrained))
    assert new["devices"] == 0 and new["env.finish_detour"] == 0.0 and new["env.shield_recover"] == 0
    assert new["env.guide"] == 0
    assert new["env.finish"] == retrained.get("env.finish", "none")
    assert new["env.shield_map"] == retrained.get("env.shield_map", False)
    assert new["deploy_env"] == retrained.get("deploy_env", [])


def test_sac_mixed_recipe():
    cfg = load_config(TrainConfig, os.path.join(ROOT, "configs", "sac_mixed.yaml"))
    assert (cfg.n_step, cfg.sac.policy_avg, cfg.action_repeat, cfg.env.shield_rays) == (3, 1e-4, 3, 128)
    assert (cfg.env.shield_substitute, cfg.env.lidar_reduce, cfg.env.reward.rs_progress) == ("nearest", "min", 1.0)
    assert (cfg.env.finish, cfg.env.grid_size, cfg.env.grid_cell) == ("reeds_shepp", 8, 1.5)
    assert cfg.total_steps == 2758080 and cfg.hidden == (128, 128, 128) and cfg.demos.enabled
