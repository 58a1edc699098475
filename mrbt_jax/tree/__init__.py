"""MRBT trees: nodes, the paper's template, compilation to JAX, renderers, modularity counts."""

from mrbt_jax.tree.compile import CompiledMRBT, CompileError, TickResult, compile_tree
from mrbt_jax.tree.nodes import (
    Fallback,
    Leaf,
    Machine,
    Node,
    Sequence,
    Status,
    action_machine,
    condition_machine,
    leaves,
    walk,
)
from mrbt_jax.tree.template import SWITCH_REWARD, build_template

__all__ = [
    "CompiledMRBT", "CompileError", "Fallback", "Leaf", "Machine", "Node", "SWITCH_REWARD", "Sequence",
    "Status", "TickResult", "action_machine", "build_template", "compile_tree", "condition_machine",
    "leaves", "walk",
]
