"""Modularity figures: size of an MRBT against the equivalent hierarchical reward machine.

MRBT counts come from the tree itself: behaviors = every node (composites and leaves); RM states
= the declared states of every leaf MBRM; RM edges = one edge per (state, label value) of every
leaf, i.e. 2 per state (the machines are total over their one formula).

The hierarchical reward machine (HRM, Furelos-Blanco et al.) with the same reward logic, as the
paper's appendix describes it for k subtasks (our reconstruction; it matches the paper's
k = 3 figures of 13 states and 24 edges):
- root RM M_0: states u_0 .. u_k (u_k accepting); k forward edges u_{i-1} -> u_i that call
  subtask RM M_i; back edges from u_i to u_{j-1} for every earlier subtask j <= i < k, taken
  when psi_j turns false: k(k-1)/2 of them.
- subtask RM M_i: states far, near, accept; edges far->near (phi), near->far (not phi),
  far->accept and near->accept (psi), and the self-loops far->far, near->near that carry the
  rewards of staying: 6 edges.
Adding a subtask costs the MRBT one subtree (O(1)); it costs the HRM k new back edges (O(k)).
"""

from __future__ import annotations

import dataclasses

from mrbt_jax.tree.nodes import Node, leaves, walk


@dataclasses.dataclass(frozen=True)
class Size:
    behaviors: int | None
    rm_states: int
    rm_edges: int


def mrbt_size(tree: Node) -> Size:
    lv = leaves(tree)
    states = sum(len(leaf.machine.states) for leaf in lv)
    return Size(behaviors=sum(1 for _ in walk(tree)), rm_states=states, rm_edges=2 * states)


def hrm_size(k: int) -> Size:
    if k < 1:
        raise ValueError("k >= 1")
    states = (k + 1) + 3 * k
    edges = k + k * (k - 1) // 2 + 6 * k
    return Size(behaviors=None, rm_states=states, rm_edges=edges)


def growth_table(ks=range(1, 11)) -> list[dict]:
    """MRBT and HRM sizes for each k (template trees with placeholder formulas)."""
    from mrbt_jax.tree.template import build_template

    @dataclasses.dataclass(frozen=True)
    class _St:
        name: str
        completion: str = "True"
        proximity: str = "True"
        navigate_mask: tuple = ("a",)
        interact_mask: tuple = ("a",)

    rows = []
    for k in ks:
        m = mrbt_size(build_template([_St(f"s{i}") for i in range(k)]))
        h = hrm_size(k)
        rows.append({"k": k, "mrbt_behaviors": m.behaviors, "mrbt_rm_states": m.rm_states,
                     "mrbt_rm_edges": m.rm_edges, "hrm_states": h.rm_states, "hrm_edges": h.rm_edges})
    return rows



def growth_markdown(ks=range(1, 11)) -> str:
    rows = growth_table(ks)
    out = ["| k | MRBT behaviors | MRBT RM states | MRBT RM edges | HRM states | HRM edges |",
           "|---:|---:|---:|---:|---:|---:|"]
    out += [f"| {r['k']} | {r['mrbt_behaviors']} | {r['mrbt_rm_states']} | {r['mrbt_rm_edges']} | "
            f"{r['hrm_states']} | {r['hrm_edges']} |" for r in rows]
    return "\n".join(out)


if __name__ == "__main__":
    print(growth_markdown())
