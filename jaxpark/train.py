"""Train an agent: ``python -m jaxpark.train [--config configs/X.yaml] [--set key=value ...] [--out DIR] [--resume]``.

With no arguments: SAC on the perpendicular scenario (``configs/sac_perpendicular.yaml``).
``--help`` lists every config key with its meaning and default. Writes into ``--out`` (default
``runs/<algo>_<scenario>``):

- ``config.yaml``: the resolved config;
- ``metrics.jsonl``: one line per evaluation (``step, wall_s, strict_success, loose_success,
  collision_rate, return, alpha, losses, ...``) on ``eval_episodes`` fixed fresh lots;
- ``learning_curve.png`` (:func:`jaxpark.render.plot_learning_curves`); ``checkpoints/`` (orbax,
  every ``checkpoint_every`` env steps, the last ``keep_checkpoints`` kept); ``policy/`` (the
  final policy, for ``jaxpark.policies.load_policy``); ``policy_best/`` (the policy of the best
  evaluation so far, its score in ``policy.json`` as ``eval_strict_success``: off-policy agents,
  DQN above all, swing between evaluations); ``demos.npz`` / ``demos.json`` with demonstrations.
  An algorithm's variants (SAC with ``sac.policy_avg``: the online actor beside the averaged
  one that ``policy/`` holds) are evaluated too (``online_strict_success``) and exported as
  ``policy_online/``.

Training stops at ``total_steps`` env steps. ``--resume`` continues from the last checkpoint in
``--out``. Ctrl-C saves a checkpoint and the policy, then exits cleanly (a second Ctrl-C aborts
at once). A NaN or infinite loss stops the run with a message and keeps the last good
checkpoint untouched.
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
    from jaxpark.agents.config import TrainConfig
    from jaxpark.config import format_keys

    p = argparse.ArgumentParser(
        prog="python -m jaxpark.train", description="Train a parking agent (SAC by default).",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="config keys (KEY = DEFAULT, then its meaning; a config file and --set KEY=VALUE override them;\n"
               "the sac.* keys are read with algo sac, the dqn.* keys with algo dqn / ddqn):\n"
               + format_keys(TrainConfig))
    p.add_argument("--config", default=None, help="YAML config (default: configs/sac_perpendicular.yaml)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a config key, e.g. --set total_steps=200000 --set env.lidar_noise=0")
    p.add_argument("--out", default=None, help="output directory (default: runs/<algo>_<scenario>)")
    p.add_argument("--resume", action="store_true", help="continue from the last checkpoint in --out")
    p.add_argument("--no-progress", action="store_true", help="no progress bar (log lines instead)")
    return p


def _read_json(path: str, default):
    try:
        with open(path, encoding="utf-8") as f:
            return json.load(f)
    except (OSError, ValueError):
        return default


def _best_eval(directory: str) -> float:
    """The evaluation score stored with ``OUT/policy_best`` (-1 when there is none yet)."""
    try:
        return float(_read_json(os.path.join(directory, "policy.json"), {})["eval_strict_success"])
    except (KeyError, TypeError, ValueError):
        return -1.0


@dataclasses.dataclass
class Run:
    """One training run's output folder and bookkeeping (what the driver's steps share)."""

    cfg: object
    out: str
    trainer: object = None
    ckpt: object = None
    rows: list = dataclasses.field(default_factory=list)
    best: float = -1.0
    wall_offset: float = 0.0
    t0: float = dataclasses.field(default_factory=time.perf_counter)

    def path(self, *names) -> str:
        return os.path.join(self.out, *names)

    def wall(self) -> float:
        return self.wall_offset + time.perf_counter() - self.t0


def prepare_demos(run: Run, resume: bool, no_progress: bool):
    """The run's demonstrations (None without ``demos.enabled``): reused from ``OUT/demos.npz``
    on a resume, else planned (with a progress bar) and saved there."""
    from jaxpark.agents import demos as dm

    cfg = run.cfg
    if not cfg.demos.enabled:
        return None
    if resume and run.ckpt.latest_step() is not None and os.path.exists(run.path("demos.npz")):
        print(f"demonstrations: reusing {run.path('demos.npz')}", flush=True)
        return dm.load_demos(run.path("demos.npz"))
    from tqdm import tqdm
    bar = tqdm(total=cfg.demos.n_lots, unit="lot", desc="Hybrid A* demonstrations", dynamic_ncols=True,
               disable=no_progress)
    try:
        demos, stats = dm.plan_demos(cfg, lambda done, total: bar.update(done - bar.n))
    finally:
        bar.close()
    print("demonstrations: " + ", ".join(f"{k} {v:.4g}" if isinstance(v, float) else f"{k} {v}"
                                         for k, v in stats.items()), flush=True)
    with open(run.path("demos.json"), "w") as f:
        json.dump(stats, f, indent=1)
    dm.save_demos(run.path("demos.npz"), demos)
    return demos


def init_or_resume(run: Run, key, demos, resume: bool):
    """The training state: restored from the last checkpoint (``--resume``; the metrics cut back to
    it), else fresh and pretrained on the demonstrations."""
    import jax

    trainer, cfg = run.trainer, run.cfg
    metrics_path = run.path("metrics.jsonl")
    if resume and run.ckpt.latest_step() is not None:
        ts = run.ckpt.restore(jax.eval_shape(lambda k: trainer.init(k, demos), key))
        run.wall_offset = _read_json(run.path("progress.json"), {}).get("wall_s", 0.0)
        if os.path.exists(metrics_path):
            with open(metrics_path) as f:
                run.rows = [r for r in (json.loads(l) for l in f if l.strip()) if r["step"] <= int(ts.step)]
        with open(metrics_path, "w") as f:
            f.writelines(json.dumps(r) + "\n" for r in run.rows)
        run.best = _best_eval(run.path("policy_best"))
        print(f"resumed from {run.ckpt.directory} at step {int(ts.step)}", flush=True)
        return ts
    if resume:
        print(f"no checkpoint in {run.ckpt.directory}; starting afresh", flush=True)
    ts = trainer.init(key, demos)
    open(metrics_path, "w").close()
    if ts.demos is not None and cfg.demos.pretrain_steps > 0:
        t = time.perf_counter()
        ts, pre = trainer.pretrain(ts, cfg.demos.pretrain_steps)
        jax.block_until_ready(ts)
        print(f"pretrained on the demonstrations: {cfg.demos.pretrain_steps} gradient steps in "
              f"{time.perf_counter() - t:.1f} s ({', '.join(f'{k} {float(v):.3g}' for k, v in pre.items())})",
              flush=True)
    return ts


def export(run: Run, ts, name: str = "policy", params=None, config=None, **extra) -> str:
    """Writes ``OUT/name``: the exported policy of ``ts`` unless ``params`` is given."""
    from jaxpark.checkpoint import export_policy
    from jaxpark.config import to_dict

    params = run.trainer.algo.export(ts.agent) if params is None else params
    return export_policy(run.path(name), run.cfg.algo, to_dict(config or run.cfg), params,
                         {"step": int(ts.step), "wall_s": round(run.wall(), 1), **extra})


def _variant_config(cfg, name: str):
    """The config recorded with a variant's export (the online actor of an averaged SAC: no averaging)."""
    if name == "online" and cfg.sac is not None:
        return dataclasses.replace(cfg, sac=dataclasses.replace(cfg.sac, policy_avg=0.0))
    return cfg


