"""The JAX backend agrees with the plain-Python backend on random predicate values."""

import jax
import jax.numpy as jnp
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

import envs
from mrbt_jax.logic import compile_formula, compile_labeler, evaluate, parse_formula
from tests.logic.test_parser import VALID

LR = envs.task_space("lockedroom")
FORMULAS = [parse_formula(t, LR) for t in VALID] + [
    parse_formula(t, LR, expect=None) for t in (
        "agent_pos[0] * 5 - 1", "manhattan(agent_pos, key_pos[carrying_color])",
        "chebyshev(agent_pos, goal_pos) if missing(carrying_color) else -3", "-agent_pos[1] + max(2, 3)",
    )]


def random_preds(rng):
    small = lambda *shape: rng.integers(-1, 4, size=shape).astype(np.int32)  # noqa: E731
    return {
        "agent_pos": small(2), "agent_dir": np.int32(rng.integers(0, 4)), "front_pos": small(2),
        "carrying_type": np.int32(rng.choice([-1, 5, 6, 7])), "carrying_color": np.int32(rng.integers(-1, 6)),
        "key_pos": small(6, 2), "door_pos": small(6, 2), "door_state": rng.integers(-1, 3, 6).astype(np.int32),
        "box_pos": small(6, 2), "box_contains": rng.integers(-1, 8, 6).astype(np.int32), "goal_pos": small(2),
    }


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_jax_equals_python(seed):
    rng = np.random.default_rng(seed)
    preds = random_preds(rng)
    task = {v: np.int32(rng.integers(0, 6)) for v in LR.task_vars}
    jp = {k: jnp.asarray(v) for k, v in preds.items()}
    jt = {k: jnp.asarray(v) for k, v in task.items()}
    for f in FORMULAS:
        want = evaluate(f, preds, task)
        got = np.asarray(compile_formula(f)(jp, jt))
        assert np.allclose(got, want), (f.source, got, want)


def test_labeler_is_vmappable_and_jittable():
    fs = [parse_formula(t, LR) for t in VALID]
    lab = jax.jit(jax.vmap(compile_labeler(fs)))
    rng = np.random.default_rng(1)
    batch = [random_preds(rng) for _ in range(16)]
    tasks = [{v: np.int32(rng.integers(0, 6)) for v in LR.task_vars} for _ in range(16)]
    stack = lambda xs: {k: jnp.stack([jnp.asarray(x[k]) for x in xs]) for k in xs[0]}  # noqa: E731
    out = np.asarray(lab(stack(batch), stack(tasks)))
    assert out.shape == (16, len(fs))
    for i in range(16):
        assert out[i].tolist() == [bool(evaluate(f, batch[i], tasks[i])) for f in fs]


def test_sentinel_index_semantics():
    f = parse_formula("key_pos[carrying_color] == -1", LR)
    preds = random_preds(np.random.default_rng(0))
    preds["key_pos"][:] = 3
    preds["carrying_color"] = np.int32(-1)  # nothing carried: indexing by -1 yields missing
    assert evaluate(f, preds, {}) is True
    assert bool(compile_formula(f)({k: jnp.asarray(v) for k, v in preds.items()}, {}))
    preds["carrying_color"] = np.int32(5)
    assert evaluate(f, preds, {}) is False
