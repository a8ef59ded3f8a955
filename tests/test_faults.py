"""Fault injection on training (fast; the long many-kills run is benchmarks/faults.py).

- a run killed with SIGKILL at a random moment resumes with metrics (and a final policy) that
  continue exactly: the same metrics.jsonl rows and params as an uninterrupted run;
- a truncated or zeroed file in every part of a checkpoint (and its manifest) is detected and
  named; --resume falls back to the newest checkpoint that restores, in one line;
- a failing disk: a checkpoint that cannot be saved warns and training goes on, the next one
  tries again, three in a row stop the run (exit 4) with its last good checkpoint kept; an
  output directory that cannot be created stops the run before any work;
- bad values are refused up front, before --out exists; a resume with another config is refused
  naming the keys; demonstrations are bound to their config; Ctrl-C at any phase ends in one line.
"""

import errno
import json
import os
import random
import shutil
import signal
import subprocess
import sys
import time

import jax
import numpy as np
import pytest
import yaml

CACHE = jax.config.jax_compilation_cache_dir   # set by conftest.py; the killed runs share it

#: A tiny run: 6 chunks of 64 env steps, a checkpoint after each, an evaluation after every second.
TINY = {"hidden": [16, 16], "num_envs": 4, "batch_size": 16, "buffer_size": 256, "learning_starts": 32,
        "updates_per_step": 1, "log_every": 64, "eval_every": 128, "eval_episodes": 4, "checkpoint_every": 64,
        "keep_checkpoints": 2, "total_steps": 384,
        "env": {"scenario": "perpendicular", "n_rays": 8, "grid_size": 1, "max_steps": 20},
        "curriculum": {"walk_min": 1.0, "walk_max": 3.0}, "demos": {"enabled": False}}
STEPS = [128, 256, 384]


def rows(out):
    """metrics.jsonl without the wall clock (the only field that differs between runs)."""
    lines = (out / "metrics.jsonl").read_text().splitlines()
    return [{k: v for k, v in json.loads(l).items() if k != "wall_s"} for l in lines]


def hidden(out):
    """Temporary names that killed writers could leave (the next run removes them)."""
    return sorted(os.path.relpath(os.path.join(b, n), out) for b, ds, fs in os.walk(out) for n in ds + fs
                  if n.startswith(".") or ".orbax-checkpoint-tmp" in n)


@pytest.fixture(scope="module")
def config(tmp_path_factory):
    path = tmp_path_factory.mktemp("cfg") / "tiny.yaml"
    path.write_text(yaml.safe_dump(TINY))
    return path


@pytest.fixture(scope="module", autouse=True)
def shared_trainers():
    """One compiled trainer per config for the in-process runs of this module (what differs
    between them is the driver's I/O, not the jitted code; total_steps is not compiled in), and
    a stand-in learning curve (the subprocess run draws the real one)."""
    import dataclasses

    from jaxpark.agents import trainer as tr
    made, make = {}, tr.make_trainer

    def shared(cfg, *args, **kwargs):
        key = dataclasses.replace(cfg, total_steps=1)
        if args or kwargs:
            return make(cfg, *args, **kwargs)
        if key not in made:
            made[key] = make(cfg)
        return made[key]
    def quick_plot(paths, out, **kwargs):     # the learning curve is render's (tested there); ~1 s a plot
        from jaxpark.fileio import write_bytes
        write_bytes(out, b"png")

    with pytest.MonkeyPatch.context() as m:
        m.setattr(tr, "make_trainer", shared)
        m.setattr("jaxpark.render.plot_learning_curves", quick_plot)
        yield


