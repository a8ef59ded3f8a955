"""The training and evaluation command lines: --help, config errors, a tiny run with metrics,
checkpoints, resume and an exported policy, and the evaluate JSON (DESIGN.md §7)."""

import json
import os
import subprocess
import sys

import jax
import numpy as np
import pytest
import yaml

TINY = {"hidden": [16, 16], "num_envs": 4, "batch_size": 16, "buffer_size": 256, "learning_starts": 32,
        "updates_per_step": 1, "log_every": 64, "eval_every": 64, "eval_episodes": 4, "checkpoint_every": 64,
        "total_steps": 128, "env": {"scenario": "perpendicular", "n_rays": 8, "grid_size": 1, "max_steps": 20},
        "curriculum": {"walk_min": 1.0, "walk_max": 3.0}}


def test_help():
    for mod, flag in (("jaxpark.train", "--resume"), ("jaxpark.evaluate", "--json")):
        out = subprocess.run([sys.executable, "-m", mod, "--help"], capture_output=True, text=True, timeout=600)
        assert out.returncode == 0 and "usage" in out.stdout.lower() and flag in out.stdout
        if mod == "jaxpark.train":
            train_help = out.stdout
    # train --help names every config key, with its default and (for the training stack's own
    # groups) its meaning.
    from jaxpark.agents.config import TrainConfig
    from jaxpark.config import describe
    lines = train_help.splitlines()
    for key, default, comment in describe(TrainConfig):
        at = [i for i, l in enumerate(lines) if l.startswith(f"  {key} = ")]
        assert len(at) == 1, key
        if not key.startswith("env."):
            assert comment and comment in " ".join(lines[at[0]:at[0] + 2]), key
    for key in ("env.shield_rays", "sac.policy_avg", "demos.n_lots", "dqn.target_period", "curriculum.walk_max"):
        assert f"  {key} = " in train_help


def test_bad_set_key(tmp_path, capsys):
    from jaxpark import train
    assert train.main(["--set", "no_such_key=1", "--out", str(tmp_path)]) == 2
    assert "no_such_key" in capsys.readouterr().err
    assert train.main(["--set", "env.n_rays=many", "--out", str(tmp_path)]) == 2
    capsys.readouterr()
    assert train.main(["--set", "action_repeat=0", "--out", str(tmp_path)]) == 2
    assert "action_repeat must be >= 1" in capsys.readouterr().err


def test_not_a_policy(tmp_path):
    from jaxpark.policies import load_policy
    with pytest.raises(ValueError, match="not a jaxpark policy"):
        load_policy(tmp_path)


def test_the_policy_loader_says_what_is_wrong_in_words(tmp_path):
    """Each bad policy directory gets one line that names the path and says what is wrong."""
    import shutil

    from jaxpark.policies import load_policy
    root = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "policies", "sac_perpendicular")
    good = json.loads(open(os.path.join(root, "policy.json")).read())

    def policy(name, meta=None, params=None, text=None):
        d = tmp_path / name
        shutil.copytree(root, d)
        if meta is not None or text is not None:
            (d / "policy.json").write_bytes(text if text is not None else json.dumps(meta).encode())
        if params is not None:
            (d / "params.msgpack").write_bytes(params)
        return d

    (tmp_path / "a_file").write_text("x")
    (tmp_path / "empty").mkdir()
    cases = [
        (tmp_path / "a_file", "a_file is a file, not a policy directory (a policy directory holds policy.json"),
        (policy("p0") / "policy.json", "p0/policy.json is a file: give the policy directory that holds it"),
        (tmp_path / "nowhere", "nowhere: no such policy directory"),
        (tmp_path / "empty", "empty is not a jaxpark policy: it has no policy.json and no params.msgpack"),
        (policy("p1", {k: v for k, v in good.items() if k != "config"}),
         "p1/policy.json has no 'config' (the training config the policy was trained with)"),
        (policy("p2", {**good, "config": "hello"}), "p2/policy.json: 'config' must be a mapping of training config "
                                                    "keys, got a str"),
        (policy("p3", {**good, "config": {**good["config"], "hiddenn": [3]}}), "p3/policy.json config: unknown key(s) ['hiddenn']"),
        (policy("p4", {**good, "config": {**good["config"], "algo": "foo"}}), "p4/policy.json config.algo: 'foo' is not an algorithm"),
        (policy("p5", text=b"{not json"), "p5/policy.json: not valid JSON (Expecting property name"),
        (policy("p6", text=b"[1, 2]"), "p6/policy.json: holds a JSON list, not a policy description"),
        (policy("p7", text=b"\xff\xfe{}"), "p7/policy.json: not UTF-8 text"),
        (policy("p8", {**good, "format": "other/2"}), "p8/policy.json: format is 'other/2', not 'jaxpark-policy/1'"),
        (policy("p9", params=b""), "p9/params.msgpack is empty"),
        (policy("p10", params=b"\xc1\xc1\xc1"), "p10/params.msgpack: not a msgpack file (truncated or corrupt"),
        (policy("p11", params=open(os.path.join(root, "params.msgpack"), "rb").read()[:300]),
         "p11/params.msgpack: not a msgpack file (truncated or corrupt"),
        (policy("p12", {**good, "config": {**good["config"], "deploy_env": ["n_rays=64"]}}),
         "p12/policy.json config: deploy_env n_rays=64 changes the observation from 105 to 137 numbers"),
        (policy("p13", {**good, "config": {**good["config"], "deploy_env": ["shield_mapp=true"]}}),
         "p13/policy.json config: deploy_env shield_mapp: unknown key 'shield_mapp'"),
    ]
    for path, message in cases:
        with pytest.raises(ValueError) as e:
            load_policy(path)
        assert message in str(e.value) and "\n" not in str(e.value), (path, str(e.value))


