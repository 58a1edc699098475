"""The Fetch task spaces (or any environment of this project) as a `brax.envs.Env`, with the
MRBT's reward and action mask; needs the `[brax]` extra.

    from brax.envs.wrappers import training
    from envs.fetch.brax_env import make_brax

    env = make_brax("pickandplace", ablation="mrbt")          # engine: MJX on a GPU, C on a CPU
    env = training.wrap(env, episode_length=env.episode_length)   # Brax's vmap/episode/auto-reset
    state = jax.jit(env.reset)(jax.random.split(key, 64))
    state = jax.jit(env.step)(state, actions)                 # actions [64, action_size]

Why `brax.envs.Env` and not MuJoCo Playground's `MjxEnv`: Brax's wrappers and trainers (which
Playground's own training recipes call) need only this contract (reset(rng) / step(state, action)
-> State, observation_size, action_size, backend), while `MjxEnv` also asks for an `mjx.Model`,
an XML path and MJX data in the state, which the C-engine path (the fast one on CPUs) does not
have. A Playground user can pass this env to `brax.training.agents.ppo.train` as Playground does.

Discrete actions under Brax's continuous-action trainers (documented adapter): the action is a
vector of `num_actions` scores; the env takes the highest-scoring action *the MRBT allows*
(`argmax(where(mask, scores, -inf))`), so Brax's PPO explores only allowed actions, as masked PPO
does. An integer action (shape []) is taken as it is (also when the mask forbids it).

Brax's PPO trainer (brax 0.14.2) calls `jax.device_put_replicated`, which JAX 0.10 removed;
`brax_ppo_compat()` puts back a one-line equivalent (jax.device_put of the stacked copies) so that
`brax.training.agents.ppo.train.train(environment=make_brax(...), ...)` runs (tested, slow test).

Where things are: `state.pipeline_state` carries the wrapped env's state, its PRNG key and the
current mask (so Brax's AutoResetWrapper restores all three together); `state.info["action_mask"]`
is the mask for the next action; `state.metrics` has `success`; `state.info["truncation"]` is set
at the env's own step limit (Brax's EpisodeWrapper sets it too at `episode_length`).
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
from brax.envs.base import Env, State
from flax import struct


@struct.dataclass
class BraxPipelineState:
    env_state: Any
    key: jax.Array
    action_mask: jax.Array  # bool[num_actions]


def flatten_obs(obs: dict) -> jax.Array:
    """Every leaf but action_mask, float32, in sorted key order (the gym adapter's "flat" order)."""
    return jnp.concatenate([jnp.ravel(obs[k]).astype(jnp.float32) for k in sorted(obs) if k != "action_mask"])


class BraxEnv(Env):
    """A JAX env of this project (reset(key, params) / step(key, state, action, params), an
    "action_mask" in its observation, e.g. MRBTWrapper) behind Brax's `Env` contract."""

    def __init__(self, env, params=None, backend: str | None = None):
        self.env = env
        self.params = env.default_params if params is None else params
        self.num_actions = int(env.num_actions)
        self._backend = backend or getattr(_innermost(env), "engine", "jax")
        obs, _ = jax.eval_shape(env.reset, jax.random.key(0), self.params)
        self._obs_size = int(sum(v.size for k, v in obs.items() if k != "action_mask"))
        self._has_mask = "action_mask" in obs
        limit = getattr(self.params, "max_steps", getattr(getattr(self.params, "env", None), "max_steps", None))
        self.episode_length = int(limit) if limit is not None else 1000  # the env's own step limit

    @property
    def observation_size(self) -> int:
        return self._obs_size

    @property
    def action_size(self) -> int:
        return self.num_actions

    @property
    def backend(self) -> str:
        return self._backend

    def _mask(self, obs):
        return obs["action_mask"] if self._has_mask else jnp.ones((self.num_actions,), jnp.bool_)

    def discrete_action(self, action: jax.Array, mask: jax.Array) -> jax.Array:
        if action.ndim == 0 and jnp.issubdtype(action.dtype, jnp.integer):
            return action.astype(jnp.int32)
        scores = jnp.where(mask, action.astype(jnp.float32), -jnp.inf)
        return jnp.argmax(scores).astype(jnp.int32)

    def reset(self, rng: jax.Array) -> State:
        if not jnp.issubdtype(rng.dtype, jax.dtypes.prng_key):
            rng = jax.random.wrap_key_data(rng)  # Brax passes raw uint32 keys
        key, k = jax.random.split(rng)
        obs, env_state = self.env.reset(k, self.params)
        mask = self._mask(obs)
        zero = jnp.zeros((), jnp.float32)
        return State(pipeline_state=BraxPipelineState(env_state, jax.random.key_data(key), mask),
                     obs=flatten_obs(obs), reward=zero, done=zero,
                     metrics={"success": zero, "env_reward": zero},
                     info={"action_mask": mask, "truncation": zero, "action": jnp.zeros((), jnp.int32)})

    def step(self, state: State, action: jax.Array) -> State:
        ps = state.pipeline_state
        key, k = jax.random.split(jax.random.wrap_key_data(ps.key))
        a = self.discrete_action(action, ps.action_mask)
        obs, env_state, reward, terminated, truncated, info = self.env.step(k, ps.env_state, a, self.params)
        mask = self._mask(obs)
        done = (terminated | truncated).astype(jnp.float32)
        metrics = {"success": info["success"].astype(jnp.float32),
                   "env_reward": jnp.asarray(info.get("env_reward", reward), jnp.float32)}
        new_info = {**state.info, "action_mask": mask, "action": a,
                    "truncation": jnp.where(truncated & ~terminated, 1.0, 0.0).astype(jnp.float32)}
        return state.replace(pipeline_state=BraxPipelineState(env_state, jax.random.key_data(key), mask),
                             obs=flatten_obs(obs), reward=reward.astype(jnp.float32), done=done,
                             metrics={**state.metrics, **metrics}, info=new_info)


def brax_ppo_compat() -> None:
    """Give JAX back `device_put_replicated` (removed in JAX 0.10, still called by Brax's PPO)."""
    try:
        jax.device_put_replicated  # noqa: B018
        return
    except AttributeError:
        pass

    def device_put_replicated(x, devices):
        return jax.tree.map(lambda a: jax.device_put(jnp.broadcast_to(a, (len(devices),) + jnp.shape(a))), x)

    jax.device_put_replicated = device_put_replicated


def _innermost(env):
    while hasattr(env, "env"):
        env = env.env
    return env


def make_brax(name: str = "pickandplace", ablation: str = "mrbt", spec: str | None = None, **env_kwargs) -> BraxEnv:
    """A registered task space (pickandplace | pickandplace2, or a MiniGrid one) with its MRBT as a
    Brax env; `spec` defaults to experiments/specs/<task space>.yaml; env_kwargs go to envs.make
    (engine=mjx|c|auto, stochastic=...)."""
    import envs
    from mrbt_jax.spec_files import load_spec_for
    from mrbt_jax.wrappers import MRBTWrapper

    base = envs.make(name, **env_kwargs)
    tree_spec = None if ablation == "task" and spec is None else load_spec_for(spec, base.task_space.name)[0]
    return BraxEnv(MRBTWrapper(base, tree_spec, ablation))
