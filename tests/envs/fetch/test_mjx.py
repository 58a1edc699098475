"""MJX and MuJoCo's C engine step the same MJCF to the same states (scripted expert episodes).

MJX on a CPU is slow to compile (about a minute here) and to run, so this file compiles one
unbatched step and replays a few expert episodes recorded on the C engine; the batched check is
in test_mjx_vmap.py (slow).
Tolerance: 3 mm on grip and block positions, 2 mm on the finger gap, at every step (MJX runs in
float32, the C engine in float64, both with 5 Newton / 8 line-search iterations).
"""

import jax
import numpy as np
import pytest

from envs.fetch.cengine import CEngineBatch
from envs.fetch.env import FetchEnv
from envs.fetch.expert import expert_policy

POS_TOL = 3e-3
WIDTH_TOL = 2e-3


@pytest.fixture(scope="module")
def env():
    return FetchEnv("pickandplace2")


@pytest.fixture(scope="module")
def jitted(env):
    return jax.jit(env.reset), jax.jit(env.step)


def test_reset_contract(env, jitted):
    reset, _ = jitted
    obs, state = reset(jax.random.PRNGKey(0), env.default_params)
    assert obs["state"].shape == (31,) and obs["state"].dtype == np.float32
    assert obs["mission"].shape == (12,)
    preds = env.predicates(state)
    assert set(preds) == {p.name for p in env.task_space.schema.predicates}
    assert set(env.task(state)) == {"target_color"}
    assert env.num_actions == 8


@pytest.mark.parametrize("seed", [0, 1])
def test_mjx_matches_c_engine_on_expert_episode(env, jitted, seed):
    reset, step = jitted
    batch = CEngineBatch("pickandplace2", 1)
    act = jax.jit(jax.vmap(expert_policy))
    key = jax.random.PRNGKey(seed)
    key, k = jax.random.split(key)
    _, c_state = batch.reset(k)
    _, m_state = reset(jax.random.split(k, 1)[0], env.default_params)
    one = lambda tree: jax.tree_util.tree_map(lambda x: np.asarray(x)[0], tree)
    worst = 0.0
    for t in range(60):
        c_preds = one(batch.predicates(c_state))
        m_preds = jax.device_get(env.predicates(m_state))
        for name in ("grip_pos", "block_pos", "target_pos"):
            err = np.max(np.abs(c_preds[name] - m_preds[name]))
            worst = max(worst, err)
            assert err < POS_TOL, (t, name, c_preds[name], m_preds[name])
        assert abs(c_preds["finger_width"] - m_preds["finger_width"]) < WIDTH_TOL, t
        a = np.asarray(act(batch.predicates(c_state), batch.task(c_state)))
        key, k = jax.random.split(key)
        _, c_state, _, c_term, _, _ = batch.step(k, c_state, a)
        _, m_state, _, m_term, _, m_info = step(jax.random.split(k, 1)[0], m_state, a[0], env.default_params)
        assert bool(m_info["success"]) == bool(m_term)
        if bool(c_term[0]) or bool(m_term):
            break
    assert bool(c_term[0]) and bool(m_term), "both engines should finish the expert episode"
    print(f"seed {seed}: {t + 1} actions, worst position difference {worst * 1000:.2f} mm")
