"""Lots across devices: a one-axis :class:`jax.sharding.Mesh` named ``lots``.

Everything batched in jaxpark has the lots (or the replay rows) on its leading axis, so one
mesh axis carries it all: lot arrays are split along that axis over the devices, everything
else (network parameters, optimiser state, the replay buffer, counters) is replicated. The
programs stay the single-device programs: ``jax.jit`` partitions them from the placement of
their inputs and the constraints below (GSPMD), so a mean over a sharded batch becomes a
cross-device all-reduce, and the gradients are averaged across devices without a line of
collective code. The numbers that define a run (lots, batch size, episodes) are global: a config
means the same run on one device or many, up to the order of floating-point sums.

With several processes (:func:`initialize_distributed`) the mesh spans the devices of every
process; each process drives its own and :func:`to_host` gathers a global value onto every
process (a collective: all processes call it).

    mesh = make_mesh()                       # all devices (``devices=n``: n per process)
    states = put_lots(states, mesh)          # f32[lots, ...] leaves split over the devices
    params = put_replicated(params, mesh)
"""

from __future__ import annotations

import os
from typing import Any

import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

AXIS = "lots"   #: the mesh axis the lots and the replay rows are split along

#: Environment variables :func:`initialize_distributed` reads when its arguments are not given.
ENV_COORDINATOR = "JAX_COORDINATOR_ADDRESS"
ENV_NUM_PROCESSES = "JAX_NUM_PROCESSES"
ENV_PROCESS_ID = "JAX_PROCESS_ID"


def process_devices(devices: int = 0) -> list:
    """The devices a mesh of ``devices`` per process uses: the first ``devices`` local devices of
    every process (all of them for 0), in process order. ``ValueError`` when a process has fewer."""
    if devices < 0:
        raise ValueError(f"devices must be >= 0 (0: all local devices), got {devices}")
    by_process: dict[int, list] = {}
    for d in jax.devices():
        by_process.setdefault(d.process_index, []).append(d)
    chosen = []
    for p in sorted(by_process):
        local = by_process[p]
        if devices > len(local):
            raise ValueError(f"devices is {devices}, but process {p} has {len(local)} "
                             f"{jax.default_backend()} device{'s' if len(local) != 1 else ''} "
                             f"(on a CPU: XLA_FLAGS=--xla_force_host_platform_device_count=N)")
        chosen += local[:devices or len(local)]
    return chosen


def make_mesh(devices: int = 0) -> Mesh:
    """A one-axis mesh (:data:`AXIS`) over :func:`process_devices`."""
    return Mesh(np.array(process_devices(devices)), (AXIS,))


def local_mesh() -> Mesh:
    """A one-axis mesh over this process's devices (what a single-process command splits over)."""
    return Mesh(np.array(jax.local_devices()), (AXIS,))


def single_device_mesh(mesh: Mesh | None = None) -> Mesh:
    """A one-device mesh (the first device of ``mesh``, default this process's first)."""
    device = mesh.devices.flat[0] if mesh is not None else jax.local_devices()[0]
    return Mesh(np.array([device]), (AXIS,))


def mesh_size(mesh: Mesh) -> int:
    return int(mesh.devices.size)


def describe(mesh: Mesh) -> str:
    """``"4 cpu devices in 1 process"``: what a run says it runs on."""
    n, procs = mesh_size(mesh), len({d.process_index for d in mesh.devices.flat})
    kind = mesh.devices.flat[0].platform
    return f"{n} {kind} device{'s' if n != 1 else ''} in {procs} process{'es' if procs != 1 else ''}"


def divides(n: int, mesh: Mesh) -> bool:
    return n % mesh_size(mesh) == 0


def lots_spec(leaf, axis: int = 0) -> PartitionSpec:
    """The spec of a leaf whose axis ``axis`` is the lots (replicated when it has no such axis)."""
    if np.ndim(leaf) <= axis:
        return PartitionSpec()
    return PartitionSpec(*([None] * axis), AXIS)


def lots_shardings(tree: Any, mesh: Mesh, axis: int = 0) -> Any:
    """A pytree of :class:`NamedSharding` that splits every leaf of ``tree`` along ``axis``."""
    return jax.tree_util.tree_map(lambda x: NamedSharding(mesh, lots_spec(x, axis)), tree)


def replicated_shardings(tree: Any, mesh: Mesh) -> Any:
    return jax.tree_util.tree_map(lambda _: NamedSharding(mesh, PartitionSpec()), tree)


def put_lots(tree: Any, mesh: Mesh) -> Any:
    """``tree`` placed with its leading axis split over the mesh (every process passes the same
    global value)."""
    return jax.device_put(tree, lots_shardings(tree, mesh))


def put_replicated(tree: Any, mesh: Mesh) -> Any:
    return jax.device_put(tree, replicated_shardings(tree, mesh))