def test_config_files_that_are_not_configs(tmp_path, capsys):
    from jaxpark import train
    (tmp_path / "latin1.yaml").write_bytes(b"algo: s\xe4c\n")
    for path, message in ((tmp_path, "is a directory, not a config file"),
                          (tmp_path / "latin1.yaml", "latin1.yaml: not UTF-8 text"),
                          (tmp_path / "none.yaml", "none.yaml: no such config file")):
        assert train.main(["--config", str(path), "--out", str(tmp_path / "out")]) == 2
        err = capsys.readouterr().err.strip()
        assert message in err and "\n" not in err, err
    assert not (tmp_path / "out").exists()


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    from jaxpark import train
    d = tmp_path_factory.mktemp("run")
    cfg = d / "tiny.yaml"
    cfg.write_text(yaml.safe_dump(TINY))
    assert train.main(["--config", str(cfg), "--out", str(d / "out"), "--no-progress"]) == 0
    return d


def test_train_outputs_and_resume(run_dir, capsys):
    from jaxpark import train
    from jaxpark.policies import load_policy
    out = run_dir / "out"
    rows = [json.loads(l) for l in (out / "metrics.jsonl").read_text().splitlines()]
    assert [r["step"] for r in rows] == [64, 128]
    for key in ("step", "wall_s", "strict_success", "loose_success", "collision_rate", "return", "alpha", "losses"):
        assert key in rows[0]
    assert (out / "learning_curve.png").stat().st_size > 1000
    assert (out / "checkpoints" / "128").is_dir()
    pol = load_policy(out / "policy")
    assert pol.method == "sac" and pol.env_config.n_rays == 8
    obs = np.zeros((3, pol.obs_dim), np.float32)
    a = jax.jit(pol.act)(obs)
    assert a.shape == (3, 2) and np.all(np.abs(np.asarray(a)) <= 1)
    np.testing.assert_array_equal(a, pol.act(obs))           # deterministic
    # policy_best: the policy of the best evaluation so far, with its score.
    best = json.loads((out / "policy_best" / "policy.json").read_text())
    assert best["eval_strict_success"] == max(r["strict_success"] for r in rows)
    assert best["step"] == next(r["step"] for r in rows if r["strict_success"] == best["eval_strict_success"])
    assert load_policy(out / "policy_best").obs_dim == pol.obs_dim
    capsys.readouterr()
    assert train.main(["--config", str(run_dir / "tiny.yaml"), "--out", str(out), "--resume", "--no-progress",
                       "--set", "total_steps=192"]) == 0
    assert "resumed" in capsys.readouterr().out
    rows = [json.loads(l) for l in (out / "metrics.jsonl").read_text().splitlines()]
    assert [r["step"] for r in rows] == [64, 128, 192]


