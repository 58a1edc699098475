"""Spreading PPO runs over several devices with a 2-D mesh of axes ("runs", "data").

- "runs": the independent runs of a study (ablations x seeds, the vmapped leading axis) are split
  across devices. No communication at all: each device trains its own runs.
- "data": the parallel environments of each run are split across devices; the network parameters
  are replicated. The training step is the *same* jitted program as on one device — XLA's SPMD
  partitioner turns the batch means of the loss into all-reduces, so gradients are averaged across
  the data axis exactly as one device averages over the same global batch (same minibatches, same
  order; only float summation order differs).

Both axes may be used at once (`runs=2,data=4` on 8 devices). Multi-host runs call
`jax.distributed.initialize()` first (config key `distributed=true`); the mesh then spans the
devices of every host.

    mesh = make_mesh(devices=4, layout="runs=2,data=2", num_runs=8, num_envs=32)
    trainer = ppo.make_trainer(config, env, mesh=mesh)    # constrains env arrays to "data"
    run = jax.jit(jax.vmap(lambda rs: trainer.run(rs, None, n), spmd_axis_name=RUNS))
    rs = jax.device_put(rs, runner_state_shardings(rs, mesh))
"""

from __future__ import annotations

import dataclasses
import math

import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding
from jax.sharding import PartitionSpec as P

RUNS, DATA = "runs", "data"
AXES = (RUNS, DATA)


class MeshError(ValueError):
    pass


def parse_layout(layout: str | None, num_devices: int, num_runs: int, num_envs: int) -> dict[str, int]:
    """Axis sizes from `layout`: None / "auto" (as many devices on "runs" as divide the run count,
    the rest on "data"), "runs", "data", or "runs=R,data=D" (R * D = num_devices)."""
    if num_devices < 1:
        raise MeshError(f"devices must be at least 1, got {num_devices}")
    text = "auto" if layout in (None, "", "auto") else str(layout).replace(" ", "")
    if text == "auto":
        runs = math.gcd(num_runs, num_devices)
        sizes = {RUNS: runs, DATA: num_devices // runs}
    elif text in AXES:
        sizes = {RUNS: 1, DATA: 1, text: num_devices}
    else:
        sizes = {RUNS: 1, DATA: 1}
        for part in text.split(","):
            name, eq, value = part.partition("=")
            if name not in AXES or not eq or not value.isdigit() or int(value) < 1:
                raise MeshError(f"mesh={layout!r}: expected auto, runs, data or runs=R,data=D with positive ints")
            sizes[name] = int(value)
        if sizes[RUNS] * sizes[DATA] != num_devices:
            raise MeshError(f"mesh={layout!r} has {sizes[RUNS] * sizes[DATA]} devices, but devices={num_devices}")
    if num_runs % sizes[RUNS]:
        raise MeshError(f"{num_runs} runs (ablations x seeds) do not split over runs={sizes[RUNS]} devices; "
                        "change seeds, devices or mesh")
    if num_envs % sizes[DATA]:
        raise MeshError(f"num_envs={num_envs} does not split over data={sizes[DATA]} devices; "
                        "change ppo.num_envs, devices or mesh")
    return sizes


def resolve_devices(devices) -> list:
    """`devices`: 1 (default), a count, or "all" (every device of every process)."""
    available = jax.devices()
    if devices in ("all", "auto"):
        return available
    if isinstance(devices, bool) or not isinstance(devices, int) or devices < 1:
        raise MeshError(f"devices must be a positive int or 'all', got {devices!r}")
    if devices > len(available):
        raise MeshError(f"devices={devices}, but only {len(available)} {jax.default_backend()} device(s) are "
                        "visible (on the CPU, XLA_FLAGS=--xla_force_host_platform_device_count=N makes N)")
    return available[:devices]


def make_mesh(devices=1, layout: str | None = None, num_runs: int = 1, num_envs: int = 1) -> Mesh | None:
    """A ("runs", "data") mesh, or None for one device (the unsharded program, unchanged)."""
    devs = resolve_devices(devices)
    sizes = parse_layout(layout, len(devs), num_runs, num_envs)
    if len(devs) == 1:
        return None
    return Mesh(np.asarray(devs).reshape(sizes[RUNS], sizes[DATA]), AXES)


def data_size(mesh: Mesh | None) -> int:
    return 1 if mesh is None else int(mesh.shape[DATA])


def env_constraint(mesh: Mesh | None):
    """`f(tree) -> tree` placing the leading (environment) axis of every array on "data"; the
    identity without a data axis. Under `vmap(..., spmd_axis_name="runs")` the run axis is added."""
    if data_size(mesh) == 1:
        return lambda tree: tree
    sharding = NamedSharding(mesh, P(DATA))

    def constrain(tree):
        return jax.tree_util.tree_map(
            lambda x: jax.lax.with_sharding_constraint(x, sharding) if getattr(x, "ndim", 0) else x, tree)

    return constrain


def runner_state_shardings(rs, mesh: Mesh, batched: bool = True):
    """NamedShardings for a ppo.RunnerState (or its abstract shape): params, optimiser state, key and
    counters replicated over "data"; env state, observations and episode counters split on it.
    `batched`: the state carries a leading run axis (a study), which goes on "runs"."""
    lead = (RUNS,) if batched else ()

    def spec(per_env: bool):
        def leaf(x):
            axes = lead + ((DATA,) if per_env else ())
            return NamedSharding(mesh, P(*axes[: len(x.shape)]))
        return leaf

    per_env = {"env_state", "obs", "ep_return", "ep_length"}
    return rs.replace(**{f.name: jax.tree_util.tree_map(spec(f.name in per_env), getattr(rs, f.name))
                         for f in dataclasses.fields(rs)})


def run_axis_shardings(tree, mesh: Mesh):
    """Leading axis of every leaf on "runs" (batched env params, metrics, eval keys)."""
    return jax.tree_util.tree_map(lambda x: NamedSharding(mesh, P(*((RUNS,)[: len(x.shape)]))), tree)


def put(tree, shardings):
    """`jax.device_put(tree, shardings)`; with several processes every process holds the same host
    values (same config, same keys) and contributes the shards of its own devices."""
    if jax.process_count() == 1:
        return jax.device_put(tree, shardings)

    def one(x, sharding):
        host = np.asarray(x)
        return jax.make_array_from_callback(host.shape, sharding, lambda index: host[index])

    return jax.tree_util.tree_map(one, tree, shardings)


def gather(tree):
    """Host copies of (possibly multi-host) sharded arrays."""
    if jax.process_count() > 1:
        from jax.experimental import multihost_utils

        return multihost_utils.process_allgather(tree, tiled=True)
    return jax.device_get(tree)


def describe(mesh: Mesh | None) -> str:
    if mesh is None:
        return f"1 device ({jax.devices()[0].device_kind})"
    return (f"{mesh.devices.size} devices ({mesh.devices.flat[0].device_kind}), mesh runs={mesh.shape[RUNS]} "
            f"data={mesh.shape[DATA]}, {jax.process_count()} process(es)")
