"""Pictures of an MRBT: PNG or SVG, with Graphviz's `dot` when it is on PATH, else drawn with
matplotlib (no Graphviz needed). Leaves may carry their states (a compiled state vector) and one
leaf may be highlighted (e.g. the ticked one).

    python -m experiments.render spec=lockedroom format=png out=tree.png      # engine=auto|dot|matplotlib
"""

from __future__ import annotations

import shutil
import subprocess
import textwrap
from pathlib import Path
from typing import Sequence as Seq

from mrbt_jax.tree.nodes import Leaf, Node, Sequence, Status
from mrbt_jax.tree.render import _formula_text, _mask_text, render_dot

ENGINES = ("auto", "dot", "matplotlib")
_STATE_COLOUR = {Status.SUCCESS: "#b7e4b7", Status.RUNNING: "#ffe08a", Status.FAILURE: "#f4b6b6"}
_STATE_NAME = {Status.SUCCESS: "success", Status.RUNNING: "running", Status.FAILURE: "failure"}


def layout(tree: Node) -> list[dict]:
    """Nodes in depth-first order with x (leaves 0, 1, 2, ... left to right; a composite centred
    over its children), depth, parent index, label and leaf index (None for composites)."""
    out: list[dict] = []
    next_leaf = [0]

    def rec(node, depth, parent):
        i = len(out)
        item = {"node": node, "depth": depth, "parent": parent, "leaf": None}
        out.append(item)
        if isinstance(node, Leaf):
            item["leaf"] = next_leaf[0]
            item["x"] = float(next_leaf[0])
            next_leaf[0] += 1
            kind = "?" if node.machine.kind == "condition" else "!"
            item["label"] = f"{kind} {node.name}\n" + "\n".join(textwrap.wrap(_formula_text(node), 28)) + \
                f"\nmask: {_mask_text(node)}"
        else:
            sym = ("→" if isinstance(node, Sequence) else "?") + ("*" if node.memory else "")
            xs = [out[rec(c, depth + 1, i)]["x"] for c in node.children]
            item["x"] = (min(xs) + max(xs)) / 2 if xs else float(next_leaf[0])
            item["label"] = f"{sym} {node.name}"
        return i

    rec(tree, 0, None)
    return out


def draw_matplotlib(tree: Node, path, leaf_states: Seq[int] | None = None, highlight: int | None = None,
                    title: str | None = None) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    items = layout(tree)
    n_leaves = max(1, sum(it["leaf"] is not None for it in items))
    depth = max(it["depth"] for it in items) + 1
    fig, ax = plt.subplots(figsize=(max(4.0, 2.3 * n_leaves), max(2.5, 1.6 * depth)))
    for it in items:
        if it["parent"] is not None:
            p = items[it["parent"]]
            ax.plot([p["x"], it["x"]], [-p["depth"], -it["depth"]], color="#777777", lw=1, zorder=1)
    for it in items:
        node = it["node"]
        face, edge, lw = "#dddddd", "#444444", 1.0
        text = it["label"]
        if isinstance(node, Leaf):
            face = "#ffffff"
            if leaf_states is not None:
                st = Status(int(leaf_states[it["leaf"]]))
                face = _STATE_COLOUR[st]
                text += f"\n[{_STATE_NAME[st]}]"
            if highlight is not None and it["leaf"] == highlight:
                edge, lw = "#1f5fd1", 3.0
        style = "round,pad=0.3" if isinstance(node, Leaf) and node.machine.kind == "condition" else "square,pad=0.3"
        ax.text(it["x"], -it["depth"], text, ha="center", va="center", fontsize=7, zorder=2,
                bbox={"boxstyle": style, "facecolor": face, "edgecolor": edge, "linewidth": lw})
    ax.set_xlim(-0.8, n_leaves - 0.2)
    ax.set_ylim(-depth + 0.4, 0.6)
    ax.axis("off")
    if title:
        ax.set_title(title, fontsize=9)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def draw(tree: Node, path, engine: str = "auto", leaf_states: Seq[int] | None = None,
         highlight: int | None = None, title: str | None = None) -> tuple[Path, str]:
    """Write a PNG or SVG (by path's suffix) of the tree; returns (path, engine used). Graphviz
    draws the plain tree; leaf states and a highlight are drawn by matplotlib."""
    if engine not in ENGINES:
        raise ValueError(f"engine={engine!r}; valid: {', '.join(ENGINES)}")
    path = Path(path)
    fmt = path.suffix.lstrip(".").lower()
    if fmt not in ("png", "svg"):
        raise ValueError(f"{path}: the picture must be a .png or .svg file")
    dot = shutil.which("dot")
    if engine == "dot" and dot is None:
        raise RuntimeError("engine=dot: Graphviz's dot is not on PATH (apt-get install graphviz)")
    if engine != "matplotlib" and dot is not None and leaf_states is None and highlight is None:
        subprocess.run([dot, f"-T{fmt}", "-o", str(path)], input=render_dot(tree).encode(), check=True)
        return path, "dot"
    return draw_matplotlib(tree, path, leaf_states, highlight, title), "matplotlib"


