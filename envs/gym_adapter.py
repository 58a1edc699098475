"""Gymnasium adapters over the JAX environments, so non-JAX code (e.g. stable-baselines3) can use
them: `GymEnv` (one environment, `gymnasium.Env`) and `GymVectorEnv` (a batch stepped by one
jitted vmapped call, `gymnasium.vector.VectorEnv`, same-step autoreset).

Both expose `action_masks()`: the last observation's "action_mask" (added by the MRBT wrapper)
or, for a bare environment, all actions allowed.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv


def _space_for(name: str, leaf, env) -> spaces.Space:
    shape, dtype = tuple(leaf.shape), np.dtype(leaf.dtype)
    if name == "action_mask" or dtype == np.bool_:
        return spaces.MultiBinary(shape if shape else 1)
    if name == "direction" and shape == ():
        return spaces.Discrete(4)
    if name == "mission" and hasattr(env, "codec"):
        return spaces.Box(0, len(env.codec.vocab) - 1, shape, dtype)
    if np.issubdtype(dtype, np.integer):
        info = np.iinfo(dtype)
        return spaces.Box(info.min, info.max, shape, dtype)
    return spaces.Box(-np.inf, np.inf, shape, dtype)


def observation_space(env) -> spaces.Dict:
    obs_shape, _ = jax.eval_shape(env.reset, jax.random.key(0), env.default_params)
    return spaces.Dict({k: _space_for(k, v, _base_env(env)) for k, v in obs_shape.items()})


def _base_env(env):
    while hasattr(env, "env") and not hasattr(env, "codec"):
        env = env.env
    return env


def _to_numpy(tree):
    return jax.tree.map(np.asarray, tree)


class GymEnv(gym.Env):
    """One JAX environment behind the gymnasium.Env API (no autoreset, as gymnasium expects)."""

    metadata = {"render_modes": ["rgb_array", "ansi"]}

    def __init__(self, env, seed: int = 0, render_mode: str | None = None):
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}")
        self.env = env
        self.params = env.default_params
        self.render_mode = render_mode
        self.action_space = spaces.Discrete(env.num_actions)
        self.observation_space = observation_space(env)
        self._reset = jax.jit(env.reset)
        self._step = jax.jit(env.step)
        self._key = jax.random.key(seed)
        self._state = None
        self._obs = None

    def _convert(self, obs):
        out = _to_numpy(obs)
        for k, sp in self.observation_space.spaces.items():
            if isinstance(sp, spaces.Discrete):
                out[k] = np.int64(out[k])
        return out

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        if seed is not None:
            self._key = jax.random.key(seed)
        self._key, k = jax.random.split(self._key)
        obs, self._state = self._reset(k, self.params)
        self._obs = self._convert(obs)
        return self._obs, {}

    def step(self, action):
        if self._state is None:
            raise RuntimeError("call reset() before step()")
        if not self.action_space.contains(int(action)):
            raise ValueError(f"action {action!r} outside {self.action_space}")
        self._key, k = jax.random.split(self._key)
        obs, self._state, r, term, trunc, info = self._step(k, self._state, jnp.int32(action), self.params)
        self._obs = self._convert(obs)
        return self._obs, float(r), bool(term), bool(trunc), _to_numpy(info)

    def action_masks(self) -> np.ndarray:
        if self._obs is not None and "action_mask" in self._obs:
            return np.asarray(self._obs["action_mask"], bool)
        return np.ones(self.env.num_actions, bool)

    @property
    def state(self):
        return self._state

    def render(self):
        if self.render_mode is None or self._state is None:
            return None
        from envs.minigrid.render import render_rgb, render_text

        inner = getattr(self._state, "env_state", self._state)  # wrappers may nest the env state
        return render_rgb(inner) if self.render_mode == "rgb_array" else render_text(inner)


class GymVectorEnv(VectorEnv):
    """num_envs JAX environments stepped together; a finished sub-environment is reset in the same
    step (its final observation and info are in info["final_obs"] / info["final_info"])."""

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP}

    def __init__(self, env, num_envs: int, seed: int = 0):
        if num_envs < 1:
            raise ValueError(f"num_envs must be >= 1, got {num_envs}")
        self.env = env
        self.num_envs = int(num_envs)
        self.params = env.default_params
        self.single_action_space = spaces.Discrete(env.num_actions)
        self.single_observation_space = observation_space(env)
        self.action_space = spaces.MultiDiscrete(np.full(self.num_envs, env.num_actions))
        self.observation_space = gym.vector.utils.batch_space(self.single_observation_space, self.num_envs)
        self._key = jax.random.key(seed)
        params = self.params
        v_reset = jax.vmap(env.reset, in_axes=(0, None))
        v_step = jax.vmap(env.step, in_axes=(0, 0, 0, None))

        def step_autoreset(key, states, actions):
            k_step, k_reset, key = jax.random.split(key, 3)
            obs, new, r, term, trunc, info = v_step(jax.random.split(k_step, self.num_envs), states, actions, params)
            r_obs, r_state = v_reset(jax.random.split(k_reset, self.num_envs), params)
            done = term | trunc

            def pick(a, b):
                return jnp.where(done.reshape(done.shape + (1,) * (a.ndim - 1)), a, b)

            states = jax.tree.map(pick, r_state, new)
            out_obs = jax.tree.map(pick, r_obs, obs)
            return key, states, out_obs, r, term, trunc, info, obs

        self._reset_fn = jax.jit(lambda k: v_reset(jax.random.split(k, self.num_envs), params))
        self._step_fn = jax.jit(step_autoreset)
        self._states = None
        self._obs = None

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        if seed is not None:
            self._key = jax.random.key(seed)
        self._key, k = jax.random.split(self._key)
        obs, self._states = self._reset_fn(k)
        self._obs = _to_numpy(obs)
        return self._obs, {}

    def step(self, actions):
        if self._states is None:
            raise RuntimeError("call reset() before step()")
        actions = jnp.asarray(np.asarray(actions), jnp.int32).reshape(self.num_envs)
        self._key, self._states, obs, r, term, trunc, info, final_obs = self._step_fn(self._key, self._states, actions)
        self._obs = _to_numpy(obs)
        info = _to_numpy(info)
        term, trunc = np.asarray(term), np.asarray(trunc)
        if np.any(term | trunc):
            info["final_obs"] = _to_numpy(final_obs)
            info["_final_obs"] = term | trunc
        return self._obs, np.asarray(r), term, trunc, info

    def action_masks(self) -> np.ndarray:
        if self._obs is not None and "action_mask" in self._obs:
            return np.asarray(self._obs["action_mask"], bool)
        return np.ones((self.num_envs, self.env.num_actions), bool)
