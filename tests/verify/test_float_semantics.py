"""Float formulas (Fetch): Z3 decides them over the reals with the decimal constants as written,
the runtime (the JAX backend) in float32. The two can differ only on states where a comparison of
the formula is within float32 rounding of its threshold; this test measures that on random
formulas and on states placed next to the thresholds, against an exact evaluation (fractions of
the float32 inputs, the constants as decimals, as Z3 reads them). Bound used: every comparison
side is a sum of at most four terms of magnitude <= 3 m (the declared ranges), each float32 op
rounds by at most 2^-24 of its magnitude, so a decision can flip only when the exact margin is
below MARGIN_M = 2^-19 m (about 1.9e-6 m)."""

from __future__ import annotations

from fractions import Fraction

import jax.numpy as jnp
import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import envs  # noqa: F401  (registers the Fetch task spaces)
from mrbt_jax.logic import compile_formula, ir, parse_formula
from mrbt_jax.schema import get_task_space

SPACE = get_task_space("pickandplace2")
MARGIN_M = 2.0**-19
AXES = ("grip_pos", "block_pos", "target_pos[task.target_color]")
CONSTS = ("0.05", "0.1", "0.02", "0.425", "0.3", "1.25")


def exact(e, preds, task, margins):
    """The formula's value in exact arithmetic; `margins` collects |a - b| of every comparison."""
    ev = lambda x: exact(x, preds, task, margins)  # noqa: E731
    if isinstance(e, ir.Formula):
        return ev(e.expr)
    if isinstance(e, ir.Const):
        return Fraction(str(e.value)) if isinstance(e.value, float) else e.value
    if isinstance(e, ir.Pred):
        return preds[e.name]
    if isinstance(e, ir.TaskVar):
        return task[e.name]
    if isinstance(e, ir.Index):
        return ev(e.base)[ev(e.index)]
    if isinstance(e, ir.Neg):
        return -ev(e.x)
    if isinstance(e, ir.Arith):
        a, b = ev(e.a), ev(e.b)
        return a + b if e.op == "+" else (a - b if e.op == "-" else a * b)
    if isinstance(e, ir.Compare):
        a, b = ev(e.a), ev(e.b)
        margins.append(abs(a - b))
        return {"==": a == b, "!=": a != b, "<": a < b, "<=": a <= b, ">": a > b, ">=": a >= b}[e.op]
    if isinstance(e, ir.BoolOp):
        vals = [ev(x) for x in e.args]
        return all(vals) if e.op == "and" else any(vals)
    if isinstance(e, ir.Not):
        return not ev(e.x)
    if isinstance(e, ir.Call) and e.fn == "abs":
        return abs(ev(e.args[0]))
    raise TypeError(type(e).__name__)


def comparisons():
    side = st.sampled_from(AXES).flatmap(lambda p: st.integers(0, 2).map(lambda i: f"{p}[{i}]"))
    const = st.sampled_from(CONSTS)
    op = st.sampled_from(["<=", "<", ">=", ">"])
    return st.one_of(
        st.tuples(side, side, op, const).map(lambda t: f"abs({t[0]} - {t[1]}) {t[2]} {t[3]}"),
        st.tuples(side, side, op, const).map(lambda t: f"{t[0]} {t[2]} {t[1]} + {t[3]}"),
        st.tuples(side, side, op, const).map(lambda t: f"{t[0]} - {t[1]} {t[2]} {t[3]}"),
        st.tuples(side, op, const).map(lambda t: f"{t[0]} {t[1]} {t[2]}"))


formulas = st.lists(comparisons(), min_size=1, max_size=3).flatmap(
    lambda cs: st.sampled_from([" and ", " or "]).map(lambda j: "(" + j.join(cs) + ")"))


def states(seed: int, n: int, near: str):
    """n random float32 states in the workspace; with `near`, block and grip placed a few ulps
    from target + 0.05 on axis 0, where the thresholds of such formulas lie."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        p = {k: rng.uniform(0.4, 1.5, 3).astype(np.float32) for k in ("grip_pos", "block_pos")}
        p["target_pos"] = rng.uniform(0.4, 1.5, (2, 3)).astype(np.float32)
        t = int(rng.integers(0, 2))
        if near:
            edge = p["target_pos"][t][0] + np.float32(float(near))
            for k in ("grip_pos", "block_pos"):
                p[k][0] = np.nextafter(edge, np.float32(9), dtype=np.float32) if rng.random() < 0.5 else edge
                for _ in range(int(rng.integers(0, 3))):
                    p[k][0] = np.nextafter(p[k][0], np.float32(-9 if rng.random() < 0.5 else 9), dtype=np.float32)
        out.append((p, {"target_color": t}))
    return out


def _as_exact(p):
    return {k: np.vectorize(lambda x: Fraction(float(x)), otypes=[object])(v) for k, v in p.items()}


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(text=formulas, seed=st.integers(0, 2**16), near=st.sampled_from(["", "0.05", "0.1"]))
def test_runtime_float32_and_exact_reals_differ_only_within_rounding_of_a_threshold(text, seed, near):
    f = parse_formula(text, SPACE)
    run = compile_formula(f)
    for p, task in states(seed, 20, near):
        got = bool(run({k: jnp.asarray(v) for k, v in p.items()}, {"target_color": jnp.int32(task["target_color"])}))
        margins: list = []
        want = exact(f, _as_exact(p), task, margins)
        if got != want:
            assert min(margins) < MARGIN_M, (text, p, task, [float(m) for m in margins])


def test_a_state_on_the_threshold_does_flip():
    """Not vacuous: the constant 0.05 is 0.0500000007... in float32, so a block exactly that far from
    its target is near it at run time and not near it for Z3 (margin 7.5e-10 m < MARGIN_M)."""
    f = parse_formula("block_pos[0] - target_pos[task.target_color][0] <= 0.05", SPACE)
    run = compile_formula(f)
    p = {"grip_pos": np.full(3, 1.0, np.float32), "block_pos": np.array([0.05, 1.0, 0.425], np.float32),
         "target_pos": np.array([[0.0, 1.0, 0.425], [1.0, 1.0, 0.425]], np.float32)}
    got = bool(run({k: jnp.asarray(v) for k, v in p.items()}, {"target_color": jnp.int32(0)}))
    margins: list = []
    want = exact(f, _as_exact(p), {"target_color": 0}, margins)
    assert got is True and want is False
    assert 0 < min(margins) < MARGIN_M
