"""Fetch stepped by MuJoCo's C engine from inside `jit`: the CPU training path.

MJX is 1,000-4,000x slower than the C engine on a CPU (docs/reference.md "MJX and the Fetch
model"), which keeps Fetch training off CPUs, and it is launch-bound on a GPU at the
few-environment batches of the paper's PPO (2,048 steps per update from one environment).
This environment keeps everything of envs/fetch/core.py in JAX and runs only the N_SUBSTEPS
physics steps per action on the host, through `jax.pure_callback`, so it fits the same `jit` /
`vmap` / `lax.scan` training loop as the MJX environment:

    env = envs.make("pickandplace2", engine="c")       # config: env_kwargs.engine=c
    obs, state = env.reset(key)
    obs, state, reward, terminated, truncated, info = env.step(key, state, action)

The callback is a pure function of its inputs: the physical state it carries (qpos, qvel and the
solver's warm start, `qacc_warmstart`) is all MuJoCo reads from one step to the next for this
model (no activations, no plugins), so a step does not depend on which scratch MjData computes it.
Precision: the state is float32 between actions (as on MJX); the C engine integrates in float64.
Under `vmap` the callback receives the whole batch and steps it on one thread per core this process
may use (`os.sched_getaffinity`; MuJoCo releases the GIL in `mj_step`), each thread a contiguous
share of the environments on its own scratch MjData. Which thread steps an environment does not
change its result, so a run is bit-identical on any number of cores; experiments.parallel's
`cores_per_run` gives each run several.
"""

from __future__ import annotations

import os
import threading
from concurrent.futures import ThreadPoolExecutor

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from envs.fetch import core as C
from envs.fetch import model as M
from envs.fetch.env import FetchEnv


@struct.dataclass
class HostPhysics:
    """What the C engine needs to continue a trajectory exactly (float32 between actions)."""

    qpos: jax.Array  # float32[NQ]
    qvel: jax.Array  # float32[NV]
    qacc_warmstart: jax.Array  # float32[NV]: the constraint solver's warm start


# Scratch MjData, lent to one callback at a time. Not threading.local: XLA runs callbacks on worker
# threads whose Python thread state is torn down after each call, and freeing an MjData there crashes.
_pool: list = []
_pool_lock = threading.Lock()


def _borrow():
    import mujoco

    with _pool_lock:
        if _pool:
            return _pool.pop()
    return mujoco.MjData(M.load_model())


def _give_back(d) -> None:
    with _pool_lock:
        _pool.append(d)


_stepping_pools: dict[int, ThreadPoolExecutor] = {}


def stepping_threads() -> int:
    """Threads a batch is stepped on: one per core this process may use."""
    return len(os.sched_getaffinity(0))


def _stepping_pool(threads: int) -> ThreadPoolExecutor:
    with _pool_lock:
        if threads not in _stepping_pools:
            _stepping_pools[threads] = ThreadPoolExecutor(threads, thread_name_prefix="mujoco-step")
        return _stepping_pools[threads]


def host_substeps(qpos, qvel, warm, mocap_pos, ctrl, threads: int | None = None):
    """N_SUBSTEPS C-engine steps for every environment of a batch (any leading shape), on `threads`
    threads (default `stepping_threads()`; never more than there are environments).

    Returns (qpos, qvel, qacc_warmstart) as float32 arrays of the input shapes."""
    shape = qpos.shape[:-1]
    qpos, qvel, warm = (np.asarray(x, np.float64).reshape(-1, x.shape[-1]) for x in (qpos, qvel, warm))
    mocap_pos = np.asarray(mocap_pos, np.float64).reshape(-1, M.NMOCAP, 3)
    ctrl = np.asarray(ctrl, np.float64).reshape(-1, M.NU)
    n = qpos.shape[0]
    # separate C-contiguous outputs: XLA may read callback results as raw buffers
    out = (np.empty((n, M.NQ), np.float32), np.empty((n, M.NV), np.float32), np.empty((n, M.NV), np.float32))
    threads = min(n, stepping_threads() if threads is None else threads)
    shares = np.array_split(np.arange(n), max(threads, 1))
    if len(shares) == 1:
        _step_share(shares[0], qpos, qvel, warm, mocap_pos, ctrl, out)
    else:
        pool = _stepping_pool(len(shares))
        for f in [pool.submit(_step_share, i, qpos, qvel, warm, mocap_pos, ctrl, out) for i in shares]:
            f.result()
    return tuple(o.reshape(shape + o.shape[-1:]) for o in out)


def _step_share(indices, qpos, qvel, warm, mocap_pos, ctrl, out) -> None:
    """Step the environments `indices` on one scratch MjData, writing rows of `out`."""
    import mujoco

    model, d = M.load_model(), _borrow()
    try:
        for i in indices:
            mujoco.mj_resetData(model, d)
            d.qpos[:], d.qvel[:], d.qacc_warmstart[:] = qpos[i], qvel[i], warm[i]
            d.mocap_pos[:], d.ctrl[:] = mocap_pos[i], ctrl[i]
            mujoco.mj_step(model, d, nstep=C.N_SUBSTEPS)
            out[0][i], out[1][i], out[2][i] = d.qpos, d.qvel, d.qacc_warmstart
    finally:
        _give_back(d)


def _host_substeps(physics: HostPhysics, mocap_pos, ctrl) -> HostPhysics:
    shapes = (jax.ShapeDtypeStruct(physics.qpos.shape, jnp.float32),
              jax.ShapeDtypeStruct(physics.qvel.shape, jnp.float32),
              jax.ShapeDtypeStruct(physics.qacc_warmstart.shape, jnp.float32))
    qpos, qvel, warm = jax.pure_callback(host_substeps, shapes, physics.qpos, physics.qvel, physics.qacc_warmstart,
                                         mocap_pos.astype(jnp.float32), ctrl.astype(jnp.float32),
                                         vmap_method="broadcast_all")
    return HostPhysics(qpos=qpos, qvel=qvel, qacc_warmstart=warm)


def _make_physics(qpos, qvel) -> HostPhysics:
    return HostPhysics(qpos=qpos.astype(jnp.float32), qvel=qvel.astype(jnp.float32),
                       qacc_warmstart=jnp.zeros(M.NV, jnp.float32))


class HostFetchEnv(FetchEnv):
    """One Fetch task space on MuJoCo's C engine via jax.pure_callback (envs/base.py contract).
    Everything but the engine (params, step, predicates, task) is FetchEnv's."""

    engine = "c"

    def _init_engine(self) -> None:
        if self.mj_model.na != 0:
            raise ValueError("the C-engine env carries qpos, qvel and warm start only: "
                             "the model must have no activations")

    def reset(self, key: jax.Array, params: C.FetchParams | None = None):
        state = self.core.initial_state(key, _make_physics)
        return self.core.observation(state), state

    def _substeps(self, physics: HostPhysics, cmd: C.Command) -> HostPhysics:
        return _host_substeps(physics, cmd.mocap_pos, cmd.ctrl)


__all__ = ["HostFetchEnv", "HostPhysics", "host_substeps", "stepping_threads"]
