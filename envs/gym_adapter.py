"""Gymnasium adapters over the JAX environments, so non-JAX code (stable-baselines3, sb3-contrib's
MaskablePPO, CleanRL, ...) can use them: `GymEnv` (one environment, `gymnasium.Env`) and
`GymVectorEnv` (a batch stepped by one jitted vmapped call, `gymnasium.vector.VectorEnv`, same-step
autoreset as declared in its metadata).

    env = GymEnv(MRBTWrapper(envs.make("lockedroom"), spec, "mrbt"), obs_mode="flat")
    MaskablePPO("MlpPolicy", env).learn(50_000)          # masks come from env.action_masks()

Observation modes (`obs_mode`):
- ``"dict"``  (default): the JAX observation as it is (``image`` uint8, ``direction``, ``mission``,
  ``action_mask`` when the MRBT wrapper adds one).
- ``"flat"``: one float32 vector (every leaf but ``action_mask`` flattened, in the Dict space's
  sorted key order, Discrete leaves one-hot): SB3's ``MlpPolicy``.
- ``"multi"``: a Dict of float32 Boxes (the image keeps its shape but is not uint8, so SB3's
  ``MultiInputPolicy`` flattens it instead of handing a 7x7 image to NatureCNN), Discrete leaves
  kept, ``action_mask`` dropped.

Both expose `action_masks()`: the last observation's "action_mask" (added by the MRBT wrapper)
or, for a bare environment, all actions allowed (any obs_mode).
"""

from __future__ import annotations

import weakref
from typing import Any

import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv

OBS_MODES = ("dict", "flat", "multi")
RENDER_FPS = 8  # the frame rate of the GIFs this project writes (envs.minigrid.render.write_gif)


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
    """The Dict space of the JAX environment's own observation (obs_mode="dict")."""
    obs_shape, _ = jax.eval_shape(env.reset, jax.random.key(0), env.default_params)
    return spaces.Dict({k: _space_for(k, v, _base_env(env)) for k, v in obs_shape.items()})


def _base_env(env):
    while hasattr(env, "env") and not hasattr(env, "codec"):
        env = env.env
    return env


_JITS: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()


def _jitted(env) -> dict:
    """The jitted reset/step functions of `env`, built once per environment object, so adapters over
    the same env (obs modes, params, copies in a SyncVectorEnv) share their compiled code."""
    try:
        return _JITS[env]
    except (KeyError, TypeError):
        pass
    try:  # the cached functions must not keep their env (the cache's key) alive
        ref = weakref.ref(env)
    except TypeError:
        ref = lambda: env  # noqa: E731

    def reset(key, params):  # the key split inside the jit: one dispatch per call
        key, k = jax.random.split(key)
        return (*ref().reset(k, params), key)

    def step(key, state, action, params):
        key, k = jax.random.split(key)
        return (*ref().step(k, state, action, params), key)

    def v_reset(keys, params):
        return jax.vmap(ref().reset, in_axes=(0, None))(keys, params)

    def v_step(keys, states, actions, params):
        return jax.vmap(ref().step, in_axes=(0, 0, 0, None))(keys, states, actions, params)

    def vector_reset(key, params, num_envs):
        key, k = jax.random.split(key)
        return (*v_reset(jax.random.split(k, num_envs), params), key)

    def vector_step(key, states, actions, params):  # no reset here: GymVectorEnv resets only when one ended
        key, k = jax.random.split(key)
        return (*v_step(jax.random.split(k, actions.shape[0]), states, actions, params), key)

    fns = {"reset": jax.jit(reset), "step": jax.jit(step),
           "vector_reset": jax.jit(vector_reset, static_argnums=2), "vector_step": jax.jit(vector_step)}
    try:
        _JITS[env] = fns
    except TypeError:  # not weak-referenceable: no sharing
        pass
    return fns


@jax.jit
def _pick(done, a, b):
    """Per sub-environment: a where done, else b (a pytree of batched leaves)."""
    return jax.tree.map(lambda x, y: jnp.where(done.reshape(done.shape + (1,) * (x.ndim - 1)), x, y), a, b)


