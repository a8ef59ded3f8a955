"""The side-by-side: jaxpark's SAC against SBX SAC and Stable-Baselines3 SAC on the same lots.

    python benchmarks/peer_trainers.py [--budget-s 360] [--trainers jaxpark,sbx,sb3] [--episodes 500]
                                       [--out-dir runs/peer_trainers] [--json benchmarks/results/peer_trainers.json]

Every trainer gets the same scenario and env settings (those of ``configs/sac_perpendicular.yaml``:
perpendicular, 32 LiDAR rays, no occupancy grid, each action held 2 dt steps; since 2026-12-17
also the 128-ray shield and the Reeds-Shepp finish, which the adapters apply too, while
docs/results.md §13 was measured without them), the same
wall-clock budget from its process launch (imports, compiles, demonstration planning all
inside), one after another on this machine, and the same evaluation afterwards: strict success
of its deterministic policy on the same fresh lots (``sample_cases(scenario, episodes,
seed=12345)``, exactly ``python -m jaxpark.evaluate --policy DIR --scenario perpendicular
--episodes N --check``: every trajectory verified by ``check_trajectory``), through
``jaxpark.evaluate.evaluate``.

- ``jaxpark``: ``python -m jaxpark.train --config configs/sac_perpendicular.yaml --set
  total_steps=N --out DIR``, stopped by SIGINT when the budget is spent (the CLI then finishes its
  chunk, saves a checkpoint and exports ``DIR/policy``); its learning curve is its own
  in-training evaluation (``metrics.jsonl``: 64 fixed fresh lots every 131072 env steps).
- ``sbx`` / ``sb3``: ``sbx.SAC`` / ``stable_baselines3.SAC("MlpPolicy", env)`` on
  :class:`jaxpark.adapters.sb3.ParkingVecEnv` (one lot, the documented single-env setup) with
  RL Zoo's SAC settings for continuous control (``hyperparams/sac.yml``, MuJoCo block: the SB3
  defaults -- lr 3e-4, buffer 1e6, batch 256, tau 0.005, gamma 0.99, one gradient step per env
  step, entropy coefficient auto, 2 x 256 ReLU -- with ``learning_starts`` 10000); no HER (the
  goal is in the observation). Each is exported to a jaxpark policy directory
  (:func:`jaxpark.adapters.sb3.export_policy`) every ``--snapshot-s`` seconds and at the end,
  and every snapshot is evaluated on the same lots (the learning curve).
  ``torch.set_num_threads(1)`` for SB3: measured here, a gradient step takes 16 ms with one
  thread, 22 ms with two threads and OMP_WAIT_POLICY=PASSIVE, and up to 290 ms with two
  busy-waiting OpenMP threads beside XLA's own.

Rates: env steps (dt) per second and gradient steps per second over the whole budget (startup
included), and the CPU seconds each process used (the machine is shared: the load average
before and after each run is recorded).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import re
import signal
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

CONFIG = os.path.join("configs", "sac_perpendicular.yaml")
#: RL Zoo's SAC for MuJoCo (hyperparams/sac.yml, &mujoco-defaults): SB3's defaults plus this.
PEER_SETTINGS = {"policy": "MlpPolicy", "learning_starts": 10_000}
LEVELS = (0.1, 0.25, 0.5, 0.75)


def _env_settings(config_path: str):
    from jaxpark.agents.config import TrainConfig
    from jaxpark.config import load_config

    cfg = load_config(TrainConfig, config_path)
    return cfg, {f.name: getattr(cfg.env, f.name) for f in dataclasses.fields(cfg.env) if f.name != "scenario"}


# ---------------------------------------------------------------------------------------------
# Worker: one peer's training run (its own process).

def peer_worker(args) -> int:
    launched = args.launched
    if args.worker == "sb3":
        import torch

        torch.set_num_threads(1)
        import stable_baselines3 as lib
    else:
        import sbx as lib
    import numpy as np
    from stable_baselines3.common.callbacks import BaseCallback

    from jaxpark.adapters.sb3 import ParkingVecEnv, export_policy

    cfg, env_kwargs = _env_settings(args.config)
    env = ParkingVecEnv(cfg.env.scenario, 1, seed=cfg.seed, action_repeat=cfg.action_repeat, **env_kwargs)
    model = lib.SAC(env=env, seed=cfg.seed, verbose=0, **PEER_SETTINGS)
    snapshots = []
    os.makedirs(args.run_dir, exist_ok=True)

    class Budget(BaseCallback):
        def __init__(self):
            super().__init__()
            self.next_snapshot = args.snapshot_s

        def _on_step(self) -> bool:
            now = time.time() - launched
            if now >= self.next_snapshot and now < args.budget_s:
                self.snapshot(now)
                self.next_snapshot += args.snapshot_s
            return now < args.budget_s

        def snapshot(self, now):
            path = os.path.join(args.run_dir, f"snapshot_{len(snapshots) + 1:02d}")
            export_policy(self.model, path)
            success = list(self.model.ep_success_buffer)
            snapshots.append({"wall_s": round(now, 1), "decisions": int(self.model.num_timesteps),
                              "env_steps": int(env.env_steps), "gradient_steps": int(self.model._n_updates),
                              "train_success_last100": float(np.mean(success)) if success else None, "policy": path})

    model.learn(total_timesteps=10 ** 9, callback=Budget())
    wall = time.time() - launched
    final = export_policy(model, os.path.join(args.run_dir, "policy"))
    success = list(model.ep_success_buffer)
    result = {"trainer": args.worker, "library": lib.__name__, "version": lib.__version__,
              "settings": {**PEER_SETTINGS, "num_envs": 1, "seed": cfg.seed, "learning_rate": model.learning_rate,
                           "buffer_size": model.buffer_size, "batch_size": model.batch_size, "tau": model.tau,
                           "gamma": model.gamma, "train_freq": model.train_freq.frequency,
                           "gradient_steps": model.gradient_steps, "ent_coef": str(model.ent_coef),
                           "net_arch": list(model.policy_kwargs.get("net_arch", [256, 256]))
                           if model.policy_kwargs else [256, 256],
                           "torch_threads": 1 if args.worker == "sb3" else None},
              "wall_s": round(wall, 1), "decisions": int(model.num_timesteps), "env_steps": int(env.env_steps),
              "gradient_steps": int(model._n_updates), "episodes": int(env.episodes),
              "train_success_last100": float(np.mean(success)) if success else None,
              "snapshots": snapshots, "policy": final}
    with open(os.path.join(args.run_dir, "result.json"), "w", encoding="utf-8") as f:
        json.dump(result, f, indent=1)
    return 0


# ---------------------------------------------------------------------------------------------
# The parent: runs the trainers one after another, then evaluates.

def _wait(proc, deadline: float | None = None, on_deadline=None):
    """Waits for ``proc`` (SIGINT at ``deadline`` through ``on_deadline``); returns (rc, cpu_s)."""
    sent = False
    while True:
        pid, status, usage = os.wait4(proc.pid, os.WNOHANG)
        if pid:
            proc.returncode = os.waitstatus_to_exitcode(status)
            return proc.returncode, round(usage.ru_utime + usage.ru_stime, 1)
        if deadline is not None and not sent and time.time() >= deadline:
            on_deadline()
            sent = True
        time.sleep(0.2)


def run_peer(name: str, args) -> dict:
    run_dir = os.path.join(args.out_dir, name)
    launched = time.time()
    load = os.getloadavg()
    cmd = [sys.executable, os.path.abspath(__file__), "--worker", name, "--launched", repr(launched),
           "--budget-s", str(args.budget_s), "--snapshot-s", str(args.snapshot_s), "--run-dir", run_dir,
           "--config", args.config]
    with open(os.path.join(args.out_dir, f"{name}.log"), "w") as log:
        proc = subprocess.Popen(cmd, cwd=ROOT, stdout=log, stderr=subprocess.STDOUT)
        rc, cpu = _wait(proc)
    if rc != 0:
        return {"trainer": name, "not_measured": f"worker exited with {rc} (see {args.out_dir}/{name}.log)"}
    with open(os.path.join(run_dir, "result.json"), encoding="utf-8") as f:
        result = json.load(f)
    result.update(cpu_s=cpu, loadavg_before=[round(x, 2) for x in load],
                  loadavg_after=[round(x, 2) for x in os.getloadavg()],
                  command=" ".join(["python", "benchmarks/peer_trainers.py", "--worker", name, "..."]))
    return result


def run_jaxpark(args) -> dict:
    from jaxpark.agents.config import TrainConfig
    from jaxpark.config import load_config

    cfg = load_config(TrainConfig, args.config)
    run_dir = os.path.join(args.out_dir, "jaxpark")
    cmd = [sys.executable, "-m", "jaxpark.train", "--config", args.config, "--set", f"total_steps={args.jaxpark_steps}",
           "--out", run_dir, "--no-progress"]
    load = os.getloadavg()
    launched = time.time()
    log_path = os.path.join(args.out_dir, "jaxpark.log")
    stopped = {}
    with open(log_path, "w") as log:
        proc = subprocess.Popen(cmd, cwd=ROOT, stdout=log, stderr=subprocess.STDOUT)

        def stop():
            stopped["at"] = time.time() - launched
            proc.send_signal(signal.SIGINT)

        rc, cpu = _wait(proc, launched + args.budget_s, stop)
    ended = time.time() - launched
    text = open(log_path, encoding="utf-8", errors="replace").read()
    match = re.search(r"(finished|interrupted) at env step (\d+) after (\d+) s", text)
    policy = os.path.join(run_dir, "policy")
    if rc not in (0, 130) or not match or not os.path.isdir(policy):
        tail = " | ".join(text.strip().splitlines()[-3:])
        return {"trainer": "jaxpark", "not_measured": f"python -m jaxpark.train exited with {rc}: {tail[-400:]}",
                "command": " ".join(["python"] + cmd[1:])}
    env_steps = int(match.group(2))
    # The last chunk line before the stop: the env steps reached inside the budget.
    chunks = [(int(s), float(w)) for s, w in re.findall(r"^step (\d+) wall (\d+)s", text, flags=re.M)]
    curve = []
    metrics_path = os.path.join(run_dir, "metrics.jsonl")
    if os.path.exists(metrics_path):
        with open(metrics_path, encoding="utf-8") as f:
            for line in f:
                row = json.loads(line)
                curve.append({"wall_s": row["wall_s"], "env_steps": row["step"], "strict_success": row["strict_success"],
                              "loose_success": row.get("loose_success")})
    decisions_per_collection = cfg.num_envs
    env_per_collection = cfg.num_envs * cfg.action_repeat
    collections = max(0, env_steps - cfg.learning_starts) // env_per_collection
    grads = collections * cfg.updates_per_step + (cfg.demos.pretrain_steps if cfg.demos.enabled else 0)
    return {"trainer": "jaxpark", "library": "jaxpark", "command": " ".join(["python"] + cmd[1:]),
            "settings": {"config": args.config, "num_envs": cfg.num_envs, "hidden": list(cfg.hidden),
                         "batch_size": cfg.batch_size, "updates_per_step": cfg.updates_per_step,
                         "action_repeat": cfg.action_repeat, "demos": cfg.demos.enabled,
                         "curriculum": cfg.curriculum.enabled, "learning_starts": cfg.learning_starts},
            "wall_s": round(ended, 1), "stopped_at_s": round(stopped.get("at", ended), 1),
            "trainer_wall_s": int(match.group(3)), "env_steps": env_steps,
            "decisions": env_steps // cfg.action_repeat, "gradient_steps": grads,
            "gradient_steps_note": f"pretrain_steps + updates_per_step per collection step of "
                                   f"{decisions_per_collection} decisions after learning_starts",
            "chunks": chunks, "curve": curve, "cpu_s": cpu, "loadavg_before": [round(x, 2) for x in load],
            "loadavg_after": [round(x, 2) for x in os.getloadavg()], "policy": policy,
            "policy_best": os.path.join(run_dir, "policy_best")}


def evaluate_all(results: list[dict], args) -> None:
    from jaxpark.evaluate import evaluate
    from jaxpark.policies import load_policy
    from jaxpark.scenarios import sample_cases

    cases = None
    for r in results:
        if "not_measured" in r:
            continue
        paths = [("final", r["policy"])] + [(f"snapshot_{i + 1}", s["policy"]) for i, s in enumerate(r.get("snapshots", []))]
        if r["trainer"] == "jaxpark" and os.path.isdir(r.get("policy_best", "")):
            paths.append(("policy_best", r["policy_best"]))
        for label, path in paths:
            policy = load_policy(path)
            if cases is None:
                ec = policy.env_config
                cases = sample_cases(ec.scenario, args.episodes, seed=args.eval_seed, car=policy.env_params().car,
                                     lot=(ec.lot_width, ec.lot_height))
            t = time.perf_counter()
            ev = evaluate(policy, cases, seed=args.eval_seed, check=True)
            summary = {k: ev[k] for k in ("n", "strict_success", "loose_success", "collision_rate", "timeout_rate",
                                          "mean_steps")}
            summary["eval_s"] = round(time.perf_counter() - t, 1)
            print(f"  {r['trainer']:8s} {label:12s} strict {summary['strict_success']:.3f} "
                  f"collision {summary['collision_rate']:.3f}", flush=True)
            if label == "final":
                r["eval"] = summary
            elif label == "policy_best":
                r["eval_policy_best"] = summary
            else:
                r["snapshots"][int(label.split("_")[1]) - 1]["eval"] = summary


def summarize(results: list[dict], args) -> dict:
    rows = {}
    for r in results:
        if "not_measured" in r:
            rows[r["trainer"]] = {"not_measured": r["not_measured"]}
            continue
        wall = r["wall_s"]
        row = {"strict_success": r["eval"]["strict_success"], "collision_rate": r["eval"]["collision_rate"],
               "env_steps": r["env_steps"], "gradient_steps": r["gradient_steps"], "wall_s": wall, "cpu_s": r["cpu_s"],
               "env_steps_per_s": round(r["env_steps"] / wall, 1), "gradient_steps_per_s": round(r["gradient_steps"] / wall, 1)}
        # Strict success by wall-clock minute: peers from their snapshots on the evaluation lots,
        # jaxpark from its own in-training evaluation (64 lots).
        if r["trainer"] == "jaxpark":
            points = [(c["wall_s"], c["strict_success"]) for c in r["curve"]]
            row["curve_source"] = "its in-training evaluation (64 fixed fresh lots)"
        else:
            points = [(s["wall_s"], s["eval"]["strict_success"]) for s in r["snapshots"] if "eval" in s]
            row["curve_source"] = f"snapshots on the {args.episodes} evaluation lots"
        points.append((wall, r["eval"]["strict_success"]))
        per_minute = {}
        for m in range(1, int(args.budget_s // 60) + 1):
            seen = [s for w, s in points if w <= 60 * m + 1e-6]
            per_minute[str(m)] = seen[-1] if seen else None
        row["strict_by_minute"] = per_minute
        row["time_to_level_s"] = {str(lv): next((w for w, s in points if s >= lv), None) for lv in LEVELS}
        rows[r["trainer"]] = row
    ratios = {}
    if "jaxpark" in rows and "not_measured" not in rows["jaxpark"]:
        jp = rows["jaxpark"]
        for name, row in rows.items():
            if name == "jaxpark" or "not_measured" in row:
                continue
            ratios[name] = {"env_steps_per_s": round(jp["env_steps_per_s"] / row["env_steps_per_s"], 1),
                            "gradient_steps_per_s": round(jp["gradient_steps_per_s"] / max(row["gradient_steps_per_s"], 1e-9), 2)}
    return {"rows": rows, "jaxpark_over_peer": ratios}


def print_table(summary: dict, args) -> None:
    print(f"\nstrict success on {args.episodes} fresh perpendicular lots (seed {args.eval_seed}), "
          f"{args.budget_s:.0f} s per trainer")
    print(f"{'trainer':10s} {'strict':>7s} {'env steps':>10s} {'env/s':>8s} {'grad':>8s} {'grad/s':>7s} {'cpu_s':>6s}  by minute")
    for name, row in summary["rows"].items():
        if "not_measured" in row:
            print(f"{name:10s} not measured: {row['not_measured']}")
            continue
        curve = " ".join("-" if v is None else f"{v:.2f}" for v in row["strict_by_minute"].values())
        print(f"{name:10s} {row['strict_success']:7.3f} {row['env_steps']:10d} {row['env_steps_per_s']:8.0f} "
              f"{row['gradient_steps']:8d} {row['gradient_steps_per_s']:7.1f} {row['cpu_s']:6.0f}  {curve}")
    for name, ratio in summary["jaxpark_over_peer"].items():
        print(f"jaxpark / {name}: env steps/s x{ratio['env_steps_per_s']}, gradient steps/s x{ratio['gradient_steps_per_s']}")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--budget-s", type=float, default=360.0, help="wall-clock budget per trainer, from its launch")
    p.add_argument("--trainers", default="jaxpark,sbx,sb3")
    p.add_argument("--episodes", type=int, default=500, help="fresh evaluation lots")
    p.add_argument("--eval-seed", type=int, default=12345, help="seed of the evaluation lots (evaluate's default)")
    p.add_argument("--snapshot-s", type=float, default=60.0, help="peers: export a snapshot this often")
    p.add_argument("--jaxpark-steps", type=int, default=20_000_000, help="total_steps of jaxpark's run (the budget stops it)")
    p.add_argument("--config", default=CONFIG)
    p.add_argument("--out-dir", default=os.path.join("runs", "peer_trainers"))
    p.add_argument("--json", default=os.path.join("benchmarks", "results", "peer_trainers.json"))
    # worker mode (internal)
    p.add_argument("--worker", choices=["sbx", "sb3"], help=argparse.SUPPRESS)
    p.add_argument("--launched", type=float, default=None, help=argparse.SUPPRESS)
    p.add_argument("--run-dir", default=None, help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.worker:
        args.launched = args.launched or time.time()
        return peer_worker(args)
    os.chdir(ROOT)
    os.makedirs(args.out_dir, exist_ok=True)
    results = []
    for name in [t.strip() for t in args.trainers.split(",") if t.strip()]:
        print(f"training {name} for {args.budget_s:.0f} s (load average {os.getloadavg()[0]:.2f}) ...", flush=True)
        r = run_jaxpark(args) if name == "jaxpark" else run_peer(name, args)
        print(f"  {name}: " + (r["not_measured"] if "not_measured" in r else
                               f"{r['env_steps']} env steps, {r['gradient_steps']} gradient steps in {r['wall_s']} s"),
              flush=True)
        results.append(r)
    print("evaluating ...", flush=True)
    evaluate_all(results, args)
    summary = summarize(results, args)
    print_table(summary, args)
    out = {"command": "python benchmarks/peer_trainers.py " + " ".join(argv if argv is not None else sys.argv[1:]),
           "budget_s": args.budget_s, "episodes": args.episodes, "eval_seed": args.eval_seed, "config": args.config,
           "machine": {"cpus": os.cpu_count(), "shared": True}, "summary": summary, "runs": results}
    if args.json:
        os.makedirs(os.path.dirname(args.json) or ".", exist_ok=True)
        with open(args.json, "w", encoding="utf-8") as f:
            json.dump(out, f, indent=1)
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
