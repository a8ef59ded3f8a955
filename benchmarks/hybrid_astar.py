"""Benchmark of the Hybrid A* baseline: success, planning time and path quality per scenario.

    python benchmarks/hybrid_astar.py                          # 100 sampled lots per scenario
    python benchmarks/hybrid_astar.py --n 20 --scenarios parallel --json out/ha.json
    python benchmarks/hybrid_astar.py --cases cases/unseen.json --set margin=0.1
    python benchmarks/hybrid_astar.py --set time_limit_s=0     # node budget only (reproducible)

Sampled lots come from ``jaxpark.sample_cases(name, n, seed)``; for ``mixed`` the moving
obstacles are dropped (``case.replace(moving_mask=case.moving_mask & False)``), because the
planner is static (it sees moving boxes at their t = 0 place). ``--cases FILE`` (repeatable)
plans the cases of case files instead, grouped by each case's ``scenario`` field; their moving
obstacles are kept unless ``--drop-moving``.

Success means :func:`jaxpark.check_trajectory` accepts the trajectory (``ok``: drivable,
collision-free with sub-steps, strictly parked). Per scenario it prints and saves (``--json``):
``success`` (that rate), ``strict``/``loose``/``collision`` rates, ``planner_success`` (the
planner's own verdict), planning wall time (``median_s``, ``p95_s``, ``mean_s``, ``max_s``) and
CPU time (``cpu_median_s``, ``cpu_p95_s``: steadier when the machine is shared), mean path length,
gear shifts and expansions, and the largest curvature against the car's limit, and how many
searches stopped at the expansion limit and at the time limit. The machine's load average is
recorded next to the timings, since it changes them (and, with a clock limit, which lots the
planner solves; ``--set time_limit_s=0`` leaves only the node budget).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import jaxpark  # noqa: E402
from jaxpark.config import ConfigError, to_dict  # noqa: E402
from jaxpark.planners import hybrid_astar  # noqa: E402


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="benchmarks/hybrid_astar.py", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--n", type=int, default=100, help="sampled lots per scenario (default 100)")
    p.add_argument("--seed", type=int, default=0, help="seed of the sampled lots (default 0)")
    p.add_argument("--scenarios", default=",".join(jaxpark.SCENARIOS),
                   help="comma-separated scenarios to sample (default: all three)")
    p.add_argument("--cases", action="append", default=[], metavar="FILE",
                   help="plan the cases of this jaxpark-cases JSON file or TPCAP CSV instead of sampled lots (repeatable)")
    p.add_argument("--drop-moving", action="store_true", help="drop moving obstacles from --cases files too")
    p.add_argument("--config", metavar="YAML", help="Hybrid A* config (default: configs/hybrid_astar.yaml)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="Hybrid A* config override (repeatable)")
    p.add_argument("--json", metavar="OUT", help="write the results as JSON here")
    p.add_argument("--quiet", action="store_true", help="no per-scenario progress lines")
    return p


def _static(case):
    return case.replace(moving_mask=case.moving_mask & False)


def run_case(case, cfg) -> dict:
    traj = hybrid_astar.plan(case, cfg)
    check = jaxpark.check_trajectory(case, traj)
    info = traj.info
    return {
        "name": case.name, "ok": bool(check.ok), "strict": bool(check.strict), "loose": bool(check.loose),
        "collision": not check.collision_free, "drivable": bool(check.drivable),
        "planner_success": bool(traj.success), "time_s": float(traj.time_s), "cpu_s": float(info.get("cpu_s", 0.0)),
        "setup_s": float(info.get("setup_s", 0.0)), "length_m": float(check.length_m),
        "gear_shifts": int(check.gear_shifts), "max_curvature": float(check.max_curvature),
        "curvature_limit": float(check.curvature_limit), "expansions": int(info.get("expansions", 0)),
        "solved_by": info.get("solved_by", ""), "drive_s": float(traj.t[-1]) if len(traj) else 0.0,
        "failure": info.get("failure", "") or ("; ".join(check.problems) if not check.ok else ""),
    }


def summarize(records: list[dict]) -> dict:
    times = np.array([r["time_s"] for r in records])
    cpu = np.array([r["cpu_s"] for r in records])
    ok = [r for r in records if r["ok"]]
    rate = lambda key: float(np.mean([r[key] for r in records]))
    mean_ok = lambda key: float(np.mean([r[key] for r in ok])) if ok else None
    curv = max(r["max_curvature"] / r["curvature_limit"] for r in records)
    return {
        "n": len(records), "success": rate("ok"), "strict": rate("strict"), "loose": rate("loose"),
        "collision": rate("collision"), "planner_success": rate("planner_success"),
        "median_s": float(np.median(times)), "p95_s": float(np.percentile(times, 95)),
        "mean_s": float(times.mean()), "max_s": float(times.max()),
        "cpu_median_s": float(np.median(cpu)), "cpu_p95_s": float(np.percentile(cpu, 95)),
        "mean_length_m": mean_ok("length_m"), "mean_gear_shifts": mean_ok("gear_shifts"),
        "mean_expansions": rate("expansions"), "mean_drive_s": mean_ok("drive_s"),
        "max_curvature_over_limit": float(curv),
        "expansion_limit_stops": sum("expansion limit" in r["failure"] for r in records),
        "time_limit_stops": sum("time limit" in r["failure"] for r in records),
        "failures": [{"name": r["name"], "reason": r["failure"]} for r in records if not r["ok"]],
    }


def main(argv=None) -> int:
    args = _parser().parse_args(argv)
    try:
        path = args.config
        if path is None and os.path.exists(hybrid_astar.DEFAULT_CONFIG_PATH):
            path = hybrid_astar.DEFAULT_CONFIG_PATH
        cfg = hybrid_astar.load_hybrid_astar_config(path, args.overrides)
    except (ConfigError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    groups: dict[str, list] = {}
    if args.cases:
        for f in args.cases:
            try:
                cases = jaxpark.load_cases(f)
            except jaxpark.CaseError as e:
                print(f"error: {e}", file=sys.stderr)
                return 2
            for c in cases:
                groups.setdefault(c.scenario, []).append(_static(c) if args.drop_moving else c)
    else:
        for name in [s.strip() for s in args.scenarios.split(",") if s.strip()]:
            if name not in jaxpark.SCENARIOS:
                print(f"error: unknown scenario {name!r}; choose from {list(jaxpark.SCENARIOS)}", file=sys.stderr)
                return 2
            cases = jaxpark.sample_cases(name, args.n, seed=args.seed)
            groups[name] = [_static(c) for c in cases] if name == "mixed" else cases

    # The Reeds-Shepp heuristic table is built once per process: do it before timing.
    start = time.perf_counter()
    first = next(iter(groups.values()))[0]
    hybrid_astar.plan(first, cfg)
    warmup_s = time.perf_counter() - start

    results, per_case = {}, {}
    load_before = os.getloadavg()
    for name, cases in groups.items():
        records = [run_case(c, cfg) for c in cases]
        results[name] = summarize(records)
        per_case[name] = records
        if not args.quiet:
            r = results[name]
            print(f"{name}: {r['n']} cases done", file=sys.stderr)
    load_after = os.getloadavg()

    header = (f"{'scenario':<14}{'n':>4}{'success':>9}{'loose':>7}{'coll.':>7}{'median':>9}{'p95':>9}"
              f"{'cpu med':>9}{'cpu p95':>9}{'length':>8}{'shifts':>7}{'k/kmax':>8}")
    print(header)
    for name, r in results.items():
        print(f"{name:<14}{r['n']:>4}{r['success']:>9.1%}{r['loose']:>7.0%}{r['collision']:>7.0%}"
              f"{r['median_s'] * 1e3:>7.1f}ms{r['p95_s'] * 1e3:>7.1f}ms{r['cpu_median_s'] * 1e3:>7.1f}ms"
              f"{r['cpu_p95_s'] * 1e3:>7.1f}ms{(r['mean_length_m'] or 0):>7.1f}m{(r['mean_gear_shifts'] or 0):>7.2f}"
              f"{r['max_curvature_over_limit']:>8.4f}")
        for f in r["failures"]:
            print(f"    failed {f['name']}: {f['reason']}")
    print(f"(warm-up incl. the Reeds-Shepp table: {warmup_s:.2f} s; load average {load_before[0]:.1f} -> "
          f"{load_after[0]:.1f} on {os.cpu_count()} cores)")
    if args.json:
        out = {"method": "hybrid_astar", "config": to_dict(cfg),
               "source": args.cases or {"n": args.n, "seed": args.seed, "mixed_moving_dropped": True},
               "warmup_s": warmup_s, "load_average": [load_before[0], load_after[0]], "cpu_count": os.cpu_count(),
               "scenarios": results, "per_case": per_case}
        os.makedirs(os.path.dirname(os.path.abspath(args.json)), exist_ok=True)
        with open(args.json, "w", encoding="utf-8") as f:
            json.dump(out, f, indent=1)
            f.write("\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
