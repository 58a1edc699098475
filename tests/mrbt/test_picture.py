"""mrbt_jax.tree.picture and `python -m experiments.render format=png|svg`: tree pictures drawn by
matplotlib (always) and Graphviz (where `dot` is installed)."""

import shutil

import numpy as np
import pytest

import envs  # noqa: F401  (registers the task spaces the specs name)
from experiments.render import main as render_main
from mrbt_jax.cli import run
from mrbt_jax.spec import load_spec
from mrbt_jax.spec_files import shipped_spec_path
from mrbt_jax.tree import build_template
from mrbt_jax.tree.nodes import Leaf, Status, leaves
from mrbt_jax.tree.picture import draw, layout


def main(argv):
    return run(render_main, argv)


@pytest.fixture(scope="module")
def tree():
    return build_template(load_spec(shipped_spec_path("lockedroom")).subtasks, memory=False)


def test_layout_places_leaves_in_order_and_parents_over_children(tree):
    items = layout(tree)
    lv = [it for it in items if isinstance(it["node"], Leaf)]
    assert [it["node"] for it in lv] == leaves(tree)
    assert [it["x"] for it in lv] == list(range(len(lv)))
    for i, it in enumerate(items):
        kids = [c for c in items if c["parent"] == i]
        if kids:
            assert it["x"] == pytest.approx((min(c["x"] for c in kids) + max(c["x"] for c in kids)) / 2)
            assert all(c["depth"] == it["depth"] + 1 for c in kids)


def test_matplotlib_picture_shows_states_and_the_highlighted_leaf(tree, tmp_path):
    import matplotlib.image as mpimg

    n = len(leaves(tree))
    states = [Status.SUCCESS, Status.RUNNING] + [Status.FAILURE] * (n - 2)
    path, engine = draw(tree, tmp_path / "t.png", engine="matplotlib", leaf_states=states, highlight=1)
    assert engine == "matplotlib" and path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    img = mpimg.imread(path)[..., :3]
    assert img.shape[0] > 200 and img.shape[1] > 1000

    def has(rgb):
        return bool(np.any(np.all(np.abs(img - np.array(rgb) / 255) < 0.02, axis=-1)))

    assert has((0x1F, 0x5F, 0xD1))  # the highlight's border
    assert has((0xB7, 0xE4, 0xB7)) and has((0xFF, 0xE0, 0x8A)) and has((0xF4, 0xB6, 0xB6))  # the three states
    svg, _ = draw(tree, tmp_path / "t.svg", engine="matplotlib")
    assert "<svg" in svg.read_text()[:2000]


def test_render_cli_writes_pictures(tmp_path, capsys):
    assert main(["spec=lockedroom", "format=png", f"out={tmp_path / 'a.png'}", "engine=matplotlib"]) == 0
    assert (tmp_path / "a.png").exists() and "matplotlib" in capsys.readouterr().out
    assert main(["spec=lockedroom", "format=png"]) == 2 and "needs out=" in capsys.readouterr().err
    assert main(["spec=lockedroom", "format=gif", "out=x.gif"]) == 2
    if shutil.which("dot") is None:
        assert main(["spec=lockedroom", "format=png", f"out={tmp_path / 'b.png'}", "engine=dot"]) == 2
        assert "Graphviz" in capsys.readouterr().err


@pytest.mark.skipif(shutil.which("dot") is None, reason="Graphviz's dot not installed")
def test_graphviz_picture(tree, tmp_path):
    path, engine = draw(tree, tmp_path / "g.svg", engine="auto")
    assert engine == "dot" and "pick up key" in path.read_text()
