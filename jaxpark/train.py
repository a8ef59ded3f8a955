"""Train an agent: ``python -m jaxpark.train [--config configs/X.yaml] [--set key=value ...] [--out DIR] [--resume]``.

With no arguments: SAC on the perpendicular scenario (``configs/sac_perpendicular.yaml``).
``--help`` lists every config key with its meaning and default. Writes into ``--out`` (default
``runs/<algo>_<scenario>``):

- ``config.yaml``: the resolved config (what ``--resume`` continues);
- ``metrics.jsonl``: one line per evaluation (``step, wall_s, strict_success, loose_success,
  collision_rate, return, alpha, losses, ...``) on ``eval_episodes`` fixed fresh lots;
- ``learning_curve.png`` (:func:`jaxpark.render.plot_learning_curves`); ``checkpoints/`` (every
  ``checkpoint_every`` env steps, the last ``keep_checkpoints`` kept, see
  :class:`jaxpark.checkpoint.Checkpointer`); ``policy/`` (the final policy, for
  ``jaxpark.policies.load_policy``); ``policy_best/`` (the policy of the best evaluation so far,
  its score in ``policy.json`` as ``eval_strict_success``: off-policy agents, DQN above all,
  swing between evaluations); ``demos.npz`` / ``demos.json`` with demonstrations.
  An algorithm's variants (SAC with ``sac.policy_avg``: the online actor beside the averaged
  one that ``policy/`` holds) are evaluated too (``online_strict_success``) and exported as
  ``policy_online/``.

Every file is written whole or not at all (:mod:`jaxpark.fileio`; a checkpoint is a folder
renamed into place once complete, with a manifest of its files), so a run killed at any moment
(``kill -9``, a power cut after the data reached the disk) resumes.

Training stops at ``total_steps`` env steps. ``--resume`` continues the run in ``--out``: its
recorded ``OUT/config.yaml`` (``--config`` may be left out; a ``--config`` or ``--set`` that
differs from it is refused, naming the keys, except ``total_steps``, which may change to train
longer or stop sooner, and ``devices``, which moves the run to another number of devices), from its newest checkpoint that restores (a damaged one is skipped with
one line saying which file is wrong, and moved aside to ``STEP.corrupt``); training is
deterministic, so the metrics continue exactly as an uninterrupted run's. The demonstrations are
reused from ``OUT/demos.npz`` only when they were made for this config (a hash of its env,
demonstration and action keys is stored with them); otherwise they are planned again. A new run
into an ``--out`` that holds checkpoints is refused (``--resume`` it, or use another ``--out``).

Devices and processes (:mod:`jaxpark.sharding`; README "Many devices"): the lots and batches are
split over ``devices`` devices per process (0: all that divide ``num_envs``, ``batch_size`` and
``eval_episodes``), which the first line names. ``--coordinator HOST:PORT --num-processes N
--process-id I`` (or ``$JAX_COORDINATOR_ADDRESS``, ``$JAX_NUM_PROCESSES``, ``$JAX_PROCESS_ID``)
start ``jax.distributed`` first; process 0 alone prints and writes, every process reads ``--out``
on a resume.

Every config value is checked before any work and before ``--out`` is created (one line naming
the file and the key). A checkpoint that cannot be saved (a full disk) is a warning: training
goes on from memory and the next checkpoint tries again; after ``MAX_FAILED_SAVES`` failures
in a row the run stops (exit 4) and keeps its last good checkpoint, which is never deleted
before a newer one is complete. A NaN or infinite loss stops the run (exit 3) and keeps the last
good checkpoint. Ctrl-C (or SIGTERM) at any moment stops at the next safe point (after the
current lot of the demonstrations, the pretraining, or the current chunk), saves what there is
(the demonstrations, a checkpoint, the policy) and exits with one line; a second Ctrl-C aborts at
once (exit 130). Exit status: 0 done (or stopped by Ctrl-C and saved), 2 bad input, 3 non-finite
loss, 4 cannot save, 130 interrupted before anything could be saved or aborted.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import shutil
import signal
import sys
import time

DEFAULT_CONFIG = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "configs", "sac_perpendicular.yaml")

EXIT_BAD_INPUT = 2
EXIT_NON_FINITE = 3
EXIT_CANNOT_SAVE = 4
EXIT_INTERRUPTED = 130
#: Config keys a ``--resume`` may change: where the run stops, and how many devices it is split
#: over (neither changes a step of training, up to the order of float sums across devices).
SAFE_RESUME_KEYS = ("total_steps", "devices")
#: Checkpoints in a row that may fail to save before the run stops.
MAX_FAILED_SAVES = 3


def _parser():
    from jaxpark.agents.config import TrainConfig
    from jaxpark.config import format_keys

    p = argparse.ArgumentParser(
        prog="python -m jaxpark.train", description="Train a parking agent (SAC by default).",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="config keys (KEY = DEFAULT, then its meaning; a config file and --set KEY=VALUE override them;\n"
               "the sac.* keys are read with algo sac, the dqn.* keys with algo dqn / ddqn):\n"
               + format_keys(TrainConfig))
    p.add_argument("--config", default=None, help="YAML config (default: configs/sac_perpendicular.yaml; "
                                                  "with --resume: the run's recorded OUT/config.yaml)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a config key, e.g. --set total_steps=200000 --set env.lidar_noise=0 "
                        "(on a --resume only total_steps and devices may change)")
    p.add_argument("--out", default=None, help="output directory (default: runs/<algo>_<scenario>)")
    p.add_argument("--resume", action="store_true",
                   help="continue the run in --out from its newest checkpoint that restores")
    p.add_argument("--no-progress", action="store_true", help="no progress bar (log lines instead)")
    g = p.add_argument_group("several processes (jax.distributed; see README 'Many devices')")
    g.add_argument("--coordinator", default=None, metavar="HOST:PORT",
                   help="address of process 0's coordinator (default: $JAX_COORDINATOR_ADDRESS; none: one process)")
    g.add_argument("--num-processes", type=int, default=None, metavar="N",
                   help="processes in the run (default: $JAX_NUM_PROCESSES)")
    g.add_argument("--process-id", type=int, default=None, metavar="I",
                   help="this process, 0 ... N-1; process 0 writes the run's files (default: $JAX_PROCESS_ID)")
    return p


class Refused(Exception):
    """Bad input, found before any work: ``str(e)`` is the one-line message."""


class Interrupted(Exception):
    """Ctrl-C was pressed; raised at the next safe point before the training loop."""


class _Stop:
    """The SIGINT / SIGTERM handler: the first signal asks the run to stop at the next safe point,
    a second one aborts at once (``KeyboardInterrupt``)."""

    def __init__(self):
        self.flag = False
        self.phase = "starting"

    def __call__(self, signum, frame):
        if self.flag:
            raise KeyboardInterrupt
        self.flag = True
        print(f"\ninterrupt: stopping after {self.phase} and saving what there is (Ctrl-C again to abort at once)",
              file=sys.stderr, flush=True)

    def check(self):
        if self.flag:
            raise Interrupted(self.phase)


@dataclasses.dataclass
class Run:
    """One training run's output folder and bookkeeping (what the driver's steps share)."""

    cfg: object
    out: str
    stop: _Stop = dataclasses.field(default_factory=_Stop)
    trainer: object = None
    ckpt: object = None
    rows: list = dataclasses.field(default_factory=list)
    best: float = -1.0
    wall_offset: float = 0.0
    last_good: int | None = None      # step of the newest checkpoint known to be whole
    failed_saves: list = dataclasses.field(default_factory=list)   # steps whose save failed, in a row
    demos_saved: bool = False
    main: bool = True             # this process writes the files (process 0 of a multi-process run)
    t0: float = dataclasses.field(default_factory=time.perf_counter)

    def path(self, *names) -> str:
        return os.path.join(self.out, *names)

    def wall(self) -> float:
        return self.wall_offset + time.perf_counter() - self.t0

    def last_good_text(self) -> str:
        if self.last_good is None:
            return "there is no checkpoint yet"
        return f"the last good checkpoint is step {self.last_good} in {self.ckpt.directory}"


def _warn(message: str) -> None:
    print(f"warning: {message}", file=sys.stderr, flush=True)


# ---------------------------------------------------------------------------------------------
# Up front: the config (a resume's recorded one), its values, the output directory.

def _flat(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(_flat(v, f"{prefix}{k}."))
        else:
            out[prefix + k] = v
    return out


def config_changes(recorded, given) -> list[str]:
    """``["key (recorded A, given B)", ...]`` for each dotted key where two configs differ."""
    from jaxpark.config import to_dict

    a, b = _flat(to_dict(recorded)), _flat(to_dict(given))
    show = lambda v: "unset" if v is _MISSING else json.dumps(v)
    return [f"{k} ({show(a.get(k, _MISSING))} recorded, {show(b.get(k, _MISSING))} given)"
            for k in sorted(set(a) | set(b)) if a.get(k, _MISSING) != b.get(k, _MISSING)]


_MISSING = object()


def resolve_config(args):
    """``(cfg, where, out)``: the config of the run (on a resume: the recorded one, with the
    allowed changes), the text that names where it came from, the output directory. Raises
    :class:`Refused`."""
    from jaxpark.agents.config import TrainConfig
    from jaxpark.config import ConfigError, apply_overrides, load_config

    sets = " ".join(f"--set {s}" for s in args.set)
    try:
        out = args.out
        recorded_path = None
        if args.resume:
            if out is None:
                out = _default_out(load_config(TrainConfig, args.config or DEFAULT_CONFIG, args.set))
            if os.path.isfile(os.path.join(out, "config.yaml")):
                recorded_path = os.path.join(out, "config.yaml")
        if recorded_path is None:
            where = args.config or DEFAULT_CONFIG
            cfg = load_config(TrainConfig, where, args.set)
            return cfg, where + (f" with {sets}" if sets else ""), out or _default_out(cfg)
        try:
            recorded = load_config(TrainConfig, recorded_path)
        except ConfigError as e:
            raise Refused(f"--resume: the run's recorded config is unreadable: {e}") from None
        if args.config is not None:
            cfg = load_config(TrainConfig, args.config, args.set)
            given = f"--config {args.config}" + (f" {sets}" if sets else "")
        else:
            cfg = apply_overrides(recorded, args.set)
            given = sets
    except ConfigError as e:
        raise Refused(str(e)) from None
    changes = [c for c in config_changes(recorded, cfg) if c.split(" ", 1)[0] not in SAFE_RESUME_KEYS]
    if changes:
        raise Refused(f"--resume: {given} differs from the run's recorded {recorded_path} in {'; '.join(changes)}. "
                      f"Resume without --config (only {', '.join(SAFE_RESUME_KEYS)} may change), "
                      f"or train the other config into another --out")
    return cfg, recorded_path + (f" with {sets}" if sets else ""), out


def _default_out(cfg) -> str:
    return os.path.join("runs", f"{cfg.algo}_{cfg.env.scenario}")


def check_config(cfg, where: str) -> None:
    """Every impossible value of ``cfg`` (the first named, with a count of the others) as
    :class:`Refused` naming ``where``."""
    from jaxpark.agents.config import train_config_problems
    from jaxpark.env import make_params

    bad = train_config_problems(cfg)
    if not bad:
        try:
            make_params(cfg.env)
        except (ValueError, TypeError) as e:
            bad = [str(e)]
    if bad:
        more = f" (and {len(bad) - 1} more: {'; '.join(bad[1:])})" if len(bad) > 1 else ""
        raise Refused(f"{where}: {bad[0]}{more}")


#: What a run writes into its output directory (the names whose temporaries a new start removes).
OUTPUTS = ("config.yaml", "metrics.jsonl", "learning_curve.png", "demos.npz", "demos.json", "policy")


def _remove_stale_temporaries(out: str) -> None:
    """Removes what killed writers left in ``out`` (``.NAME.*.tmp`` files of :mod:`jaxpark.fileio`,
    ``.policy*.tmp-PID`` folders of an export) and puts back a policy folder that a kill caught
    between the two renames of its export."""
    from jaxpark.checkpoint import recover_dir

    for name in os.listdir(out):
        path = os.path.join(out, name)
        if not (name.startswith(".") and name[1:].startswith(OUTPUTS)):
            continue
        if name.endswith(".old"):
            recover_dir(os.path.join(out, name[1:-len(".old")]))
        elif name.endswith(".tmp") or ".tmp-" in name:
            if os.path.isdir(path):
                shutil.rmtree(path, ignore_errors=True)
            else:
                try:
                    os.unlink(path)
                except OSError:
                    pass


def open_run(args, cfg, out: str) -> Run:
    """Creates (or reopens) the output directory and its checkpointer and records the config;
    :class:`Refused` on what stops a run before it starts."""
    import yaml

    from jaxpark.checkpoint import CheckpointError, Checkpointer, list_steps
    from jaxpark.config import to_dict
    from jaxpark.fileio import WriteError, write_text

    steps = list_steps(os.path.join(out, "checkpoints"))
    if not args.resume and steps:
        raise Refused(f"{out} already holds a run (checkpoints up to step {steps[-1]}): add --resume to continue it, "
                      f"or give another --out")
    try:
        os.makedirs(out, exist_ok=True)
    except OSError as e:
        raise Refused(f"cannot create the output directory {out}: {e.strerror or e}") from None
    from jaxpark.sharding import is_main_process

    run = Run(cfg=cfg, out=out, main=is_main_process())
    try:
        run.ckpt = Checkpointer(run.path("checkpoints"), cfg.keep_checkpoints, read_only=not run.main)
        if run.main:
            _remove_stale_temporaries(out)
            write_text(run.path("config.yaml"), yaml.safe_dump(json.loads(json.dumps(to_dict(cfg))), sort_keys=False))
    except (CheckpointError, WriteError) as e:
        raise Refused(str(e)) from None
    return run


# ---------------------------------------------------------------------------------------------
# The run.

def prepare_demos(run: Run, resume: bool, no_progress: bool):
    """The run's demonstrations (None without ``demos.enabled``): on a resume reused from
    ``OUT/demos.npz`` when they were made for this config, else planned (with a progress bar;
    Ctrl-C stops after the current lot) and saved there."""
    from jaxpark.agents import demos as dm
    from jaxpark.fileio import WriteError, write_json

    cfg = run.cfg
    if not cfg.demos.enabled:
        return None
    binding = dm.demos_binding(cfg)
    path = run.path("demos.npz")
    if resume and os.path.exists(path):
        try:
            demos = dm.load_demos(path, binding)
        except ValueError as e:
            print(f"demonstrations: {e}; planning them again", flush=True)
        else:
            print(f"demonstrations: reusing {path}", flush=True)
            run.demos_saved = True
            return demos
    from tqdm import tqdm
    bar = tqdm(total=cfg.demos.n_lots, unit="lot", desc="Hybrid A* demonstrations", dynamic_ncols=True,
               disable=no_progress)

    def progress(done, total):
        bar.update(done - bar.n)
        run.stop.phase = f"lot {done} of {total} of the demonstrations"
        run.stop.check()

    run.stop.phase = "planning the demonstrations"
    try:
        demos, stats = dm.plan_demos(cfg, progress)
    finally:
        bar.close()
    print("demonstrations: " + ", ".join(f"{k} {v:.4g}" if isinstance(v, float) else f"{k} {v}"
                                         for k, v in stats.items()), flush=True)
    if not run.main:
        return demos
    try:
        dm.save_demos(path, demos, binding)
        write_json(run.path("demos.json"), stats)
        run.demos_saved = True
    except WriteError as e:
        _warn(f"{e}; the checkpoints hold the demonstrations, a --resume without this file plans them again")
    return demos


def _read_rows(path: str) -> list:
    """The rows of a ``metrics.jsonl`` (a line that does not parse is left out)."""
    rows = []
    try:
        with open(path, encoding="utf-8") as f:
            for line in f:
                try:
                    row = json.loads(line)
                except ValueError:
                    continue
                if isinstance(row, dict) and isinstance(row.get("step"), int):
                    rows.append(row)
    except (OSError, UnicodeDecodeError):
        pass
    return rows


def write_metrics(run: Run) -> None:
    """Rewrites ``metrics.jsonl`` whole from the rows in memory (a warning when it cannot)."""
    from jaxpark.fileio import WriteError, write_text

    if not run.main:
        return
    try:
        write_text(run.path("metrics.jsonl"), "".join(json.dumps(r) + "\n" for r in run.rows))
    except WriteError as e:
        _warn(f"{e}; the rows are kept and written with the next evaluation")


def init_or_resume(run: Run, key, demos, resume: bool):
    """The training state: restored from the newest checkpoint that restores (``--resume``; the
    metrics cut back to it), else fresh and pretrained on the demonstrations."""
    import jax

    from jaxpark.checkpoint import CheckpointError

    trainer, cfg = run.trainer, run.cfg
    if resume:
        like = jax.eval_shape(lambda k: trainer.init(k, demos), key)

        def skipped(step, why, moved):
            print(f"checkpoint {step} skipped: {why}" + (f" (moved aside to {moved})" if moved else ""),
                  file=sys.stderr, flush=True)

        run.stop.phase = "restoring the checkpoint"
        try:
            ts, step, record = run.ckpt.restore_latest(like, skipped)
        except CheckpointError as e:
            raise Refused(f"--resume: {e}; resume with the config that made it") from None
        from jaxpark.sharding import agree_value

        if agree_value(-1 if step is None else step) != (-1 if step is None else step):
            raise Refused(f"--resume: process 0 restored another checkpoint than this process ({step}); "
                          f"every process must see the same {run.ckpt.directory}")
        if ts is not None:
            run.last_good = step
            run.wall_offset = float(record.get("wall_s", 0.0))
            rows = record.get("metrics")
            rows = rows if isinstance(rows, list) else _read_rows(run.path("metrics.jsonl"))
            run.rows = [r for r in rows if r["step"] <= step]
            run.best = max((r["strict_success"] for r in run.rows), default=-1.0)
            write_metrics(run)
            print(f"resumed from {run.ckpt.directory} at step {step}", flush=True)
            return ts
        print(f"no checkpoint that restores in {run.ckpt.directory}; starting afresh", flush=True)
    run.stop.phase = "initialising the networks and lots"
    ts = trainer.init(key, demos)
    write_metrics(run)
    if ts.demos is not None and cfg.demos.pretrain_steps > 0:
        run.stop.check()
        run.stop.phase = "pretraining on the demonstrations"
        t = time.perf_counter()
        ts, pre = trainer.pretrain(ts, cfg.demos.pretrain_steps)
        jax.block_until_ready(ts)
        print(f"pretrained on the demonstrations: {cfg.demos.pretrain_steps} gradient steps in "
              f"{time.perf_counter() - t:.1f} s ({', '.join(f'{k} {float(v):.3g}' for k, v in pre.items())})",
              flush=True)
    return ts


def export(run: Run, ts, name: str = "policy", params=None, config=None, **extra) -> str:
    """Writes ``OUT/name``: the exported policy of ``ts`` unless ``params`` is given (whole or
    not at all: :class:`~jaxpark.fileio.WriteError`)."""
    from jaxpark.checkpoint import export_policy
    from jaxpark.config import to_dict

    from jaxpark.sharding import to_host

    params = to_host(run.trainer.algo.export(ts.agent) if params is None else params)
    return export_policy(run.path(name), run.cfg.algo, to_dict(config or run.cfg), params,
                         {"step": int(ts.step), "wall_s": round(run.wall(), 1), **extra})


def _variant_config(cfg, name: str):
    """The config recorded with a variant's export (the online actor of an averaged SAC: no averaging)."""
    if name == "online" and cfg.sac is not None:
        return dataclasses.replace(cfg, sac=dataclasses.replace(cfg.sac, policy_avg=0.0))
    return cfg


