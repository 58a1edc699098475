import xml.etree.ElementTree as ET

import numpy as np

from mrbt_jax.spec import load_spec
from mrbt_jax.tree import build_template, compile_tree
from mrbt_jax.tree.modularity import growth_table, hrm_size, mrbt_size
from mrbt_jax.tree.render import render_ascii, render_btcpp_xml, render_dot
from tests.mrbt.test_spec import GOOD


def tree():
    return build_template(load_spec(GOOD).subtasks)


def test_ascii_markers_and_states():
    t = tree()
    text = render_ascii(t)
    lines = text.splitlines()
    assert lines[0] == "[-] MRBT"
    assert lines[1].startswith("    [o] open key-room door")
    assert sum(1 for ln in lines if ln.strip().startswith("-->")) == 6
    proc = render_ascii(build_template(load_spec(GOOD).subtasks, memory=True))
    assert proc.splitlines()[0] == "{-} MRBT"
    m = compile_tree(t, load_spec(GOOD).space)
    with_states = render_ascii(t, np.asarray(m.init()), unicode=False)
    assert "open key-room door | done [F]" in with_states and "| go to [R]" in with_states


def test_dot_is_well_formed():
    dot = render_dot(tree())
    assert dot.startswith("digraph MRBT {") and dot.rstrip().endswith("}")
    assert dot.count("->") == 1 + 2 * 5 - 1  # 11 nodes, 10 edges


def test_btcpp_xml_parses_and_maps_composites():
    root = ET.fromstring(render_btcpp_xml(tree()))
    assert root.tag == "root" and root.attrib["BTCPP_format"] == "4"
    bt = root.find("BehaviorTree")
    top = list(bt)[0]
    assert top.tag == "ReactiveSequence"
    assert [c.tag for c in top] == ["ReactiveFallback", "ReactiveFallback"]
    leaf = top[0][0]
    assert leaf.tag == "MBCondition" and "door_state" in leaf.attrib["formula"] and leaf.attrib["mask"] == "*"
    models = root.find("TreeNodesModel")
    assert {m.attrib["ID"] for m in models} == {"MBCondition", "MBAction"}
    proc = ET.fromstring(render_btcpp_xml(build_template(load_spec(GOOD).subtasks, memory=True)))
    assert list(proc.find("BehaviorTree"))[0].tag == "Sequence"


def test_paper_modularity_numbers_k3():
    subs = load_spec(GOOD).subtasks
    t3 = build_template(list(subs) + [subs[0]])
    m = mrbt_size(t3)
    assert (m.behaviors, m.rm_states, m.rm_edges) == (16, 18, 36)
    h = hrm_size(3)
    assert (h.rm_states, h.rm_edges) == (13, 24)


def test_growth_mrbt_constant_hrm_linear():
    rows = growth_table(range(1, 9))
    d_mrbt = {rows[i + 1]["mrbt_rm_edges"] - rows[i]["mrbt_rm_edges"] for i in range(len(rows) - 1)}
    assert d_mrbt == {12}  # O(1): one subtree per subtask
    d_hrm = [rows[i + 1]["hrm_edges"] - rows[i]["hrm_edges"] for i in range(len(rows) - 1)]
    assert d_hrm == [7 + k for k in range(1, 8)]  # O(k): k new back edges
