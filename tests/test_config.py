"""Configs: YAML files plus --set overrides into nested dataclasses, with clear errors."""

import dataclasses

import pytest

from jaxpark.config import ConfigError, apply_overrides, describe, format_keys, from_dict, load_config, to_dict
from jaxpark.env import EnvConfig, RewardConfig


@dataclasses.dataclass(frozen=True)
class Inner:
    lr: float = 3e-4
    layers: tuple[int, ...] = (256, 256)
    name: str = "sac"


@dataclasses.dataclass(frozen=True)
class Outer:
    seed: int = 0
    use_gpu: bool = False
    tag: str | None = None
    env: EnvConfig = EnvConfig()
    agent: Inner = Inner()


def _yaml(tmp_path, text, name="c.yaml"):
    p = tmp_path / name
    p.write_text(text, encoding="utf-8")
    return p


def test_defaults_without_file():
    cfg = load_config(Outer)
    assert cfg == Outer()


def test_yaml_file_and_nested_values(tmp_path):
    p = _yaml(tmp_path, """
seed: 3
tag: run-1
env:
  scenario: parallel
  lidar_noise: 0.0
  max_steps: 500
  reward:
    success: 5
agent:
  layers: [64, 64, 64]
""")
    cfg = load_config(Outer, p)
    assert cfg.seed == 3 and cfg.tag == "run-1"
    assert cfg.env.scenario == "parallel" and cfg.env.lidar_noise == 0.0 and cfg.env.max_steps == 500
    assert isinstance(cfg.env.reward, RewardConfig) and cfg.env.reward.success == 5.0
    assert isinstance(cfg.env.reward.success, float)
    assert cfg.env.reward.collision == RewardConfig().collision      # untouched defaults stay
    assert cfg.agent.layers == (64, 64, 64)
    assert to_dict(cfg)["env"]["reward"]["success"] == 5.0


def test_set_overrides(tmp_path):
    p = _yaml(tmp_path, "seed: 1\nenv:\n  n_rays: 32\n")
    cfg = load_config(Outer, p, ["seed=7", "env.reward.time=0.5", "env.scenario=mixed", "use_gpu=true",
                                 "agent.lr=0.001", "tag=null", "env.max_steps=200.0"])
    assert cfg.seed == 7 and cfg.env.n_rays == 32               # the file's value survives other overrides
    assert cfg.env.reward.time == 0.5 and cfg.env.scenario == "mixed" and cfg.use_gpu is True
    assert cfg.agent.lr == 0.001 and cfg.tag is None and cfg.env.max_steps == 200
    # later overrides win
    cfg = apply_overrides(cfg, ["seed=8", "seed=9"])
    assert cfg.seed == 9


def test_set_override_scientific_notation():
    """`--set agent.lr=3e-4` is how learning rates are written; it must give the float 3e-4."""
    cfg = load_config(Outer, None, ["agent.lr=3e-4", "env.lidar_noise=1e-2"])
    assert cfg.agent.lr == pytest.approx(3e-4)
    assert cfg.env.lidar_noise == pytest.approx(1e-2)


def test_yaml_scientific_notation(tmp_path):
    p = _yaml(tmp_path, "agent:\n  lr: 3e-4\n")
    assert load_config(Outer, p).agent.lr == pytest.approx(3e-4)


@pytest.mark.parametrize("override,key", [
    ("seed=abc", "seed"), ("seed=1.5", "seed"), ("use_gpu=3", "use_gpu"), ("env.lidar_noise=loud", "lidar_noise"),
    ("env.reward.success=[1, 2]", "success"), ("agent.layers=5", "layers"), ("env.scenario=3", "scenario"),
    ("seed=true", "seed"), ("env.max_steps=1e3x", "max_steps"),
])
def test_override_type_errors_name_the_key(override, key):
    with pytest.raises(ConfigError) as e:
        load_config(Outer, None, [override])
    assert key in str(e.value), str(e.value)


@pytest.mark.parametrize("override,key", [("sede=1", "sede"), ("env.lidar_nosie=0", "lidar_nosie"),
                                          ("env.reward.sucess=1", "sucess"), ("agent.lr.x=1", "lr")])
def test_unknown_override_key_names_the_key(override, key):
    with pytest.raises(ConfigError) as e:
        load_config(Outer, None, [override])
    assert key in str(e.value), str(e.value)


def test_override_without_equals():
    with pytest.raises(ConfigError, match="seed"):
        apply_overrides(Outer(), ["seed"])


def test_file_errors_name_the_file_and_key(tmp_path):
    p = _yaml(tmp_path, "env:\n  reward:\n    sucess: 1\n", name="typo.yaml")
    with pytest.raises(ConfigError) as e:
        load_config(Outer, p)
    assert "typo.yaml" in str(e.value) and "sucess" in str(e.value)
    p = _yaml(tmp_path, "seed: [1, 2]\n", name="type.yaml")
    with pytest.raises(ConfigError) as e:
        load_config(Outer, p)
    assert "type.yaml" in str(e.value) and "seed" in str(e.value)
    p = _yaml(tmp_path, "env: 3\n", name="section.yaml")
    with pytest.raises(ConfigError, match="env"):
        load_config(Outer, p)
    p = _yaml(tmp_path, "seed: [1\n", name="broken.yaml")
    with pytest.raises(ConfigError, match="broken.yaml"):
        load_config(Outer, p)
    p = _yaml(tmp_path, "- 1\n- 2\n", name="list.yaml")
    with pytest.raises(ConfigError, match="list.yaml"):
        load_config(Outer, p)
    with pytest.raises(ConfigError, match="missing.yaml"):
        load_config(Outer, tmp_path / "missing.yaml")
    assert load_config(Outer, _yaml(tmp_path, "", name="empty.yaml")) == Outer()


