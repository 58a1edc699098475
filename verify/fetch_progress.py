"""mask_progress (Fetch): from every state in which subtask i is the one the MRBT ticks and its
proximity phi_i is false, some action of the navigation mask brings phi_i closer.

The Z3 mask checks of verify/properties.py are existential (some reset states have a mask-obeying
trajectory that completes the subtask), and Fetch has no finite state space to search as MiniGrid
does (verify/stochastic_search.py). This check is universal instead, over every state of the
model's state bounds (the one-step model: any grip, block and gap within the workspace, the
targets of the reset distribution) in which subtask i is ticked, phi_i is false and the goal does
not hold, with one nominal step per allowed action (FetchModel.nominal_step).

"Closer" is read from phi_i's comparisons of float expressions: `x <= y` (or `<`) is off by
max(0, x - y), `x >= y` by max(0, y - x); a conjunction's distance is the sum of its parts'; a
disjunction is brought closer when any disjunct is (inside a conjunction it is as far off as its
nearest disjunct). An action brings phi_i closer when phi_i
becomes true or that distance falls. A navigation mask that, somewhere, has no such action
(for example carrying the block with only +z when phi_i asks for the target's x and y) fails, and
the counterexample is that state. Passing shows progress is always possible, not that phi_i is
reached: it is a ranking condition for one step, checked everywhere, where the other mask checks
show whole trajectories from a few reset states. Formulas outside this fragment (a bool predicate,
`not`, an integer comparison inside phi_i) make the check inapplicable: it is then not run.
"""

from __future__ import annotations

import time
from typing import Sequence

import z3

from mrbt_jax.logic import ir
from mrbt_jax.schema import TaskSpace
from verify import fetch_model as fm
from verify.properties import CheckResult, SubtaskFormulas
from verify.z3_backend import Encoder, encode, formula_width

SPEC = "mask_progress"


class _View:
    """The symbolic state of one FetchStep for the Z3 backend."""

    def __init__(self, model: fm.FetchModel, s: fm.FetchStep):
        self.m, self.s = model, s

    def task(self, name: str):
        return self.m.task_vars[name]

    def pred(self, name: str):
        s = self.s
        table = {"grip_pos": s.g, "grip_vel": s.gv, "finger_width": s.w, "gripper_closed": s.closed,
                 "block_pos": s.b, "block_vel": s.bv, "block_held": s.held, "target_pos": self.m.targets}
        return table[name]


class OutsideFragment(ValueError):
    """phi has a part that has no distance (named in the message)."""


def _zmax0(x):
    return z3.If(x > 0, x, z3.RealVal(0))


def _zmin(xs):
    out = xs[0]
    for x in xs[1:]:
        out = z3.If(x < out, x, out)
    return out


def closer(e: ir.Expr, before: Encoder, after: Encoder):
    """(distance before, distance after, closer): Z3 terms for expression e of phi."""
    if isinstance(e, ir.Formula):
        e = e.expr
    if isinstance(e, ir.Compare) and "float" in (e.a.type.kind, e.b.type.kind) and e.op in ("<=", "<", ">=", ">"):
        def off(enc):
            a, b = enc.real(enc(e.a)), enc.real(enc(e.b))
            return _zmax0(a - b) if e.op in ("<=", "<") else _zmax0(b - a)
        d0, d1 = off(before), off(after)
        return d0, d1, d1 < d0
    if isinstance(e, ir.BoolOp) and e.op == "and":
        parts = [closer(x, before, after) for x in e.args]
        d0, d1 = z3.Sum([p[0] for p in parts]), z3.Sum([p[1] for p in parts])
        return d0, d1, d1 < d0
    if isinstance(e, ir.BoolOp) and e.op == "or":
        # closer when any disjunct is; inside a conjunction it counts as far off as its nearest disjunct
        parts = [closer(x, before, after) for x in e.args]
        return _zmin([p[0] for p in parts]), _zmin([p[1] for p in parts]), z3.Or([p[2] for p in parts])
    raise OutsideFragment(f"{type(e).__name__} {getattr(e, 'op', '')}".strip())


def applicable(space: TaskSpace, subs: Sequence[SubtaskFormulas]) -> bool:
    if space.name not in fm.MODELS or not subs or any(s.proximity is None or s.navigate_mask is None for s in subs):
        return False
    m = fm.make_model(space.name, horizon=2, free_start=True)
    enc = Encoder(_View(m, m.states[0]), 64)
    try:
        for s in subs:
            closer(s.proximity, enc, enc)
    except OutsideFragment:
        return False
    return True


