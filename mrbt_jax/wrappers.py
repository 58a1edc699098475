"""The MRBT as an environment's reward and action-mask function.

    env = MRBTWrapper(envs.make("lockedroom"), spec, "mrbt")   # reward + obs["action_mask"]
    env = AutoReset(env)                                        # mrbt_jax.autoreset, for training loops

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
