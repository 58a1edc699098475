"""Labels decided by Z3 at training time, as the authors' stack does (docs/reference.md,
"Verification in the original": a fresh Z3 solver per predicate per step).

`Z3Labels(space)` is a drop-in `evaluate(formula, preds, task)` for `PythonMRBT`: each call
encodes the formula over the concrete predicate values through the same encoder that verification
uses (`verify.z3_backend.encode`), builds a new solver and asks whether it is satisfiable. The
values are constants, so the verdict is the formula's truth value; the cost is what the original
pays per label. Used only by the benchmark's `farama+mrbt+z3` workload.
"""

from __future__ import annotations

import numpy as np
import z3

from mrbt_jax.logic import ir
from verify.z3_backend import encode, formula_width


class _Concrete:
    def __init__(self, preds, task):
        self.preds, self.task_vals = preds, task

    def pred(self, name):  # nested Python lists of int / bool / float: what the encoder lifts
        return np.asarray(self.preds[name]).tolist()

    def task(self, name):
        return int(self.task_vals[name])


class Z3Labels:
    def __init__(self, space):
        self.space = space
        self.widths: dict[int, int] = {}  # per formula: the encoding width (static, as in verification)

    def __call__(self, f: ir.Formula | ir.Expr, preds, task) -> bool:
        e = f.expr if isinstance(f, ir.Formula) else f
        w = self.widths.get(id(e))
        if w is None:
            w = self.widths[id(e)] = formula_width(e, self.space)
        s = z3.Solver()
        s.add(encode(e, _Concrete(preds, task), self.space, width=w))
        verdict = s.check()
        if verdict == z3.unknown:
            raise RuntimeError(f"Z3 returned unknown on a ground formula: {s.reason_unknown()}")
        return verdict == z3.sat
