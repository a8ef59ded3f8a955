"""Planning time and quality per method and scenario: the paper's Table II, measured here.

    python benchmarks/plan_time.py                                   # 20 fresh lots per scenario
    python benchmarks/plan_time.py --cases cases/perpendicular.json cases/parallel.json --json out/plan_time.json
    python benchmarks/plan_time.py --scenarios parallel --n 50 --methods hybrid_astar,sac --markdown out/table2.md
    python benchmarks/plan_time.py --cases cases/mixed.json --methods sac --batched

Cases: every case of the ``--cases`` files, grouped by each case's ``scenario`` field (filtered by
``--scenarios`` when given), or else ``--n`` freshly sampled lots per scenario
(``jaxpark.sample_cases(name, n, seed)``). Every method plans the *same* cases, moving obstacles
included: Hybrid A* treats them as static boxes at t = 0, and :func:`jaxpark.check_trajectory`
judges every trajectory the same way (drivable, collision-free against static, moving and wall
boxes, strictly / loosely parked at the end).

Methods:

- ``hybrid_astar``: :func:`jaxpark.planners.hybrid_astar.plan` per case; its time is ``plan()``'s
  own ``time_s`` (the once-per-process Reeds-Shepp table build is reported apart as ``setup_s``).
- ``sac``, ``dqn``, ``ddqn``: the shipped policy ``POLICIES_DIR/{method}_{scenario}`` (falling back
  to ``{method}_mixed``, or the directory given by ``--policy METHOD=DIR``), loaded with
  ``jaxpark.policies.load_policy`` and driven by the one decision loop (deterministic
  actions, the policy's own ``EnvConfig``; no auto-reset) until it parks, collides or runs out of
  ``max_steps``. The rollout is compiled ahead (``compile_s``, reported apart), then every
  case is timed on its own with ``block_until_ready``. A method whose policy directory is
  missing is skipped with a warning. ``sac`` is the policy on its own (``finish=none``, even for
  a policy trained with the finish) and ``sac+finish`` (``dqn+finish``, ``ddqn+finish``) the same
  policy with the Reeds-Shepp finish (``finish=reeds_shepp``, :mod:`jaxpark.finish`).
- ``sac+fallback`` (``dqn+fallback``, ``ddqn+fallback``): the hybrid planner (``plan``'s
  ``sac+hybrid_astar``), ``sac+finish`` with Hybrid A* planning the cases it does not park (:func:`jaxpark.planners.dispatch.fallback_planner`;
  Hybrid A* with ``--hybrid-config`` / ``--hybrid-set``). A case's time is the policy's rollout
  plus, where it fell back, the search; ``fallback_cases`` counts those.

``--batched`` also plans all cases of a scenario in one vmapped, jitted call
(:func:`jaxpark.decisions.rollout_cases` with the whole group as one batch) and reports cases per second.

Per method and scenario: ``n``, ``median_s``, ``p95_s`` (planning wall time per case),
``strict_success``, ``loose_success``, ``collision_rate``, mean path length, gear shifts, final
position and heading errors, and ``per_case`` records. The JSON (``--json``) follows DESIGN.md §7:
``{"methods": {METHOD: {SCENARIO: {"n", "median_s", "p95_s", "strict_success",
"loose_success", ...}}}, "machine": {...}, "skipped": {...}, "config": {...}}``.
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import platform
import sys
import warnings
from typing import Sequence

import numpy as np

import jax

import jaxpark
from jaxpark.cli import finish_overrides
from jaxpark.cases import Case
from jaxpark.config import ConfigError, apply_overrides
from jaxpark.planners.dispatch import fallback_planner, hybrid_astar_planner, policy_planner
from jaxpark.decisions import policy_runner, rollout_cases
from jaxpark.trajectory import Trajectory, check_trajectory, path_quality, quality_summary

LEARNED = ("sac", "dqn", "ddqn")
#: A learned method deployed with the Reeds-Shepp finish (``--set finish=reeds_shepp``): "sac+finish".
FINISH_SUFFIX = "+finish"
#: The hybrid planner: the method with the finish, and Hybrid A* where it does not park: "sac+fallback".
FALLBACK_SUFFIX = "+fallback"
ALL_METHODS = ("hybrid_astar",) + LEARNED + tuple(m + FINISH_SUFFIX for m in LEARNED) + \
    tuple(m + FALLBACK_SUFFIX for m in LEARNED)


def log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


# ---------------------------------------------------------------------------------------------
# Machine.

def machine() -> dict:
    """CPU model (``/proc/cpuinfo``), cores, JAX version and backend, Python, platform."""
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            cpu = next(line.split(":", 1)[1].strip() for line in f if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    try:
        devices = [str(d) for d in jax.devices()]
    except RuntimeError:
        devices = []
    return {"cpu": cpu, "cores": os.cpu_count(), "jax": jax.__version__, "backend": jax.default_backend(),
            "devices": devices, "python": platform.python_version(), "platform": platform.platform(),
            "jaxpark": getattr(jaxpark, "__version__", "?")}


def machine_line(m: dict) -> str:
    return f"{m['cpu']}, {m['cores']} cores, jax {m['jax']} ({m['backend']}), python {m['python']}"


# ---------------------------------------------------------------------------------------------
# Cases.

def collect_cases(files: Sequence[str], scenarios: Sequence[str] | None, n: int, seed: int) -> dict[str, list[Case]]:
    """``{scenario: cases}`` from the files (grouped by each case's ``scenario``) or sampled."""
    groups: dict[str, list[Case]] = {}
    if files:
        for path in files:
            for case in jaxpark.load_cases(path):
                if scenarios and case.scenario not in scenarios:
                    continue
                groups.setdefault(case.scenario, []).append(case)
        if not groups:
            raise SystemExit(f"error: no case of {list(files)} is in the scenarios {list(scenarios or [])}")
        return groups
    for name in scenarios or jaxpark.SCENARIOS:
        groups[name] = jaxpark.sample_cases(name, n, seed)
    return groups


# ---------------------------------------------------------------------------------------------
# Judging and summarising.

def judge(case: Case, traj: Trajectory) -> dict:
    """One case's record: planning time and what :func:`jaxpark.check_trajectory` says."""
    check = check_trajectory(case, traj)
    return {"name": case.name, "time_s": float(traj.time_s), "strict": bool(check.strict), "loose": bool(check.loose),
            "collision": not check.collision_free, "drivable": bool(check.drivable),
            "own_success": bool(traj.success), "length_m": float(check.length_m), "gear_shifts": int(check.gear_shifts),
            "final_position_error_m": float(check.final_position_error),
            "final_yaw_error_deg": float(np.degrees(abs(check.final_yaw_error))),
            "drive_s": float(traj.t[-1] - traj.t[0]) if len(traj) else 0.0, "samples": len(traj),
            **path_quality(traj)}


def summarize(records: list[dict]) -> dict:
    """The DESIGN.md §7 fields (plus quality means) of a list of per-case records."""
    times = np.array([r["time_s"] for r in records], np.float64)
    mean = lambda key, rs=records: float(np.mean([r[key] for r in rs])) if rs else None
    ok = [r for r in records if r["strict"]]
    return {
        "n": len(records),
        "median_s": float(np.median(times)), "p95_s": float(np.percentile(times, 95)),
        "mean_s": float(times.mean()), "min_s": float(times.min()), "max_s": float(times.max()),
        "strict_success": mean("strict"), "loose_success": mean("loose"), "collision_rate": mean("collision"),
        "mean_length_m": mean("length_m"), "mean_gear_shifts": mean("gear_shifts"),
        "mean_final_position_error_m": mean("final_position_error_m"),
        "mean_final_yaw_error_deg": mean("final_yaw_error_deg"), "mean_drive_s": mean("drive_s"),
        "mean_length_m_strict": mean("length_m", ok), "mean_gear_shifts_strict": mean("gear_shifts", ok),
        "path_quality": quality_summary(records),
    }


# ---------------------------------------------------------------------------------------------
# Methods.

def hybrid_astar_missing() -> str | None:
    """Why Hybrid A* (the ``hybrid_astar`` rows, and the ``+fallback`` rows' fallback) cannot run,
    or None when it can."""
    try:
        from jaxpark.planners import hybrid_astar  # noqa: F401
    except ImportError as e:
        return f"jaxpark.planners.hybrid_astar is not importable ({e})"
    return None


def run_hybrid(cases: list[Case], config) -> tuple[list[dict], dict]:
    planner = hybrid_astar_planner(config)
    records = [judge(case, traj) for case, traj in zip(cases, planner.plan(cases))]
    return records, {"setup_s": planner.compile_s}


def _policies_module():
    # importlib so that a stand-in module placed in sys.modules (tests) is found.
    return importlib.import_module("jaxpark.policies")


def load_learned(policy_dir: str, method: str, max_steps: int | None, finish: bool = False, env_set=()):
    """A policy directory's policy (its own ``EnvConfig``, ``max_steps`` overridden when given,
    then the ``env_set`` overrides, e.g. ``shield_map=true``; deployed with the Reeds-Shepp
    finish when ``finish``, without it otherwise)."""
    policy = _policies_module().load_policy(policy_dir)
    steps = [f"max_steps={int(max_steps)}"] if max_steps else []
    policy = policy.with_env([*env_set, *finish_overrides("reeds_shepp" if finish else "none"), *steps])
    got = getattr(policy, "method", method)
    if got != method:
        warnings.warn(f"{policy_dir} holds a {got!r} policy, benchmarked under {method!r}")
    return policy


def run_learned(method: str, policy, cases: list[Case], seed: int, batched: bool,
                fallback=None) -> tuple[list[dict], dict]:
    """Times ``policy`` on each case on its own (the rollout compiled ahead, ``compile_s``),
    through the planner interface every command uses (:mod:`jaxpark.planners.dispatch`); with
    ``fallback`` (a Hybrid A* ``Planner``) as the hybrid planner."""
    planner = policy_planner(policy, method, seed)
    if fallback is not None:
        planner = fallback_planner(planner, fallback)
    records = []
    for case, traj in zip(cases, planner.plan(cases)):
        record = judge(case, traj)
        if fallback is not None:
            record.update(fallback=bool(traj.info["fallback"]), fallback_reason=traj.info["fallback_reason"],
                          first_time_s=traj.info["first_time_s"])
        records.append(record)
    extra = {"compile_s": planner.compile_s}
    if fallback is not None:
        extra["fallback_cases"] = sum(r["fallback"] for r in records)
    if batched:
        extra["batched"] = run_batched(policy, cases, seed)
    return records, extra


def run_batched(policy, cases: list[Case], seed: int) -> dict:
    """All ``cases`` in one vmapped jitted rollout: compile, then one timed call."""
    timing: dict = {}
    params = jaxpark.make_params(policy.env_config)
    fn, weights = policy_runner(policy)
    rows = [r for _, _, r in rollout_cases(params, fn, cases, policy.action_repeat, seed, len(cases), timing,
                                           policy_params=weights)]
    wall = timing["run_s"]
    return {"n": len(cases), "compile_s": timing["compile_s"], "wall_s": wall, "cases_per_s": len(cases) / wall,
            "env_strict_success": float(np.mean([r["success"] for r in rows])),
            "env_loose_success": float(np.mean([r["loose_success"] for r in rows]))}


def policy_dir_for(method: str, scenario: str, policies_dir: str, overrides: dict[str, str]) -> tuple[str | None, str]:
    """The policy directory of ``method`` for ``scenario``, and a note on how it was chosen."""
    if method in overrides:
        d = overrides[method]
        return (d, "given") if os.path.isdir(d) else (None, f"--policy {method}={d} does not exist")
    exact = os.path.join(policies_dir, f"{method}_{scenario}")
    if os.path.isdir(exact):
        return exact, "exact"
    mixed = os.path.join(policies_dir, f"{method}_mixed")
    if os.path.isdir(mixed):
        return mixed, f"no {exact}; using {mixed}"
    return None, f"no policy directory {exact}" + (f" (nor {mixed})" if mixed != exact else "")


# ---------------------------------------------------------------------------------------------
# Tables.

def _pct(x):
    return "–" if x is None else f"{100 * x:.0f}%"


def _num(x, fmt="{:.2f}"):
    return "–" if x is None else fmt.format(x)


def _time(x):
    if x is None:
        return "–"
    return f"{x * 1e3:.1f} ms" if x < 1.0 else f"{x:.2f} s"


def overall(methods: dict) -> dict:
    """Per method, the quality summary over all its cases of all scenarios."""
    out = {}
    for method, by_scen in methods.items():
        recs = [r for s in by_scen.values() for r in s.get("per_case", [])]
        if recs:
            out[method] = summarize(recs)
    return out


def _quality_cells(q: dict | None) -> list[str]:
    """Gear shifts median / p95 (all cases), p95 of the failures, p95 steering rate (rad/s)."""
    if not q or not q["all"]["n"]:
        return ["–"] * 3
    a, f = q["all"], q["failure"]
    return [f"{a['gear_shifts']['median']:g} / {a['gear_shifts']['p95']:g}",
            f"{f['gear_shifts']['p95']:g}" if f["n"] else "–", f"{a['max_steer_rate']['p95']:.2f}"]


def tables(results: dict, scenarios: Sequence[str]) -> tuple[list[list[str]], list[list[str]], list[list[str]]]:
    """Rows of (1) Table II (methods x scenarios, time + overall quality), (2) details, (3) batched."""
    methods = results["methods"]
    tot = overall(methods)
    head = ["method"] + [f"{s} median (p95)" for s in scenarios] + \
        ["strict", "loose", "collision", "length m", "shifts", "pos err m", "yaw err °"]
    t2 = [head]
    for method, by_scen in methods.items():
        row = [method]
        for s in scenarios:
            r = by_scen.get(s)
            row.append(f"{_time(r['median_s'])} ({_time(r['p95_s'])})" if r else "–")
        o = tot.get(method)
        row += [_pct(o["strict_success"]), _pct(o["loose_success"]), _pct(o["collision_rate"]),
                _num(o["mean_length_m"], "{:.1f}"), _num(o["mean_gear_shifts"], "{:.1f}"),
                _num(o["mean_final_position_error_m"]), _num(o["mean_final_yaw_error_deg"], "{:.1f}")] if o else ["–"] * 7
        t2.append(row)
    detail = [["method", "scenario", "n", "median", "p95", "compile/setup", "strict", "loose", "collision",
               "length m", "shifts", "pos err m", "yaw err °", "drive s", "shifts p50/p95", "fail shifts p95",
               "steer rate p95", "fallback"]]
    for method, by_scen in methods.items():
        for s in scenarios:
            r = by_scen.get(s)
            if not r:
                continue
            warm = r.get("compile_s", r.get("setup_s"))
            detail.append([method, s, str(r["n"]), _time(r["median_s"]), _time(r["p95_s"]), _num(warm, "{:.2f} s"),
                           _pct(r["strict_success"]), _pct(r["loose_success"]), _pct(r["collision_rate"]),
                           _num(r["mean_length_m"], "{:.1f}"), _num(r["mean_gear_shifts"], "{:.1f}"),
                           _num(r["mean_final_position_error_m"]), _num(r["mean_final_yaw_error_deg"], "{:.1f}"),
                           _num(r["mean_drive_s"], "{:.1f}"), *_quality_cells(r.get("path_quality")),
                           str(r["fallback_cases"]) if "fallback_cases" in r else "–"])
    batched = [["method", "scenario", "n", "cases/s", "batch wall", "compile s", "strict (env)"]]
    for method, by_scen in methods.items():
        for s in scenarios:
            b = (by_scen.get(s) or {}).get("batched")
            if b:
                batched.append([method, s, str(b["n"]), f"{b['cases_per_s']:.1f}", _time(b["wall_s"]),
                                f"{b['compile_s']:.1f}", _pct(b["env_strict_success"])])
    return t2, detail, batched


def format_text(rows: list[list[str]]) -> str:
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    line = lambda r: "  ".join(c.ljust(w) if i == 0 else c.rjust(w) for i, (c, w) in enumerate(zip(r, widths)))
    return "\n".join([line(rows[0]), "  ".join("-" * w for w in widths)] + [line(r) for r in rows[1:]])


def format_markdown(rows: list[list[str]]) -> str:
    out = ["| " + " | ".join(rows[0]) + " |", "|" + "|".join([":--"] + ["--:"] * (len(rows[0]) - 1)) + "|"]
    out += ["| " + " | ".join(r) + " |" for r in rows[1:]]
    return "\n".join(out)


def report(results: dict, scenarios: Sequence[str], markdown: bool) -> str:
    t2, detail, batched = tables(results, scenarios)
    fmt = format_markdown if markdown else format_text
    m = results["machine"]
    parts = []
    if markdown:
        parts.append("### Planning time per case (Table II) and quality\n")
        parts.append(f"Machine: {machine_line(m)}. Planning time = wall time of one case (learned: a warm, "
                     "compiled `make_rollout` call, a `lax.while_loop` that stops when the episode ends; "
                     "Hybrid A*: `plan()`'s own time). Success judged by `jaxpark.check_trajectory` for every method.\n")
    else:
        parts.append(f"# {machine_line(m)}")
        parts.append("Table II: planning time per case, median (p95); quality over all scenarios")
    parts.append(fmt(t2))
    parts.append("\n" + ("#### Per scenario\n" if markdown else "Per method and scenario:"))
    parts.append(fmt(detail))
    if len(batched) > 1:
        parts.append("\n" + ("#### Batched (one vmapped call per scenario)\n" if markdown else "Batched (one vmapped call per scenario):"))
        parts.append(fmt(batched))
    if results.get("skipped"):
        parts.append("\n" + ("Skipped: " if markdown else "skipped: ") +
                     "; ".join(f"{k}: {v}" for k, v in results["skipped"].items()))
    return "\n".join(parts) + "\n"


# ---------------------------------------------------------------------------------------------

def main(argv: Sequence[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(prog="benchmarks/plan_time.py", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--cases", nargs="+", default=[], metavar="FILE", help="jaxpark-cases JSON files or TPCAP CSVs (several allowed)")
    parser.add_argument("--scenarios", help="comma-separated scenarios (filters --cases; else which to sample)")
    parser.add_argument("--n", type=int, default=20, help="lots sampled per scenario without --cases (default 20)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the sampled lots and of the rollouts' keys")
    parser.add_argument("--methods", default=",".join(ALL_METHODS), help=f"comma-separated, of {','.join(ALL_METHODS)}")
    parser.add_argument("--policies-dir", default="policies", help="where {method}_{scenario} policy dirs live")
    parser.add_argument("--policy", action="append", default=[], metavar="METHOD=DIR",
                        help="use this policy directory for METHOD on every scenario (repeatable)")
    parser.add_argument("--max-steps", type=int, help="override the policies' max_steps (episode length)")
    parser.add_argument("--set", dest="env_set", action="append", default=[], metavar="KEY=VALUE",
                        help="deploy the learned policies in a changed env (repeatable), e.g. --set shield_map=true")
    parser.add_argument("--hybrid-config", metavar="YAML", help="Hybrid A* config file (default: the planner's defaults)")
    parser.add_argument("--hybrid-set", action="append", default=[], metavar="KEY=VALUE", help="Hybrid A* config override")
    parser.add_argument("--batched", action="store_true", help="also plan each scenario's cases in one vmapped call")
    parser.add_argument("--json", metavar="OUT", help="write the results (DESIGN.md §7 schema) here")
    parser.add_argument("--markdown", metavar="OUT", help="write the tables as Markdown here")
    args = parser.parse_args(argv)

    methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    for m in methods:
        if m not in ALL_METHODS:
            parser.error(f"unknown method {m!r}; choose from {', '.join(ALL_METHODS)}")
    scenarios = [s.strip() for s in args.scenarios.split(",")] if args.scenarios else None
    if scenarios and not args.cases:
        for s in scenarios:
            if s not in jaxpark.SCENARIOS:
                parser.error(f"unknown scenario {s!r}; choose from {', '.join(jaxpark.SCENARIOS)}")
    if args.n < 1:
        parser.error("--n must be at least 1")
    try:  # a bad --set fails here, not as one skipped policy after another
        jaxpark.make_params(apply_overrides(jaxpark.EnvConfig(shield=True), args.env_set, "--set"))
    except (ConfigError, ValueError) as e:
        parser.error(str(e))
    overrides = {}
    for item in args.policy:
        if "=" not in item:
            parser.error(f"--policy takes METHOD=DIR, got {item!r}")
        k, v = item.split("=", 1)
        if k not in LEARNED:
            parser.error(f"--policy {item!r}: METHOD must be one of {', '.join(LEARNED)}")
        overrides[k] = v

    info = machine()
    log(f"# {machine_line(info)}")
    try:
        groups = collect_cases(args.cases, scenarios, args.n, args.seed)
    except jaxpark.CaseError as e:
        parser.exit(2, f"error: {e}\n")
    scen_order = [s for s in (scenarios or list(jaxpark.SCENARIOS)) if s in groups] + \
        [s for s in groups if s not in (scenarios or jaxpark.SCENARIOS)]
    log("cases: " + ", ".join(f"{s} {len(groups[s])}" for s in scen_order))

    results: dict = {"methods": {}, "machine": info, "skipped": {},
                     "config": {"cases": list(args.cases), "scenarios": scen_order, "n": args.n, "seed": args.seed,
                                "methods": methods, "policies_dir": args.policies_dir, "batched": args.batched,
                                "max_steps": args.max_steps, "env_set": list(args.env_set), "hybrid_config": args.hybrid_config,
                                "hybrid_set": list(args.hybrid_set), "command": " ".join(sys.argv)}}
    hybrid_cfg = None
    if args.hybrid_config or args.hybrid_set:
        try:
            from jaxpark.planners import hybrid_astar
            hybrid_cfg = hybrid_astar.load_hybrid_astar_config(args.hybrid_config, args.hybrid_set)
        except ImportError:
            pass               # reported below, where hybrid_astar and the +fallback methods are skipped
        except ConfigError as e:
            parser.error(str(e))
    for method in methods:
        by_scen: dict = {}
        missing = hybrid_astar_missing() if method == "hybrid_astar" or method.endswith(FALLBACK_SUFFIX) else None
        if missing:   # Hybrid A* runs this method, or its fallback
            warnings.warn(f"skipping {method}: {missing}")
            results["skipped"][method] = missing
            continue
        if method == "hybrid_astar":
            for sc in scen_order:
                log(f"hybrid_astar / {sc}: {len(groups[sc])} cases")
                records, extra = run_hybrid(groups[sc], hybrid_cfg)
                by_scen[sc] = {**summarize(records), **extra, "per_case": records}
                if args.batched:
                    by_scen[sc]["batched"] = None  # a sequential search: nothing to vmap
        else:
            base = method.removesuffix(FINISH_SUFFIX).removesuffix(FALLBACK_SUFFIX)   # "sac+finish": sac's policy, with the finish
            with_finish = method != base                                              # "+fallback" has the finish too
            found = {sc: policy_dir_for(base, sc, args.policies_dir, overrides) for sc in scen_order}
            if all(d is None for d, _ in found.values()):
                looked = ", ".join(sorted({os.path.join(args.policies_dir, f"{base}_{sc}") for sc in scen_order + ["mixed"]}))
                msg = (f"no policy directory for {method} (looked for {looked}" + (f"; --policy {overrides[base]}" if base in overrides else "")
                       + "); train one or pass --policy METHOD=DIR")
                warnings.warn(f"skipping {method}: {msg}")
                results["skipped"][method] = msg
                continue
            loaded: dict = {}  # policy dir -> policy, shared by the scenarios that use it
            for sc in scen_order:
                policy_dir, note = found[sc]
                if policy_dir is None:
                    warnings.warn(f"skipping {method} on {sc}: {note}")
                    results["skipped"][f"{method}/{sc}"] = note
                    continue
                if note not in ("exact", "given"):
                    log(f"{method} / {sc}: {note}")
                if policy_dir not in loaded:
                    try:
                        loaded[policy_dir] = load_learned(policy_dir, base, args.max_steps, with_finish, args.env_set)
                    except (ImportError, FileNotFoundError, OSError, ValueError, KeyError) as e:
                        warnings.warn(f"skipping {method} on {sc}: cannot load {policy_dir}: {e}")
                        results["skipped"][f"{method}/{sc}"] = f"cannot load {policy_dir}: {e}"
                        continue
                log(f"{method} / {sc}: {len(groups[sc])} cases, policy {policy_dir}")
                fallback = hybrid_astar_planner(hybrid_cfg) if method.endswith(FALLBACK_SUFFIX) else None
                records, extra = run_learned(method, loaded[policy_dir], groups[sc], args.seed,
                                             args.batched and fallback is None, fallback)
                by_scen[sc] = {**summarize(records), **extra, "policy": policy_dir, "per_case": records}
        if by_scen:
            results["methods"][method] = by_scen

    text = report(results, scen_order, markdown=False)
    print(text, end="")
    if args.markdown:
        os.makedirs(os.path.dirname(os.path.abspath(args.markdown)), exist_ok=True)
        with open(args.markdown, "w", encoding="utf-8") as f:
            f.write(report(results, scen_order, markdown=True))
        log(f"wrote {args.markdown}")
    if args.json:
        os.makedirs(os.path.dirname(os.path.abspath(args.json)), exist_ok=True)
        with open(args.json, "w", encoding="utf-8") as f:
            json.dump(results, f, indent=1)
        log(f"wrote {args.json}")
    return results


if __name__ == "__main__":
    main()