def constrain_lots(tree: Any, mesh: Mesh | None, axis: int = 0) -> Any:
    """Inside ``jax.jit``: asks for ``tree`` split along ``axis`` (a no-op without a mesh)."""
    if mesh is None:
        return tree
    return jax.lax.with_sharding_constraint(tree, lots_shardings(tree, mesh, axis))


def over_lots(fn, mesh: Mesh | None, replicated: tuple[int, ...] = ()):
    """``fn`` (a function of lot-batched arguments that returns lot-batched outputs) run by each
    device on its own lots (``jax.shard_map``): the positional arguments in ``replicated`` are
    whole on every device, the others and every output split along their leading axis. Needed
    where a batched loop would otherwise wait on every device at each of its iterations (a
    vmapped ``while_loop`` runs until its last lot is done: under plain ``jax.jit`` partitioning
    that test is an all-reduce per iteration, here each device stops on its own). ``fn`` itself
    without a mesh or with one device."""
    if mesh is None or mesh_size(mesh) == 1:
        return fn

    def call(*args):
        specs = tuple(PartitionSpec() if i in replicated else PartitionSpec(AXIS) for i in range(len(args)))
        return jax.shard_map(fn, mesh=mesh, in_specs=specs, out_specs=PartitionSpec(AXIS), check_vma=False)(*args)
    return call


def to_host(tree: Any) -> Any:
    """A NumPy copy of ``tree`` on this process, whole (a value sharded over other processes is
    gathered: every process must call this at the same point)."""
    def one(x):
        if isinstance(x, jax.Array) and not x.is_fully_addressable:
            if x.sharding.is_fully_replicated:
                return np.asarray(x.addressable_data(0))
            from jax.experimental import multihost_utils

            return np.asarray(multihost_utils.process_allgather(x, tiled=True))
        return np.asarray(x) if isinstance(x, jax.Array) else x
    return jax.tree_util.tree_map(one, tree)


def agree_value(value: int) -> int:
    """Process 0's integer ``value`` on every process (the value itself with one process)."""
    if jax.process_count() == 1:
        return int(value)
    from jax.experimental import multihost_utils

    return int(multihost_utils.broadcast_one_to_all(np.asarray(value, np.int64)))


def agree(flag: bool) -> bool:
    """Process 0's ``flag`` on every process (the flag itself with one process)."""
    return bool(agree_value(int(bool(flag))))


def is_main_process() -> bool:
    """Whether this process writes the run's files (process 0)."""
    return jax.process_index() == 0


def distributed_settings(coordinator: str | None = None, num_processes: int | None = None,
                         process_id: int | None = None) -> dict | None:
    """The coordinator settings from the arguments, else the environment (:data:`ENV_COORDINATOR`,
    :data:`ENV_NUM_PROCESSES`, :data:`ENV_PROCESS_ID`); None when no coordinator is named.
    ``ValueError`` names what is missing or wrong."""
    coordinator = coordinator or os.environ.get(ENV_COORDINATOR) or None
    if coordinator is None:
        if num_processes is not None or process_id is not None:
            raise ValueError(f"--num-processes / --process-id need a coordinator (--coordinator HOST:PORT or "
                             f"{ENV_COORDINATOR})")
        return None

    def number(value, env: str, flag: str) -> int:
        if value is None:
            text = os.environ.get(env)
            if text is None:
                raise ValueError(f"a coordinator ({coordinator}) is named but not {flag} (or {env})")
            try:
                value = int(text)
            except ValueError:
                raise ValueError(f"{env} must be an integer, got {text!r}") from None
        return int(value)

    n = number(num_processes, ENV_NUM_PROCESSES, "--num-processes")
    i = number(process_id, ENV_PROCESS_ID, "--process-id")
    host, _, port = coordinator.rpartition(":")
    if not host or not port.isdigit():
        raise ValueError(f"the coordinator address must be HOST:PORT, got {coordinator!r}")
    if n < 1:
        raise ValueError(f"the number of processes must be >= 1, got {n}")
    if not 0 <= i < n:
        raise ValueError(f"the process id must be in [0, {n - 1}], got {i}")
    return {"coordinator_address": coordinator, "num_processes": n, "process_id": i}


def initialize_distributed(settings: dict) -> None:
    """``jax.distributed.initialize(**settings)``, with Gloo collectives between CPU processes.
    Must run before any JAX computation."""
    jax.config.update("jax_cpu_collectives_implementation", "gloo")
    jax.distributed.initialize(**settings)


__all__ = ["AXIS", "ENV_COORDINATOR", "ENV_NUM_PROCESSES", "ENV_PROCESS_ID", "process_devices", "make_mesh", "local_mesh", "single_device_mesh",
           "mesh_size", "describe", "divides", "lots_spec", "lots_shardings", "replicated_shardings", "put_lots",
           "put_replicated", "constrain_lots", "over_lots", "to_host", "agree_value", "agree", "is_main_process", "distributed_settings",
           "initialize_distributed"]
