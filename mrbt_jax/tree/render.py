"""Renderers: ASCII (py_trees-style markers), Graphviz DOT, BehaviorTree.CPP v4 XML (Groot2)."""

from __future__ import annotations

from typing import Sequence as Seq
from xml.sax.saxutils import quoteattr

from mrbt_jax.tree.nodes import Fallback, Leaf, Node, Sequence, Status, leaves

# py_trees' markers: [-] sequence, [o] selector; braces for composites with memory.
_MARK = {(Sequence, False): "[-]", (Sequence, True): "{-}", (Fallback, False): "[o]", (Fallback, True): "{o}"}
_STATUS = {Status.SUCCESS: "✓", Status.RUNNING: "*", Status.FAILURE: "✕"}


def _mask_text(leaf: Leaf) -> str:
    return "all actions" if leaf.mask is None else "{" + ", ".join(leaf.mask) + "}"


def _formula_text(leaf: Leaf) -> str:
    return "⊥" if leaf.formula is None else leaf.formula


def render_ascii(tree: Node, leaf_states: Seq[int] | None = None, unicode: bool = True) -> str:
    """One line per node; with `leaf_states` (a compiled state vector) each leaf shows its state."""
    lines: list[str] = []
    idx = [0]
    status = _STATUS if unicode else {Status.SUCCESS: "S", Status.RUNNING: "R", Status.FAILURE: "F"}

    def rec(node, depth):
        pad = "    " * depth
        if isinstance(node, Leaf):
            i = idx[0]
            idx[0] += 1
            st = ""
            if leaf_states is not None:
                st = f" [{status[Status(int(leaf_states[i]))]}]"
            kind = "MB" + ("?" if node.machine.kind == "condition" else "")
            lines.append(f"{pad}--> {node.name}{st}  {kind}({_formula_text(node)})  mask={_mask_text(node)}")
            return
        mark = _MARK[(type(node), node.memory)]
        lines.append(f"{pad}{mark} {node.name}")
        for c in node.children:
            rec(c, depth + 1)

    rec(tree, 0)
    return "\n".join(lines)


def _dot_escape(s: str) -> str:
    return s.replace("\\", "\\\\").replace('"', '\\"')


def render_dot(tree: Node) -> str:
    out = ["digraph MRBT {", '  node [fontname="Helvetica", fontsize=10];', "  ordering=out;"]
    counter = [0]

    def rec(node) -> str:
        nid = f"n{counter[0]}"
        counter[0] += 1
        if isinstance(node, Leaf):
            shape = "ellipse" if node.machine.kind == "condition" else "box"
            label = (f"{_dot_escape(node.name)}\\n{_dot_escape(_formula_text(node))}"
                     f"\\nmask: {_dot_escape(_mask_text(node))}")
            out.append(f'  {nid} [shape={shape}, label="{label}"];')
            return nid
        sym = ("→" if isinstance(node, Sequence) else "?") + ("*" if node.memory else "")
        out.append(f'  {nid} [shape=square, style=filled, fillcolor="#dddddd", '
                   f'label="{sym}\\n{_dot_escape(node.name)}"];')
        for c in node.children:
            cid = rec(c)
            out.append(f"  {nid} -> {cid};")
        return nid

    rec(tree)
    out.append("}")
    return "\n".join(out)


# Our composites in BehaviorTree.CPP v4 terms: reactive ones re-tick from the first child;
# BT.CPP's Sequence/Fallback resume at the running child and restart after success or failure,
# which is our memory semantics.
_BTCPP = {(Sequence, False): "ReactiveSequence", (Sequence, True): "Sequence",
          (Fallback, False): "ReactiveFallback", (Fallback, True): "Fallback"}


def render_btcpp_xml(tree: Node, tree_id: str = "MRBT") -> str:
    """BehaviorTree.CPP v4 XML with a TreeNodesModel, so the tree opens in Groot2."""
    lines = ['<?xml version="1.0" encoding="UTF-8"?>', '<root BTCPP_format="4" main_tree_to_execute=' +
             quoteattr(tree_id) + ">", f"  <BehaviorTree ID={quoteattr(tree_id)}>"]

    def rec(node, depth):
        pad = "  " * depth
        if isinstance(node, Leaf):
            tag = "MBCondition" if node.machine.kind == "condition" else "MBAction"
            mask = "*" if node.mask is None else ";".join(node.mask)
            lines.append(f"{pad}<{tag} name={quoteattr(node.name)} formula={quoteattr(_formula_text(node))} "
                         f"mask={quoteattr(mask)}/>")
            return
        tag = _BTCPP[(type(node), node.memory)]
        lines.append(f"{pad}<{tag} name={quoteattr(node.name)}>")
        for c in node.children:
            rec(c, depth + 1)
        lines.append(f"{pad}</{tag}>")

    rec(tree, 2)
    lines += ["  </BehaviorTree>", "  <TreeNodesModel>"]
    kinds = {lf.machine.kind for lf in leaves(tree)}
    for kind, tag, xml_kind in (("condition", "MBCondition", "Condition"), ("action", "MBAction", "Action")):
        if kind in kinds:
            lines += [f'    <{xml_kind} ID="{tag}">',
                      '      <input_port name="formula">formula over the predicates and task variables</input_port>',
                      '      <input_port name="mask">allowed actions, ";"-separated, * for all</input_port>',
                      f"    </{xml_kind}>"]
    lines += ["  </TreeNodesModel>", "</root>"]
    return "\n".join(lines) + "\n"
