"""The Fetch task spaces stepped by MuJoCo's C engine: a batch of MjData driven by the same core.

Sampling, action decoding, observation, predicates and success come from envs/fetch/core.py
(jitted and vmapped over the batch on the CPU); only the N_SUBSTEPS physics steps per action run
in C (`mujoco.mj_step(model, data, nstep)`), one MjData per environment. This is the CPU path for
tests that need many episodes (expert success, physical sanity) and the CPU baseline of the
benchmark; envs/fetch/env.py is the MJX path, and tests/envs/fetch/test_mjx.py holds the two
together.

    batch = CEngineBatch("pickandplace2", n=200)
    obs, state = batch.reset(key)
    obs, state, reward, terminated, truncated, info = batch.step(key, state, actions)  # actions int[n]
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from envs.fetch import core as C
from envs.fetch import model as M


@functools.lru_cache(maxsize=None)
def _batched(core: C.FetchCore) -> dict:
    """The core's functions, vmapped over a batch and jitted."""

    def finish(state, cmd, qpos, qvel, params):
        state = core.advance(state, cmd, C.Physics(qpos=qpos, qvel=qvel))
        return (state,) + tuple(core.outputs(state, cmd, params))

    return {
        "reset": jax.jit(jax.vmap(lambda k: core.initial_state(k, C.Physics))),
        "initial_command": jax.jit(jax.vmap(core.initial_command)),
        "command": jax.jit(jax.vmap(core.command, in_axes=(0, 0, 0, None))),
        "finish": jax.jit(jax.vmap(finish, in_axes=(0, 0, 0, 0, None))),
        "observe": jax.jit(jax.vmap(core.observation)),
        "predicates": jax.jit(jax.vmap(core.predicates)),
        "task": jax.jit(jax.vmap(core.task)),
    }


class CEngineBatch:
    def __init__(self, name: str, n: int, stochastic: bool = False, model=None):
        import mujoco

        if n < 1:
            raise ValueError(f"batch size must be >= 1, got {n}")
        self._mujoco = mujoco
        self.core = C.core_for(name)
        self.task_space = self.core.task_space
        self.n = int(n)
        self.model = M.load_model() if model is None else model
        self.datas = [mujoco.MjData(self.model) for _ in range(self.n)]
        self.default_params = C.FetchParams(open_prob=C.STOCHASTIC_OPEN_PROB if stochastic else 0.0)
        fns = _batched(self.core)  # shared by every batch of this task space: compiled once per batch size
        self._reset, self._initial_command, self._command = fns["reset"], fns["initial_command"], fns["command"]
        self._finish, self._observe = fns["finish"], fns["observe"]
        self.predicates, self.task = fns["predicates"], fns["task"]

    def _load(self, i: int, qpos, qvel, mocap_pos, ctrl) -> None:
        d = self.datas[i]
        self._mujoco.mj_resetData(self.model, d)
        d.qpos[:], d.qvel[:], d.mocap_pos[:], d.ctrl[:] = qpos, qvel, mocap_pos, ctrl
        self._mujoco.mj_forward(self.model, d)

    def _physics(self) -> C.Physics:
        qpos = np.stack([d.qpos for d in self.datas]).astype(np.float32)
        qvel = np.stack([d.qvel for d in self.datas]).astype(np.float32)
        return C.Physics(qpos=jnp.asarray(qpos), qvel=jnp.asarray(qvel))

    def reset(self, key: jax.Array, params=None):
        """Reset every environment of the batch (keys split from `key`)."""
        state = self._reset(jax.random.split(key, self.n))
        cmd = jax.device_get(self._initial_command(state))
        qpos, qvel = np.asarray(state.physics.qpos), np.asarray(state.physics.qvel)
        for i in range(self.n):
            self._load(i, qpos[i], qvel[i], cmd.mocap_pos[i], cmd.ctrl[i])
        return self._observe(state), state

    def step(self, key: jax.Array, state: C.FetchState, actions, params=None):
        """Step every environment; `actions` int[n]. Finished environments are stepped too (no auto-reset)."""
        params = self.default_params if params is None else params
        actions = np.asarray(actions)
        if actions.shape != (self.n,):
            raise ValueError(f"actions must have shape ({self.n},), got {actions.shape}")
        C._check_action(actions, self.core.num_actions)
        cmd = jax.device_get(self._command(jax.random.split(key, self.n), state, jnp.asarray(actions, jnp.int32),
                                           params))
        for i, d in enumerate(self.datas):
            d.mocap_pos[:] = cmd.mocap_pos[i]
            d.ctrl[:] = cmd.ctrl[i]
            self._mujoco.mj_step(self.model, d, nstep=C.N_SUBSTEPS)
        phys = self._physics()
        state, obs, reward, terminated, truncated, info = self._finish(state, cmd, phys.qpos, phys.qvel, params)
        return obs, state, reward, terminated, truncated, info

    def place(self, state: C.FetchState, qpos, closed=None) -> C.FetchState:
        """Put every environment at qpos (float[n, NQ]) at rest, keeping targets and missions; the
        finger command becomes `closed` (bool[n], default: unchanged). For tests and demos."""
        qpos = np.asarray(qpos, np.float64).reshape(self.n, M.NQ)
        closed = np.asarray(state.closed if closed is None else closed, bool).reshape(self.n)
        qvel = np.zeros((self.n, M.NV))
        physics = C.Physics(qpos=jnp.asarray(qpos, jnp.float32), qvel=jnp.asarray(qvel, jnp.float32))
        state = state.replace(physics=physics, closed=jnp.asarray(closed))
        cmd = jax.device_get(self._initial_command(state))
        ctrl = np.where(closed[:, None], C.FINGER_CLOSED_CTRL, C.FINGER_OPEN_CTRL) * np.ones((1, M.NU))
        for i in range(self.n):
            self._load(i, qpos[i], qvel[i], cmd.mocap_pos[i], ctrl[i])
        return state