def evaluate(run: Run, ts, metrics: dict, eval_key) -> dict:
    """Evaluates ``ts`` (and its variants) on the fixed fresh lots, appends the row to
    ``metrics.jsonl``, redraws the learning curve and keeps ``policy_best`` up to date (an output
    that cannot be written is a warning: training goes on)."""
    from jaxpark.fileio import WriteError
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
    write_metrics(run)
    if not run.main:
        return row
    try:
        plot_learning_curves([run.path("metrics.jsonl")], run.path("learning_curve.png"), labels=[run.cfg.algo])
    except WriteError as e:
        _warn(f"{e}; training goes on")
    if row["strict_success"] > run.best:
        try:
            export(run, ts, "policy_best", eval_strict_success=row["strict_success"])
            run.best = row["strict_success"]
        except WriteError as e:
            _warn(f"{e}; training goes on")
    return row


def save(run: Run, ts) -> bool:
    """Checkpoints ``ts`` (with the wall clock and the metrics so far); False, after a warning,
    when the save failed (the previous checkpoints stay as they were). Every process takes part
    (the lots are gathered from all of them), process 0 writes, and all learn whether it could."""
    from jaxpark.checkpoint import CheckpointError
    from jaxpark.sharding import agree, to_host

    step = int(ts.step)
    if run.last_good == step:    # the final save may fall on a checkpoint_every step
        return True
    host = to_host(ts)
    ok = True
    if run.main:
        try:
            run.ckpt.save(step, host, {"wall_s": run.wall(), "metrics": [r for r in run.rows if r["step"] <= step]})
        except CheckpointError as e:
            ok = False
            _warn(f"{e}; training goes on ({run.last_good_text()}), the next checkpoint tries again")
    if not agree(ok):
        run.failed_saves.append(step)
        return False
    run.last_good = step
    run.failed_saves = []
    return True