# -- a compact panel for animations (one per frame: no matplotlib, fixed size per tree) -----------

_PANEL_LINE = 15
_ACTIVE_EDGE = (31, 95, 209)


def _rgb(hex_colour: str) -> tuple[int, int, int]:
    return tuple(int(hex_colour[i:i + 2], 16) for i in (1, 3, 5))


def tree_panel(tree: Node, leaf_states: Seq[int] | None = None, ticked: Seq[bool] | None = None,
               active: int | None = None, notes: Seq[str] = (), width: int = 380, note_lines: int = 4):
    """uint8[h, width, 3]: the tree as an indented outline (-> Sequence, ? Fallback, * memory),
    leaves coloured by state, ticked leaves marked '>', the active leaf (whose mask applies) boxed,
    then `note_lines` lines of notes (step reward, allowed actions). The height depends only on
    the tree and note_lines, so every frame of one animation has the same size."""
    import numpy as np
    from PIL import Image, ImageDraw, ImageFont

    font = ImageFont.load_default(size=11)
    items = layout(tree)
    h = (len(items) + note_lines) * _PANEL_LINE + 12
    img = Image.new("RGB", (width, h), (255, 255, 255))
    d = ImageDraw.Draw(img)
    for row, it in enumerate(items):
        node, y = it["node"], 4 + row * _PANEL_LINE
        x = 6 + 14 * it["depth"]
        if isinstance(node, Leaf):
            k = it["leaf"]
            kind = "?" if node.machine.kind == "condition" else "!"
            text = f"{kind} {node.name}"
            if leaf_states is not None:
                st = Status(int(leaf_states[k]))
                d.rectangle([x - 3, y - 1, width - 4, y + _PANEL_LINE - 2], fill=_rgb(_STATE_COLOUR[st]))
                text += f"  [{_STATE_NAME[st]}]"
            if ticked is not None and ticked[k]:
                d.text((x - 12, y), ">", fill=(0, 0, 0), font=font)
            if active is not None and k == active:
                d.rectangle([x - 3, y - 1, width - 4, y + _PANEL_LINE - 2], outline=_ACTIVE_EDGE, width=2)
        else:
            text = ("->" if isinstance(node, Sequence) else "?") + ("*" if node.memory else "") + f" {node.name}"
        d.text((x, y), text, fill=(0, 0, 0), font=font)
    y0 = 8 + len(items) * _PANEL_LINE
    d.line([4, y0 - 3, width - 4, y0 - 3], fill=(150, 150, 150))
    for i, line in enumerate(list(notes)[:note_lines]):
        d.text((6, y0 + i * _PANEL_LINE), line, fill=(0, 0, 0), font=font)
    return np.asarray(img)
