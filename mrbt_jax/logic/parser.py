"""Parse formula text into the typed IR, validating it against a task space's schema.

The text is read with `ast.parse(mode="eval")` and only a whitelist of node kinds is accepted;
the text is never evaluated. Grammar (Python syntax, restricted):

    expr    := expr ("and"|"or") expr | "not" expr | expr "if" expr "else" expr
             | expr CMP expr [CMP expr ...]        CMP in == != < <= > >=
             | expr ("+"|"-"|"*") expr | "-" expr
             | FN "(" expr, ... ")"                 FN in abs min max manhattan chebyshev
                                                       adjacent missing
             | NAME | NAME "[" expr "]" ... | "task." VAR | INT | FLOAT | True | False
    NAME    := a predicate of the schema, a schema constant (e.g. OPEN) or a domain value in
               upper case (e.g. RED)

One arithmetic semantics for every backend (JAX: int32/float32; Python and Z3: exact) is
enforced here, so that they agree on every formula this accepts:
- a float value (a float literal such as 1.0, or float arithmetic) never meets an integer value
  of the state (an int predicate or arithmetic over one): that is a type error with a hint, as
  is an integer literal too large to be exact in float32 meeting a float;
- every integer subexpression is proved, by interval analysis from the predicates' declared
  ranges (mrbt_jax.logic.ranges), to stay inside int32; otherwise a type error names the
  subexpression and its range.
"""

from __future__ import annotations

import ast
import difflib
import math

from mrbt_jax.logic import ir, ranges
from mrbt_jax.logic.ir import BOOL, FLOAT, INT, Type
from mrbt_jax.schema import SENTINEL, TaskSpace

MAX_SOURCE_CHARS = 4000
MAX_DEPTH = 64

_FUNCTIONS = {
    "abs": "abs(x): absolute value of a number",
    "min": "min(a, b, ...): smallest of two or more numbers",
    "max": "max(a, b, ...): largest of two or more numbers",
    "manhattan": "manhattan(p, q): sum of |p_i - q_i| over two positions",
    "chebyshev": "chebyshev(p, q): max of |p_i - q_i| over two positions",
    "adjacent": "adjacent(p, q): manhattan(p, q) == 1 for integer positions",
    "missing": "missing(x): every element of x is -1 (missing or occluded)",
}

_CMP = {ast.Eq: "==", ast.NotEq: "!=", ast.Lt: "<", ast.LtE: "<=", ast.Gt: ">", ast.GtE: ">="}
_ARITH = {ast.Add: "+", ast.Sub: "-", ast.Mult: "*"}

_CONSTRUCT_NAMES = {
    ast.Lambda: "lambda expressions",
    ast.ListComp: "list comprehensions",
    ast.SetComp: "set comprehensions",
    ast.DictComp: "dict comprehensions",
    ast.GeneratorExp: "generator expressions",
    ast.Dict: "dict literals",
    ast.List: "list literals",
    ast.Set: "set literals",
    ast.Tuple: "tuple literals",
    ast.JoinedStr: "f-strings",
    ast.NamedExpr: "assignment expressions (:=)",
    ast.Starred: "starred expressions",
    ast.Await: "await",
    ast.Yield: "yield",
    ast.YieldFrom: "yield",
    ast.Slice: "slices",
}


class FormulaError(ValueError):
    """A formula that does not parse or does not type-check; names position and construct."""

    def __init__(self, message: str, source: str, pos: ir.Pos | None = None, hint: str | None = None):
        self.message, self.source, self.pos, self.hint = message, source, pos, hint
        super().__init__(self.render())

    def render(self) -> str:
        where = f"line {self.pos[0]}, column {self.pos[1] + 1}: " if self.pos else ""
        out = f"{where}{self.message}"
        if self.pos:
            lines = self.source.splitlines() or [""]
            line = lines[min(self.pos[0], len(lines)) - 1]
            out += f"\n    {line}\n    {' ' * self.pos[1]}^"
        if self.hint:
            out += f"\n  hint: {self.hint}"
        return out

    def one_line(self, limit: int = 400) -> str:
        """The error on one line (for a CLI's `error:` line): position, message, the formula
        (cut short), hint."""
        where = f"column {self.pos[1] + 1}: " if self.pos else ""
        src = " ".join(self.source.split())
        src = src if len(src) <= 120 else src[:117] + "..."
        out = f"{where}{self.message}" + (f" in `{src}`" if src else "") + (f"; hint: {self.hint}" if self.hint else "")
        return out if len(out) <= limit else out[: limit - 3] + "..."


