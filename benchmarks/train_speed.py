"""Training throughput per config: env steps/s and gradient steps/s while training, compile apart.

    python benchmarks/train_speed.py [--configs configs/sac_perpendicular.yaml,...] [--chunks 3] [--json OUT]

For each config: the time to build and compile (``init`` plus the first chunk), then the steady
rate over ``--chunks`` further chunks of ``log_every`` env steps (each chunk = collection on
``num_envs`` lots + ``updates_per_step`` gradient steps per collection step, one jitted scan).
With ``action_repeat`` k a collection step is ``num_envs`` decisions of k env steps each; both
rates are printed.
The machine load is printed with the numbers (this machine is shared).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import jax

from jaxpark.agents import TrainConfig, steps_per_iteration
from jaxpark.agents.demos import plan_demos
from jaxpark.agents.trainer import make_trainer
from jaxpark.config import load_config

DEFAULT = "configs/sac_perpendicular.yaml,configs/sac_parallel.yaml,configs/sac_mixed.yaml"


def measure(path: str, chunks: int, overrides=()) -> dict:
    cfg = load_config(TrainConfig, path, overrides)
    demos = plan_demos(cfg)[0] if cfg.demos.enabled else None   # not timed: planning is not training
    t = time.perf_counter()
    trainer = make_trainer(cfg)
    ts = trainer.init(jax.random.PRNGKey(0), demos)
    ts = jax.block_until_ready(ts)
    init_s = time.perf_counter() - t
    # First chunk past learning_starts: compile + run. Jump the counter so updates really run.
    ts = ts.replace(step=ts.step + cfg.learning_starts)
    t = time.perf_counter()
    ts, _ = trainer.train_chunk(ts, trainer.iters_per_chunk)
    ts = jax.block_until_ready(ts)
    first_s = time.perf_counter() - t
    t = time.perf_counter()
    for _ in range(chunks):
        ts, _ = trainer.train_chunk(ts, trainer.iters_per_chunk)
    ts = jax.block_until_ready(ts)
    dt = time.perf_counter() - t
    iters = chunks * trainer.iters_per_chunk
    steady = dt / chunks
    return {"config": path, "num_envs": cfg.num_envs, "updates_per_step": cfg.updates_per_step, "hidden": list(cfg.hidden),
            "action_repeat": cfg.action_repeat, "decisions_per_s": round(iters * cfg.num_envs / dt, 1),
            "env_steps_per_s": round(iters * steps_per_iteration(cfg) / dt, 1), "grad_steps_per_s": round(iters * cfg.updates_per_step / dt, 1),
            "compile_s": round(init_s + max(first_s - steady, 0.0), 1), "load_avg_1min": round(os.getloadavg()[0], 2),
            "cpus": os.cpu_count()}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--configs", default=DEFAULT)
    p.add_argument("--chunks", type=int, default=3)
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    p.add_argument("--json", default=None)
    args = p.parse_args(argv)
    results = []
    for path in args.configs.split(","):
        r = measure(path, args.chunks, args.set)
        print(json.dumps(r), flush=True)
        results.append(r)
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"results": results}, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
