"""Typed IR of the restricted formula language.

Every node carries its static `type` and the source position `pos` = (line, column) it came
from. Backends (JAX here, Z3 in verify/, plain Python for tests and baselines) walk this IR;
none of them ever sees model text.

Semantics stated once, for every backend:
- int arithmetic is exact: the type checker proves every int subexpression stays inside int32
  (mrbt_jax/logic/ranges.py); a float value never meets an int value of the state (only int
  literals exact in float32 are promoted to float);
- `x == -1` on a vector means every element is -1 (the sentinel), `a == b` on vectors means all
  elements equal, `a != b` is its negation;
- indexing a predicate by a value that is the sentinel -1 (e.g. `key_pos[carrying_color]` while
  nothing is carried) yields the sentinel: -1 elements (False for bool predicates);
- manhattan(a, b) = sum |a_i - b_i|, chebyshev(a, b) = max |a_i - b_i|,
  adjacent(a, b) = manhattan(a, b) == 1, missing(x) = every element of x is -1;
- `a if c else b` evaluates to a where c holds, else b.
"""

from __future__ import annotations

import dataclasses
from typing import Literal

from mrbt_jax.schema import Dim

Pos = tuple[int, int]


@dataclasses.dataclass(frozen=True)
class Type:
    kind: Literal["bool", "int", "float", "enum"]
    dims: tuple[Dim, ...] = ()
    domain: str | None = None  # value domain of enum kinds

    @property
    def is_scalar(self) -> bool:
        return not self.dims

    @property
    def is_numeric(self) -> bool:
        return self.kind in ("int", "float")

    def element(self) -> "Type":
        return Type(self.kind, (), self.domain)

    def __str__(self) -> str:
        base = f"enum<{self.domain}>" if self.kind == "enum" else self.kind
        return base + "".join(f"[{d}]" for d in self.dims)


BOOL = Type("bool")
INT = Type("int")
FLOAT = Type("float")


@dataclasses.dataclass(frozen=True)
class Expr:
    type: Type
    pos: Pos


@dataclasses.dataclass(frozen=True)
class Const(Expr):
    value: bool | int | float


@dataclasses.dataclass(frozen=True)
class Pred(Expr):
    name: str


@dataclasses.dataclass(frozen=True)
class TaskVar(Expr):
    name: str


@dataclasses.dataclass(frozen=True)
class Index(Expr):
    base: Expr
    index: Expr


@dataclasses.dataclass(frozen=True)
class Neg(Expr):
    x: Expr


@dataclasses.dataclass(frozen=True)
class Arith(Expr):
    op: Literal["+", "-", "*"]
    a: Expr
    b: Expr


@dataclasses.dataclass(frozen=True)
class Compare(Expr):
    op: Literal["==", "!=", "<", "<=", ">", ">="]
    a: Expr
    b: Expr


@dataclasses.dataclass(frozen=True)
class BoolOp(Expr):
    op: Literal["and", "or"]
    args: tuple[Expr, ...]


@dataclasses.dataclass(frozen=True)
class Not(Expr):
    x: Expr


@dataclasses.dataclass(frozen=True)
class IfElse(Expr):
    cond: Expr
    then: Expr
    orelse: Expr


@dataclasses.dataclass(frozen=True)
class Call(Expr):
    fn: Literal["abs", "min", "max", "manhattan", "chebyshev", "adjacent", "missing"]
    args: tuple[Expr, ...]


def children(e: Expr) -> tuple[Expr, ...]:
    if isinstance(e, Index):
        return (e.base, e.index)
    if isinstance(e, (Neg, Not)):
        return (e.x,)
    if isinstance(e, (Arith, Compare)):
        return (e.a, e.b)
    if isinstance(e, (BoolOp, Call)):
        return e.args
    if isinstance(e, IfElse):
        return (e.cond, e.then, e.orelse)
    return ()


def predicates_used(e: Expr) -> set[str]:
    out = {e.name} if isinstance(e, Pred) else set()
    for c in children(e):
        out |= predicates_used(c)
    return out


def task_vars_used(e: Expr) -> set[str]:
    out = {e.name} if isinstance(e, TaskVar) else set()
    for c in children(e):
        out |= task_vars_used(c)
    return out


@dataclasses.dataclass(frozen=True)
class Formula:
    """A parsed, validated formula: its source text and its typed IR."""

    source: str
    expr: Expr

    @property
    def type(self) -> Type:
        return self.expr.type

    def __str__(self) -> str:
        return self.source