def parse_formula(source: str, space: TaskSpace, expect: Type | None = BOOL) -> ir.Formula:
    """Parse and type-check `source`; by default the result must be a bool formula."""
    if not isinstance(source, str):
        raise FormulaError(f"a formula must be a string, got {type(source).__name__}", str(source))
    text = source.strip()
    if not text:
        raise FormulaError("empty formula", source)
    if len(text) > MAX_SOURCE_CHARS:
        raise FormulaError(f"formula longer than {MAX_SOURCE_CHARS} characters", text[:200])
    # Formulas are single expressions; joined lines are allowed (as inside parentheses).
    text_one = " ".join(text.splitlines()) if "\n" in text else text
    _refuse_non_ascii(text_one)
    try:
        tree = ast.parse(text_one, mode="eval")
    except SyntaxError as e:
        col = (e.offset or 1) - 1
        raise FormulaError(f"syntax error: {e.msg}", text_one, (1, max(col, 0))) from None
    expr = _Checker(text_one, space).visit(tree.body, 0)
    if expect is not None and expr.type != expect:
        raise FormulaError(
            f"the formula is of type {expr.type}, expected {expect}",
            text_one,
            expr.pos,
            "compare the value with something, e.g. `... == 1`" if expect == BOOL else None,
        )
    return ir.Formula(text, expr)


def _refuse_non_ascii(text: str) -> None:
    """Formulas are ASCII. Python's parser NFKC-folds identifiers, so `cａrrying_type` (a fullwidth
    a) would read as the predicate `carrying_type` while the stored text keeps the lookalike: the
    raw text is checked before parsing."""
    import unicodedata

    for i, ch in enumerate(text):
        if ch.isascii():
            continue
        j = i
        while j > 0 and (text[j - 1].isalnum() or text[j - 1] == "_"):
            j -= 1
        k = i
        while k < len(text) and (text[k].isalnum() or text[k] == "_"):
            k += 1
        word = text[j:k]
        folded = unicodedata.normalize("NFKC", word)
        name = unicodedata.name(ch, "unnamed")
        hint = (f"retype it as {folded!r} in ASCII" if folded.isascii() and folded != word
                else "formulas are written in ASCII: predicates, constants and operators")
        within = f" in the name {word!r}" if word and word != ch else ""
        raise FormulaError(f"non-ASCII character {ch!r} (U+{ord(ch):04X} {name}){within}", text, (1, i), hint)