def test_averaged_actor_ships_beside_the_online_one(run_dir, tmp_path):
    from jaxpark import train
    from jaxpark.policies import load_policy
    out = tmp_path / "avg"
    assert train.main(["--config", str(run_dir / "tiny.yaml"), "--out", str(out), "--no-progress",
                       "--set", "sac.policy_avg=0.1", "--set", "total_steps=64"]) == 0
    row = json.loads((out / "metrics.jsonl").read_text().splitlines()[-1])
    assert {"online_strict_success", "online_collision_rate"} <= set(row)
    avg, online = load_policy(out / "policy"), load_policy(out / "policy_online")
    assert avg.train_config.sac.policy_avg == 0.1 and online.train_config.sac.policy_avg == 0.0
    assert json.loads((out / "policy_online" / "policy.json").read_text())["online"]
    obs = np.random.default_rng(0).normal(size=(5, avg.obs_dim)).astype(np.float32)
    assert not np.allclose(avg.act(obs), online.act(obs))    # two different actors


def test_evaluate_json(run_dir, tmp_path, capsys):
    import jaxpark
    from jaxpark import evaluate
    policy = str(run_dir / "out" / "policy")
    js = tmp_path / "eval.json"
    assert evaluate.main(["--policy", policy, "--scenario", "perpendicular", "--episodes", "3", "--json", str(js)]) == 0
    bar = capsys.readouterr().err                  # the progress bar, on stderr by default
    assert "sac rollouts: 100%" in bar and "3/3" in bar
    res = json.loads(js.read_text())
    for key in ("n", "strict_success", "loose_success", "collision_rate", "timeout_rate", "mean_steps", "per_case"):
        assert key in res
    assert res["n"] == 3 and set(res["per_case"][0]) >= {"name", "strict", "loose", "collision", "steps"}
    cases = tmp_path / "cases.json"
    jaxpark.save_cases(cases, jaxpark.sample_cases("perpendicular", 2, seed=5))
    assert evaluate.main(["--policy", policy, "--cases", str(cases), "--json", str(js), "--no-progress"]) == 0
    assert "rollouts" not in capsys.readouterr().err
    res = json.loads(js.read_text())
    assert res["n"] == 2 and res["checked"] and res["per_case"][0]["name"] == "perp-000"
    timeouts = [not c["strict"] and not c["collision"] and c["steps"] >= 20 for c in res["per_case"]]
    assert res["timeout_rate"] == pytest.approx(np.mean(timeouts))
    assert evaluate.main(["--policy", str(tmp_path), "--scenario", "parallel"]) == 2


def test_evaluate_deploys_a_policy_in_a_changed_env(run_dir, tmp_path, capsys):
    """--set overrides the policy's env config (here: the shield with a denser scan), is recorded
    in the JSON, and refuses what the network cannot read or the config does not know."""
    from jaxpark import evaluate
    from jaxpark.policies import load_policy
    policy = str(run_dir / "out" / "policy")
    js = tmp_path / "eval.json"
    sets = ["--set", "shield=true", "--set", "shield_rays=32"]
    assert evaluate.main(["--policy", policy, "--scenario", "perpendicular", "--episodes", "2", "--json", str(js), *sets]) == 0
    res = json.loads(js.read_text())
    assert res["env_overrides"] == ["shield=true", "shield_rays=32"] and res["n"] == 2
    deployed = load_policy(policy).with_env(["shield=true", "shield_rays=32"])
    assert deployed.env_params().scan_rays == 32 and deployed.env_params().n_rays == 8
    capsys.readouterr()
    assert evaluate.main(["--policy", policy, "--scenario", "perpendicular", "--set", "n_rays=16"]) == 2
    assert "changes the observation" in capsys.readouterr().err
    assert evaluate.main(["--policy", policy, "--scenario", "perpendicular", "--set", "shield_rayz=32"]) == 2
    assert "shield_rayz" in capsys.readouterr().err
    assert evaluate.main(["--policy", policy, "--scenario", "perpendicular", "--set", "shield=true",
                          "--set", "shield_rays=12"]) == 2
    assert "shield_rays must be 0 or a multiple of n_rays" in capsys.readouterr().err


