"""Compile an MRBT into static structure plus arrays, and tick it inside jit/vmap.

The tree's shape is static: `tick` unrolls it at trace time into a few branch-free element-wise
ops per node (a status per node computed bottom-up, "is ticked" flags top-down), which XLA
fuses with the environment step. The runtime state is one int32 vector:
`[leaf states (Status values) ..., resume index of each memory composite ...]`.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from mrbt_jax.logic import Formula, compile_labeler, parse_formula
from mrbt_jax.schema import TaskSpace
from mrbt_jax.tree.nodes import Leaf, Node, Sequence, Status

_S, _R, _F = int(Status.SUCCESS), int(Status.RUNNING), int(Status.FAILURE)


class CompileError(ValueError):
    pass


def _structure(node: Node, leaf_ids: dict, mem_ids: list, counter: list) -> tuple:
    """Nested tuples: ("leaf", i) or (kind, memory_slot or -1, children)."""
    if isinstance(node, Leaf):
        i = counter[0]
        counter[0] += 1
        leaf_ids[i] = node
        return ("leaf", i)
    slot = -1
    if node.memory:
        slot = len(mem_ids)
        mem_ids.append(node)
    kind = "seq" if isinstance(node, Sequence) else "fb"
    return (kind, slot, tuple(_structure(c, leaf_ids, mem_ids, counter) for c in node.children))


class TickResult(struct.PyTreeNode):
    state: jax.Array  # int32[state_size]
    reward: jax.Array  # float32
    mask: jax.Array  # bool[num_actions]
    ticked: jax.Array  # bool[num_leaves], the leaves this tick visited
    status: jax.Array  # int32, the root's status


class CompiledMRBT(struct.PyTreeNode):
    """A compiled MRBT. Arrays are pytree leaves (vmappable, e.g. over reward tables); the tree
    shape and formulas are static."""

    next_state: jax.Array  # int32[L, 3, 2]
    reward_table: jax.Array  # float32[L, 3, 2]
    init_leaf_state: jax.Array  # int32[L]
    masks: jax.Array  # bool[L, A]
    formula_index: jax.Array  # int32[L]; -1: the constant-false formula
    structure: tuple = struct.field(pytree_node=False)
    formulas: tuple[Formula, ...] = struct.field(pytree_node=False)
    leaf_names: tuple[str, ...] = struct.field(pytree_node=False)
    action_names: tuple[str, ...] = struct.field(pytree_node=False)
    num_memory: int = struct.field(pytree_node=False)

    @property
    def num_leaves(self) -> int:
        return len(self.leaf_names)

    @property
    def num_formulas(self) -> int:
        return len(self.formulas)

    @property
    def num_actions(self) -> int:
        return len(self.action_names)

    @property
    def state_size(self) -> int:
        return self.num_leaves + self.num_memory

    # -- labelling ---------------------------------------------------------------------------
    def label(self, predicates: Any, task: Any) -> jax.Array:
        """The label vector sigma: bool[num_formulas], formula i evaluated on (predicates, task)."""
        return compile_labeler(self.formulas)(predicates, task)

    # -- runtime -----------------------------------------------------------------------------
    def init(self) -> jax.Array:
        return jnp.concatenate([self.init_leaf_state, jnp.zeros((self.num_memory,), jnp.int32)])

    def reset(self, labels: jax.Array) -> tuple[jax.Array, jax.Array]:
        """Initial state ticked once on the initial labels; that tick's reward is discarded, so
        conditions already true at the start earn nothing. Returns (state, mask)."""
        out = self.tick_full(self.init(), labels)
        return out.state, out.mask

    def tick(self, state: jax.Array, labels: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array]:
        out = self.tick_full(state, labels)
        return out.state, out.reward, out.mask

    def tick_full(self, state: jax.Array, labels: jax.Array) -> TickResult:
        L = self.num_leaves
        u = state[:L]
        mem = state[L:]
        labels = jnp.asarray(labels, jnp.bool_)
        if self.num_formulas:
            lab = jnp.where(self.formula_index >= 0, labels[jnp.clip(self.formula_index, 0)], False)
        else:
            lab = jnp.zeros((L,), jnp.bool_)
        li = lab.astype(jnp.int32)
        rows = jnp.arange(L)
        cand = self.next_state[rows, u, li]
        pay = self.reward_table[rows, u, li]

        ticked = [None] * L
        new_mem = [None] * self.num_memory

        def visit(node, is_ticked):
            if node[0] == "leaf":
                ticked[node[1]] = is_ticked
                return cand[node[1]]
            kind, slot, kids = node
            cont = _S if kind == "seq" else _F  # the status that passes the tick on
            start = mem[slot] if slot >= 0 else None
            done = jnp.asarray(False)
            result = jnp.asarray(cont, jnp.int32)
            run_idx = jnp.asarray(0, jnp.int32)
            for j, child in enumerate(kids):
                active = jnp.asarray(True) if start is None else (j >= start)
                s = visit(child, is_ticked & ~done & active)
                stop = active & ~done & (s != cont)
                result = jnp.where(stop, s, result)
                run_idx = jnp.where(stop & (s == _R), j, run_idx)
                done = done | stop
            if slot >= 0:
                new_mem[slot] = jnp.where(is_ticked & (result == _R), run_idx, 0).astype(jnp.int32)
            return result

        status = visit(self.structure, jnp.asarray(True))
        ticked_v = jnp.stack(ticked)
        new_u = jnp.where(ticked_v, cand, u).astype(jnp.int32)
        reward = jnp.sum(jnp.where(ticked_v, pay, 0.0))
        last = jnp.max(jnp.where(ticked_v, rows, -1))
        mask = self.masks[last]
        parts = [new_u] + ([jnp.stack(new_mem)] if self.num_memory else [])
        return TickResult(jnp.concatenate(parts), reward, mask, ticked_v, status)

    # -- inspection --------------------------------------------------------------------------
    def leaf_states(self, state) -> list[Status]:
        return [Status(int(x)) for x in np.asarray(state)[: self.num_leaves]]


def compile_tree(tree: Node, task_space: TaskSpace) -> CompiledMRBT:
    """Compile any tree of Leaf / Sequence / Fallback nodes against a task space."""
    leaf_ids: dict[int, Leaf] = {}
    mem_nodes: list = []
    structure = _structure(tree, leaf_ids, mem_nodes, [0])
    leaves = [leaf_ids[i] for i in range(len(leaf_ids))]
    actions = tuple(task_space.actions)
    formulas: list[Formula] = []
    by_text: dict[str, int] = {}
    fidx, masks = [], []
    for leaf in leaves:
        if leaf.formula is None:
            fidx.append(-1)
        else:
            text = leaf.formula.strip()
            if text not in by_text:
                try:
                    by_text[text] = len(formulas)
                    formulas.append(parse_formula(text, task_space))
                except ValueError as e:
                    del by_text[text]
                    raise CompileError(f"leaf {leaf.name!r}: {e}") from None
            fidx.append(by_text[text])
        if leaf.mask is None:
            masks.append([True] * len(actions))
        else:
            unknown = [a for a in leaf.mask if a not in actions]
            if unknown:
                raise CompileError(f"leaf {leaf.name!r}: unknown actions {unknown}; valid: {', '.join(actions)}")
            if not leaf.mask:
                raise CompileError(f"leaf {leaf.name!r}: an action mask must allow at least one action")
            masks.append([a in leaf.mask for a in actions])
    return CompiledMRBT(
        next_state=jnp.asarray([[[int(s) for s in row] for row in lf.machine.next_state] for lf in leaves], jnp.int32),
        reward_table=jnp.asarray([lf.machine.reward for lf in leaves], jnp.float32),
        init_leaf_state=jnp.asarray([int(lf.machine.init) for lf in leaves], jnp.int32),
        masks=jnp.asarray(masks, jnp.bool_),
        formula_index=jnp.asarray(fidx, jnp.int32),
        structure=structure,
        formulas=tuple(formulas),
        leaf_names=tuple(lf.name for lf in leaves),
        action_names=actions,
        num_memory=len(mem_nodes),
    )