class _Checker:
    def __init__(self, source: str, space: TaskSpace):
        self.src = source
        self.space = space
        self.schema = space.schema
        self.domain_consts = self.schema.domain_constants()

    # -- helpers -----------------------------------------------------------------------------
    def err(self, node, message, hint=None):
        pos = (getattr(node, "lineno", 1), getattr(node, "col_offset", 0)) if node is not None else None
        raise FormulaError(message, self.src, pos, hint)

    def pos(self, node) -> ir.Pos:
        return (node.lineno, node.col_offset)

    def suggest(self, name, options):
        close = difflib.get_close_matches(name, list(options), n=3)
        return f"did you mean {' or '.join(repr(c) for c in close)}?" if close else None

    def names(self):
        return (
            [p.name for p in self.schema.predicates]
            + list(self.schema.constants)
            + list(self.domain_consts)
            + ["task", "True", "False"]
        )

    # -- dispatch ----------------------------------------------------------------------------
    def visit(self, node, depth) -> ir.Expr:
        if depth > MAX_DEPTH:
            self.err(node, f"formula nested deeper than {MAX_DEPTH} levels")
        method = getattr(self, "visit_" + type(node).__name__, None)
        if method is None:
            what = _CONSTRUCT_NAMES.get(type(node), f"'{type(node).__name__}' expressions")
            self.err(node, f"{what} are not allowed in formulas", "formulas are single expressions over predicates, "
                     "task variables, constants, arithmetic, comparisons, and/or/not, if-else and the "
                     f"functions {', '.join(_FUNCTIONS)}")
        return method(node, depth + 1)

    def visit_Constant(self, node, depth):
        v = node.value
        if isinstance(v, bool):
            return ir.Const(BOOL, self.pos(node), v)
        if isinstance(v, int):
            if not ranges.INT32_MIN <= v <= ranges.INT32_MAX:
                self.err(node, f"integer literal {v} is outside int32 [{ranges.INT32_MIN}, {ranges.INT32_MAX}]",
                         "the runtime evaluates integers in int32")
            return ir.Const(INT, self.pos(node), v)
        if isinstance(v, float):
            return ir.Const(FLOAT, self.pos(node), v)
        self.err(node, f"{type(v).__name__} constants are not allowed", "use numbers, True/False or named constants")

    def visit_Name(self, node, depth):
        n = node.id
        pos = self.pos(node)
        try:
            p = self.schema.predicate(n)
        except KeyError:
            p = None
        if p is not None:
            return ir.Pred(Type(p.kind, tuple(p.dims), p.domain), pos, n)
        if n in self.schema.constants:
            return ir.Const(INT, pos, int(self.schema.constants[n]))
        if n in self.domain_consts:
            dom, i = self.domain_consts[n]
            return ir.Const(Type("enum", (), dom), pos, i)
        if n == "task":
            self.err(node, "`task` must be followed by a task variable, e.g. task." +
                     (next(iter(self.space.task_vars), "color")))
        if n in _FUNCTIONS:
            self.err(node, f"{n} is a function and must be called: {_FUNCTIONS[n]}")
        if n.startswith("__"):
            self.err(node, f"name {n!r} is not allowed",
                     "formulas can only name predicates, task variables and constants")
        self.err(node, f"unknown name {n!r}", self.suggest(n, self.names()) or
                 f"known predicates: {', '.join(p.name for p in self.schema.predicates)}")

    def visit_Attribute(self, node, depth):
        if isinstance(node.value, ast.Name) and node.value.id == "task":
            var = node.attr
            if var not in self.space.task_vars:
                known = ", ".join(self.space.task_vars) or "none"
                self.err(node, f"unknown task variable {var!r}",
                         self.suggest(var, self.space.task_vars) or f"task variables of {self.space.name}: {known}")
            return ir.TaskVar(Type("enum", (), self.space.task_vars[var]), self.pos(node), var)
        self.err(node, f"attribute access `.{node.attr}` is not allowed",
                 "only `task.<variable>` uses a dot; index predicates with [ ] instead")

    def visit_Subscript(self, node, depth):
        base = self.visit(node.value, depth)
        sl = node.slice
        if isinstance(sl, ast.Slice):
            self.err(sl, "slices are not allowed", "index one element, e.g. agent_pos[0]")
        idx = self.visit(sl, depth)
        if not base.type.dims:
            self.err(node, f"{self._desc(base)} of type {base.type} cannot be indexed")
        dim = base.type.dims[0]
        rest = base.type.dims[1:]
        if isinstance(dim, str):
            if not (idx.type.kind == "enum" and idx.type.is_scalar and idx.type.domain == dim):
                consts = ", ".join(v.upper() for v in self.schema.domain(dim).values)
                tvars = [f"task.{v}" for v, d in self.space.task_vars.items() if d == dim]
                self.err(sl, f"{self._desc(base)} is indexed by a {dim}, got {idx.type}",
                         f"use a {dim} value: " + ", ".join(tvars + [consts]))
        else:
            if not (isinstance(idx, ir.Const) and idx.type == INT):
                self.err(sl, f"{self._desc(base)} has a dimension of length {dim}: index it with an integer literal",
                         f"e.g. [{0}]")
            if not 0 <= idx.value < dim:
                self.err(sl, f"index {idx.value} out of range for a dimension of length {dim}")
        return ir.Index(Type(base.type.kind, rest, base.type.domain), self.pos(node), base, idx)

    def visit_UnaryOp(self, node, depth):
        if (isinstance(node.op, ast.USub) and isinstance(node.operand, ast.Constant)
                and type(node.operand.value) is int and node.operand.value == -ranges.INT32_MIN):
            return ir.Const(INT, self.pos(node), ranges.INT32_MIN)  # -2147483648 is an int32 literal
        x = self.visit(node.operand, depth)
        if isinstance(node.op, ast.Not):
            self._need_bool(x, node.operand, "not")
            return ir.Not(BOOL, self.pos(node), x)
        if isinstance(node.op, ast.USub):
            if isinstance(x, ir.Const) and x.type.is_numeric:
                return self._int32(ir.Const(x.type, self.pos(node), -x.value), node)
            self._need_numeric_scalar(x, node.operand, "-")
            return self._int32(ir.Neg(x.type, self.pos(node), x), node)
        if isinstance(node.op, ast.UAdd):
            self._need_numeric_scalar(x, node.operand, "+")
            return x
        self.err(node, f"operator {type(node.op).__name__} is not allowed")

    def visit_BinOp(self, node, depth):
        op = _ARITH.get(type(node.op))
        if op is None:
            sym = {ast.Div: "/", ast.FloorDiv: "//", ast.Mod: "%", ast.Pow: "**", ast.BitAnd: "&",
                   ast.BitOr: "|", ast.BitXor: "^", ast.LShift: "<<", ast.RShift: ">>", ast.MatMult: "@"}
            s = sym.get(type(node.op), type(node.op).__name__)
            hint = "use `and` / `or` for logic" if s in ("&", "|") else "only +, - and * are allowed"
            self.err(node, f"operator {s} is not allowed", hint)
        a, b = self.visit(node.left, depth), self.visit(node.right, depth)
        self._need_numeric_scalar(a, node.left, op)
        self._need_numeric_scalar(b, node.right, op)
        self._no_mix([(a, node.left), (b, node.right)], op)
        t = FLOAT if FLOAT in (a.type, b.type) else INT
        return self._int32(ir.Arith(t, self.pos(node), op, a, b), node)

    def visit_BoolOp(self, node, depth):
        op = "and" if isinstance(node.op, ast.And) else "or"
        args = []
        for v in node.values:
            e = self.visit(v, depth)
            self._need_bool(e, v, op)
            args.append(e)
        return ir.BoolOp(BOOL, self.pos(node), op, tuple(args))

    def visit_Compare(self, node, depth):
        for op_node in node.ops:
            if type(op_node) not in _CMP:
                self.err(node, f"comparison `{type(op_node).__name__}` is not allowed",
                         "use ==, !=, <, <=, > or >= (`in`, `is` are not part of the language)")
        terms = [self.visit(node.left, depth)] + [self.visit(c, depth) for c in node.comparators]
        srcs = [node.left] + list(node.comparators)
        pairs = []
        for i, op_node in enumerate(node.ops):
            pairs.append(self._compare(_CMP[type(op_node)], terms[i], terms[i + 1], srcs[i], srcs[i + 1], node))
        if len(pairs) == 1:
            return pairs[0]
        return ir.BoolOp(BOOL, self.pos(node), "and", tuple(pairs))

    def visit_IfExp(self, node, depth):
        c = self.visit(node.test, depth)
        self._need_bool(c, node.test, "if")
        a, b = self.visit(node.body, depth), self.visit(node.orelse, depth)
        t = self._join(a, b, node)
        if t == FLOAT:
            self._no_mix([(a, node.body), (b, node.orelse)], "if-else")
        return self._int32(ir.IfElse(t, self.pos(node), c, a, b), node)

    def visit_Call(self, node, depth):
        if not isinstance(node.func, ast.Name):
            self.err(node, "only the built-in formula functions can be called",
                     f"functions: {', '.join(_FUNCTIONS)}")
        fn = node.func.id
        if fn not in _FUNCTIONS:
            self.err(node.func, f"unknown function {fn!r}",
                     self.suggest(fn, _FUNCTIONS) or f"functions: {', '.join(_FUNCTIONS)}")
        if node.keywords:
            self.err(node, f"{fn}() takes no keyword arguments")
        args = tuple(self.visit(a, depth) for a in node.args)
        pos = self.pos(node)
        if fn == "abs":
            self._arity(node, fn, args, 1)
            self._need_numeric_scalar(args[0], node.args[0], fn)
            return self._int32(ir.Call(args[0].type, pos, fn, args), node)
        if fn in ("min", "max"):
            if len(args) < 2:
                self.err(node, f"{fn}() needs at least two arguments: {_FUNCTIONS[fn]}")
            for a, src in zip(args, node.args):
                self._need_numeric_scalar(a, src, fn)
            self._no_mix(list(zip(args, node.args)), f"{fn}()")
            t = FLOAT if any(a.type == FLOAT for a in args) else INT
            return ir.Call(t, pos, fn, args)
        if fn in ("manhattan", "chebyshev", "adjacent"):
            self._arity(node, fn, args, 2)
            a, b = args
            for e, src in zip(args, node.args):
                if not (e.type.is_numeric and len(e.type.dims) == 1 and isinstance(e.type.dims[0], int)):
                    self.err(src, f"{fn}() takes positions (1-d numeric vectors), got {e.type}",
                             "e.g. manhattan(agent_pos, key_pos[task.key_color])")
            if a.type.dims != b.type.dims:
                self.err(node, f"{fn}() needs positions of equal length, got {a.type} and {b.type}")
            if a.type.kind != b.type.kind:
                self.err(node, f"{fn}() of an integer and a float position: `{self._seg(node.args[0])}` is {a.type}, "
                         f"`{self._seg(node.args[1])}` is {b.type}", "integer and float values do not mix")
            if fn == "adjacent":
                if FLOAT in (a.type.element(), b.type.element()):
                    self.err(node, "adjacent() is for integer grid positions", "use chebyshev(p, q) <= eps for floats")
                self._int32(ir.Call(INT, pos, "manhattan", args), node)  # the distance it compares with 1
                return ir.Call(BOOL, pos, fn, args)
            t = FLOAT if FLOAT in (a.type.element(), b.type.element()) else INT
            return self._int32(ir.Call(t, pos, fn, args), node)
        if fn == "missing":
            self._arity(node, fn, args, 1)
            if args[0].type.kind == "bool":
                self.err(node.args[0], "missing() applies to positions, states and colours, not to bool values")
            return ir.Call(BOOL, pos, fn, args)
        raise AssertionError(fn)

    # -- typing rules ------------------------------------------------------------------------
    def _desc(self, e):
        if isinstance(e, ir.Pred):
            return f"predicate {e.name}"
        return "this value"

    def _arity(self, node, fn, args, n):
        if len(args) != n:
            self.err(node, f"{fn}() takes {n} argument{'s' if n > 1 else ''}, got {len(args)}: {_FUNCTIONS[fn]}")

    def _need_bool(self, e, src, ctx):
        if e.type != BOOL:
            hint = None
            if e.type.is_numeric and e.type.is_scalar:
                hint = "bool and numbers do not mix: compare the number, e.g. `x == 1` or `x > 0`"
            elif e.type.dims:
                hint = "index the predicate first, e.g. door_state[task.door_color] == OPEN"
            self.err(src, f"`{ctx}` needs a bool operand, got {e.type}", hint)

    def _need_numeric_scalar(self, e, src, ctx):
        if e.type.kind == "bool":
            self.err(src, f"`{ctx}` needs a number, got bool", "bool and numbers do not mix: use `x if cond else y`")
        if e.type.kind == "enum":
            self.err(src, f"`{ctx}` needs a number, got a {e.type.domain} value",
                     f"{e.type.domain} values can only be compared with == and !=")
        if e.type.dims:
            self.err(src, f"`{ctx}` needs a scalar, got {e.type}", "index it, e.g. agent_pos[0], or use manhattan()")

    def _compare(self, op, a, b, sa, sb, node):
        pos = (sa.lineno, sa.col_offset)
        ta, tb = a.type, b.type
        is_sentinel = lambda e: isinstance(e, ir.Const) and e.type == INT and e.value == SENTINEL  # noqa: E731
        if ta.kind == "bool" or tb.kind == "bool":
            if ta == tb == BOOL and op in ("==", "!="):
                return ir.Compare(BOOL, pos, op, a, b)
            other = tb if ta.kind == "bool" else ta
            if other.kind == "bool":
                self.err(node, f"bool values cannot be ordered with {op}")
            self.err(node, f"cannot compare bool with {other}", "bool and numbers do not mix")
        if ta.dims or tb.dims:
            if op not in ("==", "!="):
                self.err(node, f"positions/arrays cannot be ordered with {op}",
                         "compare components, e.g. agent_pos[0] < 5, or use manhattan()")
            if ta.dims and tb.dims:
                if ta.dims != tb.dims or (ta.kind == "enum") != (tb.kind == "enum"):
                    self.err(node, f"cannot compare {ta} with {tb}")
                if ta.kind == "enum" and ta.domain != tb.domain:
                    self.err(node, f"cannot compare {ta} with {tb}")
                return ir.Compare(BOOL, pos, op, a, b)
            scalar = b if ta.dims else a
            if is_sentinel(scalar):
                return ir.Compare(BOOL, pos, op, a, b)
            self.err(node, f"cannot compare {ta} with {tb}",
                     "an array compares with an array of the same shape, or with -1 (missing)")
        if ta.kind == "enum" or tb.kind == "enum":
            if op not in ("==", "!="):
                dom = ta.domain if ta.kind == "enum" else tb.domain
                self.err(node, f"{dom} values cannot be ordered with {op}", "use == or !=")
            if ta.kind == "enum" and tb.kind == "enum":
                if ta.domain != tb.domain:
                    self.err(node, f"cannot compare a {ta.domain} with a {tb.domain}")
                return ir.Compare(BOOL, pos, op, a, b)
            num = b if ta.kind == "enum" else a
            if is_sentinel(num):
                return ir.Compare(BOOL, pos, op, a, b)
            dom = ta.domain if ta.kind == "enum" else tb.domain
            consts = ", ".join(v.upper() for v in self.schema.domain(dom).values)
            left = f"a {dom} value" if ta.kind == "enum" else str(ta)
            right = f"a {dom} value" if tb.kind == "enum" else str(tb)
            self.err(node, f"cannot compare {left} with {right}",
                     f"a {dom} value compares with a {dom} constant ({consts}) or -1 for missing")
        self._no_mix([(a, sa), (b, sb)], op)
        return ir.Compare(BOOL, pos, op, a, b)

    # -- one arithmetic semantics (see the module docstring) ------------------------------------
    def _seg(self, node) -> str:
        seg = ast.get_source_segment(self.src, node) if node is not None else None
        seg = seg or "this value"
        return seg if len(seg) <= 80 else seg[:77] + "..."

    def _range_hint(self, e) -> str:
        preds = sorted(ir.predicates_used(e))
        parts = []
        for n in preds:
            try:
                lo, hi = ranges.pred_range(self.space, n)
                parts.append(f"{n} in [{_num(lo)}, {_num(hi)}]")
            except ranges.UnboundedRange:
                parts.append(f"{n} unbounded")
        return ("from the declared ranges " + ", ".join(parts) + "; " if parts else "") + \
            "use smaller constants, or compare the operands directly (e.g. `x == KEY` instead of `x * c == KEY * c`)"

    def _int32(self, e, node):
        """e, after proving that its integer values stay inside int32 (the runtime's integers)."""
        if e.type != INT:
            return e
        try:
            lo, hi = ranges.value_range(e, self.space)
        except ranges.UnboundedRange as err:
            self.err(node, f"`{self._seg(node)}`: {err}, so its integer arithmetic cannot be proved to stay "
                     "inside int32", "compare the predicate directly instead of computing with it")
        if lo < ranges.INT32_MIN or hi > ranges.INT32_MAX:
            self.err(node, f"integer overflow: `{self._seg(node)}` ranges over [{_num(lo)}, {_num(hi)}], outside int32 "
                     f"[{ranges.INT32_MIN}, {ranges.INT32_MAX}] (the runtime computes in int32 and would wrap around, "
                     "while the verifier computes exactly)", self._range_hint(e))
        return e

    def _no_mix(self, operands, ctx):
        """No float value meets an integer value of the state (see the module docstring)."""
        floats = [(e, n) for e, n in operands if e.type == FLOAT]
        if not floats:
            return
        for e, n in operands:
            if e.type != INT:
                continue
            fe, fn = floats[0]
            if isinstance(e, ir.Const):
                if abs(e.value) > ranges.FLOAT32_EXACT_INT:
                    self.err(n, f"integer literal {e.value} meets the float `{self._seg(fn)}` but is not exact in "
                             f"float32 (|x| > 2^24)", "use a float literal of a representable value")
                continue
            if isinstance(fe, ir.Const):
                lit = self._seg(fn)
                whole = float(fe.value).is_integer()
                self.err(fn, f"float literal {lit} in an integer formula: `{ctx}` combines it with the integer operand "
                         f"`{self._seg(n)}`",
                         f"integer predicates take integer literals: write {int(fe.value)} instead of {lit}" if whole
                         else (f"`{self._seg(n)}` only takes whole values: compare it with a whole number "
                               f"(e.g. `x <= {math.floor(fe.value)}` for `x <= {lit}`)") if ctx in _CMP.values()
                         else "integer formulas compute with integers only: use an integer literal")
            self.err(fn, f"`{ctx}` combines the float `{self._seg(fn)}` with the integer operand `{self._seg(n)}`",
                     "integer and float values do not mix: use integer literals with integer predicates")

    def _join(self, a, b, node):
        if a.type == b.type:
            return a.type
        if a.type.is_numeric and b.type.is_numeric and a.type.is_scalar and b.type.is_scalar:
            return FLOAT
        self.err(node, f"the branches of if-else have different types: {a.type} and {b.type}")


def _num(x):
    return int(x) if float(x).is_integer() else x