def test_deploy_env_is_the_env_the_exported_policy_runs_in(run_dir, tmp_path, capsys):
    """A config's ``deploy_env`` travels with the exported policy: ``load_policy`` deploys it in
    the trained env with those overrides (``train_config.env`` stays as trained), ``evaluate``
    records them and ``--set`` goes on top; a deploy_env the policy could not run in is refused
    before a run starts."""
    import shutil

    from jaxpark import evaluate, train
    from jaxpark.policies import load_policy
    policy = tmp_path / "policy"
    shutil.copytree(run_dir / "out" / "policy", policy)
    meta = json.loads((policy / "policy.json").read_text())
    assert meta["config"]["deploy_env"] == []                  # the tiny run's config has none
    meta["config"]["deploy_env"] = ["shield=true", "shield_map=true"]
    (policy / "policy.json").write_text(json.dumps(meta))
    loaded = load_policy(policy)
    assert loaded.env_config.shield and loaded.env_config.shield_map and loaded.env_params().shield_map
    assert not loaded.train_config.env.shield and not loaded.train_config.env.shield_map
    js = tmp_path / "eval.json"
    base = ["--policy", str(policy), "--scenario", "perpendicular", "--episodes", "2", "--json", str(js)]
    assert evaluate.main(base) == 0
    res = json.loads(js.read_text())
    assert res["deploy_env"] == ["shield=true", "shield_map=true"] and "env_overrides" not in res
    assert not loaded.with_env(["shield_map=false"]).env_config.shield_map
    out = str(tmp_path / "run")
    for bad, message in ((["deploy_env=[n_rays=16]"], "deploy_env n_rays=16 changes the observation"),
                         (["deploy_env=[shield_map=true]"], "shield_map needs shield: true"),
                         (["deploy_env=[shield_map]"], "deploy_env: expected key=value")):
        assert train.main(["--config", str(run_dir / "tiny.yaml"), "--out", out, *sum((["--set", b] for b in bad), [])]) == 2
        assert message in capsys.readouterr().err
    assert not os.path.exists(out)


def test_finish_flag_turns_the_finish_on_and_off(run_dir, tmp_path, capsys):
    """``--finish`` of evaluate, plan and render: the default keeps what the policy was trained
    with (no override), ``reeds_shepp`` / ``none`` override it and are recorded; a bad choice, or
    ``--finish`` for Hybrid A*, is a usage error."""
    from jaxpark import evaluate, plan, render
    policy = str(run_dir / "out" / "policy")
    js = tmp_path / "eval.json"
    base = ["--policy", policy, "--scenario", "perpendicular", "--episodes", "2", "--json", str(js)]
    assert evaluate.main(base) == 0
    assert "env_overrides" not in json.loads(js.read_text())
    assert evaluate.main(base + ["--finish", "reeds_shepp"]) == 0
    assert json.loads(js.read_text())["env_overrides"] == ["finish=reeds_shepp"]
    with pytest.raises(SystemExit) as exit_:
        evaluate.main(base + ["--finish", "always"])
    assert exit_.value.code == 2 and "--finish" in capsys.readouterr().err
    cases = tmp_path / "cases.json"
    from jaxpark import make_cases
    assert make_cases.main(["--scenario", "perpendicular", "-n", "1", "--seed", "3", "--out", str(cases)]) == 0
    out = tmp_path / "plans"
    assert plan.main(["--method", "sac", "--policy", policy, "--cases", str(cases), "--out", str(out),
                      "--finish", "reeds_shepp", "--no-progress"]) == 0
    for tool, args in ((plan, ["--method", "hybrid_astar", "--cases", str(cases), "--out", str(out)]),
                       (render, ["--method", "hybrid_astar", "--cases", str(cases), "--out", str(tmp_path / "a.png")])):
        with pytest.raises(SystemExit) as exit_:
            tool.main(args + ["--finish", "none"])
        assert exit_.value.code == 2 and "--finish" in capsys.readouterr().err