@pytest.fixture(scope="module")
def runs(config, tmp_path_factory):
    """An uninterrupted run of the tiny config (in this process) and, beside it, one in a
    subprocess killed with SIGKILL a random moment after its first checkpoint."""
    import threading

    from jaxpark import train
    from jaxpark.checkpoint import list_steps
    root = tmp_path_factory.mktemp("runs")
    killed = root / "killed"
    env = {**os.environ, "JAX_COMPILATION_CACHE_DIR": CACHE, "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS": "0.5"}
    proc = subprocess.Popen([sys.executable, "-m", "jaxpark.train", "--config", str(config), "--out", str(killed),
                             "--no-progress"], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    delay = random.Random(22).uniform(0.0, 0.5)

    def killer():
        while not list_steps(killed / "checkpoints") and proc.poll() is None:
            time.sleep(0.02)
        time.sleep(delay)
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    watcher = threading.Thread(target=killer)
    watcher.start()
    try:
        reference = root / "reference"
        assert train.main(["--config", str(config), "--out", str(reference), "--no-progress"]) == 0
        assert [r["step"] for r in rows(reference)] == STEPS
    finally:
        watcher.join()
    return {"reference": reference, "killed": killed, "delay": delay, "exit": proc.returncode}


@pytest.fixture(scope="module")
def reference(runs):
    return runs["reference"]


def test_sigkill_at_a_random_moment_resumes_exactly(config, runs, capsys):
    from jaxpark import train
    from jaxpark.checkpoint import Checkpointer, list_steps
    out, reference = runs["killed"], runs["reference"]
    killed_at = list_steps(out / "checkpoints")
    what = f"killed {runs['delay']:.2f} s after the first checkpoint (status {runs['exit']}, checkpoints {killed_at})"
    # What a kill leaves is whole: each checkpoint folder verifies, each metrics line parses.
    ck = Checkpointer(out / "checkpoints")
    for step in ck.all_steps():
        ck.verify(step)
    assert all(r["step"] in STEPS for r in rows(out)), what
    capsys.readouterr()
    assert train.main(["--config", str(config), "--out", str(out), "--no-progress", "--resume"]) == 0
    text = capsys.readouterr().out
    assert ("resumed from" in text) == bool(killed_at), (what, text)
    assert rows(out) == rows(reference), what
    assert (out / "policy" / "params.msgpack").read_bytes() == (reference / "policy" / "params.msgpack").read_bytes()
    assert hidden(out) == []
    assert list_steps(out / "checkpoints") == [320, 384]


def _damage(path, how, rng=None):
    size = os.path.getsize(path)
    with open(path, "r+b") as f:
        if how == "truncated":
            f.truncate(size // 2)
        elif how == "zeroed":
            f.write(b"\0" * size)
        else:                                       # one bit flipped
            at = rng.randrange(size)
            f.seek(at)
            byte = f.read(1)[0]
            f.seek(at)
            f.write(bytes([byte ^ (1 << rng.randrange(8))]))


def test_a_damaged_file_in_any_part_of_a_checkpoint_is_named(reference, tmp_path):
    """Each file of a checkpoint (the state, the manifest) truncated, zeroed or with one bit
    flipped somewhere: verify names the file and what is wrong with it, in one line."""
    from jaxpark.checkpoint import MANIFEST_FILE, STATE_FILE, CheckpointError, Checkpointer
    src = reference / "checkpoints" / "384"
    assert sorted(os.listdir(src)) == sorted([MANIFEST_FILE, STATE_FILE])
    Checkpointer(src.parent, read_only=True).verify(384)
    rng = random.Random(0)
    tried = []
    for rel in (STATE_FILE, MANIFEST_FILE):
        for how in ("truncated", "zeroed", *["flipped"] * 10):
            root = tmp_path / str(len(tried))
            shutil.copytree(src, root / "384")
            _damage(root / "384" / rel, how, rng)
            with pytest.raises(CheckpointError) as e:
                Checkpointer(root, read_only=True).verify(384)
            message = str(e.value)
            assert "\n" not in message and message.startswith(rel), message
            if rel == STATE_FILE:
                assert {"truncated": "truncated", "zeroed": "is zeroed", "flipped": "is corrupt"}[how] in message
            tried.append(how)
            shutil.rmtree(root)
    assert len(tried) == 24


def test_a_manifest_changed_without_changing_its_content_is_corrupt(reference, tmp_path):
    """A flipped bit that JSON reads back as the same content (a float's 17th digit, found by a
    fresh-clone CI run of the test above; here, one more space) still names the manifest."""
    from jaxpark.checkpoint import MANIFEST_FILE, CheckpointError, Checkpointer
    shutil.copytree(reference / "checkpoints" / "384", tmp_path / "384")
    path = tmp_path / "384" / MANIFEST_FILE
    raw = path.read_bytes()
    assert json.loads(raw) == json.loads(raw[:-1] + b" \n")
    path.write_bytes(raw[:-1] + b" \n")
    with pytest.raises(CheckpointError, match=f"^{MANIFEST_FILE} is corrupt .its bytes differ"):
        Checkpointer(tmp_path, read_only=True).verify(384)


def test_an_old_orbax_checkpoint_still_restores(tmp_path):
    """Checkpoints written by orbax's CheckpointManager (STEP/default, no manifest, zero-size
    arrays as one-element placeholders) restore through orbax."""
    import orbax.checkpoint as ocp

    from jaxpark.checkpoint import Checkpointer
    state = {"a": np.arange(6, dtype=np.float32).reshape(2, 3), "b": np.zeros((0, 4), np.float32),
             "n": np.asarray(7, np.int32)}
    saved = {**state, "b": np.zeros((1,), np.float32)}
    manager = ocp.CheckpointManager(str(tmp_path), options=ocp.CheckpointManagerOptions(
        create=True, enable_async_checkpointing=False))
    manager.save(64, args=ocp.args.StandardSave(saved), force=True)
    manager.wait_until_finished()
    manager.close()
    back = Checkpointer(tmp_path).restore(state)
    for k in state:
        np.testing.assert_array_equal(back[k], state[k])
        assert back[k].shape == state[k].shape


def test_resume_skips_a_damaged_checkpoint_in_one_line(config, reference, tmp_path, capsys):
    """An empty state file in the newest checkpoint: the resume says so, moves it aside, and
    continues from the one before, ending with the same metrics."""
    from jaxpark import train
    out = tmp_path / "out"
    shutil.copytree(reference, out)
    (out / "checkpoints" / "384" / "state.msgpack").write_bytes(b"")
    (out / "checkpoints" / ".448.tmp-1").mkdir()          # what a save killed midway leaves
    capsys.readouterr()
    assert train.main(["--out", str(out), "--no-progress", "--resume", "--set", "total_steps=448"]) == 0
    captured = capsys.readouterr()
    skip = [l for l in captured.err.splitlines() if "skipped" in l]
    assert len(skip) == 1 and skip[0].startswith("checkpoint 384 skipped: state.msgpack is truncated (0 of ")
    assert skip[0].endswith(f"bytes) (moved aside to {out / 'checkpoints' / '384'}.corrupt)")
    assert "Traceback" not in captured.err and "resumed from" in captured.out and "step 320" in captured.out
    assert rows(out) == rows(reference) + rows(out)[3:] and [r["step"] for r in rows(out)[3:]] == [448]
    assert hidden(out) == []
    assert yaml.safe_load((out / "config.yaml").read_text())["total_steps"] == 448   # the run remembers it


def test_a_failing_disk_warns_retries_and_stops_before_losing_the_last_good_checkpoint(config, reference, tmp_path,
                                                                                       monkeypatch, capsys):
    """Saves 2, 4, 5 and 6 fail (a full disk): each warns, 3 still saves, and the third failure in a
    row stops the run with exit 4, its last good checkpoint (192) kept and the metrics exact."""
    from jaxpark import checkpoint, train
    real = checkpoint._write_file
    calls = []

    def full_disk(path, data):
        if os.path.basename(path) == checkpoint.STATE_FILE:
            calls.append(path)
            if len(calls) in (2, 4, 5, 6):
                with open(path, "wb") as f:        # the disk fills up part way
                    f.write(data[:len(data) // 3])
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return real(path, data)

    monkeypatch.setattr(checkpoint, "_write_file", full_disk)
    out = tmp_path / "out"
    capsys.readouterr()
    assert train.main(["--config", str(config), "--out", str(out), "--no-progress", "--set", "total_steps=640"]) == 4
    err = capsys.readouterr().err
    warnings = [l for l in err.splitlines() if l.startswith("warning:")]
    assert len(warnings) == 4 and all("No space left on device" in w and "training goes on" in w for w in warnings)
    assert "the last good checkpoint is step 64" in warnings[0] and "step 192" in warnings[-1]
    assert "3 checkpoints in a row (steps 256, 320, 384) could not be saved" in err and "Traceback" not in err
    assert checkpoint.list_steps(out / "checkpoints") == [64, 192] and hidden(out) == []
    assert rows(out) == rows(reference)


def test_a_policy_export_is_whole_or_the_old_one(reference, tmp_path, monkeypatch):
    """A policy export that fails part way (the disk fills up while policy.json is written)
    raises one WriteError line and leaves the old policy as it was, with no temporaries."""
    from jaxpark import checkpoint
    from jaxpark.fileio import WriteError
    from jaxpark.policies import load_policy
    target = tmp_path / "policy"
    shutil.copytree(reference / "policy", target)
    before = {n: (target / n).read_bytes() for n in os.listdir(target)}
    meta = json.loads(before["policy.json"])
    params = load_policy(target).params
    real = checkpoint.atomic_write

    def failing(path, mode="w", **kw):
        if os.path.basename(path) == "policy.json":
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return real(path, mode, **kw)
    monkeypatch.setattr(checkpoint, "atomic_write", failing)
    with pytest.raises(WriteError) as e:
        checkpoint.export_policy(target, "sac", meta["config"], params, {"step": 999})
    assert str(e.value) == f"cannot write {target}: No space left on device"
    assert {n: (target / n).read_bytes() for n in os.listdir(target)} == before and os.listdir(tmp_path) == ["policy"]
    monkeypatch.setattr(checkpoint, "atomic_write", real)
    checkpoint.export_policy(target, "sac", meta["config"], params, {"step": 999})
    assert json.loads((target / "policy.json").read_text())["step"] == 999 and os.listdir(tmp_path) == ["policy"]


def test_an_output_that_cannot_be_created_stops_before_any_work(tmp_path, capsys):
    from jaxpark import train
    blocker = tmp_path / "file"
    blocker.write_text("x")
    assert train.main(["--set", "total_steps=64", "--out", str(blocker / "out")]) == 2
    assert "cannot create the output directory" in capsys.readouterr().err
    out = tmp_path / "out"
    out.mkdir()
    (out / "checkpoints").write_text("not a directory")
    assert train.main(["--set", "total_steps=64", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: cannot create the checkpoint directory") and "\n" not in err


@pytest.mark.parametrize("setting, message", [
    ("total_steps=-1", "total_steps must be >= 1, got -1"), ("total_steps=0", "total_steps must be >= 1"),
    ("num_envs=0", "num_envs must be >= 1"), ("batch_size=-4", "batch_size must be >= 1"),
    ("buffer_size=0", "buffer_size must be >= 1"), ("eval_episodes=0", "eval_episodes must be >= 1"),
    ("keep_checkpoints=0", "keep_checkpoints must be >= 1"), ("learning_starts=-1", "learning_starts must be >= 0"),
    ("hidden=[]", "hidden must be a non-empty list"), ("obs_dtype=int8", "obs_dtype must be one of"),
    ("gamma=0", "gamma must be in (0, 1]"), ("sac.tau=2", "sac.tau must be in (0, 1]"),
    ("demos.enabled=true", None), ("env.n_rays=0", "n_rays")])
def test_bad_values_are_refused_before_the_output_exists(tmp_path, capsys, setting, message):
    from jaxpark import train
    out = tmp_path / "out"
    extra = ["--set", "demos.n_lots=0"] if setting.startswith("demos") else []
    assert train.main(["--set", setting, *extra, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and err.startswith("error: ") and "sac_perpendicular.yaml" in err
    assert (message or "demos.n_lots must be >= 1") in err
    assert not out.exists()


def test_an_unknown_algorithm_names_the_file(tmp_path, capsys):
    from jaxpark import train
    cfg = tmp_path / "x.yaml"
    cfg.write_text("algo: sacc\n")
    assert train.main(["--config", str(cfg), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert err == f"error: {cfg}.algo: 'sacc' is not an algorithm (known: ddqn, dqn, sac)"
    assert not (tmp_path / "out").exists()


def test_a_resume_keeps_the_recorded_config(config, reference, tmp_path, capsys):
    """Another --config or a --set that changes the run is refused naming the keys; the recorded
    config is untouched; a new run into a run's directory is refused."""
    from jaxpark import train
    before = (reference / "config.yaml").read_text()
    other = tmp_path / "other.yaml"
    other.write_text(yaml.safe_dump({**TINY, "hidden": [32], "env": {**TINY["env"], "n_rays": 16}}))
    assert train.main(["--config", str(other), "--out", str(reference), "--resume"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "env.n_rays (8 recorded, 16 given)" in err and "hidden ([16, 16] recorded, [32] given)" in err
    assert train.main(["--out", str(reference), "--resume", "--set", "sac.tau=0.01"]) == 2
    assert "sac.tau (0.05 recorded, 0.01 given)" in capsys.readouterr().err
    assert train.main(["--config", str(config), "--out", str(reference)]) == 2
    assert "already holds a run (checkpoints up to step 384): add --resume" in capsys.readouterr().err
    assert (reference / "config.yaml").read_text() == before
    # Without its config.yaml (a run of an older version), a whole checkpoint that does not fit
    # the given config is refused, not skipped as damaged: nothing is moved aside.
    bare = tmp_path / "bare"
    shutil.copytree(reference, bare)
    (bare / "config.yaml").unlink()
    assert train.main(["--config", str(other), "--out", str(bare), "--resume"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: --resume: checkpoint 384 is whole but does not fit this run's training state")
    assert "\n" not in err and sorted(os.listdir(bare / "checkpoints")) == ["320", "384"]


def _fake_demos(cfg, rows_=12):
    """A small, well-formed demonstration set for ``cfg`` (what plan_demos returns, without planning)."""
    import jax.numpy as jnp

    import jaxpark
    from jaxpark.agents import demos as dm
    from jaxpark.agents import replay as rb
    from jaxpark.cases import stack_cases
    from jaxpark.env import make_params
    d = make_params(cfg.env).obs_dim
    rng = np.random.default_rng(0)
    data = {"obs": rng.normal(size=(rows_, d)).astype(np.float32), "action": rng.uniform(-1, 1, (rows_, 2)).astype(np.float32),
            "reward": rng.normal(size=rows_).astype(np.float32), "next_obs": rng.normal(size=(rows_, d)).astype(np.float32),
            "terminated": np.zeros(rows_, bool), "valid": np.ones(rows_, bool)}
    buf = rb.add(rb.init(jax.tree_util.tree_map(lambda a: a[0], data), rows_,
                         {"obs": jnp.float16, "next_obs": jnp.float16}), data)
    cases = stack_cases(jaxpark.sample_cases(cfg.env.scenario, 2, seed=0))
    return dm.Demos(buffer=buf, pose=jnp.zeros((rows_, 5)), cases=jax.tree_util.tree_map(jnp.asarray, cases),
                    first=jnp.array([0, 6], jnp.int32), count=jnp.array([6, 6], jnp.int32))


def test_demonstrations_are_bound_to_their_config(tmp_path, monkeypatch, capsys):
    import dataclasses

    from jaxpark import train
    from jaxpark.agents import demos as dm
    from jaxpark.agents.config import TrainConfig
    from jaxpark.config import load_config
    cfg = load_config(TrainConfig, None, ["demos.enabled=true", "env.n_rays=8", "env.grid_size=1"])
    demos = _fake_demos(cfg)
    path = tmp_path / "demos.npz"
    dm.save_demos(path, demos, dm.demos_binding(cfg))
    back = dm.load_demos(path, dm.demos_binding(cfg))
    for a, b in zip(jax.tree_util.tree_leaves(back), jax.tree_util.tree_leaves(demos)):
        np.testing.assert_array_equal(a, b)
    # What changes the demonstrations changes the binding; what only shapes training does not.
    other = lambda **kw: dm.demos_binding(dataclasses.replace(cfg, demos=dataclasses.replace(cfg.demos, **kw)))
    assert other(n_lots=7) != dm.demos_binding(cfg) and other(bc_weight=0.5) == dm.demos_binding(cfg)
    assert dm.demos_binding(dataclasses.replace(cfg, env=dataclasses.replace(cfg.env, n_rays=16))) != dm.demos_binding(cfg)
    with pytest.raises(ValueError, match="made for another config"):
        dm.load_demos(path, other(n_lots=7))
    dm.save_demos(tmp_path / "old.npz", demos)
    with pytest.raises(ValueError, match="records no config binding"):
        dm.load_demos(tmp_path / "old.npz", dm.demos_binding(cfg))
    for how in ("truncated", "zeroed"):
        bad = tmp_path / f"{how}.npz"
        shutil.copy(path, bad)
        _damage(bad, how)
        with pytest.raises(ValueError, match=r"unreadable \(truncated or corrupt"):
            dm.load_demos(bad, dm.demos_binding(cfg))
    # prepare_demos on a resume: a mismatched file is planned again (and replaced), never reused.
    planned = []
    monkeypatch.setattr(dm, "plan_demos", lambda c, progress=None: (planned.append(1), (demos, {"lots": 2}))[1])
    run = train.Run(cfg=cfg, out=str(tmp_path))
    shutil.copy(tmp_path / "old.npz", path)
    assert train.prepare_demos(run, True, True) is demos and planned == [1]
    assert "records no config binding" in capsys.readouterr().out
    assert train.prepare_demos(run, True, True) is not demos and planned == [1]     # now bound: reused
    assert "reusing" in capsys.readouterr().out


def _interrupt_in(monkeypatch, module, name, times=1):
    real = getattr(module, name)

    def wrapped(*args, **kwargs):
        for _ in range(times):
            signal.raise_signal(signal.SIGINT)
        return real(*args, **kwargs)
    monkeypatch.setattr(module, name, wrapped)


def test_ctrl_c_in_each_phase_ends_in_one_line(config, tmp_path, monkeypatch, capsys):
    from jaxpark import train
    from jaxpark.agents import demos as dm
    from jaxpark.agents import trainer as tr
    base = ["--config", str(config), "--no-progress"]
    # While the trainer is built (before any state exists): nothing to save.
    with monkeypatch.context() as m:
        _interrupt_in(m, tr, "make_trainer")
        assert train.main([*base, "--out", str(tmp_path / "a")]) == 130
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1] == "interrupted while building the trainer; no checkpoint yet" and len(err) == 2
    # While the demonstrations are planned: stops after the current lot.
    with monkeypatch.context() as m:
        def plan(cfg, progress):
            for i in range(1, 11):
                if i == 3:
                    signal.raise_signal(signal.SIGINT)
                progress(i, 10)
            raise AssertionError("not stopped")
        m.setattr(dm, "plan_demos", plan)
        assert train.main([*base, "--out", str(tmp_path / "b"), "--set", "demos.enabled=true"]) == 130
    err = capsys.readouterr().err
    assert "interrupted while planning lot 3 of 10 of the demonstrations; no checkpoint yet" in err
    assert "Traceback" not in err
    # A second Ctrl-C (here in the first chunk) aborts at once.
    with monkeypatch.context() as m:
        make = tr.make_trainer

        def twice(cfg, *a, **kw):
            t = make(cfg, *a, **kw)

            def chunk(ts, n):
                signal.raise_signal(signal.SIGINT)
                signal.raise_signal(signal.SIGINT)
                raise AssertionError("not aborted")
            return t._replace(train_chunk=chunk)
        m.setattr(tr, "make_trainer", twice)
        assert train.main([*base, "--out", str(tmp_path / "c")]) == 130
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("aborted at once (second Ctrl-C) while compiling and running the first chunk; "
                              "there is no checkpoint yet") and "Traceback" not in "\n".join(err)


def test_ctrl_c_during_pretraining_saves_the_pretrained_state(config, tmp_path, monkeypatch, capsys):
    from jaxpark import train
    from jaxpark.agents import demos as dm
    from jaxpark.agents import trainer as tr
    from jaxpark.policies import load_policy
    monkeypatch.setattr(dm, "plan_demos", lambda cfg, progress=None: (_fake_demos(cfg), {"lots": 2}))
    make = tr.make_trainer

    def interrupted(cfg, *a, **kw):
        t = make(cfg, *a, **kw)

        def pretrain(ts, n):
            out = t.pretrain(ts, n)
            signal.raise_signal(signal.SIGINT)
            return out
        return t._replace(pretrain=pretrain)
    monkeypatch.setattr(tr, "make_trainer", interrupted)
    out = tmp_path / "out"
    assert train.main(["--config", str(config), "--out", str(out), "--no-progress", "--set", "demos.enabled=true",
                       "--set", "demos.pretrain_steps=3"]) == 0
    captured = capsys.readouterr()
    assert "interrupt: stopping after pretraining on the demonstrations" in captured.err
    assert captured.out.strip().splitlines()[-1].startswith("interrupted at env step 0")
    from jaxpark.checkpoint import list_steps
    assert list_steps(out / "checkpoints") == [0] and (out / "demos.npz").is_file()
    assert load_policy(out / "policy").train_config.demos.pretrain_steps == 3


def test_an_early_ctrl_c_of_a_jaxpark_command_is_one_line():
    """jaxpark.cli.catch_early_interrupts (called by the package before it imports JAX): in a
    `python -m jaxpark.X` process an uncaught Ctrl-C is one line and exit 130, and one that is
    caught or swallowed is remembered; in any other process it changes nothing."""
    cli = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "jaxpark", "cli.py")
    script = ("import importlib.util, os, signal, sys, time\n"
              f"spec = importlib.util.spec_from_file_location('cli', {cli!r}); cli = importlib.util.module_from_spec(spec)\n"
              "spec.loader.exec_module(cli)\n"
              "print(cli.catch_early_interrupts(sys.argv[1:]), flush=True)\n"
              "if sys.argv[-1] == 'swallow':\n"
              "    try:\n        os.kill(os.getpid(), signal.SIGINT); time.sleep(5)\n"
              "    except KeyboardInterrupt:\n        pass\n"
              "    print(cli.interrupted_early(), flush=True)\n"
              "else:\n    os.kill(os.getpid(), signal.SIGINT); time.sleep(5)\n")
    py = [sys.executable, "-c", script]
    done = subprocess.run([*py, "python", "-m", "jaxpark.evaluate", "--policy", "p"], capture_output=True, text=True)
    assert done.stdout == "True\n" and done.stderr == "\nevaluate: interrupted (Ctrl-C)\n"
    assert done.returncode in (-signal.SIGINT, 128 + signal.SIGINT)
    done = subprocess.run([*py, "python", "-u", "-m", "jaxpark.train", "swallow"], capture_output=True, text=True)
    assert done.stdout == "True\nTrue\n" and done.returncode == 0
    done = subprocess.run([*py, "python", "script.py", "-m", "jaxpark.train"], capture_output=True, text=True)
    assert done.stdout.startswith("False") and "Traceback" in done.stderr and "KeyboardInterrupt" in done.stderr
