"""IR -> jittable, vmappable JAX functions of (predicates, task).

`predicates` is a mapping name -> array shaped as the schema declares (int32 / float32 / bool),
`task` a mapping task variable -> int32 scalar. The functions are built once per formula by
closing over the IR; tracing them emits a handful of element-wise ops that XLA fuses with the
environment step.
"""

from __future__ import annotations

from typing import Callable, Mapping, Sequence

import jax.numpy as jnp

from mrbt_jax.logic import ir
from mrbt_jax.schema import SENTINEL

Fn = Callable[[Mapping, Mapping], jnp.ndarray]


def _missing_value(t: ir.Type):
    return False if t.kind == "bool" else SENTINEL


def _num(x, t: ir.Type):
    return x.astype(jnp.float32) if t.kind == "float" else x


def compile_expr(e: ir.Expr) -> Fn:
    if isinstance(e, ir.Const):
        v = e.value
        dtype = jnp.bool_ if e.type.kind == "bool" else (jnp.float32 if e.type.kind == "float" else jnp.int32)
        return lambda p, t: jnp.asarray(v, dtype)
    if isinstance(e, ir.Pred):
        name = e.name
        return lambda p, t: jnp.asarray(p[name])
    if isinstance(e, ir.TaskVar):
        name = e.name
        return lambda p, t: jnp.asarray(t[name], jnp.int32)
    if isinstance(e, ir.Index):
        base, idx = compile_expr(e.base), compile_expr(e.index)
        fill = _missing_value(e.type)
        if isinstance(e.index, ir.Const):
            k = int(e.index.value)
            return lambda p, t: base(p, t)[k]

        def index(p, t):
            b, i = base(p, t), idx(p, t)
            got = jnp.take(b, jnp.clip(i, 0, b.shape[0] - 1), axis=0)
            return jnp.where(i >= 0, got, jnp.asarray(fill, got.dtype))

        return index
    if isinstance(e, ir.Neg):
        x = compile_expr(e.x)
        return lambda p, t: -x(p, t)
    if isinstance(e, ir.Arith):
        a, b = compile_expr(e.a), compile_expr(e.b)
        ta = e.type
        op = {"+": jnp.add, "-": jnp.subtract, "*": jnp.multiply}[e.op]
        return lambda p, t: op(_num(a(p, t), ta), _num(b(p, t), ta))
    if isinstance(e, ir.Compare):
        a, b = compile_expr(e.a), compile_expr(e.b)
        op = {"==": jnp.equal, "!=": jnp.not_equal, "<": jnp.less, "<=": jnp.less_equal,
              ">": jnp.greater, ">=": jnp.greater_equal}[e.op]
        if e.a.type.dims or e.b.type.dims:
            if e.op == "==":
                return lambda p, t: jnp.all(jnp.equal(a(p, t), b(p, t)))
            return lambda p, t: jnp.any(jnp.not_equal(a(p, t), b(p, t)))
        promote = ir.FLOAT if "float" in (e.a.type.kind, e.b.type.kind) else e.a.type
        return lambda p, t: op(_num(a(p, t), promote), _num(b(p, t), promote))
    if isinstance(e, ir.BoolOp):
        fs = [compile_expr(x) for x in e.args]
        op = jnp.logical_and if e.op == "and" else jnp.logical_or

        def boolop(p, t):
            out = fs[0](p, t)
            for f in fs[1:]:
                out = op(out, f(p, t))
            return out

        return boolop
    if isinstance(e, ir.Not):
        x = compile_expr(e.x)
        return lambda p, t: jnp.logical_not(x(p, t))
    if isinstance(e, ir.IfElse):
        c, a, b = compile_expr(e.cond), compile_expr(e.then), compile_expr(e.orelse)
        te = e.type
        return lambda p, t: jnp.where(c(p, t), _num(a(p, t), te), _num(b(p, t), te))
    if isinstance(e, ir.Call):
        fs = [compile_expr(x) for x in e.args]
        te = e.type
        if e.fn == "abs":
            return lambda p, t: jnp.abs(fs[0](p, t))
        if e.fn in ("min", "max"):
            op = jnp.minimum if e.fn == "min" else jnp.maximum

            def minmax(p, t):
                out = _num(fs[0](p, t), te)
                for f in fs[1:]:
                    out = op(out, _num(f(p, t), te))
                return out

            return minmax
        if e.fn in ("manhattan", "chebyshev", "adjacent"):
            ts = te if e.fn != "adjacent" else ir.INT
            red = jnp.max if e.fn == "chebyshev" else jnp.sum

            def dist(p, t):
                d = red(jnp.abs(_num(fs[0](p, t), ts) - _num(fs[1](p, t), ts)))
                return d == 1 if e.fn == "adjacent" else d

            return dist
        if e.fn == "missing":
            return lambda p, t: jnp.all(fs[0](p, t) == SENTINEL)
    raise TypeError(f"unknown IR node {type(e).__name__}")


def compile_formula(f: ir.Formula) -> Fn:
    return compile_expr(f.expr)


def compile_labeler(formulas: Sequence[ir.Formula]) -> Fn:
    """All formulas at once: (predicates, task) -> bool[len(formulas)] (the label vector)."""
    fs = [compile_formula(f) for f in formulas]
    if not fs:
        return lambda p, t: jnp.zeros((0,), jnp.bool_)
    return lambda p, t: jnp.stack([jnp.asarray(f(p, t), jnp.bool_) for f in fs])