def test_train_with_demonstrations_resumes(tmp_path, capsys):
    """A tiny run with Hybrid A* demonstrations and two-step decisions: planning statistics,
    pretraining, a resume that restores the demonstration buffer from the checkpoint, and an
    exported policy that evaluates with its action repeat."""
    from jaxpark import evaluate, train
    from jaxpark.policies import load_policy
    cfg = tmp_path / "demo.yaml"
    cfg.write_text(yaml.safe_dump({**TINY, "total_steps": 64, "learning_starts": 8, "action_repeat": 2,
                                   "env": {**TINY["env"], "max_steps": 400},
                                   "demos": {"enabled": True, "n_lots": 2, "pretrain_steps": 5}}))
    out = tmp_path / "out"
    assert train.main(["--config", str(cfg), "--out", str(out), "--no-progress"]) == 0
    text = capsys.readouterr().out
    assert "pretrained on the demonstrations: 5 gradient steps" in text
    stats = json.loads((out / "demos.json").read_text())
    assert stats["lots"] == 2 and stats["parked"] >= 1 and stats["transitions"] > 10
    assert (out / "demos.npz").stat().st_size > 1000
    assert train.main(["--config", str(cfg), "--out", str(out), "--resume", "--no-progress",
                       "--set", "total_steps=128"]) == 0
    text = capsys.readouterr().out
    assert "resumed" in text and "reusing" in text      # the saved demonstrations, not a re-plan
    policy = load_policy(out / "policy")
    assert policy.action_repeat == 2
    js = tmp_path / "eval.json"
    assert evaluate.main(["--policy", str(out / "policy"), "--scenario", "perpendicular", "--episodes", "2",
                          "--json", str(js)]) == 0
    assert json.loads(js.read_text())["n"] == 2


def test_non_finite_loss_stops_and_keeps_the_last_checkpoint(run_dir, tmp_path, capsys):
    """A reward that overflows makes the critic loss infinite once learning starts (the second
    chunk): the run stops with status 3 and a message, writes no policy, and the checkpoint of
    the last good chunk stays the latest."""
    from jaxpark import train
    from jaxpark.checkpoint import Checkpointer
    out = tmp_path / "nan"
    assert train.main(["--config", str(run_dir / "tiny.yaml"), "--out", str(out), "--no-progress",
                       "--set", "learning_starts=64", "--set", "checkpoint_every=64", "--set", "total_steps=256",
                       "--set", "env.reward.time=1e38", "--set", "env.reward.distance=1e38"]) == 3
    err = capsys.readouterr().err
    assert "non-finite" in err and "critic_loss" in err and "step 64" in err
    assert not (out / "policy").exists()
    ck = Checkpointer(out / "checkpoints")
    assert ck.all_steps() == [64]
    ck.close()


def test_ctrl_c_saves_a_checkpoint_and_the_policy(run_dir, tmp_path, monkeypatch, capsys):
    """Ctrl-C during a chunk: the run finishes that chunk, saves a checkpoint and the policy, and
    exits 0; a resume continues from there."""
    import signal

    from jaxpark import train
    from jaxpark.agents import trainer as tr
    make = tr.make_trainer

    def interrupted_trainer(cfg, *args, **kw):
        t = make(cfg, *args, **kw)

        def chunk(ts, n):
            out = t.train_chunk(ts, n)
            signal.raise_signal(signal.SIGINT)         # as if Ctrl-C came during the first chunk
            return out
        return t._replace(train_chunk=chunk)

    monkeypatch.setattr(tr, "make_trainer", interrupted_trainer)
    out = tmp_path / "ctrl_c"
    assert train.main(["--config", str(run_dir / "tiny.yaml"), "--out", str(out), "--no-progress",
                       "--set", "total_steps=640"]) == 0
    assert "interrupted at env step 64" in capsys.readouterr().out
    assert (out / "checkpoints" / "64").is_dir() and (out / "policy" / "params.msgpack").is_file()
    monkeypatch.setattr(tr, "make_trainer", make)
    assert train.main(["--config", str(run_dir / "tiny.yaml"), "--out", str(out), "--no-progress", "--resume",
                       "--set", "total_steps=128"]) == 0
    assert "resumed from" in capsys.readouterr().out and (out / "checkpoints" / "128").is_dir()