def _to_numpy(tree):
    return jax.tree.map(np.array, tree)  # writable copies (SB3 edits rewards in place)


class ObsFormat:
    """Turns the JAX environment's observation (numpy, any leading batch shape) into `obs_mode`'s."""

    def __init__(self, dict_space: spaces.Dict, mode: str):
        if mode not in OBS_MODES:
            raise ValueError(f"obs_mode must be one of {', '.join(OBS_MODES)}, got {mode!r}")
        self.mode, self.source = mode, dict_space
        self.keys = [k for k in dict_space.spaces if mode == "dict" or k != "action_mask"]
        if mode == "dict":
            self.space = dict_space
        elif mode == "multi":
            self.space = spaces.Dict({k: self._multi_space(dict_space[k]) for k in self.keys})
        else:
            lows, highs = zip(*(self._bounds(dict_space[k]) for k in self.keys))
            self.space = spaces.Box(np.concatenate(lows), np.concatenate(highs), dtype=np.float32)

    @staticmethod
    def _multi_space(sp):
        if isinstance(sp, spaces.Discrete):
            return sp
        lo, hi = ObsFormat._bounds(sp)
        return spaces.Box(lo.reshape(sp.shape), hi.reshape(sp.shape), dtype=np.float32)

    @staticmethod
    def _bounds(sp):
        if isinstance(sp, spaces.Discrete):
            return np.zeros(sp.n, np.float32), np.ones(sp.n, np.float32)
        if isinstance(sp, spaces.MultiBinary):
            n = int(np.prod(sp.shape))
            return np.zeros(n, np.float32), np.ones(n, np.float32)
        return sp.low.astype(np.float32).ravel(), sp.high.astype(np.float32).ravel()

    def __call__(self, obs: dict, batch: tuple = ()):
        if self.mode == "dict":
            out = dict(obs)
            for k, sp in self.source.spaces.items():
                if isinstance(sp, spaces.Discrete):
                    out[k] = np.asarray(out[k], np.int64) if batch else np.int64(out[k])
            return out
        if self.mode == "multi":
            out = {}
            for k in self.keys:
                sp = self.source[k]
                if isinstance(sp, spaces.Discrete):
                    out[k] = np.asarray(obs[k], np.int64) if batch else np.int64(obs[k])
                else:
                    out[k] = np.asarray(obs[k], np.float32)
            return out
        parts = []
        for k in self.keys:
            sp, x = self.source[k], np.asarray(obs[k])
            if isinstance(sp, spaces.Discrete):
                parts.append(np.eye(sp.n, dtype=np.float32)[x.astype(np.int64)].reshape(batch + (sp.n,)))
            else:
                parts.append(x.astype(np.float32).reshape(batch + (-1,)))
        return np.concatenate(parts, axis=-1)


def _mask_of(obs: dict, num_actions: int, batch: tuple = ()) -> np.ndarray:
    if "action_mask" in obs:
        return np.asarray(obs["action_mask"], bool)
    return np.ones(batch + (num_actions,), bool)


def _check_action(action, n: int) -> int:
    """An integer in [0, n): Python or NumPy ints and 0-d integer arrays; bools, floats, strings
    and arrays of another shape are refused (TypeError), out-of-range values too (ValueError)."""
    if isinstance(action, (bool, np.bool_, str, bytes)):
        raise TypeError(f"action must be an integer in [0, {n}), got {action!r} ({type(action).__name__})")
    if not isinstance(action, (int, np.integer)):
        arr = np.asarray(action) if hasattr(action, "__array__") else None
        if arr is None or arr.shape != () or not np.issubdtype(arr.dtype, np.integer):
            raise TypeError(f"action must be an integer in [0, {n}), got {action!r} ({type(action).__name__})")
        action = arr.item()
    a = int(action)
    if not 0 <= a < n:
        raise ValueError(f"action {a} outside Discrete({n}) (valid: 0..{n - 1})")
    return a


