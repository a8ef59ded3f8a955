"""Every shipped policy re-evaluated and compared, case by case, with its recorded evaluation.

    python benchmarks/shipped_policies.py                                  # 1000 fresh lots each
    python benchmarks/shipped_policies.py --policies sac_mixed,ddqn_parallel --json out/shipped.json

For each ``policies/NAME`` the recorded evaluation is ``benchmarks/results/eval_NAME.json``
(written by ``python -m jaxpark.evaluate --policy policies/NAME --scenario S --episodes 1000
--check --json ...``, seed 12345). The policy is evaluated again the same way and the table
gives both strict success rates and the number of lots whose outcome (strict, loose,
collision, steps) changed. A refactor that keeps every number shows 0 changed lots; a change
of the simulator or the decision loop shows how far it moved each policy.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
FIELDS = ("strict", "loose", "collision", "steps")


def compare(recorded: dict, now: dict) -> dict:
    """Rates of both evaluations and the lots whose outcome differs."""
    old = {c["name"]: c for c in recorded["per_case"]}
    changed = [c["name"] for c in now["per_case"] if any(old.get(c["name"], {}).get(f) != c[f] for f in FIELDS)]
    return {"n": now["n"], "recorded_strict": recorded["strict_success"], "strict": now["strict_success"],
            "delta_points": round(100 * (now["strict_success"] - recorded["strict_success"]), 2),
            "changed_lots": len(changed), "first_changed": changed[:10]}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="benchmarks/shipped_policies.py", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--policies", default=None, help="comma-separated names under policies/ (default: all)")
    p.add_argument("--results", default=os.path.join(ROOT, "benchmarks", "results"), help="recorded eval_NAME.json files")
    p.add_argument("--json", default=None, help="write the comparison here")
    args = p.parse_args(argv)

    from jaxpark.evaluate import evaluate
    from jaxpark.policies import load_policy
    from jaxpark.scenarios import sample_cases

    names = args.policies.split(",") if args.policies else sorted(
        d for d in os.listdir(os.path.join(ROOT, "policies")) if os.path.isdir(os.path.join(ROOT, "policies", d)))
    rows = {}
    print(f"{'policy':<20} {'n':>5} {'recorded':>9} {'now':>7} {'delta':>7} {'changed lots':>13} {'s':>6}")
    for name in names:
        path = os.path.join(args.results, f"eval_{name}.json")
        if not os.path.exists(path):
            print(f"{name:<20} no recorded evaluation {path}; skipped", file=sys.stderr)
            continue
        with open(path, encoding="utf-8") as f:
            recorded = json.load(f)
        policy = load_policy(os.path.join(ROOT, "policies", name))
        ec = policy.env_config
        seed = 12345
        t = time.perf_counter()
        cases = sample_cases(ec.scenario, recorded["n"], seed=seed, car=policy.env_params().car,
                             lot=(ec.lot_width, ec.lot_height))
        now = evaluate(policy, cases, seed=seed, check=bool(recorded.get("checked", True)))
        rows[name] = {**compare(recorded, now), "seconds": round(time.perf_counter() - t, 1)}
        r = rows[name]
        print(f"{name:<20} {r['n']:>5} {r['recorded_strict']:>9.3f} {r['strict']:>7.3f} {r['delta_points']:>+7.2f} "
              f"{r['changed_lots']:>13} {r['seconds']:>6.0f}", flush=True)
    if args.json:
        with open(args.json, "w", encoding="utf-8") as f:
            json.dump(rows, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
