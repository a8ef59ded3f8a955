"""TPCAP benchmark: Hybrid A* on the 20 cases of the Trajectory Planning Competition for
Automated Parking, each trajectory checked by the TPCAP rule.

    taskset -c 0 python benchmarks/tpcap.py                        # all CaseN.csv, table + JSON
    python benchmarks/tpcap.py --cases-dir DIR --json out/tpcap.json --set time_limit_s=0
    python benchmarks/tpcap.py --perturb 3                         # also 3 perturbed starts per case
    python benchmarks/tpcap.py --policy policies/sac_tpcap         # the learned planner beside it

The cases are read from ``--cases-dir`` (default: the repository's ``data/tpcap``, else
``../shared/tpcap`` next to the repository): every ``*.csv`` there, in case-number order
(:func:`jaxpark.tpcap.load_tpcap`; the lot is TPCAP's planning area, re-centred).

Every trajectory is validated by :func:`jaxpark.tpcap.tpcap_success` (ends stopped within 0.10 m
and 2 degrees of the goal; drivable at the car's turning limit; no contact with any obstacle or
the area's border): ``success`` is that verdict, not the planner's own (``planner_success``).
Per case it prints and saves the planning time (``time_s``: wall, ``cpu_s``: this process's CPU
time, steadier on a shared machine), the path length, the gear changes and the goal errors; the
failures are listed with their reasons.

Settings: ``configs/hybrid_astar.yaml`` (or ``--config``) and ``--set``, as for ``python -m
jaxpark.plan --method hybrid_astar --cases data/tpcap/Case*.csv``. TPCAP lots are up to 54 m x
21 m with up to 53 obstacles, several times the search space of a 20 m lot; the default greedy
search (f = g + 4 h) keeps every case within the 1 s budget (with 1.5, the default before
2026-12-16, the largest one, Case19, needs about 9 s of CPU: ``--set heuristic_weight=1.5``).

Start-up (the Reeds-Shepp tables, built once per process and car) is done before any timing,
by planning the case with the largest lot once (``warmup_s``); each case's ``setup_s`` is what
was still built for it (0 after the warm-up). The machine's load average is recorded next to the
timings, since it changes them. ``--perturb K`` also plans ``K`` copies of each case with the
start moved by up to 0.3 m in x and y and 5 degrees in heading (seeded; a copy whose start
collides is skipped), a check that the settings do not merely fit the 20 files.

Exit status: 0 when it ran (whatever the results), 2 on a usage error, a bad config or an
unreadable case.
"""

from __future__ import annotations

import argparse
import glob
import math
import os
import re
import sys
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from jaxpark.cases import CaseError, case_problems  # noqa: E402
from jaxpark.config import ConfigError, to_dict  # noqa: E402
from jaxpark.fileio import write_json  # noqa: E402
from jaxpark.planners import hybrid_astar  # noqa: E402
from jaxpark.tpcap import load_tpcap, tpcap_success  # noqa: E402
from plan_time import machine  # noqa: E402