class GymEnv(gym.Env):
    """One JAX environment behind the gymnasium.Env API (no autoreset, as gymnasium expects)."""

    metadata = {"render_modes": ["rgb_array", "ansi"], "render_fps": RENDER_FPS}

    def __init__(self, env, seed: int = 0, render_mode: str | None = None, obs_mode: str = "dict", params=None):
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}")
        self.env = env
        self.params = env.default_params if params is None else params
        self.render_mode = render_mode
        self.obs_mode = obs_mode
        self.action_space = spaces.Discrete(env.num_actions)
        self._format = ObsFormat(observation_space(env), obs_mode)
        self.observation_space = self._format.space
        fns = _jitted(env)
        self._reset, self._step = fns["reset"], fns["step"]
        self._key = jax.random.key(seed)
        self._state = None
        self._mask = None

    def _convert(self, obs):
        obs = _to_numpy(obs)
        self._mask = _mask_of(obs, self.env.num_actions)
        return self._format(obs)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        if seed is not None:
            self._key = jax.random.key(seed)
        obs, self._state, self._key = self._reset(self._key, self.params)
        return self._convert(obs), {}

    def step(self, action):
        if self._state is None:
            raise RuntimeError("call reset() before step()")
        a = _check_action(action, self.env.num_actions)
        obs, self._state, r, term, trunc, info, self._key = self._step(self._key, self._state, np.int32(a), self.params)
        obs, r, term, trunc, info = jax.device_get((obs, r, term, trunc, info))
        return self._convert(obs), float(r), bool(term), bool(trunc), _to_numpy(info)

    def action_masks(self) -> np.ndarray:
        if self._mask is not None:
            return self._mask.copy()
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


def _split_info(info: dict, keep: np.ndarray) -> dict:
    """Gymnasium's vector info layout: each key's batched values (zero where not kept) and `_key`,
    the boolean mask of the sub-environments that have it; nested dicts recursively. No key at all
    when no sub-environment has it (as SyncVectorEnv when every sub-environment was reset)."""
    out = {}
    if not keep.any():
        return out
    for k, v in info.items():
        if isinstance(v, dict):
            out[k] = _split_info(v, keep)
        else:
            v = np.asarray(v)
            out[k] = np.where(keep.reshape(keep.shape + (1,) * (v.ndim - 1)), v, np.zeros_like(v))
        out[f"_{k}"] = keep.copy()
    return out