def train_loop(run: Run, ts, no_progress: bool):
    """Chunks until ``total_steps`` or Ctrl-C, evaluating every ``eval_every`` and checkpointing
    every ``checkpoint_every`` env steps. ``(ts, status, interrupted)``: status 3 on a non-finite
    loss (``ts`` then the last good state), 4 when ``MAX_FAILED_SAVES`` checkpoints in a row
    could not be saved."""
    import jax
    from tqdm import tqdm

    cfg, trainer, stop = run.cfg, run.trainer, run.stop
    eval_key = jax.random.PRNGKey(cfg.seed + 1_000_003)
    last_eval, last_ckpt = int(ts.step) // cfg.eval_every, int(ts.step) // cfg.checkpoint_every
    bar = tqdm(total=cfg.total_steps, initial=min(int(ts.step), cfg.total_steps), unit="step", unit_scale=True,
               dynamic_ncols=True, disable=no_progress or not run.main, desc=f"{cfg.algo}/{cfg.env.scenario}")
    prev = {k: float(v) for k, v in ts.stats.items()}
    metrics: dict = {}
    try:
        while int(ts.step) < cfg.total_steps and not stop.flag:
            first, t_chunk = not metrics, time.perf_counter()
            stop.phase = "compiling and running the first chunk" if first else "this chunk"
            new_ts, metrics = trainer.train_chunk(ts, trainer.iters_per_chunk)
            metrics = {k: float(v) for k, v in jax.device_get(metrics).items()}
            bad = [k for k, v in metrics.items() if not math.isfinite(v)]
            if bad:
                print(f"\nerror: non-finite {', '.join(bad)} at env step {int(new_ts.step)}; stopping. "
                      f"The last good checkpoint (step {run.last_good}) is kept in {run.ckpt.directory}.",
                      file=sys.stderr, flush=True)
                return ts, EXIT_NON_FINITE, False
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
                stop.phase = "this evaluation"
                row = evaluate(run, ts, metrics, eval_key)
                tqdm.write(f"eval @ {row['step']}: strict {row['strict_success']:.3f} loose {row['loose_success']:.3f} "
                           f"collision {row['collision_rate']:.3f} return {row['return']:.1f} "
                           f"level {row['curriculum_level']:.2f} wall {row['wall_s']:.0f}s")
            if int(ts.step) // cfg.checkpoint_every > last_ckpt:
                last_ckpt = int(ts.step) // cfg.checkpoint_every
                stop.phase = "this checkpoint"
                if not save(run, ts) and len(run.failed_saves) >= MAX_FAILED_SAVES:
                    print(f"\nerror: {len(run.failed_saves)} checkpoints in a row (steps "
                          f"{', '.join(map(str, run.failed_saves))}) could not be saved; stopping so that no more "
                          f"training is lost: {run.last_good_text()} (free some space, then --resume)",
                          file=sys.stderr, flush=True)
                    return ts, EXIT_CANNOT_SAVE, False
    finally:
        bar.close()
    return ts, 0, stop.flag


