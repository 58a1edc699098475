"""Environment wrappers: the MRBT as reward and action-mask function, and auto-reset.

    env = MRBTWrapper(envs.make("lockedroom"), spec, "mrbt")   # reward + obs["action_mask"]
    env = AutoReset(env)                                        # for training loops
    batch_step_of(env)(keys, states, actions, params)          # = vmap(env.step), resets only finished envs

Ablations (docs/reference.md, paper Section "Ablation Study"):
- ``task``:      binary task reward only (1 on the step the goal is reached), no mask.
- ``procedure``: the template tree whose Sequences keep memory (subtask rewards never taken back),
                 plus the task reward, no mask.
- ``rbt``:       the reactive template tree plus the task reward, no mask.
- ``mrbt``:      the reactive tree plus the task reward, and the tree's action mask.
The environment's own reward is replaced (kept in info["env_reward"]). Every ablation puts an
``action_mask`` in the observation (all true when the ablation has none), so one policy network
and one learner serve all four.

``MRBTWrapper(env, spec, "all")`` serves every ablation from one wrapper: its params carry the
ablation index (``params_for("rbt")``), so one jit can vmap training over ablations and seeds.
A single-ablation wrapper takes the inner environment's params unchanged.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
from flax import struct

ABLATIONS = ("task", "procedure", "rbt", "mrbt")


def ablation_index(name: str) -> int:
    try:
        return ABLATIONS.index(name)
    except ValueError:
        raise ValueError(f"unknown ablation {name!r}; valid: {', '.join(ABLATIONS)} (or 'all')") from None


class MRBTState(struct.PyTreeNode):
    env_state: Any
    reactive: jax.Array  # int32 state of the reactive tree (empty when unused)
    memory: jax.Array  # int32 state of the memory (Procedure) tree (empty when unused)


class MRBTParams(struct.PyTreeNode):
    """Params of an ``ablation="all"`` wrapper: the inner env's params and the ablation to apply."""

    env: Any
    ablation: jax.Array  # int32 index into ABLATIONS


def _as_spec(spec):
    from mrbt_jax.spec import Spec, load_spec

    return spec if isinstance(spec, Spec) else load_spec(spec)


class MRBTWrapper:
    def __init__(self, env, spec, ablation: str):
        from mrbt_jax.tree import build_template, compile_tree

        if ablation == "all":
            self.ablations = ABLATIONS
        else:
            ablation_index(ablation)
            self.ablations = (ablation,)
        self.ablation = ablation
        self.env = env
        self.task_space = env.task_space
        self.spec = None
        self.reactive_tree = None
        self.memory_tree = None
        needs_tree = any(a != "task" for a in self.ablations)
        if spec is None:
            if needs_tree:
                raise ValueError(f"ablation {ablation!r} needs an MRBT spec (only 'task' runs without one)")
        else:
            self.spec = _as_spec(spec)
            ts_name = self.spec.task_space if isinstance(self.spec.task_space, str) else self.spec.task_space.name
            if ts_name != env.task_space.name:
                raise ValueError(f"spec is for task space {ts_name!r} but the environment is {env.task_space.name!r}")
        if any(a in ("rbt", "mrbt") for a in self.ablations):
            self.reactive_tree = compile_tree(build_template(self.spec.subtasks, memory=False), env.task_space)
        if "procedure" in self.ablations:
            self.memory_tree = compile_tree(build_template(self.spec.subtasks, memory=True), env.task_space)
        if self.reactive_tree is not None and self.reactive_tree.num_actions != env.num_actions:
            raise ValueError(f"tree has {self.reactive_tree.num_actions} actions, env has {env.num_actions}")

    # -- the env contract ------------------------------------------------------------------------
    @property
    def num_actions(self) -> int:
        return self.env.num_actions

    @property
    def default_params(self):
        if self.ablation == "all":
            return self.params_for("mrbt")
        return self.env.default_params

    def params_for(self, ablation: str, env_params=None) -> MRBTParams:
        """Params selecting one ablation of an ``ablation="all"`` wrapper."""
        if self.ablation != "all":
            raise ValueError(f"params_for needs an ablation='all' wrapper; this one is fixed to {self.ablation!r}")
        env_params = self.env.default_params if env_params is None else env_params
        return MRBTParams(env=env_params, ablation=jnp.asarray(ablation_index(ablation), jnp.int32))

    def predicates(self, state: MRBTState):
        return self.env.predicates(state.env_state)

    def task(self, state: MRBTState):
        return self.env.task(state.env_state)

    def _split_params(self, params):
        if self.ablation == "all":
            return params.env, params.ablation
        return params, None

    def _labels(self, env_state):
        preds, task = self.env.predicates(env_state), self.env.task(env_state)
        tree = self.reactive_tree if self.reactive_tree is not None else self.memory_tree
        return tree.label(preds, task)

    def _empty(self):
        return jnp.zeros((0,), jnp.int32)

    def _select(self, ablation_id, per_ablation: dict):
        """Pick the value for the wrapper's ablation: statically if it has one, else by index."""
        if ablation_id is None:
            return per_ablation[self.ablations[0]]
        out = per_ablation[self.ablations[0]]
        for name in self.ablations[1:]:
            out = jnp.where(ablation_id == ablation_index(name), per_ablation[name], out)
        return out

    def _mask(self, ablation_id, tree_mask):
        full = jnp.ones((self.num_actions,), jnp.bool_)
        if tree_mask is None:
            return full
        return self._select(ablation_id, {a: (tree_mask if a == "mrbt" else full) for a in self.ablations})

    def reset(self, key, params):
        env_params, ablation_id = self._split_params(params)
        obs, env_state = self.env.reset(key, env_params)
        reactive, memory, tree_mask = self._empty(), self._empty(), None
        if self.reactive_tree is not None or self.memory_tree is not None:
            labels = self._labels(env_state)
            if self.reactive_tree is not None:
                reactive, tree_mask = self.reactive_tree.reset(labels)  # the reset tick's reward is discarded
            if self.memory_tree is not None:
                memory, _ = self.memory_tree.reset(labels)
        obs = {**obs, "action_mask": self._mask(ablation_id, tree_mask)}
        return obs, MRBTState(env_state=env_state, reactive=reactive, memory=memory)

    def step(self, key, state: MRBTState, action, params):
        env_params, ablation_id = self._split_params(params)
        obs, env_state, env_reward, terminated, truncated, info = self.env.step(
            key, state.env_state, action, env_params)
        task_reward = info["success"].astype(jnp.float32)
        reactive, memory, tree_mask = state.reactive, state.memory, None
        rewards = {"task": task_reward}
        if self.reactive_tree is not None or self.memory_tree is not None:
            labels = self._labels(env_state)
            if self.reactive_tree is not None:
                reactive, r_tree, tree_mask = self.reactive_tree.tick(state.reactive, labels)
                rewards["rbt"] = rewards["mrbt"] = r_tree + task_reward
            if self.memory_tree is not None:
                memory, r_mem, _ = self.memory_tree.tick(state.memory, labels)
                rewards["procedure"] = r_mem + task_reward
        reward = self._select(ablation_id, {a: rewards[a] for a in self.ablations}).astype(jnp.float32)
        obs = {**obs, "action_mask": self._mask(ablation_id, tree_mask)}
        info = {**info, "env_reward": env_reward, "task_reward": task_reward}
        return obs, MRBTState(env_state, reactive, memory), reward, terminated, truncated, info


