"""Formula IR -> Z3 expression over a symbolic state at one time step.

Same semantics as `mrbt_jax.logic.ir` states (and as the JAX and plain-Python backends), node by
node:
- integers are signed bit-vectors wide enough that no intermediate value of the formula can
  overflow: `formula_width` bounds every node by interval arithmetic over the schema's value
  ranges, so bit-vector arithmetic equals exact integer arithmetic (QF_FD stays fast, see
  docs/reference.md "Z3 encoding lessons");
- floats are Z3 reals; an int meeting a float is promoted exactly (BV2Int -> ToReal);
- `x == -1` on a vector: every element is -1; vector `==` is element-wise conjunction;
- indexing by a value equal to -1 yields the sentinel (-1 elements, False for bools);
- manhattan / chebyshev / adjacent / missing as in the IR docstring.

A symbolic state is anything with `pred(name)` and `task(name)`: `pred` returns the
predicate's value as nested Python lists (one level per dimension) of Z3 bit-vectors
(signed, any width <= the formula width) or Z3 Bools (bool predicates) or Z3 reals (float
predicates); `task` returns a bit-vector holding the task variable's domain index.
"""

from __future__ import annotations

import math
from typing import Protocol

import z3

from mrbt_jax.logic import ir, ranges
from mrbt_jax.schema import SENTINEL, Schema, TaskSpace


class SymbolicState(Protocol):
    def pred(self, name: str): ...

    def task(self, name: str): ...


class Z3BackendError(ValueError):
    """A formula the backend cannot encode exactly (named, never silently approximated)."""


# -- value ranges (the type checker's interval analysis, mrbt_jax/logic/ranges.py) ------------------

def value_range(e: ir.Expr, space: TaskSpace) -> tuple[float, float]:
    """Inclusive bounds of every value node `e` can take (interval arithmetic)."""
    try:
        return ranges.value_range(e, space)
    except ranges.UnboundedRange as err:
        raise Z3BackendError(f"predicate {err.predicate} has no declared range; the Z3 backend needs one") from None


def _max_abs(e: ir.Expr, space: TaskSpace) -> float:
    try:
        return ranges.intermediate_max_abs(e, space)
    except ranges.UnboundedRange as err:
        raise Z3BackendError(f"predicate {err.predicate} has no declared range; the Z3 backend needs one") from None


def formula_width(f: ir.Formula | ir.Expr, space: TaskSpace, minimum: int = 8) -> int:
    """Signed bit-vector width in which every intermediate value of `f` is exact."""
    e = f.expr if isinstance(f, ir.Formula) else f
    m = _max_abs(e, space)
    if math.isinf(m) or math.isnan(m):
        raise Z3BackendError("formula has unbounded values")
    bits = max(1, int(m)).bit_length() + 1  # + sign bit
    return max(minimum, bits)


# -- encoding -----------------------------------------------------------------------------------

