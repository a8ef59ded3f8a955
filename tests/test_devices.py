"""Many devices and processes (jaxpark.sharding): 4 CPU devices against 1, checkpoints moved
between device counts, a two-process ``jax.distributed`` run on localhost, and the bad settings.

The multi-device checks run in subprocesses: XLA's host device count is fixed when JAX starts
(``XLA_FLAGS=--xla_force_host_platform_device_count=N``), and this process has one device.
"""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys

import jax
import pytest
import yaml

from jaxpark import sharding, train
from jaxpark.agents import trainer as tr
from jaxpark.agents.config import TrainConfig

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _env(devices: int) -> dict:
    env = {k: v for k, v in os.environ.items() if not k.startswith("JAX_")}
    env["XLA_FLAGS"] = f"--xla_force_host_platform_device_count={devices}"
    env["PYTHONPATH"] = ROOT
    return env


@pytest.fixture(scope="module")
def four_devices():
    """The measurements of ``tests/multidevice.py`` (SAC: agreement and checkpoints) on 4 devices."""
    done = subprocess.run([sys.executable, os.path.join(ROOT, "tests", "multidevice.py")], env=_env(4), cwd=ROOT,
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_four_devices_train_like_one_step_for_step(four_devices):
    r = four_devices["agreement"]["sac"]
    assert four_devices["devices"] == 4 and r["devices"] == [1, 4]
    # The lots are split (2 of 8 on each device), the parameters replicated.
    assert r["lots_on"] == 4 and r["lot_shard_rows"] == 2 and r["params_replicated"]
    assert r["grad_steps"] >= 100 and r["steps"][0] == r["steps"][1]
    # Chunk by chunk the same losses, the same parameters at the end (float summation order only).
    assert r["max_loss_gap"] < 1e-4, r
    assert r["param_gap"] < 1e-5, r
    # ... and the same episodes: the same lots were driven the same way.
    assert r["episodes"][0] == r["episodes"][1] > 0 and r["success"][0] == r["success"][1]
    assert r["eval_strict"][0] == r["eval_strict"][1]


def test_checkpoints_move_between_device_counts(four_devices):
    for way in ("4->1", "1->4"):
        r = four_devices["checkpoints"][way]
        assert r["restored_exactly"], way
        assert r["lots_on"] == int(way[-1]) and r["step"] == 6 * 32
        # Resumed on the other device count, the run goes on as the uninterrupted one-device run.
        assert r["param_gap"] < 1e-5 and r["buffer_gap"] < 1e-5, (way, r)


def test_rollouts_split_over_devices_drive_the_lots_as_one_device_does(four_devices):
    """``rollout_cases`` over a mesh: each device drives its own lots, the policy's weights on
    every device, and the lots end as on one device (float summation order only)."""
    r = four_devices["rollouts"]
    assert r["devices"] == [4, 1]
    assert r["steps"][0] == r["steps"][1] and r["success"][0] == r["success"][1]
    assert r["max_x_gap"] < 1e-4, r


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


TINY = {"algo": "sac", "hidden": [16, 16], "num_envs": 8, "batch_size": 16, "buffer_size": 512, "learning_starts": 32,
        "updates_per_step": 1, "log_every": 64, "eval_every": 1_000_000, "eval_episodes": 8, "checkpoint_every": 128,
        "total_steps": 128, "env": {"n_rays": 8, "grid_size": 4, "max_steps": 30}}


def test_two_processes_train_and_a_single_process_resumes(tmp_path):
    """Two ``python -m jaxpark.train`` processes on localhost (2 CPU devices each) train one run;
    only process 0 writes; the checkpoint then resumes in one process on one device."""
    cfg = tmp_path / "tiny.yaml"
    cfg.write_text(yaml.safe_dump(TINY))
    out = tmp_path / "run"
    address = f"127.0.0.1:{_free_port()}"
    procs = [subprocess.Popen([sys.executable, "-m", "jaxpark.train", "--config", str(cfg), "--out", str(out),
                               "--no-progress", "--coordinator", address, "--num-processes", "2",
                               "--process-id", str(i)], env=_env(2), cwd=ROOT, stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True) for i in (0, 1)]
    try:
        logs = [p.communicate(timeout=400) for p in procs]
    finally:
        for p in procs:
            p.kill()
    assert [p.returncode for p in procs] == [0, 0], [err[-2000:] for _, err in logs]
    assert "devices: 4 cpu devices in 2 processes" in logs[0][0]
    # Process 1 prints nothing of its own (Gloo's C++ library prints its connections to stdout,
    # "[Gloo] Rank 1 is connected to 1 peer ranks. ...", at times split over two lines).
    gloo = lambda line: line.startswith("[Gloo]") or "peer ranks" in line or not line.strip()
    assert [line for line in logs[1][0].splitlines() if not gloo(line)] == []
    rows = [json.loads(line) for line in (out / "metrics.jsonl").read_text().splitlines()]
    assert [r["step"] for r in rows] == [128]
    assert sorted(os.listdir(out / "checkpoints")) == ["128"]
    assert (out / "policy" / "policy.json").is_file()
    # The run's recorded config is the given one; a single process resumes the 2-process run.
    assert yaml.safe_load((out / "config.yaml").read_text())["devices"] == 0
    assert train.main(["--out", str(out), "--resume", "--set", "total_steps=192", "--set", "devices=1",
                       "--no-progress"]) == 0
    assert sorted(os.listdir(out / "checkpoints")) == ["128", "192"]


def test_devices_key_and_mesh():
    cfg = TrainConfig(num_envs=6, batch_size=16, eval_episodes=8)
    mesh = tr.training_mesh(cfg)
    assert sharding.mesh_size(mesh) == 1 and sharding.describe(mesh) == "1 cpu device in 1 process"
    with pytest.raises(ValueError, match="process 0 has 1 cpu device"):
        sharding.make_mesh(4)
    with pytest.raises(ValueError, match="devices must be >= 0"):
        sharding.make_mesh(-1)


def test_bad_device_settings_are_refused(tmp_path, capsys):
    out = str(tmp_path / "run")
    assert train.main(["--set", "devices=-1", "--out", out]) == 2
    assert "devices must be >= 0" in capsys.readouterr().err
    assert train.main(["--set", "devices=4", "--out", out]) == 2
    assert "devices is 4, but process 0 has 1 cpu device" in capsys.readouterr().err
    assert not os.path.exists(out)                       # refused before anything was written
    assert train.main(["--num-processes", "2", "--out", out]) == 2
    assert "need a coordinator" in capsys.readouterr().err
    assert train.main(["--coordinator", "localhost", "--num-processes", "2", "--process-id", "0", "--out", out]) == 2
    assert "HOST:PORT" in capsys.readouterr().err
    assert train.main(["--coordinator", "localhost:1234", "--num-processes", "2", "--process-id", "2",
                       "--out", out]) == 2
    assert "process id must be in [0, 1]" in capsys.readouterr().err
    assert train.main(["--coordinator", "localhost:1234", "--process-id", "0", "--out", out]) == 2
    assert "--num-processes" in capsys.readouterr().err


def test_distributed_settings_from_the_environment(monkeypatch):
    assert sharding.distributed_settings() is None
    monkeypatch.setenv(sharding.ENV_COORDINATOR, "10.0.0.1:7000")
    monkeypatch.setenv(sharding.ENV_NUM_PROCESSES, "4")
    monkeypatch.setenv(sharding.ENV_PROCESS_ID, "3")
    assert sharding.distributed_settings() == {"coordinator_address": "10.0.0.1:7000", "num_processes": 4,
                                               "process_id": 3}
    assert sharding.distributed_settings(process_id=1)["process_id"] == 1     # a flag wins over the variable
    monkeypatch.setenv(sharding.ENV_NUM_PROCESSES, "four")
    with pytest.raises(ValueError, match="JAX_NUM_PROCESSES must be an integer"):
        sharding.distributed_settings()


def test_to_host_and_placement_on_one_device():
    mesh = sharding.local_mesh()
    x = sharding.put_lots({"a": jax.numpy.arange(6.0), "b": jax.numpy.zeros(())}, mesh)
    host = sharding.to_host(x)
    assert host["a"].tolist() == list(range(6)) and host["b"].shape == ()
    assert sharding.agree(True) and sharding.agree_value(7) == 7