def evaluate(run: Run, ts, metrics: dict, eval_key) -> dict:
    """Evaluates ``ts`` (and its variants) on the fixed fresh lots, appends the row to
    ``metrics.jsonl``, redraws the learning curve and keeps ``policy_best`` up to date."""
    from jaxpark.render import plot_learning_curves

    trainer = run.trainer
    ev = {k: float(v) for k, v in trainer.evaluate(trainer.algo.export(ts.agent), eval_key).items()}
    for name, params in trainer.algo.variants(ts.agent).items():
        other = trainer.evaluate(params, eval_key)
        ev.update({f"{name}_{k}": float(other[k]) for k in ("strict_success", "collision_rate")})
    stats = {k: float(v) for k, v in ts.stats.items()}
    row = {"step": int(ts.step), "wall_s": round(run.wall(), 1), **ev,
           "alpha": float(metrics.get("alpha", math.nan)),
           "losses": {k: float(v) for k, v in metrics.items() if k.endswith("loss")},
           "curriculum_level": float(ts.level),
           "train_success": stats["success"] / max(stats["episodes"], 1.0),
           "train_generator_success": stats["gen_success"] / max(stats["gen_episodes"], 1.0)}
    run.rows.append(row)
    with open(run.path("metrics.jsonl"), "a") as f:
        f.write(json.dumps(row) + "\n")
    plot_learning_curves([run.path("metrics.jsonl")], run.path("learning_curve.png"), labels=[run.cfg.algo])
    if row["strict_success"] > run.best:
        run.best = row["strict_success"]
        export(run, ts, "policy_best", eval_strict_success=row["strict_success"])
    return row


def save(run: Run, ts) -> None:
    if run.ckpt.latest_step() != int(ts.step):   # the final save may fall on a checkpoint_every step
        run.ckpt.save(int(ts.step), ts)
    with open(run.path("progress.json"), "w") as f:
        json.dump({"step": int(ts.step), "wall_s": run.wall()}, f)


