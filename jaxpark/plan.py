"""Plan every case of one or more case files with one method and save the trajectories.

    python -m jaxpark.plan --method hybrid_astar --cases cases.json --out out/ha
    python -m jaxpark.plan --method hybrid_astar --cases tpcap/Case1.csv tpcap/Case2.csv --out out/tpcap
    python -m jaxpark.plan --method hybrid_astar --cases cases.json --out out/ha --set margin=0.1
    python -m jaxpark.plan --method sac --policy policies/sac_perpendicular --cases cases.json --out out/sac
    python -m jaxpark.plan --method sac --policy policies/sac_mixed --fallback hybrid_astar --cases cases.json --out out/hybrid

Writes ``OUT/NAME.csv`` (columns ``t,x,y,yaw,v,steer``, DESIGN.md section 6) for each case and
``OUT/summary.json``::

    {"method", "compile_s", "cases": {NAME: {"strict", "loose", "collision", "time_s",
                                             "length_m", "gear_shifts", ...}}, ...}

``--cases`` takes several files (after one ``--cases`` or with ``--cases`` again), jaxpark-cases
JSON or TPCAP CSVs (``jaxpark.tpcap``); case names must stay distinct as file names.

Each trajectory is written in the frame of the file its case came from: a TPCAP case is
re-centred on loading (its coordinates reach 1e9 m), so its CSV is shifted back by the case's
``origin`` (``Trajectory.shifted``); the summary's numbers are measured in the case's own frame.
For a TPCAP case the record adds ``tpcap_success`` (:func:`jaxpark.tpcap.tpcap_success`: stopped
within 0.10 m and 2 degrees of the goal, drivable, no contact), ``goal_error_m``,
``goal_error_deg``, ``tpcap_problems`` and ``origin``.

``strict`` / ``loose`` / ``collision`` are what :func:`jaxpark.check_trajectory` finds on the
case (not the planner's own opinion, which is ``planner_success``). ``time_s`` is the planning
wall time of the case. ``compile_s`` is the one-time cost before the first case: the jit
compilation of the rollout for learned policies, the Reeds-Shepp heuristic table for Hybrid A*.

Methods:
- ``hybrid_astar``: :func:`jaxpark.planners.hybrid_astar.plan`; ``--config`` is a Hybrid A*
  YAML (default: ``configs/hybrid_astar.yaml`` when present, else the built-in defaults) and
  ``--set key=value`` overrides its keys.
- ``sac``, ``dqn``, ``ddqn``: the policy in ``--policy DIR`` (``jaxpark.policies.load_policy``)
  driven by the one decision loop (:mod:`jaxpark.planners.dispatch`), compiled once for the
  whole file, case ``i`` with the noise key of ``evaluate`` (so ``plan`` and ``evaluate --cases``
  agree case for case for the same ``--seed``, up to rounding: ``plan`` runs one case per call,
  ``evaluate`` a vmapped batch, see :mod:`jaxpark.decisions`); ``--set key=value`` overrides fields of the
  policy's ``EnvConfig`` (e.g. ``max_steps=500``); ``--finish none|reeds_shepp`` turns the
  Reeds-Shepp finish off or on (default: as the policy was trained).
- a learned method with ``--fallback hybrid_astar``: the hybrid planner. The policy plans every
  case; a case its rollout does not park is planned again by Hybrid A* (``--config`` is then
  the Hybrid A* config), whose trajectory is written; ``time_s`` is the time of both, and the
  record's ``info`` says ``fallback`` (true where Hybrid A* planned it) and ``first_time_s``.

Exit status: 0 on success (whatever the planning results), 2 on a usage error, a bad case file
(the message names the file, case and field), a bad config or an unloadable policy.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import sys

from jaxpark.cli import add_finish_argument, finish_overrides
from jaxpark.planners.dispatch import FALLBACKS, LEARNED, METHODS


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m jaxpark.plan", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--method", required=True, choices=METHODS, help="planner to run")
    p.add_argument("--policy", metavar="DIR", help="policy directory (required for sac, dqn, ddqn)")
    p.add_argument("--cases", required=True, action="extend", nargs="+", metavar="FILE",
                   help="case file(s): jaxpark-cases JSON or TPCAP CSV (several: --cases A B or --cases A --cases B)")
    p.add_argument("--out", required=True, metavar="DIR", help="output directory (created if missing)")
    p.add_argument("--fallback", choices=FALLBACKS,
                   help="learned methods: plan the cases the policy does not park with this planner (the hybrid planner)")
    p.add_argument("--config", metavar="YAML", help="Hybrid A* config (hybrid_astar, or the --fallback)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="config override (repeatable): Hybrid A* keys, or EnvConfig keys for learned methods")
    p.add_argument("--seed", type=int, default=12345,
                   help="seed of the sensor noise (learned methods; the same default and keys as evaluate)")
    add_finish_argument(p)
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p


def _fail(message: str) -> int:
    print(f"error: {message}", file=sys.stderr)
    return 2


def safe_name(name: str) -> str:
    """A file name for a case name (path separators and odd characters become ``_``)."""
    cleaned = re.sub(r"[^A-Za-z0-9._-]+", "_", name).strip("._")
    return cleaned or "case"


def case_record(case, traj) -> dict:
    """The summary entry of one planned case: what check_trajectory says, plus planner info (and
    the TPCAP verdict for a TPCAP case)."""
    from jaxpark.tpcap import is_tpcap_case, tpcap_success
    from jaxpark.trajectory import check_trajectory, path_quality

    check = check_trajectory(case, traj)
    info = {k: v for k, v in traj.info.items()}
    extra = {}
    if is_tpcap_case(case):
        verdict = tpcap_success(case, traj)
        extra = {"tpcap_success": bool(verdict["success"]), "goal_error_m": verdict["goal_error_m"],
                 "goal_error_deg": verdict["goal_error_deg"], "tpcap_problems": list(verdict["problems"]),
                 "origin": [float(v) for v in case.origin]}
    return {
        "strict": bool(check.strict), "loose": bool(check.loose), "collision": not check.collision_free,
        "ok": bool(check.ok), "drivable": bool(check.drivable), "planner_success": bool(traj.success),
        "time_s": float(traj.time_s), "length_m": float(check.length_m), "gear_shifts": int(check.gear_shifts),
        "max_curvature": float(check.max_curvature), "curvature_limit": float(check.curvature_limit),
        "final_position_error_m": float(check.final_position_error),
        "final_yaw_error_rad": float(check.final_yaw_error), "samples": len(traj),
        "drive_s": float(traj.t[-1]) if len(traj) else 0.0, "max_steer_rate": path_quality(traj)["max_steer_rate"],
        "problems": list(check.problems), **extra, "info": info,
    }


def main(argv=None) -> int:
    parser = _parser()
    args = parser.parse_args(argv)
    if args.method in LEARNED and not args.policy:
        parser.error(f"--method {args.method} needs --policy DIR (a trained policy directory)")
    if args.method == "hybrid_astar" and args.policy:
        parser.error("--policy is only for the learned methods (sac, dqn, ddqn)")
    if args.method == "hybrid_astar" and args.fallback:
        parser.error("--fallback is only for the learned methods (Hybrid A* is the fallback)")
    if args.method in LEARNED and args.config and not args.fallback:
        parser.error("--config is the Hybrid A* config (of hybrid_astar or the --fallback); "
                     "for a learned policy use --set KEY=VALUE on its EnvConfig")
    if args.method == "hybrid_astar" and args.finish != "policy":
        parser.error("--finish is only for the learned methods (Hybrid A* plans all the way to the spot)")

    from tqdm import tqdm

    from jaxpark.cases import CaseError, load_cases
    from jaxpark.config import ConfigError

    cases = []
    for path in args.cases:
        try:
            cases += load_cases(path)
        except CaseError as e:
            return _fail(str(e))
        except OSError as e:
            return _fail(f"{path}: {e}")
    names = [safe_name(c.name) for c in cases]
    if len(set(names)) != len(names):
        where = args.cases[0] if len(args.cases) == 1 else ", ".join(args.cases)
        return _fail(f"{where}: case names collide once made file names: {names}")
    from jaxpark.fileio import WriteError, write_json
    from jaxpark.planners.dispatch import make_planner
    from jaxpark.trajectory import quality_summary

    try:
        if args.method == "hybrid_astar":
            planner = make_planner("hybrid_astar", config=args.config, overrides=args.overrides)
        else:
            planner = make_planner(args.method, policy=args.policy, overrides=args.overrides + finish_overrides(args.finish),
                                   seed=args.seed, config=args.config, fallback=args.fallback)
            got = getattr(planner.policy, "method", args.method)
            if got and got != args.method:
                print(f"warning: {args.policy} holds a {got!r} policy, run as --method {args.method}", file=sys.stderr)
    except (ConfigError, ValueError) as e:
        return _fail(str(e))
    try:
        os.makedirs(args.out, exist_ok=True)
    except OSError as e:
        return _fail(f"cannot create --out {args.out}: {e}")

    records = {}
    trajectories = planner.plan(cases)
    for case, fname in tqdm(list(zip(cases, names)), desc=planner.method, unit="case", file=sys.stderr,
                            disable=args.no_progress):
        traj = next(trajectories)
        origin = tuple(getattr(case, "origin", (0.0, 0.0)))
        try:
            # In the frame of the case's file (TPCAP cases are re-centred on loading).
            (traj.shifted(origin) if origin != (0.0, 0.0) else traj).save_csv(os.path.join(args.out, fname + ".csv"))
        except WriteError as e:
            return _fail(str(e))
        records[case.name] = dict(case_record(case, traj), csv=fname + ".csv")

    n = len(records)
    times = sorted(r["time_s"] for r in records.values())
    frac = lambda key: sum(bool(r[key]) for r in records.values()) / n
    summary = {
        "method": planner.method, "compile_s": round(planner.compile_s, 6), "cases": records,
        "n": n, "strict_success": frac("strict"), "loose_success": frac("loose"),
        "collision_rate": frac("collision"), "median_time_s": times[n // 2] if n % 2 else 0.5 * (times[n // 2 - 1] + times[n // 2]),
        "max_time_s": times[-1],
        "cases_file": os.path.abspath(args.cases[0]) if len(args.cases) == 1 else [os.path.abspath(f) for f in args.cases],
        "policy": os.path.abspath(args.policy) if args.policy else None, "config": planner.config,
        "path_quality": quality_summary([{**r, "duration_s": r["drive_s"]} for r in records.values()]),
    }
    fallen = sum(bool(r["info"].get("fallback")) for r in records.values())
    if args.fallback:
        summary["fallback_cases"] = fallen
    tpcap = [r["tpcap_success"] for r in records.values() if "tpcap_success" in r]
    if tpcap:
        summary["tpcap_success"] = sum(tpcap) / len(tpcap)
        summary["tpcap_n"] = len(tpcap)
    try:
        write_json(os.path.join(args.out, "summary.json"), _jsonable(summary))
    except WriteError as e:
        return _fail(str(e))
    print(f"{planner.method}: {n} cases, strict {summary['strict_success']:.0%}, loose {summary['loose_success']:.0%}, "
          f"collisions {summary['collision_rate']:.0%}, "
          + (f"TPCAP solved {sum(tpcap)}/{len(tpcap)}, " if tpcap else "")
          + (f"{fallen} by the {args.fallback} fallback, " if args.fallback else "")
          + f"median {summary['median_time_s'] * 1e3:.1f} ms "
          f"-> {os.path.join(args.out, 'summary.json')}")
    return 0


def _jsonable(value):
    import numpy as np

    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, float) and value != value:
        return None
    return value


if __name__ == "__main__":
    from jaxpark.cli import run_main
    sys.exit(run_main(main, "plan"))
