"""Sample random lots of a scenario and save them as a ``jaxpark-cases/1`` file.

    python -m jaxpark.make_cases --scenario perpendicular -n 100 --seed 7 --out cases/perp.json
    python -m jaxpark.make_cases --scenario mixed -n 20 --no-moving --car tpcap --out mixed.json
"""

from __future__ import annotations

import argparse
import os
import sys

import jaxpark
from jaxpark.cases import save_cases
from jaxpark.fileio import WriteError
from jaxpark.scenarios import ALL_SCENARIOS, sample_cases
from jaxpark.vehicle import CAR_PRESETS, car_preset

#: m, the lot of configs/sac_tpcap.yaml.
TPCAP_LOT = (28.0, 28.0)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m jaxpark.make_cases", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenario", required=True, choices=ALL_SCENARIOS)
    parser.add_argument("-n", "--num", type=int, default=100, help="number of lots (default 100)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--car", default="default", choices=sorted(CAR_PRESETS))
    parser.add_argument("--no-moving", action="store_true", help="drop moving obstacles (static planners)")
    parser.add_argument("--out", required=True, help="output JSON file")
    args = parser.parse_args(argv)
    if args.num < 1:
        parser.error("-n must be at least 1")
    lot = TPCAP_LOT if args.scenario == "tpcap" else (20.0, 20.0)   # the lots the shipped configs train on
    cases = sample_cases(args.scenario, args.num, seed=args.seed, car=car_preset(args.car), lot=lot)
    if args.no_moving:
        cases = [c.replace(moving_mask=c.moving_mask & False) for c in cases]
    try:
        os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
        save_cases(args.out, cases)
    except OSError as e:
        print(f"error: {e}" if isinstance(e, WriteError) else f"error: cannot write {args.out}: {e.strerror or e}",
              file=sys.stderr)
        return 2
    jaxpark.load_cases(args.out)  # what we wrote must load
    print(f"wrote {len(cases)} {args.scenario} cases to {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
