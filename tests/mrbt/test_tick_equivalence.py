"""The compiled JAX tick equals the plain-Python reference interpreter on random trees and traces."""

import jax
import jax.numpy as jnp
import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mrbt_jax.tree import Fallback, Leaf, Machine, Sequence, Status, compile_tree
from mrbt_jax.tree.nodes import leaves
from tests.mrbt.conftest import ACTIONS, bool_space
from tests.reference_interpreter import ReferenceMRBT

N_PROPS = 5
PROPS = [f"p{i}" for i in range(N_PROPS)]
SPACE = bool_space(PROPS)
STATUSES = list(Status)

machines = st.builds(
    lambda states, init_i, nxt, rew: Machine(
        kind="random", states=tuple(states), init=states[init_i % len(states)],
        next_state=tuple(tuple(Status(x) for x in row) for row in nxt),
        reward=tuple(tuple(float(x) for x in row) for row in rew)),
    st.lists(st.sampled_from(STATUSES), min_size=1, max_size=3, unique=True),
    st.integers(0, 2),
    st.lists(st.lists(st.sampled_from([0, 1, 2]), min_size=2, max_size=2), min_size=3, max_size=3),
    st.lists(st.lists(st.sampled_from([-1.0, -0.5, 0.0, 0.25, 0.5, 2.0]), min_size=2, max_size=2),
             min_size=3, max_size=3),
)

leaf_nodes = st.builds(
    lambda m, f, mask: Leaf("leaf", m, f, mask),
    machines,
    st.one_of(st.none(), st.sampled_from(PROPS), st.sampled_from([f"not {p}" for p in PROPS])),
    st.one_of(st.none(), st.lists(st.sampled_from(ACTIONS), min_size=1, max_size=4, unique=True).map(tuple)),
)


def composite(children, max_children=3):
    return st.builds(lambda kind, mem, kids: (Sequence if kind else Fallback)(tuple(kids), memory=mem),
                     st.booleans(), st.booleans(), st.lists(children, min_size=1, max_size=max_children))


def depth(node):
    return 0 if isinstance(node, Leaf) else 1 + max(depth(c) for c in node.children)


# depth >= 3 by construction: three composite levels over small random subtrees (mixed kinds,
# memory flags and machines at every level), at most 2 * 2 * 3 * 4 leaves
small_trees = st.recursive(leaf_nodes, lambda c: composite(c, 3), max_leaves=4)
deep_trees = composite(composite(composite(small_trees, 3), 2), 2)


def reference_run(tree, trace):
    ref = ReferenceMRBT(tree, ACTIONS)
    out = []
    for labels in trace:
        truth = lambda f, lab=labels: _truth(f, lab)  # noqa: E731
        r, mask, _ = ref.tick(truth)
        out.append(([int(s) for s in ref.leaf_states()], r, mask))
    return out


def _truth(formula, labels):
    if formula.startswith("not "):
        return not labels[PROPS.index(formula[4:])]
    return labels[PROPS.index(formula)]


def compiled_run(mrbt, traces):
    """traces: bool[B, T, N_PROPS] -> leaf states [B,T,L], rewards [B,T], masks [B,T,A].

    One jit(vmap(label + tick)) per tree, stepped from Python: compiling a scan per random tree
    would dominate the test's run time without testing anything more.
    """

    def step(state, props):
        preds = {p: props[i] for i, p in enumerate(PROPS)}
        return mrbt.tick(state, mrbt.label(preds, {}))

    batched = jax.jit(jax.vmap(step))
    B, T = traces.shape[:2]
    state = jnp.tile(mrbt.init(), (B, 1))
    out_s, out_r, out_m = [], [], []
    for t in range(T):
        state, r, mask = batched(state, jnp.asarray(traces[:, t]))
        out_s.append(np.asarray(state[:, : mrbt.num_leaves]))
        out_r.append(np.asarray(r))
        out_m.append(np.asarray(mask))
    return np.stack(out_s, 1), np.stack(out_r, 1), np.stack(out_m, 1)


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(tree=deep_trees, seed=st.integers(0, 2**31 - 1))
def test_compiled_tick_matches_reference(tree, seed):
    assert depth(tree) >= 3
    rng = np.random.default_rng(seed)
    B, T = 3, 12
    traces = rng.random((B, T, N_PROPS)) < rng.uniform(0.2, 0.8)
    mrbt = compile_tree(tree, SPACE)
    states, rewards, masks = map(np.asarray, compiled_run(mrbt, traces))
    for b in range(B):
        expected = reference_run(tree, traces[b])
        for t, (ref_states, ref_r, ref_mask) in enumerate(expected):
            assert states[b, t].tolist() == ref_states, (b, t)
            assert abs(float(rewards[b, t]) - ref_r) < 1e-6, (b, t)
            assert tuple(bool(x) for x in masks[b, t]) == ref_mask, (b, t)


def test_unbatched_jit_tick_matches_reference():
    # a fixed mixed tree with memory composites at several depths, ticked one step at a time
    from mrbt_jax.tree import action_machine, condition_machine

    c, a = condition_machine(), action_machine()
    tree = Sequence((
        Fallback((Leaf("c0", c, "p0"), Sequence((Leaf("a1", a, "p1", ("a0",)), Leaf("b", a, None, ("a1",))),
                                                memory=True))),
        Fallback((Leaf("c2", c, "p2"), Fallback((Leaf("a3", a, "p3", ("a2",)),
                                                 Sequence((Leaf("c4", c, "p4", ("a3",)), Leaf("b2", a, None)),
                                                          memory=True)), memory=True))),
    ), memory=True)
    mrbt = compile_tree(tree, SPACE)
    ref = ReferenceMRBT(tree, ACTIONS)
    tick = jax.jit(mrbt.tick_full)
    rng = np.random.default_rng(0)
    state = mrbt.init()
    for _ in range(200):
        props = rng.random(N_PROPS) < 0.5
        out = tick(state, mrbt.label({p: jnp.asarray(props[i]) for i, p in enumerate(PROPS)}, {}))
        r, mask, ticked = ref.tick(lambda f: _truth(f, props))
        state = out.state
        assert [int(s) for s in ref.leaf_states()] == np.asarray(state[: mrbt.num_leaves]).tolist()
        assert abs(float(out.reward) - r) < 1e-6
        assert tuple(np.asarray(out.mask).tolist()) == mask
        assert int(np.asarray(out.ticked).sum()) == len(ticked)


def test_leaves_in_tick_order():
    from mrbt_jax.tree import action_machine

    a = action_machine()
    tree = Sequence((Leaf("x", a, "p0"), Fallback((Leaf("y", a, "p1"), Leaf("z", a, "p2")))))
    assert [lf.name for lf in leaves(tree)] == ["x", "y", "z"]
