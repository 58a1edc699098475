"""envs.checked: the opt-in checkify mode of jitted env steps reports bad actions that the plain
jitted step runs silently (out of range as a no-op, 3.7 as 3, NaN as 0)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.experimental import checkify

import envs

KEY = jax.random.key(0)


@pytest.fixture(scope="module")
def doorkey():
    env = envs.checked(envs.make("doorkey", size=5))
    return env, env.reset(KEY)[1]


@pytest.mark.parametrize("action, words", [
    (7, "action 7 is out of range"),
    (-1, "action -1 is out of range"),
    (2**31 - 1, "action 2147483647 is out of range"),
    (3.7, "is not an integer"),
    (float("nan"), "NaN or infinite"),
    (float("inf"), "NaN or infinite"),
])
def test_bad_actions_are_reported(doorkey, action, words):
    env, state = doorkey
    with pytest.raises(checkify.JaxRuntimeError, match=words) as e:
        env.step(KEY, state, action)
    assert "[0, 7)" in str(e.value)


def test_the_plain_jitted_step_runs_them_silently(doorkey):
    """What the checked mode is for: without it, 7 and 3.7 step without complaint."""
    env, state = doorkey
    step = jax.jit(env.env.step)
    for action in (7, 3.7):
        step(KEY, state, action)


def test_good_actions_step_as_the_plain_env_does(doorkey):
    env, state = doorkey
    for action in (0, 2, jnp.int32(3), 2.0):
        got = env.step(KEY, state, action)
        want = env.env.step(KEY, state, jnp.int32(action))
        for a, b in zip(jax.tree.leaves(got), jax.tree.leaves(want)):
            np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def test_checked_step_composes_with_vmap_under_checkify(doorkey):
    env, _ = doorkey
    states = jax.vmap(env.reset)(jax.random.split(KEY, 3))[1]
    step = checkify.checkify(jax.jit(jax.vmap(lambda s, a: env.checked_step(KEY, s, a))))
    err, _ = step(states, jnp.array([0, 1, 2]))
    assert err.get() is None
    err, _ = step(states, jnp.array([0, 9, 2]))
    assert "action 9 is out of range" in err.get()


def test_a_bool_action_is_refused_when_traced(doorkey):
    env, state = doorkey
    with pytest.raises(TypeError, match="dtype bool"):
        env.step(KEY, state, True)
