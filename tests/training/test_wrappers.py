"""Ablation wiring: hand-made label traces give the exact reward and mask of each ablation.

Expected values are computed by hand from docs/reference.md "MRBT semantics" (condition +-0.5
on switching, go-to +-0.5, lazy ticks, memory Sequences for Procedure, +1 task reward, reset tick discarded).
"""

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mrbt_jax.autoreset import AutoReset
from mrbt_jax.wrappers import ABLATIONS, MRBTWrapper
from tests.training.toy_envs import TRACE_SPEC, TraceEnv

# rows: (c1, p1, c2, p2, goal); row 0 is the reset state
TRACE = (
    (0, 0, 0, 0, 0),  # reset: go to 1 running, mask nav1
    (0, 1, 0, 0, 0),  # near object 1: go-to 1 succeeds +0.5, mask interact1
    (0, 0, 0, 0, 0),  # walked away: reactive -0.5 (go-to 1 re-ticked); Procedure remembers: 0
    (0, 1, 0, 0, 0),  # back: reactive +0.5; Procedure 0
    (1, 0, 0, 0, 0),  # subtask 1 done: +0.5 both; subtask 2's go-to running, mask nav2
    (1, 0, 0, 1, 0),  # near object 2: +0.5 both, mask interact2
    (0, 0, 0, 1, 0),  # key dropped: reactive -0.5 (cond 1) -0.5 (go-to 1 remembered Success); Procedure 0
    (1, 0, 0, 1, 0),  # re-acquired: reactive +0.5 (go-to 2 still Success, no pay); Procedure 0
    (1, 0, 1, 0, 1),  # task done: +0.5 (cond 2) + 1 task
)
EXPECTED_REWARD = {
    "task": [0, 0, 0, 0, 0, 0, 0, 1.0],
    "procedure": [0.5, 0, 0, 0.5, 0.5, 0, 0, 1.5],
    "rbt": [0.5, -0.5, 0.5, 0.5, 0.5, -1.0, 0.5, 1.5],
    "mrbt": [0.5, -0.5, 0.5, 0.5, 0.5, -1.0, 0.5, 1.5],
}
L, R, P, T = 1, 2, 4, 8  # bit per action (left, right, pickup, toggle)
NAV, INTERACT1, INTERACT2, FULL = L | R, P, T, L | R | P | T
EXPECTED_MRBT_MASK = [NAV, INTERACT1, NAV, INTERACT1, NAV, INTERACT2, NAV, INTERACT2, FULL]  # reset first


def bits(mask):
    return int(sum(1 << i for i, m in enumerate(np.asarray(mask)) if m))


def rollout(env, params):
    obs, state = env.reset(jax.random.key(0), params)
    rewards, masks, dones = [], [bits(obs["action_mask"])], []
    for _ in range(len(TRACE) - 1):
        obs, state, r, term, trunc, info = env.step(jax.random.key(1), state, jnp.int32(0), params)
        rewards.append(float(r))
        masks.append(bits(obs["action_mask"]))
        dones.append(bool(term))
    return rewards, masks, dones


@pytest.mark.parametrize("ablation", ABLATIONS)
def test_trace_rewards_and_masks(ablation):
    env = MRBTWrapper(TraceEnv(TRACE), TRACE_SPEC, ablation)
    rewards, masks, dones = rollout(env, env.default_params)
    np.testing.assert_allclose(rewards, EXPECTED_REWARD[ablation], atol=1e-6)
    assert masks == (EXPECTED_MRBT_MASK if ablation == "mrbt" else [FULL] * len(TRACE))
    assert dones == [False] * 7 + [True]


def test_reset_tick_reward_discarded():
    # subtask 1 already complete and object 2 already near at reset: nothing is paid for them
    trace = ((1, 0, 0, 1, 0), (1, 0, 0, 1, 0), (1, 0, 1, 0, 1))
    env = MRBTWrapper(TraceEnv(trace), TRACE_SPEC, "rbt")
    obs, state = env.reset(jax.random.key(0), None)
    _, state, r1, *_ = env.step(jax.random.key(1), state, jnp.int32(0), None)
    _, state, r2, *_ = env.step(jax.random.key(1), state, jnp.int32(0), None)
    assert float(r1) == 0.0 and float(r2) == pytest.approx(1.5)


def test_all_wrapper_vmapped_over_ablations_matches_each():
    env = MRBTWrapper(TraceEnv(TRACE), TRACE_SPEC, "all")
    params = jax.tree_util.tree_map(lambda *x: jnp.stack(x), *[env.params_for(a) for a in ABLATIONS])

    def run(p):
        obs, state = env.reset(jax.random.key(0), p)

        def step(state, _):
            obs, state, r, *_ = env.step(jax.random.key(1), state, jnp.int32(0), p)
            return state, (r, obs["action_mask"])

        _, (r, m) = jax.lax.scan(step, state, None, length=len(TRACE) - 1)
        return r, m

    r, m = jax.jit(jax.vmap(run))(params)
    chex.assert_shape(r, (len(ABLATIONS), len(TRACE) - 1))  # [ablation, step]
    chex.assert_shape(m, (len(ABLATIONS), len(TRACE) - 1, env.num_actions))
    chex.assert_type([r, m], [jnp.float32, jnp.bool_])
    for i, a in enumerate(ABLATIONS):
        np.testing.assert_allclose(np.asarray(r[i]), EXPECTED_REWARD[a], atol=1e-6)
        assert [bits(x) for x in m[i]] == (EXPECTED_MRBT_MASK[1:] if a == "mrbt" else [FULL] * (len(TRACE) - 1))


def test_bad_ablation_and_missing_spec():
    with pytest.raises(ValueError, match="valid: task, procedure, rbt, mrbt"):
        MRBTWrapper(TraceEnv(TRACE), TRACE_SPEC, "rmbt")
    with pytest.raises(ValueError, match="needs an MRBT spec"):
        MRBTWrapper(TraceEnv(TRACE), None, "mrbt")
    MRBTWrapper(TraceEnv(TRACE), None, "task")  # fine without a spec


def test_autoreset_reports_final_obs_and_restarts():
    env = AutoReset(MRBTWrapper(TraceEnv(TRACE), TRACE_SPEC, "mrbt"))
    obs, state = env.reset(jax.random.key(0), None)
    for t in range(len(TRACE) - 1):
        obs, state, r, term, trunc, info = env.step(jax.random.key(t), state, jnp.int32(0), None)
    assert bool(term) and bool(info["success"])
    # the last observation of the finished episode has the layout of a fresh one (PPO bootstraps from it)
    chex.assert_trees_all_equal_shapes_and_dtypes(info["final_obs"], obs)
    np.testing.assert_array_equal(np.asarray(info["final_obs"]["state"]), np.asarray(TRACE[-1], np.float32))
    np.testing.assert_array_equal(np.asarray(obs["state"]), np.asarray(TRACE[0], np.float32))  # new episode
    assert bits(obs["action_mask"]) == EXPECTED_MRBT_MASK[0]
    assert int(state.env_state.t) == 0
