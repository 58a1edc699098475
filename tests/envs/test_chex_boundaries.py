"""chex at the API boundaries: what the gym adapters hand out has the shapes and dtypes their
spaces declare, and the jitted steps behind them compile once, whatever integer type the actions
come in and whichever ablation the params select. (chex is a dev dependency: tests only.)"""

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from gymnasium import spaces

from envs import gym_adapter
from envs.gym_adapter import OBS_MODES, GymEnv, GymVectorEnv

NUM_ENVS = 3


def _mrbt_env(ablation="mrbt"):
    """A fresh env object per test: the adapters' jit cache is keyed on it, so every trace counted
    below is this test's own."""
    return gym_adapter.make("doorkey", size=5, ablation=ablation).env


@pytest.fixture
def counted_jit(monkeypatch):
    """jax.jit, as the adapters call it, with chex counting traces: a second trace of any of the
    adapters' functions fails the test."""
    real = jax.jit
    chex.clear_trace_counter()
    monkeypatch.setattr(gym_adapter.jax, "jit", lambda f, **kw: real(chex.assert_max_traces(f, n=1), **kw))
    yield
    chex.clear_trace_counter()


def _assert_in_space(x, space):
    chex.assert_shape(x, space.shape)
    # the mask stays bool, as action_masks() gives it (MultiBinary declares int8; its contains()
    # reads values, not the dtype); every other leaf has its space's dtype
    chex.assert_type(x, bool if isinstance(space, spaces.MultiBinary) else space.dtype)


@pytest.mark.parametrize("mode", OBS_MODES)
def test_gym_env_outputs_match_the_declared_spaces_and_step_traces_once(counted_jit, mode):
    env = GymEnv(_mrbt_env(), obs_mode=mode)
    obs, _ = env.reset(seed=0)
    leaves = [(obs, env.observation_space)] if mode == "flat" else [
        (obs[k], env.observation_space[k]) for k in env.observation_space.spaces]
    for x, space in leaves:
        _assert_in_space(x, space)
    # python int, numpy int64 and uint8: the boundary hands the jitted step one int32 every time
    for a in (2, np.int64(1), np.uint8(0), 2, np.int32(5)):
        obs2, r, term, trunc, info = env.step(a)
        assert isinstance(r, float) and isinstance(term, bool) and isinstance(trunc, bool)
        chex.assert_trees_all_equal_shapes_and_dtypes(obs2, obs)
        chex.assert_shape(env.action_masks(), (7,))
        chex.assert_type(env.action_masks(), bool)
        chex.assert_type([info["success"], info["task_reward"]], [bool, np.float32])


def test_vector_env_outputs_and_one_trace_per_function(counted_jit):
    inner = _mrbt_env()
    env = GymVectorEnv(inner, NUM_ENVS, obs_mode="flat", params=inner.default_params.replace(max_steps=jnp.int32(5)))
    obs, _ = env.reset(seed=0)
    _assert_in_space(obs, env.observation_space)
    chex.assert_shape(obs, (NUM_ENVS, *env.single_observation_space.shape))
    ended = 0
    for t in range(12):  # max_steps 5: the loop crosses resets of done sub-environments
        actions = np.array([2, 0, 1], dtype=(np.int64, np.uint8, np.int32)[t % 3])
        obs2, r, term, trunc, info = env.step(actions)
        chex.assert_trees_all_equal_shapes_and_dtypes(obs2, obs)
        chex.assert_shape([r, term, trunc], [(NUM_ENVS,)] * 3)
        chex.assert_type([term, trunc], [bool, bool])
        done = term | trunc
        # same-step autoreset: a finished env's step info moves to final_info, under `_key` masks
        step_info = info["final_info"] if done.any() else info
        chex.assert_shape([step_info["success"], step_info["_success"]], [(NUM_ENVS,)] * 2)
        chex.assert_type(step_info["_success"], bool)
        if done.any():
            np.testing.assert_array_equal(info["_final_obs"], done)
            # one object per env, as gymnasium's SyncVectorEnv: the last observation of a finished one
            for i in np.flatnonzero(done):
                chex.assert_trees_all_equal_shapes_and_dtypes(info["final_obs"][i], obs[i])
        ended += int(done.sum())
    assert ended >= NUM_ENVS


def test_all_ablations_wrapper_steps_compile_once_across_ablations_and_resets():
    """One compile serves every ablation of an "all" wrapper (the ablation is data in the params),
    and the state keeps its shapes and dtypes through steps and auto-resets."""
    from mrbt_jax.autoreset import AutoReset
    from mrbt_jax.wrappers import ABLATIONS

    inner = _mrbt_env("all")
    env = AutoReset(inner)
    chex.clear_trace_counter()
    step = jax.jit(chex.assert_max_traces(env.step, n=1))
    params = [inner.params_for(a, inner.env.default_params.replace(max_steps=jnp.int32(4))) for a in ABLATIONS]
    _, state0 = jax.jit(env.reset)(jax.random.key(0), params[0])
    state = state0
    for t in range(10):
        obs, state, r, term, trunc, info = step(jax.random.key(t), state, jnp.int32(t % 3), params[t % len(params)])
        chex.assert_trees_all_equal_shapes_and_dtypes(state, state0)
        chex.assert_type([r, term, obs["action_mask"]], [jnp.float32, jnp.bool_, jnp.bool_])
    assert bool(jnp.any(state.env_state.step_count < 4))  # max_steps 4: the loop went through a reset
    chex.clear_trace_counter()


def test_sb3_vec_env_outputs():
    pytest.importorskip("stable_baselines3")
    from envs.sb3_vec_env import SB3VecEnv

    venv = SB3VecEnv(GymVectorEnv(_mrbt_env(), NUM_ENVS, obs_mode="flat"))
    obs = venv.reset()
    chex.assert_shape(obs, (NUM_ENVS, *venv.observation_space.shape))
    obs, rewards, dones, infos = venv.step(np.array([2, 2, 2]))
    chex.assert_shape([rewards, dones], [(NUM_ENVS,)] * 2)
    chex.assert_type([obs, rewards, dones], [np.float32, np.float32, bool])
    chex.assert_shape(np.stack(venv.env_method("action_masks")), (NUM_ENVS, 7))