def check_subtask(space: TaskSpace, subs: Sequence[SubtaskFormulas], i: int, timeout_s: float) -> CheckResult:
    """mask_progress of subtask i: pass, fail (with the state where no action helps) or inconclusive."""
    from verify import counterexample as cx
    from verify.properties import inconclusive_reason

    t0 = time.perf_counter()
    m = fm.make_model(space.name, horizon=2, free_start=True)
    s = m.states[0]
    width = max(formula_width(f, space) for st in subs for f in (st.completion, st.proximity))
    view0 = _View(m, s)
    psi = [encode(st.completion, view0, space, width) for st in subs]
    phi = encode(subs[i].proximity, view0, space, width)
    goal = encode(m._goal_formula, view0, space, width)
    solver = z3.Solver()
    solver.set("timeout", max(1, int(timeout_s * 1000)))
    # s: any state of the model's bounds with the targets of the reset distribution (the free-start
    # constraints), a nominal gripper state, subtask i ticked, phi_i false, the goal not reached
    own = {str(x) for x in [*s.g, *s.b, s.w, s.closed, *s.gv, *s.bv, s.done, s.held, *m.static, *m.task_vars.values()]}
    solver.add(*[c for c in m.constraints if _mentions_only(c, own)])
    solver.add(m.nominal_invariant(s), *[v == 0 for v in s.gv + s.bv])
    solver.add(*psi[:i], z3.Not(psi[i]), z3.Not(phi), z3.Not(goal))
    # the block within the grip's reach: over the workspace in x and y (a block beyond it has fallen
    # off the table or lies where no grip goes; the bounds let it sink there, which no move undoes)
    solver.add(*[z3.And(s.b[j] >= fm.R(fm.LOW[j]), s.b[j] <= fm.R(fm.HIGH[j])) for j in range(2)])
    names = space.actions
    for k in subs[i].navigate_mask:
        n = m._new_state(f"after_{k}")
        a = z3.BitVecVal(k, 3)
        solver.add(*m.nominal_step(s, a, n), n.held == m.held_expr(n))
        enc0, enc1 = Encoder(view0, width), Encoder(_View(m, n), width)
        _, _, nearer = closer(subs[i].proximity, enc0, enc1)
        # the grip stays in the workspace (the env clamps a move beyond it: no progress that way)
        tb = m.tol["TOL_BOUND"]
        inside = z3.And([z3.And(n.g[j] >= fm.R(fm.LOW[j] - tb), n.g[j] <= fm.R(fm.HIGH[j] + tb)) for j in range(3)])
        solver.add(z3.Not(z3.And(inside, z3.Or(encode(subs[i].proximity, _View(m, n), space, width), nearer))))
    verdict = solver.check()
    seconds = round(time.perf_counter() - t0, 3)
    res = CheckResult(SPEC, i, "pass", seconds)
    st = subs[i]
    mask = "[" + ", ".join(names[a] for a in st.navigate_mask) + "]"
    if verdict == z3.unsat:
        res.detail = (f"from every ticked state with phi_{i} false, an action of {mask} brings phi_{i} closer "
                      "(one nominal step)")
        return res
    if verdict == z3.unknown:
        res.verdict = "inconclusive"
        res.reason = inconclusive_reason(solver.reason_unknown(), seconds, timeout_s)
        res.detail = f"undecided: {res.reason}"
        return res
    mdl = solver.model()

    def num(x):
        v = mdl.eval(x, model_completion=True)
        return round(float(v.as_fraction()), 4) if z3.is_rational_value(v) else str(v)

    state = {"grip_pos": [num(x) for x in s.g], "block_pos": [num(x) for x in s.b], "finger_width": num(s.w),
             "gripper_closed": z3.is_true(mdl.eval(s.closed, model_completion=True)),
             "block_held": z3.is_true(mdl.eval(s.held, model_completion=True)),
             "targets": [[num(x) for x in tg] for tg in m.targets],
             "task": {k: mdl.eval(v, model_completion=True).as_long() for k, v in m.task_vars.items()}}
    what = (f"in the state {state}, subtask {i} ({st.name!r}) is ticked and phi_{i} is false, but no action of "
            f"the navigation mask {mask} brings phi_{i} closer: the agent cannot make progress towards it there")
    res.verdict, res.detail = "fail", what
    res.counterexample = {"state": state, "mask": [names[a] for a in st.navigate_mask]}
    formulas = {f"completion psi_{i}": st.completion.source, f"proximity phi_{i}": st.proximity.source,
                f"navigate_mask eta^{{{i},1}}": mask}
    res.debug_prompt = cx.debug_prompt(SPEC, i, st.name, formulas, what, None, space, [], [])
    return res


def _mentions_only(c, mine: set[str]) -> bool:
    """Whether constraint c of the one-step model names no variable outside `mine` (the names of s_0's
    variables, the static targets and the task)."""
    seen, todo = set(), [c]
    while todo:
        e = todo.pop()
        if z3.is_const(e) and e.decl().kind() == z3.Z3_OP_UNINTERPRETED:
            if str(e) not in mine:
                return False
            continue
        for ch in e.children():
            if ch.get_id() not in seen:
                seen.add(ch.get_id())
                todo.append(ch)
    return True
