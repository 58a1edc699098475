"""IR -> plain Python/numpy evaluation, one state at a time.

Independent of the JAX backend (tests compare the two), and the per-step formula evaluator of
the "paper's stack" baseline in the benchmarks. Same semantics as stated in `ir`.
"""

from __future__ import annotations

from typing import Mapping

import numpy as np

from mrbt_jax.logic import ir
from mrbt_jax.schema import SENTINEL


def evaluate(e: ir.Expr | ir.Formula, preds: Mapping, task: Mapping):
    if isinstance(e, ir.Formula):
        e = e.expr
    ev = lambda x: evaluate(x, preds, task)  # noqa: E731
    if isinstance(e, ir.Const):
        return e.value
    if isinstance(e, ir.Pred):
        v = preds[e.name]
        return np.asarray(v) if e.type.dims else _scalar(v, e.type)
    if isinstance(e, ir.TaskVar):
        return int(task[e.name])
    if isinstance(e, ir.Index):
        base = ev(e.base)
        i = ev(e.index)
        if i < 0:
            fill = False if e.type.kind == "bool" else SENTINEL
            return np.full(np.shape(base)[1:], fill) if e.type.dims else fill
        got = np.asarray(base)[i]
        return got if e.type.dims else _scalar(got, e.type)
    if isinstance(e, ir.Neg):
        return -ev(e.x)
    if isinstance(e, ir.Arith):
        a, b = ev(e.a), ev(e.b)
        if e.type.kind == "float":
            a, b = float(a), float(b)
        return a + b if e.op == "+" else (a - b if e.op == "-" else a * b)
    if isinstance(e, ir.Compare):
        a, b = ev(e.a), ev(e.b)
        if e.a.type.dims or e.b.type.dims:
            eq = bool(np.all(np.asarray(a) == np.asarray(b)))
            return eq if e.op == "==" else not eq
        if "float" in (e.a.type.kind, e.b.type.kind):
            a, b = float(np.float32(a)), float(np.float32(b))
        return {"==": a == b, "!=": a != b, "<": a < b, "<=": a <= b, ">": a > b, ">=": a >= b}[e.op]
    if isinstance(e, ir.BoolOp):
        vals = [bool(ev(x)) for x in e.args]
        return all(vals) if e.op == "and" else any(vals)
    if isinstance(e, ir.Not):
        return not ev(e.x)
    if isinstance(e, ir.IfElse):
        out = ev(e.then) if ev(e.cond) else ev(e.orelse)
        return float(out) if e.type.kind == "float" else out
    if isinstance(e, ir.Call):
        args = [ev(x) for x in e.args]
        if e.fn == "abs":
            return abs(args[0])
        if e.fn in ("min", "max"):
            vals = [float(a) for a in args] if e.type.kind == "float" else args
            return min(vals) if e.fn == "min" else max(vals)
        if e.fn in ("manhattan", "chebyshev", "adjacent"):
            dt = np.float64 if e.type.kind == "float" else np.int64
            d = np.abs(np.asarray(args[0], dt) - np.asarray(args[1], dt))
            if e.fn == "chebyshev":
                return float(d.max()) if dt is np.float64 else int(d.max())
            s = float(d.sum()) if dt is np.float64 else int(d.sum())
            return s == 1 if e.fn == "adjacent" else s
        if e.fn == "missing":
            return bool(np.all(np.asarray(args[0]) == SENTINEL))
    raise TypeError(f"unknown IR node {type(e).__name__}")


def _scalar(v, t: ir.Type):
    v = np.asarray(v).item()
    if t.kind == "bool":
        return bool(v)
    if t.kind == "float":
        return float(v)
    return int(v)


def label(formulas, preds: Mapping, task: Mapping) -> list[bool]:
    return [bool(evaluate(f, preds, task)) for f in formulas]
