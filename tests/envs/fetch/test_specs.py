"""The shipped hand-written Fetch specs load, and the scripted expert's demonstrations agree with them:
the expert's actions lie inside the MRBT masks and its successful episodes collect every subtask reward."""

from pathlib import Path

import jax
import numpy as np
import pytest

from envs.fetch.expert import run_expert_cengine
from mrbt_jax.spec import load_spec
from mrbt_jax.tree import build_template, compile_tree

SPECS = Path(__file__).resolve().parents[3] / "experiments" / "specs"


@pytest.mark.parametrize("name", ["pickandplace", "pickandplace2"])
def test_expert_demonstrations_fit_the_shipped_spec(name):
    spec = load_spec(SPECS / f"{name}.yaml")
    assert spec.task_space == name and spec.provenance.source == "hand-written"
    mrbt = compile_tree(build_template(spec.subtasks, memory=False), spec_task_space(spec))
    demo = run_expert_cengine(name, 24, seed=21, record=True)
    preds, actions, done = demo["predicates"], demo["actions"], demo["done"]
    T, n = actions.shape
    assert preds["block_pos"].shape == (T + 1, n, 3) and done.shape == (T, n)
    assert preds["target_pos"].shape[2] == (1 if name == "pickandplace" else 2)
    task = {k: np.asarray(v) for k, v in demo["task"].items()}

    label = jax.jit(jax.vmap(mrbt.label))
    tick = jax.jit(jax.vmap(mrbt.tick))
    reset = jax.jit(jax.vmap(mrbt.reset))
    at = lambda t: {k: v[t] for k, v in preds.items()}
    state, mask = reset(label(at(0), task))
    inside = total = 0
    ret = np.zeros(n)
    alive = np.ones(n, bool)
    for t in range(T):
        m = np.asarray(mask)
        inside += np.sum(m[np.arange(n), actions[t]] & alive)
        total += alive.sum()
        state, reward, mask = tick(state, label(at(t + 1), task))
        ret += np.where(alive, np.asarray(reward), 0.0)
        alive &= ~done[t]
    assert inside / total >= 0.99, f"{name}: {inside}/{total} expert actions inside the masks"
    ok = demo["success"]
    assert ok.mean() >= 0.9
    # each of the k = 2 subtasks pays +0.5 for proximity and +0.5 for completion
    assert np.all(ret[ok] >= 2.0 - 1e-6), ret[ok]


def spec_task_space(spec):
    import envs

    return envs.task_space(spec.task_space)
