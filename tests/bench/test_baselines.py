"""The paper's-stack baselines against independent truth.

- The Python MRBT tick (experiments/bench/baselines/python_mrbt.py) against the compiled JAX tick on
  random predicate sequences: two separate implementations of the node semantics.
- The Farama labeller against our JAX predicates of the same state (imported through
  envs/minigrid/farama.py), and the whole paper's-stack wrapper's reward and mask against the
  compiled tree along the same Farama trajectory.
- Placeholder modules: stand in only for missing packages, fail loudly when used.
"""

from __future__ import annotations

import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from experiments.bench.baselines import placeholders
from experiments.bench.baselines.python_mrbt import PythonMRBT
from experiments.bench.suite import spec_for
from mrbt_jax.tree import build_template, compile_tree


def _random_preds(rng, n):
    """n random LockedRoom-shaped predicate dicts on a 3x3 patch, so formulas flip often."""
    out = []
    for _ in range(n):
        out.append({
            "agent_pos": rng.integers(0, 3, 2), "front_pos": rng.integers(0, 3, 2),
            "agent_dir": int(rng.integers(0, 4)),
            "carrying_type": int(rng.choice([-1, 5])), "carrying_color": int(rng.integers(-1, 6)),
            "key_pos": rng.integers(-1, 3, (6, 2)), "door_pos": rng.integers(-1, 3, (6, 2)),
            "door_state": rng.integers(-1, 3, 6), "box_pos": np.full((6, 2), -1), "box_contains": np.full(6, -1),
            "goal_pos": rng.integers(-1, 3, 2),
        })
    return out


@pytest.mark.parametrize("task", ["lockedroom", "doorkey"])
def test_python_mrbt_matches_compiled_tick(task):
    spec, _ = spec_for(task)
    tree = compile_tree(build_template(spec.subtasks), spec.space)
    task_vars = {"key_color": 1, "room_color": 2, "door_color": 1} if task == "lockedroom" else {}
    rng = np.random.default_rng(0)
    seq = _random_preds(rng, 300)
    stacked = {k: jnp.asarray(np.stack([np.asarray(p[k]) for p in seq])) for k in seq[0]}
    jtask = {k: jnp.int32(v) for k, v in task_vars.items()}

    @jax.jit
    def compiled_run(stacked):
        first = jax.tree_util.tree_map(lambda x: x[0], stacked)
        state, mask0 = tree.reset(tree.label(first, jtask))

        def step(state, p):
            state, r, mask = tree.tick(state, tree.label(p, jtask))
            return state, (r, mask)

        _, (rs, masks) = jax.lax.scan(step, state, jax.tree_util.tree_map(lambda x: x[1:], stacked))
        return mask0, rs, masks

    mask0, rs, masks = jax.device_get(compiled_run(stacked))
    py = PythonMRBT(spec)
    assert tuple(mask0) == py.reset(seq[0], task_vars)
    nonzero = 0
    for t, preds in enumerate(seq[1:]):
        r, mask = py.tick(preds, task_vars)
        assert r == pytest.approx(float(rs[t])), f"step {t}"
        assert mask == tuple(bool(x) for x in masks[t]), f"step {t}"
        nonzero += r != 0
    assert nonzero > 20  # the sequence exercised switches, not only zeros


@pytest.mark.parametrize("task", ["lockedroom", "doorkey"])
def test_farama_labeller_and_paper_stack_match_ours(task):
    from envs.minigrid.farama import state_from_farama
    from envs.minigrid.predicates import predicates
    from experiments.bench.baselines import farama
    from experiments.bench.suite import make_base_env

    spec, _ = spec_for(task)
    jenv = make_base_env(task)
    tree = compile_tree(build_template(spec.subtasks), spec.space)
    preds_of = jax.jit(predicates)
    label = jax.jit(tree.label)
    tick = jax.jit(tree.tick)
    fenv = farama.make_env(task, spec.to_dict())  # the paper's stack: Farama + Python MRBT
    rng = np.random.default_rng(1)
    checked = 0
    for episode in range(2):
        _, info = fenv.reset(seed=10 + episode)
        s = state_from_farama(jenv, fenv)
        tstate, mask = tree.reset(label(preds_of(s), jenv.task(s)))
        assert tuple(info["action_mask"]) == tuple(bool(x) for x in mask)
        for _ in range(60):
            a = int(rng.choice([0, 1, 2, 2, 2, 3, 5]))
            _, reward, term, trunc, info = fenv.step(a)
            s = state_from_farama(jenv, fenv)
            ours = jax.device_get(preds_of(s))
            theirs = farama.farama_predicates(fenv.unwrapped)
            for k in ours:
                np.testing.assert_array_equal(np.asarray(theirs[k]), np.asarray(ours[k]), err_msg=k)
            tstate, r, mask = tick(tstate, label(ours, jenv.task(s)))
            assert reward == pytest.approx(float(r) + float(info["success"]))
            assert tuple(info["action_mask"]) == tuple(bool(x) for x in mask)
            checked += 1
            if term or trunc:
                break
    assert checked >= 60


def test_placeholders_only_for_missing_packages_and_fail_when_used():
    name = "mrbt_bench_no_such_pkg"
    try:
        placed = placeholders.install([f"{name}.sub", "json"])
        assert placed == [name]  # json is real: never shadowed
        import json

        assert not getattr(json, "__placeholder__", False)
        from mrbt_bench_no_such_pkg.sub import Thing  # noqa: I001

        class Child(Thing):  # subclassing a placeholder works (navix's agent modules do this)
            pass

        with pytest.raises(placeholders.PlaceholderError, match=name):
            Thing()
        with pytest.raises(placeholders.PlaceholderError):
            Child()
        assert name in placeholders.placeholders_in_use()
        with pytest.raises(ImportError, match="not installed"):
            placeholders.import_with_placeholders(name + "_too", [])
    finally:
        for k in [k for k in sys.modules if k.startswith(name)]:
            del sys.modules[k]


@pytest.mark.parametrize("task", ["lockedroom", "doorkey"])
def test_z3_labels_agree_with_python_evaluate(task):
    """The authors'-stack labeller (a fresh Z3 solver per formula) against `logic.evaluate`, on
    every formula of the spec over random predicate states; the Z3-labelled tick then gives the
    same rewards and masks as the plain Python tick."""
    from experiments.bench.baselines.z3_labels import Z3Labels
    from mrbt_jax.logic import evaluate

    spec, _ = spec_for(task)
    task_vars = {"key_color": 1, "room_color": 2, "door_color": 1} if task == "lockedroom" else {}
    z3_eval = Z3Labels(spec.space)
    formulas = [f for pair in spec.formulas() for f in pair]
    seq = _random_preds(np.random.default_rng(2), 60)
    verdicts = {True: 0, False: 0}
    for preds in seq:
        for f in formulas:
            want = bool(evaluate(f, preds, task_vars))
            assert z3_eval(f, preds, task_vars) == want
            verdicts[want] += 1
    assert min(verdicts.values()) > 10  # both verdicts exercised
    plain, with_z3 = PythonMRBT(spec), PythonMRBT(spec, evaluate=Z3Labels(spec.space))
    assert plain.reset(seq[0], task_vars) == with_z3.reset(seq[0], task_vars)
    for preds in seq[1:]:
        assert plain.tick(preds, task_vars) == with_z3.tick(preds, task_vars)