DEFAULT_DIRS = (os.path.join(ROOT, "data", "tpcap"), os.path.join(os.path.dirname(ROOT), "shared", "tpcap"))
DEFAULT_JSON = os.path.join(ROOT, "benchmarks", "results", "tpcap.json")


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="benchmarks/tpcap.py", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--cases-dir", metavar="DIR",
                   help=f"folder of TPCAP CaseN.csv files (default: the first of {', '.join(DEFAULT_DIRS)})")
    p.add_argument("--json", metavar="OUT", default=DEFAULT_JSON,
                   help="write the results here (default: benchmarks/results/tpcap.json)")
    p.add_argument("--config", metavar="YAML", help="Hybrid A* config (default: configs/hybrid_astar.yaml)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="Hybrid A* config override (repeatable)")
    p.add_argument("--perturb", type=int, default=0, metavar="K",
                   help="also plan K perturbed copies of each case (start +-0.3 m, +-5 deg)")
    p.add_argument("--seed", type=int, default=0, help="seed of the perturbed starts (default 0)")
    p.add_argument("--policy", metavar="DIR", help="also drive this learned policy (e.g. policies/sac_tpcap) on every "
                   "case, without and with the Reeds-Shepp finish, and report it beside Hybrid A*")
    p.add_argument("--policy-seed", type=int, default=12345, help="sensor-noise seed of the policy's rollouts (default 12345)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p


def run_policy(directory: str, cases: list, seed: int) -> dict:
    """The learned policy on every case through the one planner interface, without and with the
    Reeds-Shepp finish: per variant the TPCAP verdicts, strict success (``check_trajectory``) and
    the planning time per case (after the compile, which is reported apart)."""
    from jaxpark.planners.dispatch import load_policy, policy_planner
    from jaxpark.trajectory import check_trajectory
    out = {}
    for label, overrides in (("policy", []), ("policy+finish", ["finish=reeds_shepp"])):
        policy = load_policy(directory, overrides)
        planner = policy_planner(policy, seed=seed)
        records = []
        for case, traj in zip(cases, planner.plan(cases)):
            verdict, check = tpcap_success(case, traj), check_trajectory(case, traj)
            records.append({"name": case.name, "success": bool(verdict["success"]), "strict": bool(check.ok),
                            "collision": not check.collision_free, "time_s": float(traj.time_s),
                            "length_m": round(check.length_m, 3), "gear_shifts": check.gear_shifts,
                            "goal_error_m": round(verdict["goal_error_m"], 3)})
        times = np.array([r["time_s"] for r in records])
        out[label] = {"overrides": overrides, "compile_s": planner.compile_s, "n": len(records),
                      "solved": sum(r["success"] for r in records), "strict": sum(r["strict"] for r in records),
                      "collisions": sum(r["collision"] for r in records), "median_s": float(np.median(times)),
                      "max_s": float(times.max()), "cases": records}
    return out


def case_files(directory: str) -> list[str]:
    """The ``*.csv`` files of ``directory``, in the order of the number in their names."""
    def key(path):
        m = re.search(r"(\d+)", os.path.basename(path))
        return (int(m.group(1)) if m else math.inf, os.path.basename(path))
    return sorted(glob.glob(os.path.join(directory, "*.csv")), key=key)


def run_case(case, cfg) -> dict:
    """Plans one case and checks it by the TPCAP rule: its record."""
    traj = hybrid_astar.plan(case, cfg)
    verdict = tpcap_success(case, traj)
    info = traj.info
    return {
        "name": case.name, "success": bool(verdict["success"]), "planner_success": bool(traj.success),
        "valid": bool(verdict["valid"]), "time_s": float(traj.time_s), "cpu_s": float(info.get("cpu_s", 0.0)),
        "setup_s": float(info.get("setup_s", 0.0)), "length_m": float(info.get("path_length_m", 0.0)),
        "gear_shifts": int(info.get("gear_shifts", 0)), "goal_error_m": float(verdict["goal_error_m"]),
        "goal_error_deg": float(verdict["goal_error_deg"]), "expansions": int(info.get("expansions", 0)),
        "tight_expansions": int(info.get("tight_expansions", 0)), "solved_by": info.get("solved_by", ""),
        "drive_s": float(traj.t[-1]) if len(traj) else 0.0, "polygons": int(info.get("polygons", 0)),
        "lot": [float(v) for v in np.asarray(case.lot)],
        "problems": list(verdict["problems"]) + ([info["failure"]] if "failure" in info else []),
    }


def perturbed(case, rng, k: int):
    """Up to ``k`` copies of ``case`` with the start moved (+-0.3 m, +-5 deg), colliding ones skipped."""
    out = []
    for j in range(k):
        d = np.array([rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3), math.radians(rng.uniform(-5.0, 5.0))])
        copy = case.replace(start=(np.asarray(case.start, np.float64) + d).astype(np.float32), name=f"{case.name}~{j}")
        if not any(field == "start" for field, _ in case_problems(copy)):
            out.append(copy)
    return out


def summarize(records: list[dict]) -> dict:
    if not records:
        return {"n": 0}
    times = np.array([r["time_s"] for r in records])
    cpu = np.array([r["cpu_s"] for r in records])
    return {
        "n": len(records), "solved": sum(r["success"] for r in records),
        "success": float(np.mean([r["success"] for r in records])),
        "median_s": float(np.median(times)), "max_s": float(times.max()),
        "cpu_median_s": float(np.median(cpu)), "cpu_max_s": float(cpu.max()),
        "within_1s": int(np.sum(times <= 1.0)), "cpu_within_1s": int(np.sum(cpu <= 1.0)),
        "solved_within_1s": sum(r["success"] and r["time_s"] <= 1.0 for r in records),
        "failures": [{"name": r["name"], "problems": r["problems"]} for r in records if not r["success"]],
    }


def table(records: list[dict]) -> str:
    head = f"{'case':<10} {'ok':<3} {'time s':>7} {'cpu s':>7} {'length m':>9} {'gears':>5} {'goal m':>8} {'goal deg':>8} {'exp':>6}"
    rows = [head, "-" * len(head)]
    for r in records:
        rows.append(f"{r['name']:<10} {'yes' if r['success'] else 'NO':<3} {r['time_s']:7.3f} {r['cpu_s']:7.3f} "
                    f"{r['length_m']:9.2f} {r['gear_shifts']:5d} {r['goal_error_m']:8.1e} {r['goal_error_deg']:8.1e} "
                    f"{r['expansions']:6d}")
    return "\n".join(rows)


def _machine() -> dict:
    """:func:`plan_time.machine` (CPU, cores, JAX, Python) plus the cores this process may use."""
    try:
        affinity = sorted(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        affinity = None
    return {**machine(), "affinity": affinity}


def main(argv=None) -> int:
    args = _parser().parse_args(argv)
    directory = args.cases_dir
    if directory is None:
        directory = next((d for d in DEFAULT_DIRS if os.path.isdir(d)), None)
        if directory is None:
            print(f"error: no TPCAP cases folder found (tried {', '.join(DEFAULT_DIRS)}); use --cases-dir DIR",
                  file=sys.stderr)
            return 2
    files = case_files(directory)
    if not files:
        print(f"error: no *.csv case files in {directory}", file=sys.stderr)
        return 2
    try:
        path = args.config
        if path is None and os.path.exists(hybrid_astar.DEFAULT_CONFIG_PATH):
            path = hybrid_astar.DEFAULT_CONFIG_PATH
        overrides = list(args.overrides)
        cfg = hybrid_astar.load_hybrid_astar_config(path, overrides)
        cases = [load_tpcap(f) for f in files]
    except (ConfigError, ValueError, CaseError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    from tqdm import tqdm

    rng = np.random.default_rng(args.seed)
    extra = [c for case in cases for c in perturbed(case, rng, args.perturb)] if args.perturb > 0 else []

    # Start-up: the Reeds-Shepp tables (built once per process and car; the far table of the
    # largest lot serves every smaller one).
    start = time.perf_counter()
    hybrid_astar.plan(max(cases, key=lambda c: float(np.hypot(*np.asarray(c.lot)))), cfg)
    warmup_s = time.perf_counter() - start

    load_before = os.getloadavg()
    records = [run_case(c, cfg) for c in tqdm(cases, desc="tpcap", unit="case", file=sys.stderr,
                                                  disable=args.no_progress)]
    perturbed_records = [run_case(c, cfg) for c in tqdm(extra, desc="perturbed", unit="case", file=sys.stderr,
                                                            disable=args.no_progress or not extra)]
    load_after = os.getloadavg()

    print(table(records))
    summary = summarize(records)
    print(f"\nsolved {summary['solved']}/{summary['n']} by the TPCAP rule; planning time median "
          f"{summary['median_s']:.3f} s, max {summary['max_s']:.3f} s (cpu max {summary['cpu_max_s']:.3f} s); "
          f"solved within 1 s: {summary['solved_within_1s']}/{summary['n']}; warm-up {warmup_s:.2f} s; "
          f"load {load_before[0]:.2f} -> {load_after[0]:.2f}")
    for f in summary["failures"]:
        print(f"  FAILED {f['name']}: {'; '.join(f['problems']) or 'unknown'}")
    result = {"cases_dir": os.path.abspath(directory), "config": to_dict(cfg), "overrides": overrides,
              "machine": _machine(), "load_average_before": list(load_before), "load_average_after": list(load_after),
              "warmup_s": warmup_s, "summary": summary, "cases": records}
    if extra:
        psum = summarize(perturbed_records)
        print(f"perturbed starts: solved {psum['solved']}/{psum['n']}, planning time median {psum['median_s']:.3f} s, "
              f"max {psum['max_s']:.3f} s (cpu max {psum['cpu_max_s']:.3f} s)")
        for f in psum["failures"]:
            print(f"  FAILED {f['name']}: {'; '.join(f['problems']) or 'unknown'}")
        result["perturbed"] = {"per_case": args.perturb, "seed": args.seed, "summary": psum, "cases": perturbed_records}
    if args.policy:
        try:
            learned = run_policy(args.policy, cases, args.policy_seed)
        except ValueError as e:
            print(f"error: {e}", file=sys.stderr)
            return 2
        result["learned"] = {"policy": args.policy, "seed": args.policy_seed, **learned}
        for label, r in learned.items():
            print(f"{label} ({args.policy}): solved {r['solved']}/{r['n']} by the TPCAP rule, {r['strict']} strict, "
                  f"{r['collisions']} collisions; planning time median {r['median_s']:.3f} s (compile {r['compile_s']:.1f} s)")
            print("  solved: " + (", ".join(c["name"] for c in r["cases"] if c["success"]) or "none"))
    if args.json:
        write_json(args.json, result)
        print(f"-> {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
