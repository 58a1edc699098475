"""envs.fetch.brax_env: the Fetch task space with its MRBT as a `brax.envs.Env`, under Brax's own
training wrappers (vmap, episode, auto-reset) and, in the slow test, Brax's PPO trainer.
Skipped where brax is not installed (pip install -e .[brax])."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

brax = pytest.importorskip("brax")

from brax.envs.base import Env  # noqa: E402
from brax.envs.wrappers import training  # noqa: E402

from envs.fetch.brax_env import BraxEnv, brax_ppo_compat, flatten_obs, make_brax  # noqa: E402


@pytest.fixture(scope="module")
def fetch():
    return make_brax("pickandplace", ablation="mrbt", engine="c")


def test_contract_and_the_mrbt_reward_and_mask(fetch):
    assert isinstance(fetch, Env) and fetch.backend == "c"
    assert (fetch.observation_size, fetch.action_size, fetch.episode_length) == (40, 8, 100)
    inner = fetch.env  # the MRBTWrapper
    key = jax.random.PRNGKey(3)  # Brax hands raw uint32 keys
    st = jax.jit(fetch.reset)(key)
    k0, k = jax.random.split(jax.random.wrap_key_data(key))
    obs, s = inner.reset(k, inner.default_params)
    np.testing.assert_array_equal(st.obs, flatten_obs(obs))
    np.testing.assert_array_equal(st.info["action_mask"], obs["action_mask"])
    # scores favour the last action; the env takes the best-scoring action the MRBT allows
    scores = jnp.arange(8, dtype=jnp.float32)
    st2 = jax.jit(fetch.step)(st, scores)
    allowed = np.flatnonzero(np.asarray(obs["action_mask"]))
    assert int(st2.info["action"]) == allowed.max()
    _, k1 = jax.random.split(k0)
    obs2, _, r, term, trunc, info = inner.step(k1, s, jnp.int32(allowed.max()), inner.default_params)
    assert float(st2.reward) == pytest.approx(float(r))
    np.testing.assert_allclose(st2.obs, flatten_obs(obs2), rtol=1e-6, atol=1e-6)
    assert float(st2.metrics["success"]) == float(info["success"])


def test_brax_training_wrappers_vmap_episode_and_autoreset(fetch):
    env = training.wrap(fetch, episode_length=3)
    st = jax.jit(env.reset)(jax.random.split(jax.random.PRNGKey(0), 4))
    assert st.obs.shape == (4, 40) and st.info["action_mask"].shape == (4, 8)
    first = np.asarray(st.obs)
    step = jax.jit(env.step)
    for _ in range(3):
        st = step(st, jnp.ones((4, 8)))
    assert np.asarray(st.done).tolist() == [1.0] * 4 and np.asarray(st.info["truncation"]).tolist() == [1.0] * 4
    np.testing.assert_array_equal(np.asarray(st.obs), first)  # auto-reset to each env's first state
    assert isinstance(st.pipeline_state.action_mask, jax.Array)
    st = step(st, jnp.ones((4, 8)))
    assert np.asarray(st.info["steps"]).tolist() == [1.0] * 4


def test_integer_actions_and_other_envs(fetch):
    mask = jnp.array([False, True, True, False, True, False, False, False])
    assert int(fetch.discrete_action(jnp.int32(3), mask)) == 3  # an integer action is taken as it is
    assert int(fetch.discrete_action(jnp.array([9.0, 1, 2, 8, 0, 7, 7, 7]), mask)) == 2  # best allowed
    env = make_brax("doorkey", size=5)  # any task space of the registry
    assert isinstance(env, BraxEnv) and env.episode_length == 250 and env.action_size == 7


@pytest.mark.slow
def test_brax_ppo_runs_on_fetch(fetch):
    """Brax's own PPO trainer (continuous scores -> the best allowed discrete action) runs a few
    iterations on PickAndPlace with the MRBT's reward and mask, and evaluates."""
    from brax.training.agents.ppo import train as ppo

    brax_ppo_compat()
    seen = []
    make_policy, params, metrics = ppo.train(
        environment=fetch, num_timesteps=2000, episode_length=fetch.episode_length, num_envs=8, batch_size=8,
        num_minibatches=2, unroll_length=10, num_updates_per_batch=1, num_evals=2, num_eval_envs=8, seed=0,
        progress_fn=lambda step, m: seen.append((step, dict(m))))
    assert len(seen) == 2 and seen[-1][0] >= 2000
    assert "eval/episode_reward" in metrics and np.isfinite(float(metrics["eval/episode_reward"]))
    policy = make_policy(params, deterministic=True)
    st = fetch.reset(jax.random.PRNGKey(1))
    action, _ = policy(st.obs, jax.random.PRNGKey(2))
    assert action.shape == (8,)
