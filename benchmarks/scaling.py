"""Env steps/s and gradient steps/s against the number of devices the lots are split over.

    python benchmarks/scaling.py                                  # 1, 2, 4 CPU devices
    python benchmarks/scaling.py --devices 1,2 --lots 4096 --json benchmarks/results/scaling.json
    python benchmarks/scaling.py --backend gpu                    # the GPUs of the machine, when it has any

On a CPU the devices are XLA host devices (``XLA_FLAGS=--xla_force_host_platform_device_count=N``):
each measurement runs in its own subprocess, since the count is fixed when JAX starts. N host
devices share the machine's cores, so on a 2-core CPU more than 2 cannot be faster; what the
numbers show is how the one program partitions (:mod:`jaxpark.sharding`). Every number is named
with its device.

Two measurements per device count, each after a first call that compiles (reported apart):

- **env**: ``benchmarks/env_throughput.py``'s measurement with a fresh lot at every reset
  (``--lot-bank 0``): ``--lots`` auto-resetting lots of each scenario stepped with uniform random
  actions inside one jitted ``lax.scan`` of ``--steps`` steps, the lots split over the devices;
  env steps per second = lots x steps / best wall time of ``--repeats``;
- **train**: one chunk of ``python -m jaxpark.train``'s default config (``configs/sac_perpendicular.yaml``,
  demonstrations off, learning from the first step, ``--set`` overrides) split over the devices:
  gradient steps per second and env steps per second of the whole chunk (collection and updates).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DEFAULT_CONFIG = os.path.join(ROOT, "configs", "sac_perpendicular.yaml")


def measure_env(scenario: str, lots: int, steps: int, repeats: int, mesh) -> dict:
    """``benchmarks/env_throughput.py``'s measurement (fresh lots at every reset) on ``mesh``."""
    sys.path.insert(0, os.path.join(ROOT, "benchmarks"))
    from env_throughput import measure

    r = measure(scenario, lots, steps, repeats, lot_bank=0, mesh=mesh)
    return {"scenario": scenario, "lots": lots, "steps": steps, "env_steps_per_s": r["steps_per_s"],
            "compile_s": r["compile_s"], "best_run_s": r["best_run_s"]}


def measure_train(config: str, sets: list[str], devices: int, repeats: int) -> dict:
    import jax

    from jaxpark.agents.config import TrainConfig
    from jaxpark.agents.trainer import make_trainer
    from jaxpark.config import load_config

    cfg = load_config(TrainConfig, config, sets)
    cfg = dataclasses.replace(cfg, devices=devices, learning_starts=0, demos=dataclasses.replace(cfg.demos, enabled=False))
    trainer = make_trainer(cfg)
    ts = trainer.init(jax.random.PRNGKey(0))
    t = time.perf_counter()
    ts, _ = jax.block_until_ready(trainer.train_chunk(ts, trainer.iters_per_chunk))
    compile_s = time.perf_counter() - t
    best = float("inf")
    for _ in range(repeats):
        t = time.perf_counter()
        ts, _ = jax.block_until_ready(trainer.train_chunk(ts, trainer.iters_per_chunk))
        best = min(best, time.perf_counter() - t)
    iters = trainer.iters_per_chunk
    return {"config": os.path.relpath(config, ROOT), "sets": sets, "num_envs": cfg.num_envs,
            "batch_size": cfg.batch_size, "updates_per_step": cfg.updates_per_step, "iterations": iters,
            "grad_steps_per_s": iters * cfg.updates_per_step / best,
            "env_steps_per_s": iters * cfg.num_envs * cfg.action_repeat / best, "compile_s": compile_s,
            "best_chunk_s": best}


def worker(args) -> dict:
    """The measurements of one device count, in this process (its devices already set up)."""
    import jax

    from jaxpark import sharding

    devices = jax.local_devices()[:args.worker]
    if len(devices) < args.worker:
        raise SystemExit(f"asked for {args.worker} devices, this process has {len(jax.local_devices())}")
    from jax.sharding import Mesh
    import numpy as np

    mesh = Mesh(np.array(devices), (sharding.AXIS,))
    out = {"devices": args.worker, "device": f"{devices[0].platform}: {devices[0].device_kind}",
           "env": [measure_env(s, args.lots, args.steps, args.repeats, mesh) for s in args.scenarios]}
    if not args.no_train:
        out["train"] = measure_train(args.config, args.set, args.worker, args.repeats)
    return out


