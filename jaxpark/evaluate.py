"""Evaluate a policy: ``python -m jaxpark.evaluate --policy DIR (--cases FILE | --scenario NAME --episodes N) [--json OUT] [--seed S]``.

Rolls the deterministic policy out on every case through the one decision loop
(:func:`jaxpark.decisions.rollout_cases`: case ``i`` with the noise key ``split(PRNGKey(seed), n)[i]``,
the same as ``python -m jaxpark.plan``), ``--batch`` cases per vmapped call. With ``--cases`` each trajectory is verified by ``jaxpark.check_trajectory``
(drivable, collision-free with sub-step interpolation, strictly parked), and that check decides
``strict``; with ``--scenario`` the simulator's own success flags are used (add ``--check`` to
verify those trajectories too). The JSON (DESIGN.md §7) holds ``n, strict_success,
loose_success, collision_rate, timeout_rate, mean_steps, per_case[{name, strict, loose,
collision, steps}]`` plus timing (``compile_s``, ``plan_ms_per_case``); a progress bar of the
cases done goes to stderr (``--no-progress``: none). ``--set KEY=VALUE`` deploys the policy in a
changed env (a stronger safety shield, no sensor noise, ...) without retraining; the overrides
are recorded in the JSON as ``env_overrides`` (applied after the policy's own ``deploy_env``,
recorded as ``deploy_env``); ``--finish none|reeds_shepp`` turns the
Reeds-Shepp finish off or on whatever the policy was trained with (default: as trained).
``--fallback hybrid_astar`` evaluates the hybrid planner (``jaxpark.planners.dispatch.fallback_planner``):
every case the policy's rollout does not park (the simulator's strict success) is planned again by
Hybrid A* (``--hybrid-config``, default ``configs/hybrid_astar.yaml``), and every trajectory is
judged by ``check_trajectory`` (``--check`` is implied); the JSON adds ``fallback``,
``fallback_config``, ``fallback_cases`` (the cases whose trajectory is Hybrid A*'s),
``fallback_searches`` (where it ran: also where the policy parked with more than
``dispatch.DITHER_SHIFTS`` gear shifts), ``dithered_cases`` (those of them where Hybrid A*'s plan,
with fewer shifts, was taken), ``policy_strict_success``, ``fallback_unparked_rate`` (fell back,
and Hybrid A* neither parked nor collided) and ``fallback_ms_per_case`` (the mean Hybrid A*
time of its searches), and each case ``fallback``, ``fallback_reason``, ``policy_strict`` and,
where it ran, ``fallback_s``; ``timeout_rate`` counts the policy's timeouts that did not fall
back (none).
"""

from __future__ import annotations

import argparse
import json
import sys
import time

from jaxpark.cli import add_finish_argument, finish_overrides
from jaxpark.scenarios import ALL_SCENARIOS


def _parser():
    p = argparse.ArgumentParser(prog="python -m jaxpark.evaluate", description="Evaluate a trained parking policy.")
    p.add_argument("--policy", required=True, help="policy directory (OUT/policy of jaxpark.train, or policies/sac_X)")
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--cases", help="a jaxpark-cases JSON file or TPCAP CSV")
    src.add_argument("--scenario", choices=ALL_SCENARIOS, help="fresh random lots of this scenario")
    p.add_argument("--episodes", type=int, default=100, help="number of random lots with --scenario (default 100)")
    p.add_argument("--seed", type=int, default=12345, help="seed of the random lots and of the sensor noise")
    p.add_argument("--check", action="store_true", help="verify the trajectories with check_trajectory with --scenario too")
    p.add_argument("--batch", type=int, default=256, help="cases rolled out per vmapped call")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="deploy the policy in a changed env: override a field of its env config (repeatable), "
                        "e.g. --set shield_rays=128; the observation's size cannot change")
    add_finish_argument(p)
    p.add_argument("--fallback", choices=("hybrid_astar",),
                   help="plan the cases the policy does not park with this planner (the hybrid planner); implies --check")
    p.add_argument("--hybrid-config", metavar="YAML",
                   help="the --fallback's Hybrid A* config (default: configs/hybrid_astar.yaml when present)")
    p.add_argument("--json", default=None, help="write the results here")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p


