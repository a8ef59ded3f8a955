"""Train an agent: ``python -m jaxpark.train [--config configs/X.yaml] [--set key=value ...] [--out DIR] [--resume]``.

With no arguments: SAC on the perpendicular scenario (``configs/sac_perpendicular.yaml``).
Writes into ``--out`` (default ``runs/<algo>_<scenario>``):

- ``config.yaml``: the resolved config;
- ``metrics.jsonl``: one line per evaluation (``step, wall_s, strict_success, loose_success,
  collision_rate, return, alpha, losses, ...``) on ``eval_episodes`` fixed fresh lots;
- ``learning_curve.png``; ``checkpoints/`` (orbax, every ``checkpoint_every`` env steps, the last
  ``keep_checkpoints`` kept); ``policy/`` (the final policy, for ``jaxpark.policies.load_policy``);
  ``policy_best/`` (the policy of the best evaluation so far, its score in ``policy.json`` as
  ``eval_strict_success``: off-policy agents, DQN above all, swing between evaluations).
  With ``policy_avg`` (SAC) ``policy/`` is the averaged actor and ``policy_online/`` the last
  online one; ``metrics.jsonl`` then also carries the online actor's ``online_strict_success``.

``--resume`` continues from the last checkpoint in ``--out``. Ctrl-C saves a checkpoint and the
policy, then exits cleanly (a second Ctrl-C aborts at once). A NaN or infinite loss stops the run
with a message and keeps the last good checkpoint untouched.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import signal
import sys
import time

DEFAULT_CONFIG = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "configs", "sac_perpendicular.yaml")


def _parser():
    p = argparse.ArgumentParser(prog="python -m jaxpark.train", description="Train a parking agent (SAC by default).")
    p.add_argument("--config", default=None, help="YAML config (default: configs/sac_perpendicular.yaml)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a config key, e.g. --set total_steps=200000 --set env.lidar_noise=0")
    p.add_argument("--out", default=None, help="output directory (default: runs/<algo>_<scenario>)")
    p.add_argument("--resume", action="store_true", help="continue from the last checkpoint in --out")
    p.add_argument("--no-progress", action="store_true", help="no progress bar (log lines instead)")
    return p


def _plot(path, rows):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    steps = [r["step"] for r in rows]
    fig, ax = plt.subplots(figsize=(7, 4))
    for key, label in (("strict_success", "strict success"), ("loose_success", "loose success"), ("collision_rate", "collision rate")):
        ax.plot(steps, [r[key] for r in rows], marker="o", ms=3, label=label)
    if rows and "curriculum_level" in rows[0]:
        ax.plot(steps, [r["curriculum_level"] for r in rows], ls="--", color="grey", label="curriculum level")
    ax.set_xlabel("env steps")
    ax.set_ylim(-0.02, 1.02)
    ax.grid(alpha=0.3)
    ax2 = ax.twinx()
    ax2.plot(steps, [r["return"] for r in rows], color="black", alpha=0.4, label="return")
    ax2.set_ylabel("eval return")
    ax.legend(loc="upper left", fontsize=8)
    ax.set_title("learning curve (deterministic policy on fresh lots)")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _best_eval(directory: str) -> float:
    """The evaluation score stored with ``OUT/policy_best`` (-1 when there is none yet)."""
    try:
        with open(os.path.join(directory, "policy.json"), encoding="utf-8") as f:
            return float(json.load(f)["eval_strict_success"])
    except (OSError, KeyError, TypeError, ValueError):
        return -1.0


def main(argv=None) -> int:
    args = _parser().parse_args(argv)
    from jaxpark.agents import TrainConfig, steps_per_iteration
    from jaxpark.config import ConfigError, load_config, to_dict

    try:
        cfg = load_config(TrainConfig, args.config or DEFAULT_CONFIG, args.set)
    except ConfigError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    out = args.out or os.path.join("runs", f"{cfg.algo}_{cfg.env.scenario}")
    os.makedirs(out, exist_ok=True)

    import jax
    import numpy as np
    import yaml
    from tqdm import tqdm

    from jaxpark.agents.sac import make_trainer, online_actor
    from jaxpark.checkpoint import Checkpointer, export_policy

    try:
        trainer = make_trainer(cfg)
    except (ValueError, TypeError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    cfg_dict = to_dict(cfg)
    with open(os.path.join(out, "config.yaml"), "w") as f:
        yaml.safe_dump(json.loads(json.dumps(cfg_dict)), f, sort_keys=False)
    ckpt = Checkpointer(os.path.join(out, "checkpoints"), cfg.keep_checkpoints)
    metrics_path = os.path.join(out, "metrics.jsonl")
    progress_path = os.path.join(out, "progress.json")

    t0 = time.perf_counter()
    key = jax.random.PRNGKey(cfg.seed)
    wall_offset = 0.0
    rows: list[dict] = []
    demos_path = os.path.join(out, "demos.npz")
    if cfg.demos.enabled and args.resume and ckpt.latest_step() is not None and os.path.exists(demos_path):
        from jaxpark.agents.demos import load_demos
        stats_path = os.path.join(out, "demos.json")
        stats = {}
        if os.path.exists(stats_path):
            with open(stats_path) as f:
                stats = json.load(f)
        trainer.demos.put(load_demos(demos_path), stats)
        print(f"demonstrations: reusing {demos_path}", flush=True)
    elif cfg.demos.enabled:
        from jaxpark.agents.demos import save_demos
        plan_bar = tqdm(total=cfg.demos.n_lots, unit="lot", desc="Hybrid A* demonstrations", dynamic_ncols=True,
                        disable=args.no_progress)
        try:
            demos, demo_stats = trainer.demos(lambda done, total: plan_bar.update(done - plan_bar.n))
        except RuntimeError as e:
            print(f"error: {e}", file=sys.stderr)
            return 2
        finally:
            plan_bar.close()
        print("demonstrations: " + ", ".join(f"{k} {v:.4g}" if isinstance(v, float) else f"{k} {v}"
                                             for k, v in demo_stats.items()), flush=True)
        with open(os.path.join(out, "demos.json"), "w") as f:
            json.dump(demo_stats, f, indent=1)
        save_demos(demos_path, demos)
    if args.resume and ckpt.latest_step() is not None:
        like = jax.eval_shape(trainer.init, key)
        ts = ckpt.restore(like)
        if os.path.exists(progress_path):
            with open(progress_path) as f:
                wall_offset = json.load(f).get("wall_s", 0.0)
        if os.path.exists(metrics_path):
            with open(metrics_path) as f:
                rows = [json.loads(l) for l in f if l.strip()]
            rows = [r for r in rows if r["step"] <= int(ts.step)]
            with open(metrics_path, "w") as f:
                f.writelines(json.dumps(r) + "\n" for r in rows)
        print(f"resumed from {ckpt.directory} at step {int(ts.step)}", flush=True)
    else:
        if args.resume:
            print(f"no checkpoint in {ckpt.directory}; starting afresh", flush=True)
        ts = trainer.init(key)
        open(metrics_path, "w").close()
        if trainer.pretrain is not None and cfg.demos.pretrain_steps > 0:
            t_pre = time.perf_counter()
            ts, pre = trainer.pretrain(ts, cfg.demos.pretrain_steps)
            jax.block_until_ready(ts)
            print(f"pretrained on the demonstrations: {cfg.demos.pretrain_steps} gradient steps in "
                  f"{time.perf_counter() - t_pre:.1f} s ({', '.join(f'{k} {float(v):.3g}' for k, v in pre.items())})",
                  flush=True)

    stop = {"flag": False}

    def on_sigint(signum, frame):
        if stop["flag"]:
            raise KeyboardInterrupt
        stop["flag"] = True
        print("\ninterrupt: saving after this chunk (Ctrl-C again to abort)", file=sys.stderr, flush=True)

    old_handler = signal.signal(signal.SIGINT, on_sigint)
    wall = lambda: wall_offset + time.perf_counter() - t0
    eval_key = jax.random.PRNGKey(cfg.seed + 1_000_003)
    chunk_steps = trainer.iters_per_chunk * steps_per_iteration(cfg)

    def save(ts):
        if ckpt.latest_step() != int(ts.step):   # the final save may fall on a checkpoint_every step
            ckpt.save(int(ts.step), ts)
        with open(progress_path, "w") as f:
            json.dump({"step": int(ts.step), "wall_s": wall()}, f)

    def export(ts, name="policy", params=None, config=None, **extra):
        """Writes ``OUT/name``: the exported actor of ``ts`` unless ``params`` is given."""
        params = trainer.algo.export(ts.agent) if params is None else params
        return export_policy(os.path.join(out, name), cfg.algo, cfg_dict if config is None else config, params,
                             {"step": int(ts.step), "wall_s": round(wall(), 1), **extra})

    best = {"strict": _best_eval(os.path.join(out, "policy_best")) if args.resume else -1.0}

    def evaluate(ts, metrics):
        ev = {k: float(v) for k, v in trainer.evaluate(trainer.algo.export(ts.agent), eval_key).items()}
        if cfg.policy_avg > 0:
            online = trainer.evaluate(online_actor(ts.agent), eval_key)
            ev.update({f"online_{k}": float(online[k]) for k in ("strict_success", "collision_rate")})
        stats = {k: float(v) for k, v in ts.stats.items()}
        row = {"step": int(ts.step), "wall_s": round(wall(), 1), **ev,
               "alpha": float(metrics.get("alpha", math.nan)),
               "losses": {k: float(v) for k, v in metrics.items() if k.endswith("loss")},
               "curriculum_level": float(ts.level),
               "train_success": stats["success"] / max(stats["episodes"], 1.0),
               "train_generator_success": stats["gen_success"] / max(stats["gen_episodes"], 1.0)}
        rows.append(row)
        with open(metrics_path, "a") as f:
            f.write(json.dumps(row) + "\n")
        _plot(os.path.join(out, "learning_curve.png"), rows)
        if row["strict_success"] > best["strict"]:
            best["strict"] = row["strict_success"]
            export(ts, "policy_best", eval_strict_success=row["strict_success"])
        return row

    last_eval = int(ts.step) // cfg.eval_every
    last_ckpt = int(ts.step) // cfg.checkpoint_every
    bar = tqdm(total=cfg.total_steps, initial=int(ts.step), unit="step", unit_scale=True, dynamic_ncols=True,
               disable=args.no_progress, desc=f"{cfg.algo}/{cfg.env.scenario}")
    prev_stats = {k: float(v) for k, v in ts.stats.items()}
    status = 0
    metrics = {}
    try:
        while int(ts.step) < cfg.total_steps and not stop["flag"]:
            if cfg.time_limit_s > 0 and wall() >= cfg.time_limit_s:
                tqdm.write(f"time limit of {cfg.time_limit_s:.0f} s reached at env step {int(ts.step)}")
                if not rows or rows[-1]["step"] != int(ts.step):
                    evaluate(ts, metrics)
                break
            compile_note = int(ts.step) == 0 or not metrics
            t_chunk = time.perf_counter()
            new_ts, metrics = trainer.train_chunk(ts, trainer.iters_per_chunk)
            metrics = {k: float(v) for k, v in jax.device_get(metrics).items()}
            bad = [k for k, v in metrics.items() if not math.isfinite(v)]
            if bad:
                print(f"\nerror: non-finite {', '.join(bad)} at env step {int(new_ts.step)}; stopping. "
                      f"The last good checkpoint (step {ckpt.latest_step()}) is kept in {ckpt.directory}.",
                      file=sys.stderr, flush=True)
                status = 3
                break
            ts = new_ts
            stats = {k: float(v) for k, v in ts.stats.items()}
            d_ep = stats["episodes"] - prev_stats["episodes"]
            d_gen = stats["gen_episodes"] - prev_stats["gen_episodes"]
            train_succ = (stats["success"] - prev_stats["success"]) / max(d_ep, 1.0)
            gen_succ = (stats["gen_success"] - prev_stats["gen_success"]) / max(d_gen, 1.0)
            prev_stats = stats
            bar.update(int(ts.step) - bar.n)
            post = {"succ": f"{train_succ:.2f}", "gen_succ": f"{gen_succ:.2f}", "level": f"{float(ts.level):.2f}",
                    "alpha": f"{metrics.get('alpha', 0):.3g}"}
            if rows:
                post["eval_strict"] = f"{rows[-1]['strict_success']:.2f}"
            bar.set_postfix(post, refresh=False)
            if args.no_progress:
                print(f"step {int(ts.step)} wall {wall():.0f}s chunk {time.perf_counter() - t_chunk:.1f}s"
                      f"{' (incl. compile)' if compile_note else ''} {post}", flush=True)
            if int(ts.step) // cfg.eval_every > last_eval or int(ts.step) >= cfg.total_steps:
                last_eval = int(ts.step) // cfg.eval_every
                row = evaluate(ts, metrics)
                tqdm.write(f"eval @ {row['step']}: strict {row['strict_success']:.3f} loose {row['loose_success']:.3f} "
                           f"collision {row['collision_rate']:.3f} return {row['return']:.1f} level {row['curriculum_level']:.2f} "
                           f"wall {row['wall_s']:.0f}s")
            if int(ts.step) // cfg.checkpoint_every > last_ckpt:
                last_ckpt = int(ts.step) // cfg.checkpoint_every
                save(ts)
    except KeyboardInterrupt:
        print("\naborted without saving", file=sys.stderr)
        bar.close()
        return 130
    finally:
        signal.signal(signal.SIGINT, old_handler)
    bar.close()
    if status == 0:
        save(ts)
        path = export(ts)
        if cfg.policy_avg > 0:
            export(ts, "policy_online", params=online_actor(ts.agent), config={**cfg_dict, "policy_avg": 0.0}, online=True)
        done = "interrupted" if stop["flag"] else "finished"
        print(f"{done} at env step {int(ts.step)} after {wall():.0f} s; checkpoint in {ckpt.directory}; policy in {path}", flush=True)
    ckpt.close()
    return status


if __name__ == "__main__":
    sys.exit(main())
