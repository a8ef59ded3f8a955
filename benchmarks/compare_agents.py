"""The fair comparison of the paper: SAC vs DQN vs Double DQN on one scenario.

    python benchmarks/compare_agents.py [--scenario perpendicular] [--algos sac,dqn,ddqn]
                                        [--policies policies] [--episodes 200] [--seed 12345] [--json OUT]
    python benchmarks/compare_agents.py --train --steps 400000 [--minutes 20] [--scenario S] [--json OUT]

Fairness: every agent is evaluated the same way -- the deterministic policy on the *same*
``--episodes`` fresh random lots of the scenario (``jaxpark.scenarios.sample_cases(scenario, n,
seed)``, the scenario's own starts, no curriculum) through :func:`jaxpark.evaluate.evaluate`, the
function behind ``python -m jaxpark.evaluate`` -- and reports strict/loose success, collision
rate, timeout rate and mean steps, next to the env steps and wall time each was trained for.

- Default mode: the shipped policies ``{--policies}/{algo}_{scenario}`` (their training steps and
  wall time come from their ``policy.json``). Policies trained for different step counts are
  flagged in the table (``budget`` column): compare equal budgets only.
- ``--train``: trains each algorithm here from ``configs/{algo}_{scenario}.yaml`` (identical env,
  curriculum, network, batch, buffer and replay ratio: configs/common.yaml) for exactly
  ``--steps`` env steps (optionally also capped at ``--minutes`` of wall time each, reported),
  one after the other, then evaluates as above.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

ALGOS = ("sac", "dqn", "ddqn")
COLUMNS = ("strict_success", "loose_success", "collision_rate", "timeout_rate", "mean_steps")


def _parser():
    p = argparse.ArgumentParser(prog="python benchmarks/compare_agents.py", description=__doc__.split("\n")[0])
    p.add_argument("--scenario", default="perpendicular", choices=["perpendicular", "parallel", "mixed"])
    p.add_argument("--algos", default=",".join(ALGOS), help="comma-separated registry names (default sac,dqn,ddqn)")
    p.add_argument("--policies", default="policies", help="folder of shipped policies ALGO_SCENARIO (default policies)")
    p.add_argument("--episodes", type=int, default=200)
    p.add_argument("--seed", type=int, default=12345, help="seed of the evaluation lots and sensor noise")
    p.add_argument("--train", action="store_true", help="train each algorithm here for --steps env steps first")
    p.add_argument("--steps", type=int, default=400_000, help="env-step budget per algorithm with --train")
    p.add_argument("--minutes", type=float, default=None, help="also cap each --train run at this wall time")
    p.add_argument("--configs", default="configs", help="folder of ALGO_SCENARIO.yaml (with --train)")
    p.add_argument("--out", default="runs/compare", help="where --train writes the trained policies")
    p.add_argument("--json", default=None, help="write the results here")
    return p


def train_one(config_path: str, steps: int, minutes: float | None, out: str) -> tuple[str, dict]:
    """Trains ``config_path`` for ``steps`` env steps with the shared trainer; exports the policy."""
    import jax

    from jaxpark.agents import TrainConfig
    from jaxpark.agents.demos import plan_demos
    from jaxpark.agents.trainer import make_trainer
    from jaxpark.checkpoint import export_policy
    from jaxpark.config import load_config, to_dict

    cfg = load_config(TrainConfig, config_path, [f"total_steps={steps}"])
    start = time.perf_counter()
    trainer = make_trainer(cfg)
    ts = trainer.init(jax.random.PRNGKey(cfg.seed), plan_demos(cfg)[0] if cfg.demos.enabled else None)
    if ts.demos is not None and cfg.demos.pretrain_steps > 0:
        ts, _ = trainer.pretrain(ts, cfg.demos.pretrain_steps)
    while int(ts.step) < cfg.total_steps:
        if minutes is not None and time.perf_counter() - start > 60 * minutes:
            break
        ts, _ = trainer.train_chunk(ts, trainer.iters_per_chunk)
        print(f"  {cfg.algo}: step {int(ts.step)} level {float(ts.level):.2f} wall {time.perf_counter() - start:.0f}s",
              flush=True)
    jax.block_until_ready(ts.agent)
    info = {"step": int(ts.step), "wall_s": round(time.perf_counter() - start, 1)}
    path = export_policy(os.path.join(out, f"{cfg.algo}_{cfg.env.scenario}", "policy"), cfg.algo, to_dict(cfg),
                         trainer.algo.export(ts.agent), info)
    return path, info


def evaluate_one(policy_dir: str, scenario: str, episodes: int, seed: int) -> dict:
    from jaxpark.evaluate import evaluate
    from jaxpark.policies import load_policy
    from jaxpark.scenarios import sample_cases

    policy = load_policy(policy_dir)
    ec = policy.env_config
    if ec.scenario != scenario:
        print(f"note: {policy_dir} was trained on {ec.scenario}, evaluated on {scenario}", file=sys.stderr)
    cases = sample_cases(scenario, episodes, seed=seed, car=policy.env_params().car, lot=(ec.lot_width, ec.lot_height))
    res = evaluate(policy, cases, seed=seed, check=False)
    res.pop("per_case")
    return res


def _read_meta(policy_dir: str) -> dict:
    try:
        with open(os.path.join(policy_dir, "policy.json")) as f:
            meta = json.load(f)
    except (OSError, ValueError):
        return {}
    return {"step": meta.get("step"), "wall_s": meta.get("wall_s")}


def main(argv=None) -> int:
    args = _parser().parse_args(argv)
    algos = [a.strip() for a in args.algos.split(",") if a.strip()]
    results = {}
    for algo in algos:
        if args.train:
            cfg_path = os.path.join(args.configs, f"{algo}_{args.scenario}.yaml")
            if not os.path.exists(cfg_path):
                print(f"skip {algo}: no {cfg_path}", file=sys.stderr)
                continue
            policy_dir, info = train_one(cfg_path, args.steps, args.minutes, args.out)
        else:
            policy_dir = os.path.join(args.policies, f"{algo}_{args.scenario}")
            if not os.path.exists(os.path.join(policy_dir, "policy.json")):
                print(f"skip {algo}: no policy in {policy_dir}", file=sys.stderr)
                continue
            info = _read_meta(policy_dir)
        res = evaluate_one(policy_dir, args.scenario, args.episodes, args.seed)
        results[algo] = {**{k: res[k] for k in COLUMNS}, "n": res["n"], "train_steps": info.get("step"),
                         "train_wall_s": info.get("wall_s"), "policy": policy_dir}
    if not results:
        print("error: nothing to compare", file=sys.stderr)
        return 2
    budgets = {r["train_steps"] for r in results.values()}
    print(f"\n{args.scenario}: {args.episodes} fresh lots (seed {args.seed}), deterministic policies")
    head = f"{'algo':6s} {'strict':>7s} {'loose':>7s} {'collide':>8s} {'timeout':>8s} {'steps':>7s} {'train steps':>12s} {'train s':>8s}"
    print(head + ("" if len(budgets) == 1 else "  budget"))
    for algo, r in results.items():
        flag = "" if len(budgets) == 1 else ("  differs" if r["train_steps"] != max(b or 0 for b in budgets) else "  max")
        print(f"{algo:6s} {r['strict_success']:7.3f} {r['loose_success']:7.3f} {r['collision_rate']:8.3f} "
              f"{r['timeout_rate']:8.3f} {r['mean_steps']:7.1f} {str(r['train_steps']):>12s} {str(r['train_wall_s']):>8s}{flag}")
    out = {"scenario": args.scenario, "episodes": args.episodes, "seed": args.seed, "same_budget": len(budgets) == 1,
           "mode": "train" if args.train else "policies", "algos": results}
    if args.train:
        out["steps"] = args.steps
    if args.json:
        os.makedirs(os.path.dirname(os.path.abspath(args.json)), exist_ok=True)
        with open(args.json, "w") as f:
            json.dump(out, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
