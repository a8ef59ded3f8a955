"""Helpers that build case files (DESIGN §5) for the tests."""

import copy
import json
import math
import os
import sys
import types

import numpy as np

import jaxpark

FORMAT = "jaxpark-cases/1"

BASE_CASE = {
    "name": "perp-001", "scenario": "perpendicular",
    "lot": {"width": 20.0, "height": 20.0},
    "vehicle": {"length": 3.57, "width": 1.63, "wheelbase": 2.30, "rear_overhang": 0.55, "max_steer": 0.5236},
    "start": {"x": 4.0, "y": 8.0, "yaw": 0.0},
    "spot": {"x": 10.0, "y": 2.5, "yaw": 1.5708, "length": 4.0, "width": 2.0},
    "obstacles": [{"x": 7.5, "y": 2.5, "yaw": 1.5708, "length": 3.6, "width": 1.7}],
    "moving": [{"x": 12.0, "y": 12.0, "yaw": 0.0, "length": 0.5, "width": 0.5, "vx": 0.8, "vy": 0.0}],
}


def case_dict(**overrides):
    d = copy.deepcopy(BASE_CASE)
    for k, v in overrides.items():
        if v is None:
            d.pop(k, None)
        else:
            d[k] = v
    return d


def write(path, cases, fmt=FORMAT, raw=None):
    with open(path, "w", encoding="utf-8") as f:
        if raw is not None:
            f.write(raw)
        else:
            json.dump({"format": fmt, "cases": cases}, f)
    return path


def load_one(tmp_path, case, name="cases.json"):
    return jaxpark.load_cases(write(tmp_path / name, [case]))[0]


def parked_start(spot, car=(3.57, 0.55)):
    """Rear-axle start pose that puts the default car's footprint centred in ``spot``, aligned."""
    length, rear = car
    off = 0.5 * length - rear
    return {"x": spot["x"] - off * math.cos(spot["yaw"]), "y": spot["y"] - off * math.sin(spot["yaw"]),
            "yaw": spot["yaw"]}


def crowded_case(name="crowded"):
    """A case with 32 static and 8 moving boxes, start and spot free."""
    obstacles = []
    for i in range(32):
        row, col = divmod(i, 8)
        obstacles.append({"x": 1.5 + 2.4 * col, "y": 12.0 + 2.0 * row, "yaw": 0.1 * i, "length": 0.6, "width": 0.4})
    moving = [{"x": 1.0 + 2.2 * i, "y": 9.8, "yaw": 0.0, "length": 0.4, "width": 0.4, "vx": 0.5 * (-1) ** i,
               "vy": 0.3} for i in range(8)]
    return case_dict(name=name, obstacles=obstacles, moving=moving,
                     start={"x": 3.0, "y": 6.5, "yaw": 0.0})


def thin_pole_case(tmp_path):
    """BASE_CASE's start with a 0.2 m pole 1.3 m ahead of the front bumper's left corner, and
    nothing else: none of 8 LiDAR rays from the footprint centre reaches it (all read >= 3.9 m)."""
    v = BASE_CASE["vehicle"]
    front = BASE_CASE["start"]["x"] + v["length"] - v["rear_overhang"]   # the bumper's x (yaw 0)
    pole = {"x": front + 1.3, "y": BASE_CASE["start"]["y"] + 0.5 * v["width"] - 0.2, "yaw": 0.0,
            "length": 0.2, "width": 0.2}
    return load_one(tmp_path, case_dict(name="pole", obstacles=[pole], moving=[]))


def collides_at_full_throttle(env, case, steps: int = 60) -> bool:
    """Drives ``case`` straight ahead at full throttle (through the env's shield, if any) until
    the episode ends or ``steps`` steps; whether it ended in a collision."""
    import jax
    import jax.numpy as jnp

    s, step, full = env.reset_to(case, jax.random.key(0)), jax.jit(env.step), jnp.array([0.0, 1.0])
    for _ in range(steps):
        s = step(s, full)
        if bool(s.done):
            break
    return bool(s.info["collision"])


class StandInPolicy:
    """What ``jaxpark.policies.load_policy`` returns, as far as evaluate, plan, render and Table II
    use it, for tests that need no trained policy: ``act`` is a small function of the observation
    (elementwise only, so it gives the same numbers for one case or a batch)."""

    def __init__(self, path, env_config, act, method="sac", action_repeat=2):
        self.path, self.env_config, self._act = os.fspath(path), env_config, act
        self.method, self.action_repeat = method, action_repeat

    def act(self, obs):
        return self._act(obs)

    def with_env(self, overrides):
        assert not overrides
        return self

    def env_params(self):
        return jaxpark.make_params(self.env_config)


def install_stand_in_policies(monkeypatch, load_policy) -> None:
    """Puts a stand-in ``jaxpark.policies`` module whose ``load_policy`` is ``load_policy`` in
    ``sys.modules``, where every command (through ``importlib``) finds it."""
    module = types.ModuleType("jaxpark.policies")
    module.load_policy = load_policy
    monkeypatch.setitem(sys.modules, "jaxpark.policies", module)


def need_extra(module: str):
    """An optional extra's module (``.[gym]``, ``.[peers]``), or a skip of the test file when it is
    not installed; with ``JAXPARK_REQUIRE_EXTRAS=1`` a missing extra fails instead of skipping."""
    import importlib

    import pytest

    if os.environ.get("JAXPARK_REQUIRE_EXTRAS"):
        return importlib.import_module(module)
    return pytest.importorskip(module)
