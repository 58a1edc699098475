"""Auto-reset: an episode that ends restarts in the same step, for training loops.

    env = AutoReset(MRBTWrapper(envs.make("lockedroom"), spec, "mrbt"))
    batch_step_of(env)(keys, states, actions, params)   # = vmap(env.step), resets only finished envs
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


def _is_positive_int(x) -> bool:
    return isinstance(x, int) and not isinstance(x, bool) and x >= 1


def is_reset_chunk(x) -> bool:
    """Whether x is a valid `AutoReset(reset_chunk=...)`: "auto", a positive int or None."""
    return x is None or x == "auto" or _is_positive_int(x)


#: AutoReset's default chunk: about 1/64 of the batch is reset per loop pass: one pass per step while
#: episodes last 64+ steps on average, more passes (each as cheap) when they are shorter
AUTO_RESET_CHUNK_DIVISOR = 64

#: On a GPU, `reset_chunk="auto"` resets every env every step in groups of at most this many envs:
#: there a step is bound by its count of kernels, and the compaction and its loop add more than the
#: resets they skip cost (docs/performance.md, "Auto-reset that resets only the finished envs").
AUTO_RESET_ALL_MAX_ENVS_GPU = 4096


def auto_resets_every_env(num_envs: int, backend: str) -> bool:
    """Whether `reset_chunk="auto"` resets every env every step for a group of num_envs envs on
    `backend` (jax.default_backend()'s name): on a GPU up to AUTO_RESET_ALL_MAX_ENVS_GPU envs."""
    return backend == "gpu" and num_envs <= AUTO_RESET_ALL_MAX_ENVS_GPU


class AutoReset:
    """Resets an episode as soon as it ends (terminated or truncated).

    The returned obs/state are those of the new episode; info["final_obs"] is the observation the
    episode ended in (for bootstrapping truncated episodes); reward, flags and the rest of info
    belong to the step that ended it.

    ``step`` is the per-env function (vmap it yourself). Under vmap it must compute a fresh reset
    for every env on every step, since a per-env ``lax.cond`` becomes a select that evaluates
    both branches. ``batch_step(keys, states, actions, params)`` is the batched equivalent of
    ``jax.vmap(step, in_axes=(0, 0, 0, None))`` that resets only the envs that finished: it
    compacts their indices and runs ``env.reset`` on chunks of ``reset_chunk`` of them in a
    ``lax.while_loop`` (zero passes on a step where no episode ended, ceil(finished / chunk)
    otherwise). Env i's new episode is reset with the same key the per-env ``step`` would use, so
    ``batch_step`` is bit-identical to the vmapped ``step`` for every chunk size: each new
    episode is a fresh, independent sample of the reset distribution, reproducible from the key.

    reset_chunk: "auto" (max(1, ceil(group size / AUTO_RESET_CHUNK_DIVISOR)), except on a GPU for
    groups of at most AUTO_RESET_ALL_MAX_ENVS_GPU envs, where it is None), a positive int, or None
    (``batch_step`` is the plain vmap of ``step``: a full reset per env per step). Every choice
    gives the same results; only the speed differs.
    reset_groups: split the batch into this many groups of consecutive envs and compact the
    finished envs within each group (vmapped over groups). With the envs sharded over D devices
    (mrbt_jax.sharding's "data" axis) pass D, so that each device compacts and resets its own
    envs instead of the partitioner gathering the whole batch; the results are the same.
    """

    def __init__(self, env, reset_chunk: int | str | None = "auto", reset_groups: int = 1):
        if not is_reset_chunk(reset_chunk):
            raise ValueError(f"reset_chunk must be 'auto', a positive int or None, got {reset_chunk!r}")
        if not _is_positive_int(reset_groups):
            raise ValueError(f"reset_groups must be a positive int, got {reset_groups!r}")
        self.env = env
        self.reset_chunk = reset_chunk
        self.reset_groups = reset_groups
        self.task_space = getattr(env, "task_space", None)

    @property
    def num_actions(self) -> int:
        return self.env.num_actions

    @property
    def default_params(self):
        return self.env.default_params

    def __getattr__(self, name):  # params_for, spec, trees, ... of the wrapped env
        if name in ("env", "reset_chunk", "reset_groups"):
            raise AttributeError(name)
        return getattr(self.env, name)

    def predicates(self, state):
        return self.env.predicates(state)

    def task(self, state):
        return self.env.task(state)

    def reset(self, key, params):
        return self.env.reset(key, params)

    def step(self, key, state, action, params):
        k_step, k_reset = jax.random.split(key)
        obs, state, reward, terminated, truncated, info = self.env.step(k_step, state, action, params)
        done = terminated | truncated
        obs_reset, state_reset = self.env.reset(k_reset, params)
        pick = lambda a, b: jax.tree_util.tree_map(lambda x, y: jnp.where(done, x, y), a, b)
        info = {**info, "final_obs": obs}
        return pick(obs_reset, obs), pick(state_reset, state), reward, terminated, truncated, info

    def step_without_reset(self, key, state, action, params):
        """The inner env's step with the key ``step`` hands it, and no reset: where only each
        env's first episode matters (evaluation), it equals ``step`` until that episode ends."""
        return self.env.step(jax.random.split(key)[0], state, action, params)

    def resets_every_env(self, num_envs: int) -> bool:
        """Whether ``batch_step`` over num_envs envs is the plain vmap of ``step`` (static)."""
        if self.reset_chunk == "auto":
            return auto_resets_every_env(num_envs // self.reset_groups, jax.default_backend())
        return self.reset_chunk is None

    def chunk_size(self, num_envs: int) -> int:
        """Envs reset per loop pass of ``batch_step`` for a group of num_envs (static)."""
        if self.reset_chunk is None:
            return num_envs
        if self.reset_chunk == "auto":
            return max(1, -(-num_envs // AUTO_RESET_CHUNK_DIVISOR))
        return min(self.reset_chunk, num_envs)

    def batch_step(self, keys, states, actions, params):
        """``jax.vmap(self.step, in_axes=(0, 0, 0, None))(keys, states, actions, params)``, bit for
        bit, resetting only the envs whose episode ended (see the class docstring)."""
        n = keys.shape[0]
        g = self.reset_groups
        if self.reset_chunk is not None and n % g:
            raise ValueError(f"AutoReset(reset_groups={g}) needs a batch that splits into {g} groups, got {n} envs")
        if self.resets_every_env(n):
            return jax.vmap(self.step, in_axes=(0, 0, 0, None))(keys, states, actions, params)
        split = jax.vmap(jax.random.split)(keys)  # the per-env (k_step, k_reset) of `step`
        k_step, k_reset = split[:, 0], split[:, 1]
        obs, states, reward, terminated, truncated, info = jax.vmap(self.env.step, in_axes=(0, 0, 0, None))(
            k_step, states, actions, params)
        info = {**info, "final_obs": obs}
        done = (terminated | truncated).reshape(n)
        # compaction within each group of n / g consecutive envs (one device's share)
        obs, states = within_groups(lambda *xs: self._reset_finished(*xs, params), g, k_reset, done, obs, states)
        return obs, states, reward, terminated, truncated, info

    def _reset_finished(self, k_reset, done, obs, states, params):
        """obs/states with env i replaced by env.reset(k_reset[i]) wherever done[i], computing only
        ceil(sum(done) / chunk) chunks of resets."""
        n = done.shape[0]

        def reset_chunk(idx, carry):
            obs, states = carry
            obs_new, states_new = jax.vmap(self.env.reset, in_axes=(0, None))(
                k_reset[jnp.minimum(idx, n - 1)], params)
            put = lambda full, part: full.at[idx].set(part, mode="drop")
            return jax.tree_util.tree_map(put, obs, obs_new), jax.tree_util.tree_map(put, states, states_new)

        return over_chunks_of(done, self.chunk_size(n), reset_chunk, (obs, states))


def within_groups(fn, groups: int, *args):
    """fn applied to each of `groups` equal runs of consecutive rows of args (the leading axis of
    every leaf), vmapped over the runs, the results' runs put back in order: a compaction inside
    fn then stays within one device's share of a sharded batch. fn(*args) when groups == 1."""
    if groups == 1:
        return fn(*args)
    n = jax.tree_util.tree_leaves(args)[0].shape[0]
    split = jax.tree_util.tree_map(lambda x: x.reshape((groups, n // groups) + x.shape[1:]), args)
    return jax.tree_util.tree_map(lambda x: x.reshape((n,) + x.shape[2:]), jax.vmap(fn)(*split))


def over_chunks_of(mask, chunk: int, body, carry):
    """`carry = body(idx, carry)` over the indices where the bool[n] `mask` is true, in ascending
    order, `chunk` (static) at a time: ceil(sum(mask) / chunk) passes of a `lax.while_loop`, none
    when no entry is true. `idx` is int32[chunk], padded past the last true index with n: write with
    `.at[idx].set(..., mode="drop")`, read with `x[jnp.minimum(idx, n - 1)]`."""
    n = mask.shape[0]
    num_chunks = -(-n // chunk)
    order = jnp.nonzero(mask, size=num_chunks * chunk, fill_value=n)[0].astype(jnp.int32)
    count = jnp.sum(mask, dtype=jnp.int32)

    def one_chunk(state):
        i, carry = state
        return i + 1, body(jax.lax.dynamic_slice_in_dim(order, i * chunk, chunk), carry)

    return jax.lax.while_loop(lambda state: state[0] * chunk < count, one_chunk, (jnp.int32(0), carry))[1]


def batch_step_of(env):
    """The batched step of `env`: its ``batch_step`` when it has one (AutoReset), else the vmap of
    its ``step`` over (key, state, action) with shared params."""
    fn = getattr(env, "batch_step", None)
    return fn if fn is not None else jax.vmap(env.step, in_axes=(0, 0, 0, None))
