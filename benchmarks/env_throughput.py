"""Env steps per second of the jaxpark simulator, per scenario and number of vmapped lots.

    python benchmarks/env_throughput.py                       # 1 ... 16384 lots, all scenarios
    python benchmarks/env_throughput.py --lots 4096 --peer    # + highway-env parking-v0 side by side
    python benchmarks/env_throughput.py --lots 4096 --lot-bank 0   # a lot generated at every reset
    python benchmarks/env_throughput.py --json out/env_throughput.json

Each measurement runs ``--steps`` auto-resetting steps with uniform random actions inside one
jitted ``lax.scan`` (default sensors: 64 LiDAR rays with noise, 16 x 16 grid), after a first call
that compiles (reported apart as ``compile_s``). Steps/s = lots x steps / best wall time of
``--repeats`` runs. ``--peer`` measures highway-env's ``parking-v0`` (``pip install highway-env``)
with random actions in the same process and prints the ratio.

Reset distribution (``--lot-bank``): by default (``lots``, since issue 21) a done lot restarts on
one of a bank of as many pre-sampled random lots as there are lots (``EnvConfig.lot_bank``);
``--lot-bank 0`` generates a fresh lot at every reset (every lot pays for the generator on every
step, because ``jnp.where`` evaluates both branches); ``--lot-bank N`` a bank of N lots.

Devices: the lots are split over all local devices (:func:`jaxpark.sharding.local_mesh`, each
device stepping its own with :func:`jaxpark.sharding.over_lots`); on a CPU that is one device
unless ``XLA_FLAGS=--xla_force_host_platform_device_count=N`` splits it (``benchmarks/scaling.py``
compares the counts). ``--lots`` must then be a multiple of the device count.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time

import jax
import jax.numpy as jnp

import jaxpark
from jaxpark import sharding


def measure(scenario: str, lots: int, steps: int, repeats: int, lot_bank, mesh=None) -> dict:
    """One scenario at ``lots`` lots split over ``mesh`` (default: all local devices)."""
    lot_bank = lots if lot_bank == "lots" else int(lot_bank)
    mesh = sharding.local_mesh() if mesh is None else mesh
    if lots % sharding.mesh_size(mesh):
        sys.exit(f"--lots ({lots}) must be a multiple of the {sharding.mesh_size(mesh)} devices")
    env = jaxpark.make(scenario, lot_bank=lot_bank)
    params = env.params
    batched_step = sharding.over_lots(jax.vmap(lambda s, a: jaxpark.step(params, s, a)), mesh)

    @jax.jit
    def run(states, key):
        def body(states, k):
            actions = jax.random.uniform(k, (lots, 2), minval=-1.0, maxval=1.0)
            states = batched_step(states, actions)
            return states, states.done.sum()
        return jax.lax.scan(body, states, jax.random.split(key, steps))

    states = sharding.put_lots(jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.key(0), lots)), mesh)
    start = time.perf_counter()
    for k in (1, 2):     # split over devices, the second call compiles for the placement the first returned
        states, dones = jax.block_until_ready(run(states, jax.random.key(k)))
        if sharding.mesh_size(mesh) == 1:
            break
    compile_s = time.perf_counter() - start
    best = float("inf")
    episodes = 0
    for r in range(repeats):
        start = time.perf_counter()
        states, dones = jax.block_until_ready(run(states, jax.random.key(3 + r)))
        best = min(best, time.perf_counter() - start)
        episodes += int(dones.sum())
    return {"scenario": scenario, "lots": lots, "steps": steps, "lot_bank": lot_bank,
            "steps_per_s": lots * steps / best, "compile_s": compile_s, "best_run_s": best,
            "episodes_ended": episodes}


def measure_highway_env(seconds: float) -> dict:
    try:
        import gymnasium as gym
        import highway_env  # noqa: F401  (registers the envs)
    except ImportError:
        sys.exit("--peer needs highway-env: pip install highway-env")
    env = gym.make("parking-v0")
    env.reset(seed=0)
    steps, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        steps += 1
        if terminated or truncated:
            env.reset()
    elapsed = time.perf_counter() - start
    return {"env": "highway-env parking-v0", "version": getattr(highway_env, "__version__", "?"),
            "steps_per_s": steps / elapsed, "steps": steps}


def machine() -> dict:
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next(line.split(":", 1)[1].strip() for line in f if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    return {"cpu": cpu, "cores": os.cpu_count(), "jax": jax.__version__, "backend": jax.default_backend()}


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenarios", default=",".join(jaxpark.SCENARIOS), help="comma-separated scenarios")
    parser.add_argument("--lots", default="1,16,256,1024,4096,16384", help="comma-separated numbers of lots")
    parser.add_argument("--steps", type=int, default=50, help="steps per timed run")
    parser.add_argument("--repeats", type=int, default=3, help="timed runs per point (best is kept)")
    parser.add_argument("--lot-bank", default="lots",
                        help="auto-reset from a bank of this many pre-sampled lots; 'lots' (the default): as many "
                             "as there are lots; 0: generate a fresh lot at every reset")
    parser.add_argument("--peer", action="store_true", help="also measure highway-env parking-v0")
    parser.add_argument("--peer-seconds", type=float, default=10.0)
    parser.add_argument("--json", help="write the results here")
    args = parser.parse_args(argv)
    lots = [int(n) for n in args.lots.split(",")]
    if args.lot_bank != "lots" and not (args.lot_bank.isdigit()):
        parser.error(f"--lot-bank must be a number of lots or 'lots', got {args.lot_bank!r}")
    scenarios = [s.strip() for s in args.scenarios.split(",")]
    for s in scenarios:
        if s not in jaxpark.SCENARIOS:
            parser.error(f"unknown scenario {s!r}; choose from {', '.join(jaxpark.SCENARIOS)}")
    info = machine()
    print(f"# {info['cpu']}, {info['cores']} cores, jax {info['jax']} ({info['backend']}), lot_bank={args.lot_bank}")
    peer = measure_highway_env(args.peer_seconds) if args.peer else None
    if peer:
        print(f"highway-env parking-v0: {peer['steps_per_s']:.0f} steps/s")
    results = []
    print(f"{'scenario':>14} {'lots':>6} {'steps/s':>12} {'compile s':>10}" + ("  x highway-env" if peer else ""))
    for scenario in scenarios:
        for n in lots:
            r = measure(scenario, n, args.steps, args.repeats, args.lot_bank)
            if peer:
                r["ratio_vs_highway_env"] = r["steps_per_s"] / peer["steps_per_s"]
            results.append(r)
            extra = f"  {r['ratio_vs_highway_env']:12.0f}x" if peer else ""
            print(f"{scenario:>14} {n:>6} {r['steps_per_s']:12.0f} {r['compile_s']:10.1f}{extra}", flush=True)
    if args.json:
        os.makedirs(os.path.dirname(os.path.abspath(args.json)), exist_ok=True)
        with open(args.json, "w") as f:
            json.dump({"machine": info, "peer": peer, "results": results, "command": " ".join(sys.argv)}, f, indent=1)
        print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