def finish(run: Run, ts, interrupted: bool) -> int:
    """The last checkpoint and the exported policy (and its variants); the exit status."""
    from jaxpark.fileio import WriteError

    run.stop.phase = "saving"
    saved = save(run, ts)
    if not run.main:
        return 0 if saved else EXIT_CANNOT_SAVE
    try:
        path = export(run, ts)
        for name, params in run.trainer.algo.variants(ts.agent).items():
            export(run, ts, f"policy_{name}", params=params, config=_variant_config(run.cfg, name), **{name: True})
    except WriteError as e:
        print(f"error: {e}; {run.last_good_text()}", file=sys.stderr, flush=True)
        return EXIT_CANNOT_SAVE
    if not saved:
        print(f"error: the checkpoint of step {int(ts.step)} could not be saved; the policy is in {path}, "
              f"{run.last_good_text()}", file=sys.stderr, flush=True)
        return EXIT_CANNOT_SAVE
    print(f"{'interrupted' if interrupted else 'finished'} at env step {int(ts.step)} after {run.wall():.0f} s; "
          f"checkpoint in {run.ckpt.directory}; policy in {path}", flush=True)
    return 0


def start_processes(args) -> None:
    """``jax.distributed.initialize`` when a coordinator is named (``--coordinator`` or
    ``$JAX_COORDINATOR_ADDRESS``); before any JAX computation. :class:`Refused` on bad settings."""
    from jaxpark import sharding

    try:
        settings = sharding.distributed_settings(args.coordinator, args.num_processes, args.process_id)
    except ValueError as e:
        raise Refused(str(e)) from None
    if settings is None:
        return
    try:
        sharding.initialize_distributed(settings)
    except Exception as e:  # noqa: BLE001 - the coordination service raises several types
        raise Refused(f"cannot join the run at {settings['coordinator_address']} as process "
                      f"{settings['process_id']} of {settings['num_processes']}: {str(e).splitlines()[0][:200]}") from None


