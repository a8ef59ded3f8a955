"""Compares ways of learning to park with SAC at the same wall-clock budget and the same evaluation.

    python benchmarks/sac_methods.py [--minutes 8] [--methods plain,curriculum,demos]
                                     [--config configs/sac_perpendicular.yaml] [--episodes 128] [--json OUT]

Each method is the base config (``--config``) with a few overrides (see ``METHODS``); each trains
for ``--minutes`` of wall time (demonstration planning, pretraining and compile included, as a
user would see it) and is then
evaluated with the deterministic policy on the same ``--episodes`` fresh random lots (the
scenario's own starts). Results go to stdout and, with ``--json``, to a file.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import jax

from jaxpark.agents import TrainConfig
from jaxpark.agents.demos import plan_demos
from jaxpark.agents.trainer import make_trainer
from jaxpark.config import apply_overrides, load_config
from jaxpark.decisions import evaluate_fresh

NO_DEMOS = ["demos.enabled=false", "learning_starts=10000"]
METHODS = {
    # SAC as in the paper: generator starts only, no demonstrations.
    "plain": NO_DEMOS + ["curriculum.enabled=false"],
    # Reverse curriculum of random drives out of the spot.
    "curriculum": NO_DEMOS,
    "curriculum_gamma995": NO_DEMOS + ["gamma=0.995"],
    "curriculum_dt02": NO_DEMOS + ["env.dt=0.2", "env.max_steps=500"],
    # The shipped method (the base configs): Hybrid A* demonstrations, BC, demo starts, two-step decisions.
    "demos": [],
    # Ablations of it.
    "demos_no_bc": ["demos.bc_weight=0.0", "demos.bc_weight_end=0.0"],
    "demos_no_starts": ["demos.starts=false"],
    "demos_no_pretrain": ["demos.pretrain_steps=0"],
    # One decision per env step instead of the configs' two (action_repeat 2).
    "demos_repeat1": ["action_repeat=1"],
    # The LiDAR safety shield (jaxpark.shield) on or off, whichever the base config does not use
    # (configs/sac_mixed.yaml has it on).
    "demos_shield": ["env.shield=true", "env.reward.shield=0.1"],
    "demos_no_shield": ["env.shield=false", "env.reward.shield=0.0"],
}


def run(cfg: TrainConfig, seconds: float, episodes: int, seed: int = 0) -> dict:
    start = time.perf_counter()
    trainer = make_trainer(cfg)
    ts = trainer.init(jax.random.PRNGKey(cfg.seed), plan_demos(cfg)[0] if cfg.demos.enabled else None)
    if ts.demos is not None and cfg.demos.pretrain_steps > 0:
        ts, _ = trainer.pretrain(ts, cfg.demos.pretrain_steps)
    ts, _ = trainer.train_chunk(ts, trainer.iters_per_chunk)
    jax.block_until_ready(ts)
    compile_s = time.perf_counter() - start
    history = []
    while time.perf_counter() - start < seconds and int(ts.step) < cfg.total_steps:
        ts, metrics = trainer.train_chunk(ts, trainer.iters_per_chunk)
        stats = {k: float(v) for k, v in ts.stats.items()}
        history.append({"step": int(ts.step), "wall_s": round(time.perf_counter() - start, 1), "level": float(ts.level),
                        "train_success": stats["success"] / max(stats["episodes"], 1),
                        "alpha": float(metrics.get("alpha", float("nan")))})
        print(f"  {history[-1]}", flush=True)
    train_s = time.perf_counter() - start
    evaluate = evaluate_fresh(trainer.params, trainer.algo.policy, cfg.action_repeat, episodes)
    result = {k: float(v) for k, v in evaluate(trainer.algo.export(ts.agent), jax.random.PRNGKey(10_000 + seed)).items()}
    return {"env_steps": int(ts.step), "train_s": round(train_s, 1), "compile_s": round(compile_s, 1),
            "level": float(ts.level), "eval": result, "history": history}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--config", default="configs/sac_perpendicular.yaml")
    p.add_argument("--minutes", type=float, default=8.0)
    p.add_argument("--methods", default="plain,curriculum,demos", help=f"comma-separated, of: {', '.join(METHODS)}")
    p.add_argument("--episodes", type=int, default=128)
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    p.add_argument("--json", default=None)
    args = p.parse_args(argv)
    base = load_config(TrainConfig, args.config, args.set)
    results = {}
    unknown = [m for m in args.methods.split(",") if m not in METHODS]
    if unknown:
        p.error(f"unknown method(s) {', '.join(unknown)}; choose from {', '.join(METHODS)}")
    for name in args.methods.split(","):
        cfg = apply_overrides(base, METHODS[name])
        print(f"== {name}: {METHODS[name]} ({args.minutes} min, nproc={os.cpu_count()}, load={os.getloadavg()[0]:.1f})", flush=True)
        results[name] = run(cfg, 60 * args.minutes, args.episodes)
        print(f"== {name}: {json.dumps({k: v for k, v in results[name].items() if k != 'history'})}", flush=True)
    out = {"config": args.config, "minutes": args.minutes, "episodes": args.episodes, "results": results}
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
