"""The paper's MRBT template: a root Sequence over one subtree per subtask.

Subtree i = Fallback[ MB(psi_i) condition, Sequence[ MB(phi_i) "go to" (mask eta^{i,1}),
                                                     MB(bottom) "interact" (mask eta^{i,2}) ] ]

MB(psi_i) emits the full action space, so once every subtask is complete the last ticked leaf
is the last condition and the mask is full. The Procedure baseline is the same tree whose
Sequences keep memory: a finished subtask (root) or a reached object (inner Sequence) is not
re-checked, so its penalty never fires.
"""

from __future__ import annotations

from typing import Protocol
from typing import Sequence as Seq

from mrbt_jax.tree.nodes import Fallback, Leaf, Node, Sequence, action_machine, condition_machine

#: the switch reward (docs/reference.md "MRBT semantics"): +0.5 when a leaf's formula turns true,
#: -0.5 when it turns false
SWITCH_REWARD = 0.5


class SubtaskLike(Protocol):
    name: str
    completion: str
    proximity: str
    navigate_mask: Seq[str]
    interact_mask: Seq[str]


def subtask_tree(st: SubtaskLike, memory: bool = False, switch_reward: float = SWITCH_REWARD) -> Node:
    cond = Leaf(f"{st.name} | done", condition_machine(switch_reward), st.completion, None)
    nav = Leaf(f"{st.name} | go to", action_machine(switch_reward), st.proximity, tuple(st.navigate_mask))
    act = Leaf(f"{st.name} | interact", action_machine(switch_reward), None, tuple(st.interact_mask))
    return Fallback((cond, Sequence((nav, act), memory=memory, name=f"{st.name} | approach")), name=st.name)


def build_template(subtasks: Seq[SubtaskLike], memory: bool = False, switch_reward: float = SWITCH_REWARD) -> Node:
    """The MRBT of k subtasks (memory=False), or the Procedure baseline's tree (memory=True)."""
    if not subtasks:
        raise ValueError("the template needs at least one subtask")
    return Sequence(tuple(subtask_tree(st, memory, switch_reward) for st in subtasks), memory=memory, name="MRBT")
