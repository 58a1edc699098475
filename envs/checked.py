"""Opt-in checked env steps: out-of-range and non-integer actions reported, not run.

A jitted `env.step` cannot raise on a traced value, so the JAX envs run action 7, -1 or 2^31-1
as a silent no-op, truncate 3.7 to 3 and read NaN as 0 (the gym adapters check actions on the
host and always refuse them). `checked(env)` adds `jax.experimental.checkify` checks:

    env = envs.checked(envs.make("doorkey"))
    obs, state = env.reset(key)
    env.step(key, state, 7)          # raises checkify.JaxRuntimeError: action out of range ...

    # inside your own jitted, vmapped or scanned code: use `checked_step` and checkify the whole
    err, out = checkify.checkify(jax.jit(lambda s, a: env.checked_step(key, s, a)))(state, actions)
    err.throw()

The checks cost a reduction per step; the training loop does not use them.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jax.experimental import checkify


def check_action(action, num_actions: int):
    """`action` as int32 after checkify checks that every entry is a finite integer value in
    [0, num_actions). A dtype that is neither integer nor float is refused at trace time."""
    action = jnp.asarray(action)
    if jnp.issubdtype(action.dtype, jnp.floating):
        finite = jnp.isfinite(action)
        checkify.check(jnp.all(finite), f"action is NaN or infinite; actions are integers in [0, {num_actions})")
        whole = jnp.where(finite, action == jnp.round(action), True)
        checkify.check(jnp.all(whole), "action {a} is not an integer; actions are integers in [0, " + f"{num_actions})",
                       a=jnp.where(whole, 0, action).reshape(-1)[jnp.argmin(whole.reshape(-1))])
        values = jnp.where(finite, action, 0)
    elif jnp.issubdtype(action.dtype, jnp.integer):
        values = action
    else:
        raise TypeError(f"action dtype {action.dtype} is not an integer or float type; actions are integers "
                        f"in [0, {num_actions})")
    flat = values.reshape(-1)
    ok = (flat >= 0) & (flat < num_actions)
    checkify.check(jnp.all(ok), "action {a} is out of range; actions are integers in [0, " + f"{num_actions})",
                   a=flat[jnp.argmin(ok)])
    return values.astype(jnp.int32)


class CheckedEnv:
    """`env` with checked steps (see the module docstring); everything else is `env`'s."""

    def __init__(self, env):
        self.env = env
        self._jitted = jax.jit(checkify.checkify(self.checked_step, errors=checkify.user_checks))

    def __getattr__(self, name):
        return getattr(self.env, name)

    def checked_step(self, key, state, action, params=None):
        """The step with checkify checks, for code that is itself wrapped in checkify.checkify."""
        return self.env.step(key, state, check_action(action, self.env.num_actions), params)

    def step(self, key, state, action, params=None):
        """Jitted, checked step; a bad action raises checkify.JaxRuntimeError naming it."""
        err, out = self._jitted(key, state, action, params)
        err.throw()
        return out


def checked(env) -> CheckedEnv:
    return CheckedEnv(env)