def train_loop(run: Run, ts, no_progress: bool):
    """Chunks until ``total_steps`` or Ctrl-C, evaluating every ``eval_every`` and checkpointing
    every ``checkpoint_every`` env steps. ``(ts, status, interrupted)``: status 3 on a non-finite
    loss (``ts`` then the last good state), 130 on a second Ctrl-C."""
    import jax
    from tqdm import tqdm

    cfg, trainer = run.cfg, run.trainer
    stop = {"flag": False}

    def on_sigint(signum, frame):
        if stop["flag"]:
            raise KeyboardInterrupt
        stop["flag"] = True
        print("\ninterrupt: saving after this chunk (Ctrl-C again to abort)", file=sys.stderr, flush=True)

    old_handler = signal.signal(signal.SIGINT, on_sigint)
    eval_key = jax.random.PRNGKey(cfg.seed + 1_000_003)
    last_eval, last_ckpt = int(ts.step) // cfg.eval_every, int(ts.step) // cfg.checkpoint_every
    bar = tqdm(total=cfg.total_steps, initial=int(ts.step), unit="step", unit_scale=True, dynamic_ncols=True,
               disable=no_progress, desc=f"{cfg.algo}/{cfg.env.scenario}")
    prev = {k: float(v) for k, v in ts.stats.items()}
    metrics: dict = {}
    try:
        while int(ts.step) < cfg.total_steps and not stop["flag"]:
            first, t_chunk = not metrics, time.perf_counter()
            new_ts, metrics = trainer.train_chunk(ts, trainer.iters_per_chunk)
            metrics = {k: float(v) for k, v in jax.device_get(metrics).items()}
            bad = [k for k, v in metrics.items() if not math.isfinite(v)]
            if bad:
                print(f"\nerror: non-finite {', '.join(bad)} at env step {int(new_ts.step)}; stopping. "
                      f"The last good checkpoint (step {run.ckpt.latest_step()}) is kept in {run.ckpt.directory}.",
                      file=sys.stderr, flush=True)
                return ts, 3, False
            ts = new_ts
            stats = {k: float(v) for k, v in ts.stats.items()}
            rate = lambda a, n: (stats[a] - prev[a]) / max(stats[n] - prev[n], 1.0)
            post = {"succ": f"{rate('success', 'episodes'):.2f}", "gen_succ": f"{rate('gen_success', 'gen_episodes'):.2f}",
                    "level": f"{float(ts.level):.2f}", "alpha": f"{metrics.get('alpha', 0):.3g}"}
            prev = stats
            if run.rows:
                post["eval_strict"] = f"{run.rows[-1]['strict_success']:.2f}"
            bar.update(int(ts.step) - bar.n)
            bar.set_postfix(post, refresh=False)
            if no_progress:
                print(f"step {int(ts.step)} wall {run.wall():.0f}s chunk {time.perf_counter() - t_chunk:.1f}s"
                      f"{' (incl. compile)' if first else ''} {post}", flush=True)
            if int(ts.step) // cfg.eval_every > last_eval or int(ts.step) >= cfg.total_steps:
                last_eval = int(ts.step) // cfg.eval_every
                row = evaluate(run, ts, metrics, eval_key)
                tqdm.write(f"eval @ {row['step']}: strict {row['strict_success']:.3f} loose {row['loose_success']:.3f} "
                           f"collision {row['collision_rate']:.3f} return {row['return']:.1f} "
                           f"level {row['curriculum_level']:.2f} wall {row['wall_s']:.0f}s")
            if int(ts.step) // cfg.checkpoint_every > last_ckpt:
                last_ckpt = int(ts.step) // cfg.checkpoint_every
                save(run, ts)
    except KeyboardInterrupt:
        print("\naborted without saving", file=sys.stderr)
        return ts, 130, True
    finally:
        signal.signal(signal.SIGINT, old_handler)
        bar.close()
    return ts, 0, stop["flag"]


def finish(run: Run, ts, interrupted: bool) -> None:
    """The last checkpoint and the exported policy (and its variants)."""
    save(run, ts)
    path = export(run, ts)
    for name, params in run.trainer.algo.variants(ts.agent).items():
        export(run, ts, f"policy_{name}", params=params, config=_variant_config(run.cfg, name), **{name: True})
    print(f"{'interrupted' if interrupted else 'finished'} at env step {int(ts.step)} after {run.wall():.0f} s; "
          f"checkpoint in {run.ckpt.directory}; policy in {path}", flush=True)


def main(argv=None) -> int:
    args = _parser().parse_args(argv)
    from jaxpark.agents.config import TrainConfig
    from jaxpark.config import ConfigError, load_config, to_dict

    try:
        cfg = load_config(TrainConfig, args.config or DEFAULT_CONFIG, args.set)
    except ConfigError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    run = Run(cfg=cfg, out=args.out or os.path.join("runs", f"{cfg.algo}_{cfg.env.scenario}"))
    os.makedirs(run.out, exist_ok=True)

    import jax
    import yaml

    from jaxpark.agents.trainer import make_trainer
    from jaxpark.checkpoint import Checkpointer

    try:
        run.trainer = make_trainer(cfg)
    except (ValueError, TypeError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    with open(run.path("config.yaml"), "w") as f:
        yaml.safe_dump(json.loads(json.dumps(to_dict(cfg))), f, sort_keys=False)
    run.ckpt = Checkpointer(run.path("checkpoints"), cfg.keep_checkpoints)
    try:
        demos = prepare_demos(run, args.resume, args.no_progress)
    except RuntimeError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    ts = init_or_resume(run, jax.random.PRNGKey(cfg.seed), demos, args.resume)
    ts, status, interrupted = train_loop(run, ts, args.no_progress)
    if status == 0:
        finish(run, ts, interrupted)
    run.ckpt.close()
    return status


if __name__ == "__main__":
    sys.exit(main())
