"""jit(vmap(step)) of the MJX environment runs and matches the unbatched step.

Slow on a CPU (two MJX compilations, about two minutes here); run it with `pytest -m slow` or on
the GPU machine.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from envs.fetch.env import FetchEnv

pytestmark = pytest.mark.slow


@pytest.mark.parametrize("stochastic", [True])
def test_vmapped_step_matches_unbatched(stochastic):
    env = FetchEnv("pickandplace2", stochastic=stochastic)
    params = env.default_params
    n = 3
    keys = jax.random.split(jax.random.PRNGKey(0), n)
    obs, state = jax.jit(jax.vmap(env.reset, in_axes=(0, None)))(keys, params)
    vstep = jax.jit(jax.vmap(env.step, in_axes=(0, 0, 0, None)))
    step = jax.jit(env.step)
    rng = np.random.default_rng(0)
    singles = [jax.tree_util.tree_map(lambda x, i=i: x[i], state) for i in range(n)]
    for t in range(6):
        actions = jnp.asarray(rng.integers(0, 8, n), jnp.int32) if t else jnp.full(n, 7, jnp.int32)
        skeys = jax.random.split(jax.random.PRNGKey(100 + t), n)
        obs, state, reward, term, trunc, info = vstep(skeys, state, actions, params)
        for i in range(n):
            o, singles[i], r, te, tr, inf = step(skeys[i], singles[i], actions[i], params)
            np.testing.assert_allclose(o["state"], obs["state"][i], atol=1e-5)
            np.testing.assert_array_equal(o["mission"], obs["mission"][i])
            assert bool(inf["open_replaced"]) == bool(info["open_replaced"][i])
            assert float(r) == float(reward[i]) and bool(te) == bool(term[i]) and bool(tr) == bool(trunc[i])
    assert obs["state"].shape == (n, 31)
