"""Interval analysis of formula values from the predicates' declared domains.

`value_range(e, space)` bounds every value an IR node can take, from the schema's declared
ranges (Predicate low/high, the sentinel -1, enum domain sizes) by interval arithmetic. The type
checker (mrbt_jax.logic.parser) uses it to prove that every integer subexpression stays inside
int32, the runtime's integer type (the JAX backend computes in int32 and wraps around; the
Python backend and Z3 compute exactly), and that every integer promoted to float32 is exact.
A formula for which that cannot be proved is a type error, so the three backends agree on every
formula the type checker accepts. The Z3 backend also sizes its bit-vectors with it.
"""

from __future__ import annotations

from mrbt_jax.logic import ir
from mrbt_jax.schema import SENTINEL, TaskSpace

INT32_MIN, INT32_MAX = -(2**31), 2**31 - 1
#: integers of at most this magnitude are exact in float32 (24-bit significand)
FLOAT32_EXACT_INT = 2**24


class UnboundedRange(ValueError):
    """A predicate without a declared range: its values (and arithmetic over them) are unbounded."""

    def __init__(self, predicate: str):
        self.predicate = predicate
        super().__init__(f"predicate {predicate} has no declared range")


def pred_range(space: TaskSpace, name: str) -> tuple[float, float]:
    p = space.schema.predicate(name)
    if p.kind == "bool":
        return (0, 1)
    if p.kind == "enum":
        lo, hi = 0, len(space.schema.domain(p.domain).values) - 1
    else:
        if p.low is None or p.high is None:
            raise UnboundedRange(name)
        lo, hi = p.low, p.high
    if p.sentinel:
        lo = min(lo, SENTINEL)
    return (lo, hi)


def value_range(e: ir.Expr, space: TaskSpace) -> tuple[float, float]:
    """Inclusive bounds of every value node `e` can take (interval arithmetic)."""
    r = lambda x: value_range(x, space)  # noqa: E731
    if isinstance(e, ir.Const):
        v = float(e.value) if isinstance(e.value, float) else int(e.value)
        return (v, v)
    if isinstance(e, ir.Pred):
        return pred_range(space, e.name)
    if isinstance(e, ir.TaskVar):
        return (0, len(space.schema.domain(space.task_vars[e.name]).values) - 1)
    if isinstance(e, ir.Index):
        if e.type.kind == "bool":
            return (0, 1)
        lo, hi = r(e.base)
        if isinstance(e.index, ir.Const):  # an in-range literal index selects an element
            return (lo, hi)
        return (min(lo, SENTINEL), hi)  # an index equal to -1 yields the sentinel
    if isinstance(e, ir.Neg):
        lo, hi = r(e.x)
        return (-hi, -lo)
    if isinstance(e, ir.Arith):
        (a0, a1), (b0, b1) = r(e.a), r(e.b)
        if e.op == "+":
            return (a0 + b0, a1 + b1)
        if e.op == "-":
            return (a0 - b1, a1 - b0)
        prods = [a0 * b0, a0 * b1, a1 * b0, a1 * b1]
        return (min(prods), max(prods))
    if isinstance(e, (ir.Compare, ir.BoolOp, ir.Not)):
        return (0, 1)
    if isinstance(e, ir.IfElse):
        (a0, a1), (b0, b1) = r(e.then), r(e.orelse)
        return (min(a0, b0), max(a1, b1))
    if isinstance(e, ir.Call):
        if e.fn in ("adjacent", "missing"):
            return (0, 1)
        rs = [r(a) for a in e.args]
        if e.fn == "abs":
            lo, hi = rs[0]
            return (0 if lo <= 0 <= hi else min(abs(lo), abs(hi)), max(abs(lo), abs(hi)))
        if e.fn == "min":
            return (min(x[0] for x in rs), min(x[1] for x in rs))
        if e.fn == "max":
            return (max(x[0] for x in rs), max(x[1] for x in rs))
        if e.fn in ("manhattan", "chebyshev"):
            (a0, a1), (b0, b1) = rs
            span = max(abs(a1 - b0), abs(b1 - a0))
            n = e.args[0].type.dims[0]
            return (0, span * (n if e.fn == "manhattan" else 1))
    raise TypeError(f"unknown IR node {type(e).__name__}")


def intermediate_max_abs(e: ir.Expr, space: TaskSpace) -> float:
    """Largest magnitude of any value computed while evaluating `e` (its nodes and, for the
    distance functions, their component differences and partial sums)."""
    lo, hi = value_range(e, space)
    m = max(abs(lo), abs(hi))
    for c in ir.children(e):
        m = max(m, intermediate_max_abs(c, space))
    if isinstance(e, ir.Call) and e.fn in ("manhattan", "chebyshev", "adjacent"):
        (a0, a1), (b0, b1) = value_range(e.args[0], space), value_range(e.args[1], space)
        m = max(m, abs(a1 - b0), abs(b1 - a0)) * (e.args[0].type.dims[0] if e.fn != "chebyshev" else 1)
    return m