def test_from_dict_refuses_unknown_keys():
    with pytest.raises(ConfigError, match="bogus"):
        from_dict(RewardConfig, {"bogus": 1.0})


# --- base: files ---------------------------------------------------------------------------------

def test_base_files_deep_merge_relative_and_recursive(tmp_path):
    (tmp_path / "sub").mkdir()
    _yaml(tmp_path, "seed: 1\ntag: root\nenv:\n  n_rays: 32\n  reward:\n    success: 5\nagent:\n  lr: 0.5\n", "root.yaml")
    _yaml(tmp_path, "base: ../root.yaml\nseed: 2\nenv:\n  reward:\n    time: 0.5\n", "sub/mid.yaml")
    p = _yaml(tmp_path, "base: mid.yaml\nenv:\n  scenario: mixed\nagent:\n  layers: [8]\n", "sub/leaf.yaml")
    cfg = load_config(Outer, p, ["env.reward.collision=3"])
    assert cfg.seed == 2 and cfg.tag == "root"                       # the nearer file wins
    assert cfg.env.n_rays == 32 and cfg.env.scenario == "mixed"       # nested mappings merge key by key
    assert cfg.env.reward == RewardConfig(success=5.0, time=0.5, collision=3.0)
    assert cfg.agent == Inner(lr=0.5, layers=(8,))


def test_base_errors_name_the_file(tmp_path):
    p = _yaml(tmp_path, "base: nowhere.yaml\nseed: 1\n", "orphan.yaml")
    with pytest.raises(ConfigError, match="orphan.yaml.*nowhere.yaml"):
        load_config(Outer, p)
    _yaml(tmp_path, "base: b.yaml\n", "a.yaml")
    _yaml(tmp_path, "base: a.yaml\n", "b.yaml")
    with pytest.raises(ConfigError, match="a.yaml.*cycle"):
        load_config(Outer, tmp_path / "a.yaml")
    p = _yaml(tmp_path, "base: self.yaml\n", "self.yaml")
    with pytest.raises(ConfigError, match="self.yaml.*cycle"):
        load_config(Outer, p)
    p = _yaml(tmp_path, "base: [a.yaml]\n", "listbase.yaml")
    with pytest.raises(ConfigError, match="listbase.yaml.*base"):
        load_config(Outer, p)
    _yaml(tmp_path, "seed: [1\n", "broken_base.yaml")
    p = _yaml(tmp_path, "base: broken_base.yaml\n", "child.yaml")
    with pytest.raises(ConfigError, match="broken_base.yaml"):
        load_config(Outer, p)


# --- self-documenting keys -----------------------------------------------------------------------

@dataclasses.dataclass(frozen=True)
class Documented:
    alpha: float = 0.5          # the first key
    beta: int = 3               # the second key, whose comment
                                # goes on below it
    gamma: str = "x"
    inner: Inner | None = None  # an optional section


def test_describe_reads_the_field_comments():
    rows = {k: (d, c) for k, d, c in describe(Documented)}
    assert rows["alpha"] == (0.5, "the first key")
    assert rows["beta"] == (3, "the second key, whose comment goes on below it")
    assert rows["gamma"] == ("x", "")
    assert rows["inner.lr"] == (3e-4, "") and "inner.layers" in rows
    text = format_keys(Documented)
    assert "  beta = 3" in text and "the second key, whose comment goes on below it" in text


def test_every_training_key_documents_itself():
    """Every key of the training stack's own groups has a comment (what --help prints)."""
    from jaxpark.agents.config import TrainConfig
    rows = describe(TrainConfig)
    assert {k.split(".")[0] for k, _, _ in rows} >= {"env", "sac", "dqn", "demos", "curriculum", "algo"}
    missing = [k for k, _, c in rows if not c and not k.startswith("env.")]
    assert not missing, missing


def test_algorithm_groups_and_to_dict():
    from jaxpark.agents.config import DQNConfig, SACConfig, TrainConfig
    sac, dqn = TrainConfig(), TrainConfig(algo="ddqn")
    assert sac.sac == SACConfig() and sac.dqn is None and dqn.dqn == DQNConfig() and dqn.sac is None
    assert "dqn" not in to_dict(sac) and "sac" not in to_dict(dqn)
    assert from_dict(TrainConfig, to_dict(dqn)) == dqn
    cfg = apply_overrides(TrainConfig(algo="dqn"), ["dqn.lr=0.1"])
    assert cfg.dqn.lr == 0.1
    with pytest.raises(ConfigError, match="--set dqn.lr.*dqn group in a config of algo 'sac'"):
        apply_overrides(TrainConfig(), ["dqn.lr=0.1"])
    with pytest.raises(ConfigError, match="sac group in a config of algo 'dqn'"):
        from_dict(TrainConfig, {"algo": "dqn", "sac": {"tau": 0.1}})