def evaluate(policy, cases, seed: int = 0, check: bool = True, batch: int = 256, fallback=None,
             progress: bool = False) -> dict:
    """Results dict (DESIGN.md §7) of ``policy`` (a LoadedPolicy) on a list of cases, with the path
    quality of every case (``jaxpark.trajectory.path_quality``: length, gear shifts, duration,
    largest steering rate) and its summary over successes and failures (``path_quality``).
    ``fallback`` (a :class:`jaxpark.planners.dispatch.Planner`) plans the cases the policy's
    rollout does not park; its trajectories are always checked. ``progress`` shows a bar of the
    cases done on stderr (it moves a batch at a time; the first waits for the compilation)."""
    import numpy as np
    from tqdm import tqdm

    from jaxpark.decisions import policy_runner, rollout_cases, trajectory_from_rollout
    from jaxpark.planners.dispatch import with_fallback
    from jaxpark.trajectory import check_trajectory, path_quality, quality_summary

    per_case, timing = [], {"compile_s": 0.0, "run_s": 0.0}
    ec = policy.env_config
    judge = lambda case, traj: check_trajectory(case, traj, max_speed=ec.max_speed, strict_yaw_deg=ec.strict_yaw_deg,
                                                  strict_speed=ec.strict_speed, loose_distance=ec.loose_distance,
                                                  loose_yaw_deg=ec.loose_yaw_deg)
    fn, weights = policy_runner(policy)
    runs = rollout_cases(policy.env_params(), fn, cases, policy.action_repeat, seed, batch, timing, policy_params=weights)
    runs = tqdm(runs, total=len(cases), desc=f"{policy.method} rollouts", unit="case", file=sys.stderr,
                disable=not progress)
    for index, case, one in runs:
        entry = {"name": case.name or f"case-{index:03d}", "strict": bool(one["success"]), "loose": bool(one["loose_success"]),
                 "collision": bool(one["collision"]), "steps": int(one["steps"])}
        traj = trajectory_from_rollout(one, ec.dt, policy.method)
        entry.update(path_quality(traj))
        if check:
            res = judge(case, traj)
            entry.update(strict=bool(res.ok), loose=bool(res.loose), collision=not res.collision_free or entry["collision"],
                         sim_strict=bool(one["success"]))
        if fallback is not None:   # the policy did not park, or dithered: the fallback plans the case
            chosen, why = with_fallback(traj, lambda: next(iter(fallback.plan([case]))))
            entry.update(policy_strict=entry["strict"], fallback=why in ("failed", "dithered"), fallback_reason=why)
            if why != "first":
                entry["fallback_s"] = float(chosen.time_s) - float(traj.time_s)
            if entry["fallback"]:
                res = judge(case, chosen)
                entry.update(strict=bool(res.ok), loose=bool(res.loose), collision=not res.collision_free,
                             steps=len(chosen) - 1, **path_quality(chosen))
        per_case.append(entry)
    compile_s, run_s = timing["compile_s"], timing["run_s"]
    n = len(per_case)
    mean = lambda key: float(np.mean([c[key] for c in per_case])) if n else 0.0
    # A timeout is the policy's running out of max_steps; a fallback's trajectory does not time out.
    ran_out = lambda c: not c["strict"] and not c["collision"] and not c.get("fallback") and c["steps"] >= int(ec.max_steps)
    timeout = float(np.mean([ran_out(c) for c in per_case])) if n else 0.0
    extra = {}
    if fallback is not None:
        fallback_times = [c["fallback_s"] for c in per_case if "fallback_s" in c]
        unparked = [c["fallback"] and not c["strict"] and not c["collision"] for c in per_case]
        extra = {"fallback": fallback.method, "fallback_config": fallback.config,
                 "fallback_cases": sum(c["fallback"] for c in per_case), "fallback_searches": len(fallback_times),
                 "dithered_cases": sum(c["fallback_reason"] == "dithered" for c in per_case),
                 "policy_strict_success": mean("policy_strict"),
                 "fallback_unparked_rate": float(np.mean(unparked)) if n else 0.0,
                 "fallback_ms_per_case": round(1000 * float(np.mean(fallback_times)), 3) if fallback_times else 0.0}
    return {"n": n, "strict_success": mean("strict"), "loose_success": mean("loose"), "collision_rate": mean("collision"),
            "timeout_rate": timeout, "mean_steps": mean("steps"), "method": policy.method, "policy": policy.path,
            "checked": bool(check), "compile_s": round(max(compile_s, 0.0), 3),
            "plan_ms_per_case": round(1000 * run_s / max(n, 1), 3), **extra, "path_quality": quality_summary(per_case),
            "per_case": per_case}