class Encoder:
    """Encodes IR nodes for one symbolic state with integers as signed `width`-bit vectors."""

    def __init__(self, state: SymbolicState, width: int):
        self.state, self.w = state, width

    # helpers
    def bv(self, v: int):
        return z3.BitVecVal(v, self.w)

    def fit(self, x):
        """Lift a Python number / narrower bit-vector to this encoder's representation."""
        if isinstance(x, bool):
            return z3.BoolVal(x)
        if isinstance(x, int):
            return self.bv(x)
        if isinstance(x, float):
            return z3.RealVal(x)
        if z3.is_bv(x):
            sz = x.size()
            if sz < self.w:
                return z3.SignExt(self.w - sz, x)
            if sz > self.w:
                raise Z3BackendError(f"state value of {sz} bits exceeds the formula width {self.w}")
        return x

    def real(self, x):
        if z3.is_bv(x):
            return z3.ToReal(z3.BV2Int(x, is_signed=True))
        return x

    def num(self, x, t: ir.Type):
        return self.real(x) if t.kind == "float" else x

    def lift(self, v):
        return [self.lift(x) for x in v] if isinstance(v, list) else self.fit(v)

    def sentinel_like(self, v, kind: str):
        if isinstance(v, list):
            return [self.sentinel_like(x, kind) for x in v]
        if kind == "float":  # float vectors indexed by a task variable (Fetch target_pos[task.target_color])
            return z3.RealVal(SENTINEL)
        return z3.BoolVal(False) if kind == "bool" else self.bv(SENTINEL)

    def ite(self, c, a, b):
        if isinstance(a, list):
            return [self.ite(c, x, y) for x, y in zip(a, b)]
        return z3.If(c, a, b)

    def flat(self, v):
        if isinstance(v, list):
            out = []
            for x in v:
                out.extend(self.flat(x))
            return out
        return [v]

    def eq(self, a, b, ta: ir.Type, tb: ir.Type):
        if "float" in (ta.kind, tb.kind):
            return self.real(a) == self.real(b)
        return a == b

    # nodes
    def __call__(self, e: ir.Expr):
        if isinstance(e, ir.Formula):
            e = e.expr
        m = getattr(self, "enc_" + type(e).__name__)
        return m(e)

    def enc_Const(self, e: ir.Const):
        return self.fit(e.value)

    def enc_Pred(self, e: ir.Pred):
        return self.lift(self.state.pred(e.name))

    def enc_TaskVar(self, e: ir.TaskVar):
        return self.fit(self.state.task(e.name))

    def enc_Index(self, e: ir.Index):
        base = self(e.base)
        if isinstance(e.index, ir.Const):
            return base[int(e.index.value)]
        i = self(e.index)
        out = self.sentinel_like(base[0], e.type.kind)
        for k in range(len(base) - 1, -1, -1):
            out = self.ite(i == self.bv(k), base[k], out)
        return out

    def enc_Neg(self, e: ir.Neg):
        return -self.num(self(e.x), e.type)

    def enc_Arith(self, e: ir.Arith):
        a, b = self.num(self(e.a), e.type), self.num(self(e.b), e.type)
        return {"+": lambda: a + b, "-": lambda: a - b, "*": lambda: a * b}[e.op]()

    def enc_Compare(self, e: ir.Compare):
        a, b = self(e.a), self(e.b)
        if e.a.type.dims or e.b.type.dims:
            fa = self.flat(a) if e.a.type.dims else None
            fb = self.flat(b) if e.b.type.dims else None
            if fa is None:
                fa = [a] * len(fb)
            if fb is None:
                fb = [b] * len(fa)
            all_eq = z3.And([self.eq(x, y, e.a.type, e.b.type) for x, y in zip(fa, fb)])
            return all_eq if e.op == "==" else z3.Not(all_eq)
        if e.a.type.kind == "bool":
            return a == b if e.op == "==" else a != b
        if "float" in (e.a.type.kind, e.b.type.kind):
            a, b = self.real(a), self.real(b)
        return {"==": lambda: a == b, "!=": lambda: a != b, "<": lambda: a < b, "<=": lambda: a <= b,
                ">": lambda: a > b, ">=": lambda: a >= b}[e.op]()  # signed on bit-vectors

    def enc_BoolOp(self, e: ir.BoolOp):
        args = [self(x) for x in e.args]
        return z3.And(args) if e.op == "and" else z3.Or(args)

    def enc_Not(self, e: ir.Not):
        return z3.Not(self(e.x))

    def enc_IfElse(self, e: ir.IfElse):
        c, a, b = self(e.cond), self(e.then), self(e.orelse)
        return self.ite(c, self.num(a, e.type), self.num(b, e.type))

    def _abs(self, x):
        return z3.If(x < 0, -x, x)

    def enc_Call(self, e: ir.Call):
        args = [self(x) for x in e.args]
        if e.fn == "abs":
            return self._abs(args[0])
        if e.fn in ("min", "max"):
            vals = [self.num(a, e.type) for a in args]
            out = vals[0]
            for v in vals[1:]:
                out = z3.If(v < out, v, out) if e.fn == "min" else z3.If(v > out, v, out)
            return out
        if e.fn in ("manhattan", "chebyshev", "adjacent"):
            ts = ir.INT if e.fn == "adjacent" else e.type
            diffs = [self._abs(self.num(x, ts) - self.num(y, ts)) for x, y in zip(args[0], args[1])]
            if e.fn == "chebyshev":
                out = diffs[0]
                for d in diffs[1:]:
                    out = z3.If(d > out, d, out)
                return out
            s = diffs[0]
            for d in diffs[1:]:
                s = s + d
            return s == self.bv(1) if e.fn == "adjacent" else s
        if e.fn == "missing":
            return z3.And([x == self.bv(SENTINEL) for x in self.flat(args[0])])
        raise TypeError(f"unknown function {e.fn}")


def encode(f: ir.Formula | ir.Expr, state: SymbolicState, space: TaskSpace, width: int | None = None):
    """Z3 Bool (or value) of formula `f` over `state`; `width` defaults to the exact width."""
    e = f.expr if isinstance(f, ir.Formula) else f
    w = width if width is not None else formula_width(e, space)
    return Encoder(state, w)(e)


def schema_pred_width(schema: Schema) -> int:
    """Smallest signed width holding every (non-float) predicate value of a schema."""
    m = 1
    for p in schema.predicates:
        if p.kind == "enum":
            m = max(m, len(schema.domain(p.domain).values))
        elif p.kind == "int":
            m = max(m, abs(int(p.low or 0)), abs(int(p.high or 0)))
    return m.bit_length() + 1