def run_count(args, n: int) -> dict:
    """One device count in a subprocess (a CPU count forced by XLA_FLAGS)."""
    env = dict(os.environ, PYTHONPATH=ROOT)
    if args.backend == "cpu":
        env["XLA_FLAGS"] = f"--xla_force_host_platform_device_count={n}"
        env["JAX_PLATFORMS"] = "cpu"
    cmd = [sys.executable, os.path.abspath(__file__), "--worker", str(n), "--lots", str(args.lots),
           "--steps", str(args.steps), "--repeats", str(args.repeats), "--scenarios", ",".join(args.scenarios),
           "--config", args.config] + sum((["--set", s] for s in args.set), []) + (["--no-train"] if args.no_train else [])
    done = subprocess.run(cmd, env=env, capture_output=True, text=True)
    if done.returncode != 0:
        raise SystemExit(f"the {n}-device run failed:\n{done.stderr[-3000:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def table(results: list[dict], scenarios: list[str]) -> str:
    head = ["devices", "device"] + [f"env {s}" for s in scenarios] + ["train grad steps/s", "train env steps/s"]
    rows = [head, ["---"] * len(head)]
    for r in results:
        env = {e["scenario"]: e for e in r["env"]}
        tr = r.get("train")
        rows.append([str(r["devices"]), r["device"]] + [f"{env[s]['env_steps_per_s']:,.0f}" for s in scenarios]
                    + ([f"{tr['grad_steps_per_s']:,.0f}", f"{tr['env_steps_per_s']:,.0f}"] if tr else ["-", "-"]))
    return "\n".join("| " + " | ".join(row) + " |" for row in rows)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python benchmarks/scaling.py", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--devices", default="1,2,4", help="device counts, comma-separated (default 1,2,4)")
    p.add_argument("--backend", default="cpu", choices=("cpu", "gpu"),
                   help="cpu: forced XLA host devices; gpu: the machine's GPUs (counts up to how many it has)")
    p.add_argument("--lots", type=int, default=4096, help="lots of the env measurement (a multiple of every count)")
    p.add_argument("--steps", type=int, default=50, help="env steps per timed scan")
    p.add_argument("--repeats", type=int, default=3, help="timed runs (best kept)")
    p.add_argument("--scenarios", default="perpendicular,parallel,mixed", help="scenarios of the env measurement")
    p.add_argument("--config", default=DEFAULT_CONFIG, help="training config of the train measurement")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a training config key")
    p.add_argument("--no-train", action="store_true", help="only the env measurement")
    p.add_argument("--json", default=None, help="also write the results here")
    p.add_argument("--worker", type=int, default=None, help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    args.scenarios = [s for s in args.scenarios.split(",") if s]
    if args.worker is not None:
        print(json.dumps(worker(args)))
        return 0
    try:
        counts = [int(c) for c in args.devices.split(",") if c]
    except ValueError:
        p.error(f"--devices must be integers separated by commas, got {args.devices!r}")
    bad = [c for c in counts if c < 1 or args.lots % c]
    if bad:
        p.error(f"--lots ({args.lots}) must be a multiple of every device count; not of {bad}")
    sys.path.insert(0, os.path.join(ROOT, "benchmarks"))
    from plan_time import machine, machine_line

    info = machine()
    print(f"machine: {machine_line(info)}", flush=True)
    results = []
    for n in counts:
        t = time.perf_counter()
        results.append(run_count(args, n))
        print(f"{n} device(s) measured in {time.perf_counter() - t:.0f} s", flush=True)
    text = table(results, args.scenarios)
    print(text)
    if args.json:
        from jaxpark.fileio import write_json

        write_json(args.json, {"machine": info, "command": " ".join(["python benchmarks/scaling.py"] + sys.argv[1:]),
                               "results": results, "table": text})
    return 0


if __name__ == "__main__":
    sys.exit(main())