def describe_quality(summary: dict) -> str:
    """One line of path quality: median / 95th percentile of each metric, successes and failures."""
    parts = []
    for group in ("success", "failure"):
        q = summary.get(group) or {}
        if not q.get("n"):
            continue
        cell = lambda key, unit="": f"{q[key]['median']:g} / {q[key]['p95']:g}{unit}"
        parts.append(f"{group} (n={q['n']}): gear shifts {cell('gear_shifts')}, length {cell('length_m', ' m')}, "
                     f"duration {cell('duration_s', ' s')}, max steering rate {cell('max_steer_rate', ' rad/s')}")
    return "path quality, median / p95: " + "; ".join(parts)


def _fail(message) -> int:
    """Prints ``error: MESSAGE`` on stderr; the exit status of a usage or input error."""
    print(f"error: {message}", file=sys.stderr)
    return 2


def main(argv=None) -> int:
    args = _parser().parse_args(argv)
    if args.batch < 1:
        return _fail(f"--batch must be >= 1, got {args.batch}")
    from jaxpark.cases import CaseError, load_cases
    from jaxpark.policies import load_policy
    from jaxpark.scenarios import sample_cases

    try:
        overrides = list(args.set) + finish_overrides(args.finish)
        policy = load_policy(args.policy).with_env(overrides)     # validates the overridden env too
    except ValueError as e:
        return _fail(e)
    if args.cases:
        try:
            cases = load_cases(args.cases)
        except (CaseError, OSError) as e:
            return _fail(e)
        check = True
    else:
        if args.episodes < 1:
            return _fail("--episodes must be >= 1")
        params = policy.env_params()
        cases = sample_cases(args.scenario, args.episodes, seed=args.seed, car=params.car,
                             lot=(policy.env_config.lot_width, policy.env_config.lot_height))
        check = args.check or bool(args.fallback)   # the fallback's plans are checked: so are the policy's
    if not cases:
        return _fail("no cases")
    if args.hybrid_config and not args.fallback:
        return _fail("--hybrid-config is the config of --fallback hybrid_astar")
    fallback = None
    if args.fallback:
        from jaxpark.config import ConfigError
        from jaxpark.planners.dispatch import hybrid_astar_planner
        try:
            fallback = hybrid_astar_planner(args.hybrid_config)
        except (ConfigError, ValueError) as e:
            return _fail(e)
    result = evaluate(policy, cases, seed=args.seed, check=check, batch=args.batch, fallback=fallback,
                      progress=not args.no_progress)
    result["source"] = args.cases or f"{args.scenario} x {args.episodes} (seed {args.seed})"
    if getattr(policy, "deploy_env", ()):   # the policy's own deployment overrides, applied before --set
        result["deploy_env"] = list(policy.deploy_env)
    if overrides:
        result["env_overrides"] = overrides
    print(json.dumps({k: v for k, v in result.items() if k not in ("per_case", "path_quality")}))
    if result.get("path_quality"):
        print(describe_quality(result["path_quality"]))
    if args.json:
        from jaxpark.fileio import WriteError, write_json
        try:
            write_json(args.json, result)
        except WriteError as e:   # the results are printed above, not lost
            print(f"error: {e}", file=sys.stderr)
            return 1
    return 0


if __name__ == "__main__":
    from jaxpark.cli import run_main
    sys.exit(run_main(main, "evaluate"))