def _run(args, stop: _Stop) -> int:
    stop.phase = "starting the processes"
    start_processes(args)
    stop.phase = "reading the config"
    cfg, where, out = resolve_config(args)
    check_config(cfg, where)
    stop.check()

    from jaxpark import sharding
    from jaxpark.agents.trainer import make_trainer, training_mesh

    try:
        mesh = training_mesh(cfg)
    except ValueError as e:
        raise Refused(f"{where}: {e}") from None
    run = open_run(args, cfg, out)
    run.stop = stop
    _current["run"] = run
    if not run.main:      # process 0 speaks for the run; the others keep only their warnings and errors
        sys.stdout = open(os.devnull, "w")
    split = (f"; {cfg.num_envs} lots and batches of {cfg.batch_size} rows split over them"
             if sharding.mesh_size(mesh) > 1 else "")
    print(f"devices: {sharding.describe(mesh)}{split}", flush=True)

    import jax

    stop.phase = "building the trainer"
    run.trainer = make_trainer(cfg, mesh=mesh)
    stop.check()
    demos = prepare_demos(run, args.resume, args.no_progress)
    stop.check()
    ts = init_or_resume(run, jax.random.PRNGKey(cfg.seed), demos, args.resume)
    if stop.flag:
        return finish(run, ts, True)
    ts, status, interrupted = train_loop(run, ts, args.no_progress)
    if status == 0:
        status = finish(run, ts, interrupted)
    return status


