"""Fault injection on training, the long run: many SIGKILLs and Ctrl-Cs at random moments,
damaged checkpoints, a size-limited disk. Prints and saves JSON (benchmarks/results/faults.json).

    python benchmarks/faults.py [--budget-s 480] [--seed 0] [--json benchmarks/results/faults.json]

1. **Reference**: an uninterrupted ``python -m jaxpark.train`` of a small config (16 chunks, a
   checkpoint after each, an evaluation after every second) in a subprocess.
2. **Ctrl-C**: attempts interrupted with SIGINT at a random moment (up to 4), then a last one
   to the end: each interrupted one must end with exit 0 (saved) or 130 (nothing to save yet)
   and no traceback, and the run must end with the reference's metrics.
3. **Damaged checkpoints**: every file of the newest checkpoint truncated, zeroed or with one
   bit flipped (10 random truncations, one zeroing, 40 random bit flips per file): detected by
   :meth:`jaxpark.checkpoint.Checkpointer.verify` out of tried; then ``--resume`` runs over a
   damaged newest checkpoint (empty state file, truncated state file, zeroed manifest) that must
   skip it in one line and end with the reference's metrics.
4. **Size-limited disk**: a run whose files may not exceed 16 kB (``RLIMIT_FSIZE``: writes past
   it fail with EFBIG, as on a full disk): every checkpoint save fails; the run must warn, stop
   with exit 4 and one error line, and leave no partial file.
5. **Kills**: the same run started again and again with ``--resume``, each attempt killed with
   SIGKILL at a random moment (uniform over 90 % of the reference's wall time, so startup, compilation,
   the loop, evaluations and saves are all hit; every third attempt is killed the instant a
   checkpoint save is under way instead), until one attempt finishes. After each kill the
   output directory is checked: every checkpoint folder verifies against its manifest,
   ``metrics.jsonl`` / ``config.yaml`` / the policies / the PNG parse (a *partial file* is a
   visible file that does not). A finished campaign must end with the reference's metrics rows
   (``wall_s`` aside) and its policy bytes; a kill is *survived* when its directory was whole and
   its campaign ended exactly so. Campaigns repeat while the budget lasts.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import resource
import shutil
import signal
import subprocess
import sys
import tempfile
import time

import yaml

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

CONFIG = {"hidden": [64, 64], "num_envs": 16, "batch_size": 64, "buffer_size": 4096, "learning_starts": 256,
          "updates_per_step": 2, "log_every": 256, "eval_every": 512, "eval_episodes": 8, "checkpoint_every": 256,
          "keep_checkpoints": 2, "total_steps": 4096,
          "env": {"scenario": "perpendicular", "n_rays": 16, "grid_size": 1, "max_steps": 60},
          "curriculum": {"walk_min": 1.0, "walk_max": 4.0}, "demos": {"enabled": False}}


def train_cmd(config: str, out: str, resume: bool) -> list[str]:
    return [sys.executable, "-m", "jaxpark.train", "--config", config, "--out", out, "--no-progress",
            *(["--resume"] if resume else [])]


def env() -> dict:
    return {**os.environ, "JAX_COMPILATION_CACHE_DIR": os.path.join(ROOT, "build", "jax_cache"),
            "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS": "0.5", "PYTHONPATH": ROOT}


def rows(out: str) -> list:
    with open(os.path.join(out, "metrics.jsonl"), encoding="utf-8") as f:
        return [{k: v for k, v in json.loads(l).items() if k != "wall_s"} for l in f if l.strip()]


def params(out: str) -> bytes:
    with open(os.path.join(out, "policy", "params.msgpack"), "rb") as f:
        return f.read()


def temporaries(out: str) -> list[str]:
    return sorted(os.path.relpath(os.path.join(b, n), out) for b, ds, fs in os.walk(out) for n in ds + fs
                  if n.startswith(".") or ".orbax-checkpoint-tmp" in n)


def partial_files(out: str) -> list[str]:
    """Visible files (and checkpoint folders) that are not whole."""
    from flax import serialization

    from jaxpark.checkpoint import CheckpointError, Checkpointer, list_steps, read_policy

    bad = []
    if not os.path.isdir(out):
        return bad
    ck_dir = os.path.join(out, "checkpoints")
    if os.path.isdir(ck_dir):
        ck = Checkpointer(ck_dir, read_only=True)
        for step in list_steps(ck_dir):
            try:
                ck.verify(step)
            except CheckpointError as e:
                bad.append(f"checkpoints/{step}: {e}")
    for name in ("config.yaml",):
        path = os.path.join(out, name)
        if os.path.exists(path):
            try:
                with open(path, encoding="utf-8") as f:
                    assert isinstance(yaml.safe_load(f), dict)
            except Exception as e:  # noqa: BLE001
                bad.append(f"{name}: {e}")
    path = os.path.join(out, "metrics.jsonl")
    if os.path.exists(path):
        with open(path, encoding="utf-8") as f:
            text = f.read()
        if text and not text.endswith("\n"):
            bad.append("metrics.jsonl: cut mid-line")
        for line in text.splitlines():
            try:
                json.loads(line)
            except ValueError:
                bad.append("metrics.jsonl: a line that does not parse")
                break
    for name in ("policy", "policy_best"):
        path = os.path.join(out, name)
        if os.path.exists(path):
            try:
                _, blob = read_policy(path)
                serialization.msgpack_restore(blob)
            except Exception as e:  # noqa: BLE001
                bad.append(f"{name}: {e}")
    path = os.path.join(out, "learning_curve.png")
    if os.path.exists(path):
        with open(path, "rb") as f:
            data = f.read()
        if not (data.startswith(b"\x89PNG") and data[-8:-4] == b"IEND"):
            bad.append("learning_curve.png: not a whole PNG")
    return bad


def run_to_end(config: str, out: str, resume: bool, timeout: float = 600) -> subprocess.CompletedProcess:
    return subprocess.run(train_cmd(config, out, resume), env=env(), capture_output=True, text=True,
                          timeout=timeout, cwd=ROOT)


def attempt(config: str, out: str, kill_after: float | None, during_save: bool, sig=signal.SIGKILL):
    """One (resumed) attempt: ``(killed, returncode, stdout, stderr, what)``; killed at
    ``kill_after`` s, or the instant a checkpoint save is under way with ``during_save``."""
    proc = subprocess.Popen(train_cmd(config, out, True), env=env(), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, cwd=ROOT)
    t0 = time.perf_counter()
    ck_dir = os.path.join(out, "checkpoints")
    killed, what = False, ""
    while proc.poll() is None:
        elapsed = time.perf_counter() - t0
        if during_save:
            saving = [n for n in (os.listdir(ck_dir) if os.path.isdir(ck_dir) else []) if ".tmp" in n]
            if saving:
                proc.send_signal(sig)
                killed, what = True, f"during the save of {saving[0]} at {elapsed:.1f} s"
                break
            if elapsed > 120:
                during_save = False
                kill_after = elapsed
        elif kill_after is not None and elapsed >= kill_after:
            proc.send_signal(sig)
            killed, what = True, f"at {elapsed:.2f} s"
            break
        time.sleep(0.002 if during_save else 0.01)
    stdout, stderr = proc.communicate()
    return killed, proc.returncode, stdout, stderr, what


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--budget-s", type=float, default=480.0, help="wall-clock budget of the whole benchmark")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", default=os.path.join(ROOT, "benchmarks", "results", "faults.json"))
    args = p.parse_args(argv)
    t_start = time.perf_counter()
    left = lambda: args.budget_s - (time.perf_counter() - t_start)
    rng = random.Random(args.seed)
    work = tempfile.mkdtemp(prefix="jaxpark_faults_")
    config = os.path.join(work, "config.yaml")
    with open(config, "w") as f:
        yaml.safe_dump(CONFIG, f)
    result = {"what": "benchmarks/faults.py: SIGKILL / SIGINT at random moments of python -m jaxpark.train, "
                      "damaged checkpoints, a size-limited disk (RLIMIT_FSIZE)",
              "command": f"python benchmarks/faults.py --budget-s {args.budget_s:g} --seed {args.seed}",
              "config": CONFIG, "load_avg_start": os.getloadavg()[0]}

    # 1. Reference.
    ref = os.path.join(work, "reference")
    t = time.perf_counter()
    done = run_to_end(config, ref, False)
    result["reference"] = {"exit": done.returncode, "wall_s": round(time.perf_counter() - t, 1),
                           "rows": len(rows(ref)) if done.returncode == 0 else 0}
    print(f"reference: exit {done.returncode} in {result['reference']['wall_s']} s, {result['reference']['rows']} rows",
          flush=True)
    if done.returncode != 0:
        print(done.stderr[-2000:], file=sys.stderr)
        return 1
    ref_rows, ref_params, ref_wall = rows(ref), params(ref), result["reference"]["wall_s"]

    # 2. Ctrl-C at random moments: attempts interrupted until one finishes (at most 4 interrupts).
    ctrl = {"tried": 0, "one_line": 0, "resumed_exact": 0, "exits": [], "last_lines": []}
    out = os.path.join(work, "ctrl_c")
    code, finished = None, False
    while ctrl["tried"] < 4 and left() > 0.6 * args.budget_s:
        interrupted, code, stdout, stderr, what = attempt(config, out, rng.uniform(0.0, 0.7 * ref_wall), False,
                                                          signal.SIGINT)
        if not interrupted:
            finished = True
            break
        ctrl["tried"] += 1
        ctrl["exits"].append(code)
        ctrl["one_line"] += int(code in (0, 130) and "Traceback" not in stderr)
        last = (stderr.strip().splitlines() or [""])[-1] if code == 130 else (stdout.strip().splitlines() or [""])[-1]
        ctrl["last_lines"].append(f"{what}: {last}")
    if ctrl["tried"]:
        if not finished:
            code = run_to_end(config, out, True).returncode
        exact = code == 0 and rows(out) == ref_rows and params(out) == ref_params
        ctrl["resumed_exact"] = ctrl["tried"] if exact else 0
        print(f"Ctrl-C: {ctrl['one_line']} of {ctrl['tried']} ended cleanly (exits {ctrl['exits']}); the run then "
              f"finished {'exactly as the reference' if exact else 'NOT as the reference'}", flush=True)
    result["ctrl_c"] = ctrl

    # 3. Damaged checkpoints.
    from jaxpark.checkpoint import MANIFEST_FILE, STATE_FILE, CheckpointError, Checkpointer, list_steps

    corrupt = {"tried": 0, "detected": 0, "missed": [], "resume_tried": 0, "resume_ok": 0}
    newest = list_steps(os.path.join(ref, "checkpoints"))[-1]
    src = os.path.join(ref, "checkpoints", str(newest))
    files = sorted(os.path.relpath(os.path.join(b, n), src) for b, _, fs in os.walk(src) for n in fs)
    scratch = os.path.join(work, "damaged")
    for rel in files:
        for how in ["truncated"] * 10 + ["zeroed"] + ["flipped"] * 40:
            size = os.path.getsize(os.path.join(src, rel))
            shutil.rmtree(scratch, ignore_errors=True)
            shutil.copytree(src, os.path.join(scratch, str(newest)))
            path = os.path.join(scratch, str(newest), rel)
            with open(path, "r+b") as f:
                if how == "truncated":
                    f.truncate(rng.randrange(0, size))
                elif how == "zeroed":
                    f.write(b"\0" * size)
                else:
                    at = rng.randrange(size)
                    f.seek(at)
                    byte = f.read(1)
                    f.seek(at)
                    f.write(bytes([byte[0] ^ (1 << rng.randrange(8))]))
            corrupt["tried"] += 1
            try:
                Checkpointer(scratch, read_only=True).verify(newest)
                corrupt["missed"].append(f"{rel} {how}")
            except CheckpointError:
                corrupt["detected"] += 1
    for rel, how in ((STATE_FILE, "empty"), (STATE_FILE, "truncated"), (MANIFEST_FILE, "zeroed")):
        if left() < 0.5 * args.budget_s:
            break
        out = os.path.join(work, "resume_damaged")
        shutil.rmtree(out, ignore_errors=True)
        shutil.copytree(ref, out)
        path = os.path.join(out, "checkpoints", str(newest), rel)
        size = os.path.getsize(path)
        with open(path, "r+b") as f:
            if how == "empty":
                f.truncate(0)
            elif how == "truncated":
                f.truncate(size // 3)
            else:
                f.write(b"\0" * size)
        done = run_to_end(config, out, True)
        skips = [l for l in done.stderr.splitlines() if "skipped" in l]
        ok = (done.returncode == 0 and len(skips) == 1 and "Traceback" not in done.stderr
              and rows(out) == ref_rows and params(out) == ref_params)
        corrupt["resume_tried"] += 1
        corrupt["resume_ok"] += int(ok)
        corrupt.setdefault("resume_lines", []).append(skips[0] if skips else done.stderr.strip()[-300:])
    result["corrupt_checkpoints"] = corrupt
    print(f"damaged checkpoints: {corrupt['detected']} of {corrupt['tried']} detected; --resume over a damaged newest "
          f"checkpoint: {corrupt['resume_ok']} of {corrupt['resume_tried']} skipped it and ended exactly", flush=True)

    # 4. A size-limited disk.
    disk = {}
    if left() > 0.4 * args.budget_s:
        out = os.path.join(work, "small_disk")
        limit = 16_000

        def limit_files():
            signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
            resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

        done = subprocess.run(train_cmd(config, out, False), env=env(), capture_output=True, text=True, cwd=ROOT,
                              preexec_fn=limit_files, timeout=600)
        errors = [l for l in done.stderr.splitlines() if l.startswith("error:")]
        warnings = [l for l in done.stderr.splitlines() if l.startswith("warning:")]
        disk = {"file_size_limit": limit, "exit": done.returncode, "warnings": len(warnings),
                "error_lines": errors, "traceback": "Traceback" in done.stderr,
                "partial_files": partial_files(out), "temporaries": temporaries(out),
                "first_warning": warnings[0] if warnings else None}
        print(f"size-limited disk: exit {done.returncode}, {len(warnings)} warnings, error: "
              f"{errors[0] if errors else None}; partial files {len(disk['partial_files'])}", flush=True)
    result["small_disk"] = disk

    # 5. Kills, with the rest of the budget.
    kills = {"tried": 0, "survived": 0, "during_save": 0, "random": 0, "campaigns": 0, "campaigns_exact": 0,
             "attempts": 0, "partial_files_after_kills": 0, "temporaries_left_by_kills": 0,
             "temporaries_after_finish": 0, "examples": []}
    partial_examples = []
    while left() > 3 * ref_wall + 20:
        out = os.path.join(work, f"campaign{kills['campaigns']}")
        campaign_kills, whole = 0, True
        while True:
            n = kills["attempts"]
            during_save = n % 3 == 2
            delay = rng.uniform(0.0, 0.9 * ref_wall)
            killed, code, _, stderr, what = attempt(config, out, None if during_save else delay, during_save)
            kills["attempts"] += 1
            if not killed:
                break
            kills["tried"] += 1
            kills["during_save" if during_save else "random"] += 1
            campaign_kills += 1
            kills["temporaries_left_by_kills"] += len(temporaries(out))
            bad = partial_files(out)
            kills["partial_files_after_kills"] += len(bad)
            partial_examples += bad[:3]
            whole &= not bad
            if len(kills["examples"]) < 12:
                kills["examples"].append(what)
            if left() < 1.5 * ref_wall + 20:
                break
        if killed:   # out of time mid-campaign: finish it without kills so its kills are judged
            code = run_to_end(config, out, True).returncode
        exact = code == 0 and rows(out) == ref_rows and params(out) == ref_params
        kills["campaigns"] += 1
        kills["campaigns_exact"] += int(exact)
        kills["survived"] += campaign_kills if (exact and whole) else 0
        kills["temporaries_after_finish"] += len(temporaries(out))
        print(f"campaign {kills['campaigns']}: {campaign_kills} kills, finished exit {code}, "
              f"metrics and policy {'identical to' if exact else 'DIFFERENT from'} the reference; "
              f"{left():.0f} s of budget left", flush=True)
        shutil.rmtree(out, ignore_errors=True)
        if code != 0:
            break
    kills["partial_examples"] = partial_examples[:5]
    result["kills"] = kills

    result["wall_s"] = round(time.perf_counter() - t_start, 1)
    result["load_avg_end"] = os.getloadavg()[0]
    k = result["kills"]
    result["summary"] = {
        "kills_survived": f"{k['survived']} of {k['tried']} ({k['during_save']} during a checkpoint save)",
        "partial_files_left": k["partial_files_after_kills"] + len(disk.get("partial_files", [])),
        "temporaries_left_after_finish": k["temporaries_after_finish"],
        "corrupt_checkpoints_detected": f"{corrupt['detected']} of {corrupt['tried']}",
        "resumes_over_a_damaged_checkpoint": f"{corrupt['resume_ok']} of {corrupt['resume_tried']}",
        "ctrl_c_clean": f"{ctrl['one_line']} of {ctrl['tried']}"}
    print(json.dumps(result["summary"], indent=1))
    os.makedirs(os.path.dirname(os.path.abspath(args.json)), exist_ok=True)
    from jaxpark.fileio import write_json
    write_json(args.json, result)
    print(f"wrote {args.json}")
    shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
