"""Fetch PickAndPlace / PickAndPlace2 as pure-JAX environments on MuJoCo MJX (envs/base.py contract).

The physics engine is the only thing this module adds to envs/fetch/core.py: the env state's
`physics` is an mjx.Data, and one action runs N_SUBSTEPS `mjx.step`s. MJX is meant for
accelerators; on a CPU it is about three orders of magnitude slower than MuJoCo's C engine, which
envs/fetch/cengine.py drives with the same core for CPU tests.
"""

from __future__ import annotations

import jax

from envs.fetch import core as C
from envs.fetch import model as M


def mjx_substeps(mx, data, mocap_pos, ctrl):
    """Hold the mocap targets and finger controls for N_SUBSTEPS MJX steps."""
    from mujoco import mjx

    data = data.replace(mocap_pos=mocap_pos.astype(data.mocap_pos.dtype), ctrl=ctrl.astype(data.ctrl.dtype))
    return jax.lax.fori_loop(0, C.N_SUBSTEPS, lambda _, d: mjx.step(mx, d), data)


class FetchEnv:
    """One Fetch task space on MJX. Hashable by identity, so it can be closed over under jit."""

    engine = "mjx"

    def __init__(self, name: str = "pickandplace", *, stochastic: bool = False, goal_obs: bool = False):
        self.core = C.core_for(name, goal_obs=goal_obs)
        self.task_space = self.core.task_space
        self.stochastic = bool(stochastic)
        self.mj_model = M.load_model()
        self._init_engine()

    def _init_engine(self) -> None:
        from mujoco import mjx

        self.mjx_model = mjx.put_model(self.mj_model, impl="jax")  # the pure-JAX MJX backend, on any device
        self._data0 = mjx.make_data(self.mjx_model)

    def __repr__(self) -> str:
        goal = ", goal_obs=True" if self.core.goal_obs else ""
        return f"{type(self).__name__}({self.task_space.name!r}, stochastic={self.stochastic}{goal})"

    @property
    def default_params(self) -> C.FetchParams:
        return C.FetchParams(max_steps=C.MAX_STEPS, open_prob=C.STOCHASTIC_OPEN_PROB if self.stochastic else 0.0)

    @property
    def mission_vocab(self) -> int:
        """Number of mission word ids (pad included): the width of one one-hot mission word."""
        return len(C.MISSION_VOCAB)

    @property
    def num_actions(self) -> int:
        return self.core.num_actions

    def _make_physics(self, qpos, qvel):
        d = self._data0
        return d.replace(qpos=qpos.astype(d.qpos.dtype), qvel=qvel.astype(d.qvel.dtype))

    def reset(self, key: jax.Array, params: C.FetchParams | None = None):
        state = self.core.initial_state(key, self._make_physics)
        cmd = self.core.initial_command(state)
        d = state.physics
        state = state.replace(physics=d.replace(mocap_pos=cmd.mocap_pos.astype(d.mocap_pos.dtype),
                                                ctrl=cmd.ctrl.astype(d.ctrl.dtype)))
        return self.core.observation(state), state

    def step(self, key: jax.Array, state: C.FetchState, action: jax.Array, params: C.FetchParams | None = None):
        params = self.default_params if params is None else params
        cmd = self.core.command(key, state, action, params)
        state = self.core.advance(state, cmd, self._substeps(state.physics, cmd))
        obs, reward, terminated, truncated, info = self.core.outputs(state, cmd, params)
        return obs, state, reward, terminated, truncated, info

    def _substeps(self, physics, cmd: C.Command):
        """The engine: N_SUBSTEPS physics steps holding cmd's mocap targets and finger controls."""
        return mjx_substeps(self.mjx_model, physics, cmd.mocap_pos, cmd.ctrl)

    def predicates(self, state: C.FetchState) -> dict:
        return self.core.predicates(state)

    def task(self, state: C.FetchState) -> dict:
        return self.core.task(state)


def make(name: str, stochastic: bool = False, goal_obs: bool = False) -> FetchEnv:
    """`envs.make` entry point for pickandplace / pickandplace2."""
    return FetchEnv(name, stochastic=stochastic, goal_obs=goal_obs)


__all__ = ["FetchEnv", "make", "mjx_substeps"]