class GymVectorEnv(VectorEnv):
    """num_envs JAX environments stepped together by one jitted vmapped call.

    Autoreset is ``AutoresetMode.SAME_STEP`` (``metadata["autoreset_mode"]``), laid out as
    gymnasium's own SyncVectorEnv lays it out: a finished sub-environment is reset in the step
    that ends its episode; the observation returned is the new episode's first one, the last one is
    ``info["final_obs"][i]`` (an object array, None for the others, mask ``info["_final_obs"]``)
    and that step's info is ``info["final_info"]`` (batched, with its own ``_key`` masks; mask
    ``info["_final_info"]``). Top-level info keys hold the step info of the sub-environments that
    did not finish (``info["_success"]`` etc. say which).
    """

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": ["rgb_array"], "render_fps": RENDER_FPS}

    def __init__(self, env, num_envs: int, seed: int = 0, obs_mode: str = "dict", render_mode: str | None = None,
                 params=None):
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs must be a positive int, got {num_envs!r}")
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}")
        self.env = env
        self.num_envs = int(num_envs)
        self.params = env.default_params if params is None else params
        self.obs_mode = obs_mode
        self.render_mode = render_mode
        self._format = ObsFormat(observation_space(env), obs_mode)
        self.single_action_space = spaces.Discrete(env.num_actions)
        self.single_observation_space = self._format.space
        self.action_space = spaces.MultiDiscrete(np.full(self.num_envs, env.num_actions))
        self.observation_space = gym.vector.utils.batch_space(self.single_observation_space, self.num_envs)
        self._key = jax.random.key(seed)
        fns = _jitted(env)
        self._reset_fn, self._step_fn = fns["vector_reset"], fns["vector_step"]
        self._states = None
        self._mask = None

    def _convert(self, obs):
        self._mask = _mask_of(obs, self.env.num_actions, (self.num_envs,))
        return self._format(obs, (self.num_envs,))

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        if seed is not None:
            self._key = jax.random.key(seed)
        obs, self._states, self._key = self._reset_fn(self._key, self.params, self.num_envs)
        return self._convert(_to_numpy(obs)), {}

    def _check_actions(self, actions) -> np.ndarray:
        a = np.asarray(actions)
        if a.dtype == np.bool_ or not np.issubdtype(a.dtype, np.integer):
            raise TypeError(f"actions must be integers, got dtype {a.dtype}")
        if a.size != self.num_envs:
            raise ValueError(f"expected {self.num_envs} actions, got shape {a.shape}")
        a = a.reshape(self.num_envs)
        bad = np.flatnonzero((a < 0) | (a >= self.env.num_actions))
        if bad.size:
            raise ValueError(f"actions outside Discrete({self.env.num_actions}) at sub-environments "
                             f"{bad.tolist()}: {a[bad].tolist()}")
        return a

    def step(self, actions):
        if self._states is None:
            raise RuntimeError("call reset() before step()")
        actions = jnp.asarray(self._check_actions(actions), jnp.int32)
        obs, states, r, term, trunc, info, self._key = self._step_fn(self._key, self._states, actions, self.params)
        r, term, trunc, info = jax.device_get((r, term, trunc, info))
        r, term, trunc = np.asarray(r, np.float64), np.array(term), np.array(trunc)  # as SyncVectorEnv's
        done = term | trunc
        final_obs = obs
        if done.any():  # same-step autoreset of the finished sub-environments
            r_obs, r_states, self._key = self._reset_fn(self._key, self.params, self.num_envs)
            d = jnp.asarray(done)
            obs, states = _pick(d, r_obs, obs), _pick(d, r_states, states)
        self._states = states
        obs, final_obs = jax.device_get((obs, final_obs))
        info = _to_numpy(info)
        infos = _split_info(info, ~done)
        if done.any():
            final = self._format(_to_numpy(final_obs), (self.num_envs,))
            infos["final_obs"] = np.full(self.num_envs, None, dtype=object)
            for i in np.flatnonzero(done):
                infos["final_obs"][i] = jax.tree.map(lambda x, i=i: x[i], final)
            infos["_final_obs"] = done.copy()
            infos["final_info"] = _split_info(info, done)
            infos["_final_info"] = done.copy()
        return self._convert(_to_numpy(obs)), r, term, trunc, infos

    def action_masks(self) -> np.ndarray:
        if self._mask is not None:
            return self._mask.copy()
        return np.ones((self.num_envs, self.env.num_actions), bool)

    def render(self):
        if self.render_mode is None or self._states is None:
            return None
        from envs.minigrid.render import render_rgb

        inner = getattr(self._states, "env_state", self._states)
        return tuple(render_rgb(jax.tree.map(lambda x, i=i: np.asarray(x[i]), inner)) for i in range(self.num_envs))


def make(name: str, ablation: str = "mrbt", spec: str | None = None, num_envs: int | None = None,
         obs_mode: str = "dict", seed: int = 0, render_mode: str | None = None, **env_kwargs):
    """A registered task space with its MRBT (reward and mask of `ablation`) behind the gymnasium
    API: `GymEnv`, or `GymVectorEnv` when num_envs is given. `spec` defaults to the shipped
    experiments/specs/<task space>.yaml (re-targeted at resized variants such as doorkey size=5)."""
    import envs as registry
    from mrbt_jax.spec_files import load_spec_for
    from mrbt_jax.wrappers import MRBTWrapper

    base = registry.make(name, **env_kwargs)
    tree_spec = None if ablation == "task" and spec is None else load_spec_for(spec, base.task_space.name)[0]
    env = MRBTWrapper(base, tree_spec, ablation)
    if num_envs is None:
        return GymEnv(env, seed=seed, render_mode=render_mode, obs_mode=obs_mode)
    return GymVectorEnv(env, num_envs, seed=seed, obs_mode=obs_mode, render_mode=render_mode)