def _load_failure_modes():
    import importlib.util
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    spec = importlib.util.spec_from_file_location("failure_modes", os.path.join(root, "benchmarks", "failure_modes.py"))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_failure_modes_names_what_was_hit(run_dir, tmp_path):
    """benchmarks/failure_modes.py: the slot classes of a pose placed on a pillar and a
    pedestrian, and a run of the tiny policy whose outcomes add up."""
    import jaxpark
    fm = _load_failure_modes()
    case = next(c for c in jaxpark.sample_cases("mixed", 40, seed=3) if bool(c.obstacle_mask[12]) and bool(c.moving_mask.any()))
    box = np.asarray(case.obstacles[12])
    rows = {"x": np.array([box[0]]), "y": np.array([box[1]]), "yaw": np.array([0.0]), "steps": 0}
    expected = "cones" if max(box[3], box[4]) <= fm.CONE_SIZE + 1e-6 else "pillars"
    assert expected in fm.hit_classes(case, rows, "mixed", 0.1)
    ped = np.asarray(case.moving[int(np.argmax(np.asarray(case.moving_mask)))])
    rows = {"x": np.array([ped[0]]), "y": np.array([ped[1]]), "yaw": np.array([0.0]), "steps": 0}
    assert "pedestrians" in fm.hit_classes(case, rows, "mixed", 0.1)
    rows = {"x": np.array([0.2]), "y": np.array([10.0]), "yaw": np.array([0.0]), "steps": 0}
    assert "wall" in fm.hit_classes(case, rows, "mixed", 0.1)
    js = tmp_path / "failures.json"
    assert fm.main(["--policy", str(run_dir / "out" / "policy"), "--episodes", "3", "--set", "shield=true",
                    "--json", str(js)]) == 0
    res = json.loads(js.read_text())
    assert res["n"] == 3 and sum(res["outcomes"].values()) == 3 and res["overrides"] == ["shield=true"]
    assert fm.main(["--policy", str(run_dir / "out" / "policy"), "--set", "n_rays=3"]) == 2


def test_commands_keep_a_compilation_cache(run_dir, tmp_path):
    """``python -m jaxpark.X`` turns on JAX's persistent compilation cache: in
    ``$JAXPARK_CACHE_DIR`` (default ``~/.cache/jaxpark/jax``), none with ``off``, and a cache
    JAX already has is kept."""
    from jaxpark import cli
    assert cli.compilation_cache_dir({"XDG_CACHE_HOME": "/c"}) == os.path.join("/c", "jaxpark", "jax")
    assert cli.compilation_cache_dir({"HOME": str(tmp_path)}).endswith(os.path.join(".cache", "jaxpark", "jax"))
    assert cli.compilation_cache_dir({"JAXPARK_CACHE_DIR": "/d", "XDG_CACHE_HOME": "/c"}) == "/d"
    for off in ("off", "OFF", "0", "false", "none", ""):
        assert cli.compilation_cache_dir({"JAXPARK_CACHE_DIR": off}) is None
    before = jax.config.jax_compilation_cache_dir            # the suite's (tests/conftest.py)
    assert cli.use_compilation_cache({"JAXPARK_CACHE_DIR": str(tmp_path / "x")}) == before
    assert jax.config.jax_compilation_cache_dir == before and not (tmp_path / "x").exists()
    env = {k: v for k, v in os.environ.items() if not k.startswith("JAX_")}
    cases = tmp_path / "cases.json"
    import jaxpark
    jaxpark.save_cases(cases, jaxpark.sample_cases("perpendicular", 2, seed=5))
    command = [sys.executable, "-m", "jaxpark.evaluate", "--policy", str(run_dir / "out" / "policy"), "--cases",
               str(cases), "--no-progress"]
    done = subprocess.run(command, env={**env, "JAXPARK_CACHE_DIR": str(tmp_path / "cache")}, capture_output=True,
                          text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    assert os.listdir(tmp_path / "cache")                    # the rollout's program, written
    done = subprocess.run([sys.executable, "-m", "jaxpark.evaluate", "--policy", str(tmp_path), "--cases", str(cases)],
                          env={**env, "JAXPARK_CACHE_DIR": "off", "XDG_CACHE_HOME": str(tmp_path / "xdg")},
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 2                              # no policy there: refused, and no cache made
    assert not (tmp_path / "xdg" / "jaxpark").exists()