_current: dict = {}   # the Run of the current main() (for the messages of an interrupted one)


def _interrupted_message(where: str) -> str:
    run = _current.get("run")
    if run is None:
        return f"interrupted while {where}; nothing was written"
    saved = []
    if run.demos_saved:
        saved.append(f"the demonstrations are in {run.path('demos.npz')} (a --resume reuses them)")
    saved.append(run.last_good_text() if run.last_good is not None else "no checkpoint yet")
    return f"interrupted while {where}; " + "; ".join(saved)


def main(argv=None) -> int:
    args = _parser().parse_args(argv)
    stop = _Stop()
    _current.clear()
    handlers = {}
    for sig in (signal.SIGINT, signal.SIGTERM):
        try:
            if signal.getsignal(sig) is not signal.SIG_IGN:    # (a background job of a script ignores SIGINT)
                handlers[sig] = signal.signal(sig, stop)
        except ValueError:     # not the main thread: no handler, Ctrl-C is Python's KeyboardInterrupt
            pass
    from jaxpark.cli import interrupted_early

    if interrupted_early() and handlers:     # a Ctrl-C during the imports that Python swallowed
        stop(signal.SIGINT, None)
    try:
        return _run(args, stop)
    except Refused as e:
        print(f"error: {e}", file=sys.stderr, flush=True)
        return EXIT_BAD_INPUT
    except Interrupted as e:
        phase = str(e)
        print(_interrupted_message(phase if not phase.startswith("lot ") else "planning " + phase), file=sys.stderr,
              flush=True)
        return EXIT_INTERRUPTED
    except KeyboardInterrupt:
        run = _current.get("run")
        print(f"\naborted at once (second Ctrl-C) while {stop.phase}; "
              f"{run.last_good_text() if run is not None else 'nothing was written'}", file=sys.stderr, flush=True)
        return EXIT_INTERRUPTED
    finally:
        for sig, handler in handlers.items():
            signal.signal(sig, handler)
        _current.clear()
        if sys.stdout is not sys.__stdout__ and getattr(sys.stdout, "name", "") == os.devnull:
            sys.stdout.close()
            sys.stdout = sys.__stdout__


if __name__ == "__main__":
    from jaxpark.cli import run_main

    sys.exit(run_main(main, "train"))
