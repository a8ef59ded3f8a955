"""Why a policy fails: every episode on fresh lots sorted by outcome and, for collisions, by what was hit.

    python benchmarks/failure_modes.py --policy policies/sac_mixed [--scenario mixed] [--episodes 500]
                                       [--seed 123] [--set shield_rays=128] [--json OUT]

The policy drives :func:`jaxpark.decisions.rollout_cases` (the batched rollout behind ``evaluate``)
on ``--episodes`` lots of ``jaxpark.scenarios.sample_cases(scenario, n, seed)``. Each episode
ends as one of:

- ``strict``: parked (the simulator's strict success);
- ``collision``, split by the obstacles the footprint overlaps at the colliding step, named by the
  generator's slot layout (:mod:`jaxpark.scenarios`): the two ``neighbours`` right beside the spot,
  the rest of the ``row``, the ``far row`` across the aisle, ``pillars`` (> 0.4 m) and ``cones``
  (<= 0.4 m) of the mixed lot, ``pedestrians`` (moving boxes) and the ``wall``; with the speed, the
  time and the distance to the spot at the moment of contact;
- ``timeout``: ``max_steps`` ran out, split into ``near`` (the footprint centre within 1 m of the
  spot's) and ``far``.

``--set KEY=VALUE`` overrides a field of the policy's env config (``shield=true``,
``shield_rays=128``, ``lidar_noise=0``), so one trained policy can be diagnosed under another
sensor or shield setting. Prints a table and writes the counts and per-episode rows as JSON
(default ``benchmarks/results/failures_<policy>_<scenario>.json``).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
from collections import Counter

import numpy as np

SLOTS = {  # the generators' static-slot layout: (first index, last index + 1, class)
    "perpendicular": [(0, 1, "neighbours"), (3, 4, "neighbours"), (1, 3, "row"), (4, 6, "row"), (6, 12, "far row")],
    "parallel": [(0, 1, "neighbours"), (3, 4, "neighbours"), (1, 3, "row"), (4, 6, "row"), (6, 10, "far row")],
    "mixed": [(0, 1, "neighbours"), (3, 4, "neighbours"), (1, 3, "row"), (4, 6, "row"), (6, 12, "far row"),
              (12, 18, "pillars")],
}
CONE_SIZE = 0.4    # m: mixed-lot posts this size or smaller are cones (jaxpark.scenarios.mixed)
NEAR_SPOT = 1.0    # m: a timeout this close to the spot centre is "near"


def _parser():
    p = argparse.ArgumentParser(prog="python benchmarks/failure_modes.py", description=__doc__.split("\n")[0])
    p.add_argument("--policy", required=True, help="a policy directory (policies/X or OUT/policy)")
    p.add_argument("--scenario", default=None, choices=["perpendicular", "parallel", "mixed"],
                   help="lots to drive (default: the policy's own scenario)")
    p.add_argument("--episodes", type=int, default=500)
    p.add_argument("--seed", type=int, default=123, help="seed of the lots and of the sensor noise")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a field of the policy's env config (repeatable), e.g. shield_rays=128")
    p.add_argument("--batch", type=int, default=256, help="lots rolled out per vmapped call")
    p.add_argument("--json", default=None, help="output file (default benchmarks/results/failures_<policy>_<scenario>.json)")
    return p


def hit_classes(case, rows, scenario: str, dt: float) -> list[str]:
    """The classes of everything the footprint overlaps at the last recorded pose of ``rows``
    (one ``make_rollout`` episode that ended in a collision), in the slot layout of ``scenario``."""
    from jaxpark import geometry
    from jaxpark.trajectory import moving_obstacle_track

    k = int(rows["steps"])
    foot = np.asarray(case.car.footprint(rows["x"][k], rows["y"][k], rows["yaw"][k]), np.float32)
    classes = []
    static = np.asarray(case.obstacles, np.float32)
    mask = np.asarray(case.obstacle_mask, bool)
    overlap = np.asarray(geometry.boxes_overlap(foot[None], static)) & mask if len(static) else np.zeros(0, bool)
    for index in np.flatnonzero(overlap):
        name = "other"
        for lo, hi, label in SLOTS[scenario]:
            if lo <= index < hi:
                name = label
        if name == "pillars" and max(static[index, 3], static[index, 4]) <= CONE_SIZE + 1e-6:
            name = "cones"
        classes.append(name)
    if np.any(case.moving_mask):
        poses = np.stack([rows["x"][:k + 1], rows["y"][:k + 1], rows["yaw"][:k + 1]], axis=1)
        moving = moving_obstacle_track(case, k + 1, dt, poses)[k][:, :5]
        if np.any(np.asarray(geometry.boxes_overlap(foot[None], moving)) & np.asarray(case.moving_mask, bool)):
            classes.append("pedestrians")
    lot = np.asarray(case.lot, np.float32)
    if bool(geometry.box_outside_lot(foot, lot[0], lot[1])):
        classes.append("wall")
    return sorted(set(classes)) or ["unresolved"]


def diagnose(policy, cases, scenario: str, seed: int = 123, batch: int = 256) -> list[dict]:
    """One row per case: outcome, what was hit, speed (m/s), time (s) and spot distance (m)."""
    from jaxpark.decisions import policy_runner, rollout_cases

    dt = float(policy.env_config.dt)
    out = []
    fn, weights = policy_runner(policy)
    for index, case, one in rollout_cases(policy.env_params(), fn, cases, policy.action_repeat, seed, batch,
                                          policy_params=weights):
        k = int(one["steps"])
        center = np.asarray(case.car.footprint(one["x"][k], one["y"][k], one["yaw"][k]))[:2]
        spot_dist = float(np.hypot(*(center - np.asarray(case.spot)[:2])))
        row = {"case": index, "steps": k, "time_s": round(k * dt, 2), "speed": round(abs(float(one["v"][k])), 3),
               "spot_dist": round(spot_dist, 3)}
        if bool(one["success"]):
            row["outcome"] = "strict"
        elif bool(one["collision"]):
            row.update(outcome="collision", hit=hit_classes(case, one, scenario, dt))
        else:
            row.update(outcome="timeout", where="near" if spot_dist <= NEAR_SPOT else "far")
        out.append(row)
    return out


def summarise(rows: list[dict]) -> dict:
    """Counts by outcome, by hit class and by timeout place, and collision speed/time medians."""
    n = len(rows)
    hits = [r for r in rows if r["outcome"] == "collision"]
    return {
        "n": n,
        "outcomes": dict(Counter(r["outcome"] for r in rows)),
        "collisions_by_class": dict(Counter(c for r in hits for c in r["hit"]).most_common()),
        "timeouts": dict(Counter(r["where"] for r in rows if r["outcome"] == "timeout")),
        "collision_median_speed": float(np.median([r["speed"] for r in hits])) if hits else None,
        "collision_median_time_s": float(np.median([r["time_s"] for r in hits])) if hits else None,
        "collision_median_spot_dist": float(np.median([r["spot_dist"] for r in hits])) if hits else None,
        "collisions_within_2m_of_spot": sum(r["spot_dist"] <= 2.0 for r in hits),
    }


def main(argv=None) -> int:
    args = _parser().parse_args(argv)
    from jaxpark.policies import load_policy
    from jaxpark.scenarios import sample_cases

    if args.episodes < 1:
        print("error: --episodes must be >= 1", file=sys.stderr)
        return 2
    try:
        policy = load_policy(args.policy).with_env(args.set)
        params = policy.env_params()
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    scenario = args.scenario or policy.env_config.scenario
    cases = sample_cases(scenario, args.episodes, seed=args.seed, car=params.car,
                         lot=(policy.env_config.lot_width, policy.env_config.lot_height))
    rows = diagnose(policy, cases, scenario, seed=args.seed, batch=args.batch)
    summary = {"policy": args.policy, "scenario": scenario, "seed": args.seed, "overrides": args.set,
               "env": dataclasses.asdict(policy.env_config), **summarise(rows)}
    n = summary["n"]
    print(f"{args.policy} on {n} {scenario} lots (seed {args.seed}){' with ' + ', '.join(args.set) if args.set else ''}")
    for outcome, count in sorted(summary["outcomes"].items(), key=lambda kv: -kv[1]):
        print(f"  {outcome:10s} {count:5d}  {100 * count / n:5.1f} %")
    for name, count in summary["collisions_by_class"].items():
        print(f"    hit {name:12s} {count:5d}")
    for where, count in summary["timeouts"].items():
        print(f"    timeout {where:8s} {count:5d}")
    if summary["collision_median_speed"] is not None:
        print(f"  collisions: median speed {summary['collision_median_speed']:.2f} m/s, median time "
              f"{summary['collision_median_time_s']:.1f} s, {summary['collisions_within_2m_of_spot']} within 2 m of the spot")
    path = args.json or os.path.join("benchmarks", "results",
                                     f"failures_{os.path.basename(os.path.normpath(args.policy))}_{scenario}.json")
    os.makedirs(os.path.dirname(path) or ".", exist_ok=True)
    with open(path, "w") as f:
        json.dump({**summary, "episodes": rows}, f, indent=1)
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