def _is_positive_int(x) -> bool:
    return isinstance(x, int) and not isinstance(x, bool) and x >= 1


#: AutoReset's default chunk: about 1/64 of the batch is reset per loop pass: one pass per step while
#: episodes last 64+ steps on average, more passes (each as cheap) when they are shorter
AUTO_RESET_CHUNK_DIVISOR = 64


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

    reset_chunk: "auto" (max(1, ceil(group size / AUTO_RESET_CHUNK_DIVISOR))), a positive int, or
    None (``batch_step`` is the plain vmap of ``step``: a full reset per env per step).
    reset_groups: split the batch into this many groups of consecutive envs and compact the
    finished envs within each group (vmapped over groups). With the envs sharded over D devices
    (mrbt_jax.sharding's "data" axis) pass D, so that each device compacts and resets its own
    envs instead of the partitioner gathering the whole batch; the results are the same.
    """

    def __init__(self, env, reset_chunk: int | str | None = "auto", reset_groups: int = 1):
        if not (reset_chunk is None or reset_chunk == "auto" or _is_positive_int(reset_chunk)):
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
        if self.reset_chunk is None:
            return jax.vmap(self.step, in_axes=(0, 0, 0, None))(keys, states, actions, params)
        n = keys.shape[0]
        g = self.reset_groups
        if n % g:
            raise ValueError(f"AutoReset(reset_groups={g}) needs a batch that splits into {g} groups, got {n} envs")
        split = jax.vmap(jax.random.split)(keys)  # the per-env (k_step, k_reset) of `step`
        k_step, k_reset = split[:, 0], split[:, 1]
        obs, states, reward, terminated, truncated, info = jax.vmap(self.env.step, in_axes=(0, 0, 0, None))(
            k_step, states, actions, params)
        info = {**info, "final_obs": obs}
        done = (terminated | truncated).reshape(n)
        if g == 1:
            obs, states = self._reset_finished(k_reset, done, obs, states, params)
        else:  # compaction within each group of n / g consecutive envs (one device's share)
            grouped = jax.tree_util.tree_map(lambda x: x.reshape((g, n // g) + x.shape[1:]),
                                             (k_reset, done, obs, states))
            out = jax.vmap(self._reset_finished, in_axes=(0, 0, 0, 0, None))(*grouped, params)
            obs, states = jax.tree_util.tree_map(lambda x: x.reshape((n,) + x.shape[2:]), out)
        return obs, states, reward, terminated, truncated, info

    def _reset_finished(self, k_reset, done, obs, states, params):
        """obs/states with env i replaced by env.reset(k_reset[i]) wherever done[i], computing only
        ceil(sum(done) / chunk) chunks of resets."""
        n = done.shape[0]
        chunk = self.chunk_size(n)
        num_chunks = -(-n // chunk)
        # indices of the finished envs in ascending order, padded with n (dropped by the scatter)
        order = jnp.nonzero(done, size=num_chunks * chunk, fill_value=n)[0].astype(jnp.int32)
        count = jnp.sum(done, dtype=jnp.int32)

        def more(carry):
            return carry[0] * chunk < count

        def reset_chunk(carry):
            i, obs, states = carry
            idx = jax.lax.dynamic_slice_in_dim(order, i * chunk, chunk)
            obs_new, states_new = jax.vmap(self.env.reset, in_axes=(0, None))(
                k_reset[jnp.minimum(idx, n - 1)], params)
            put = lambda full, part: full.at[idx].set(part, mode="drop")
            return (i + 1, jax.tree_util.tree_map(put, obs, obs_new),
                    jax.tree_util.tree_map(put, states, states_new))

        _, obs, states = jax.lax.while_loop(more, reset_chunk, (jnp.int32(0), obs, states))
        return obs, states


def batch_step_of(env):
    """The batched step of `env`: its ``batch_step`` when it has one (AutoReset), else the vmap of
    its ``step`` over (key, state, action) with shared params."""
    fn = getattr(env, "batch_step", None)
    return fn if fn is not None else jax.vmap(env.step, in_axes=(0, 0, 0, None))
