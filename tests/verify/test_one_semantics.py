"""One arithmetic semantics: on every formula the type checker accepts, the JAX backend (int32),
the plain-Python backend (exact integers) and the Z3 backend (exact bit-vectors) agree, on
random states and on states at the edges of the declared ranges. Random formulas are built from
the DoorKey schema with overflow-prone constants (2^16, 2^24, 2^31 - 1, -2^31, ...); the type
checker must reject exactly the ones whose values leave int32 (tested against the JAX backend
itself, with the range proof switched off)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import z3
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from mrbt_jax.logic import FormulaError, compile_formula, evaluate, parse_formula
from mrbt_jax.logic import parser as parser_mod
from mrbt_jax.schema import SENTINEL, get_task_space
from tests.verify.test_z3_backend import Concrete
from verify.z3_backend import encode

SPACE = get_task_space("doorkey")
BIG = [0, 1, -1, 2, 3, 7, 15, 255, 46340, 46341, 65535, 65536, 2**20, 2**24, 2**24 + 1, 2**30,
       143165576, 143165577, 2**31 - 1, -2**31]
LEAVES = ["agent_pos[0]", "agent_pos[1]", "agent_dir", "carrying_type", "front_pos[0]", "key_pos[YELLOW][0]",
          "door_state[YELLOW]", "box_contains[RED]", "goal_pos[1]", "KEY", "LOCKED"]


def _lit(v: int) -> str:
    return f"({v})" if v < 0 else str(v)


literal = st.one_of(st.sampled_from(BIG), st.integers(-2**31, 2**31 - 1)).map(_lit)


def terms():
    def extend(t):
        return st.one_of(
            st.tuples(t, st.sampled_from(["+", "-", "*"]), t).map(lambda x: f"({x[0]} {x[1]} {x[2]})"),
            t.map(lambda x: f"-({x})"),
            t.map(lambda x: f"abs({x})"),
            st.tuples(st.sampled_from(["min", "max"]), t, t).map(lambda x: f"{x[0]}({x[1]}, {x[2]})"),
            st.tuples(t, t, t, t).map(lambda x: f"({x[0]} if {x[1]} < {x[2]} else {x[3]})"),
        )
    near_edge = st.tuples(st.sampled_from(LEAVES), st.sampled_from(BIG), st.sampled_from(BIG)).map(
        lambda x: f"({x[0]} * {_lit(x[1])} + {_lit(x[2])})")  # overflow-prone: often just past int32
    base = st.one_of(st.sampled_from(LEAVES), literal, near_edge,
                     st.sampled_from(["manhattan(agent_pos, goal_pos)", "chebyshev(front_pos, key_pos[YELLOW])"]))
    return st.recursive(base, extend, max_leaves=6)


def formulas():
    cmp = st.tuples(terms(), st.sampled_from(["==", "!=", "<", "<=", ">", ">="]), terms()).map(
        lambda x: f"{x[0]} {x[1]} {x[2]}")
    return st.recursive(cmp, lambda b: st.one_of(
        st.tuples(b, st.sampled_from(["and", "or"]), b).map(lambda x: f"({x[0]} {x[1]} {x[2]})"),
        b.map(lambda x: f"not ({x})")), max_leaves=3)


def states(rng, n):
    """n states: values drawn in the declared ranges, a third of them at the range edges."""
    out = []
    for _ in range(n):
        s = {}
        for p in SPACE.schema.predicates:
            shape = SPACE.schema.shape(p)
            lo = 0 if p.kind == "enum" else int(p.low)
            hi = len(SPACE.schema.domain(p.domain).values) - 1 if p.kind == "enum" else int(p.high)
            if p.sentinel:
                lo = SENTINEL
            v = rng.integers(lo, hi + 1, size=shape)
            edge = rng.random(shape) < 0.35
            v = np.where(edge, np.where(rng.random(shape) < 0.5, lo, hi), v).astype(np.int32)
            s[p.name] = v if shape else np.int32(v)
        out.append(s)
    return out


def three_backends(f, sts):
    """(jax, python, z3) truth values of f on each state."""
    stacked = {k: jnp.stack([jnp.asarray(s[k]) for s in sts]) for k in sts[0]}
    with jax.default_device(jax.devices("cpu")[0]):
        j = np.asarray(jax.vmap(lambda p: compile_formula(f)(p, {}))(stacked)).tolist()
    py = [bool(evaluate(f, s, {})) for s in sts]
    zz = []
    for s in sts:
        v = z3.simplify(encode(f, Concrete(s, {}), SPACE))
        assert z3.is_true(v) or z3.is_false(v), v
        zz.append(z3.is_true(v))
    return [bool(x) for x in j], py, zz


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(text=formulas(), seed=st.integers(0, 2**32 - 1))
def test_backends_agree_on_every_accepted_formula(text, seed):
    try:
        f = parse_formula(text, SPACE)
    except FormulaError as e:
        event("rejected: " + ("overflow" if "overflow" in e.message or "int32" in e.message else "other"))
        return
    event("accepted")
    j, py, zz = three_backends(f, states(np.random.default_rng(seed), 12))
    assert j == py == zz, (text, j, py, zz)


# near the int32 bound, from the declared range agent_pos[0] in [0, 15]: 15 * 143165576 = 2147483640
EDGE_ACCEPTED = ["agent_pos[0] * 143165576 > 2147483000", "agent_pos[0] * 143165576 + 7 == 2147483647",
                 "-agent_pos[0] * 143165576 - 7 < -2147483000",
                 "(-2147483648) + agent_pos[0] < 0", "abs(goal_pos[0] * 134217728) >= 0",
                 "carrying_type * 195225786 == KEY * 195225786"]
EDGE_REJECTED = ["agent_pos[0] * 143165577 > 2147483000", "agent_pos[0] * 143165576 + 8 > 2147483000",
                 "(-2147483648) - agent_pos[0] < 0", "carrying_type * 65536 * 65536 == KEY * 65536 * 65536",
                 "goal_pos[0] * 134217728 * 2 > 0", "carrying_type * 214748365 > 0"]


@pytest.mark.parametrize("text", EDGE_ACCEPTED)
def test_formulas_at_the_int32_edge_are_accepted_and_agree(text):
    f = parse_formula(text, SPACE)
    j, py, zz = three_backends(f, states(np.random.default_rng(0), 64))
    assert j == py == zz


@pytest.mark.parametrize("text", EDGE_REJECTED)
def test_formulas_past_the_int32_edge_are_rejected_and_would_wrap(text, monkeypatch):
    with pytest.raises(FormulaError, match="overflow|int32"):
        parse_formula(text, SPACE)
    # independent truth: without the range proof, some state in the declared ranges makes the
    # JAX backend (int32) disagree with exact arithmetic, i.e. the rejection is needed
    monkeypatch.setattr(parser_mod._Checker, "_int32", lambda self, e, node: e)
    f = parse_formula(text, SPACE)
    sts = states(np.random.default_rng(1), 256)
    j, py, _ = three_backends(f, sts)
    assert j != py


def test_the_issue_example_would_be_true_at_reset_in_jax():
    """carrying_type * 65536 * 65536 == KEY * ... wraps to 0 == 0 in int32: "true at reset"."""
    text = "carrying_type * 65536 * 65536 == KEY * 65536 * 65536 or door_state[YELLOW] != LOCKED"
    with pytest.raises(FormulaError) as e:
        parse_formula(text, SPACE)
    assert "`carrying_type * 65536 * 65536` ranges over [-4294967296, 42949672960]" in str(e.value)
    assert "carrying_type in [-1, 10]" in str(e.value)
