"""The paper's five logic specifications (appendix table) as Z3 queries over one unrolling.

For subtask i with completion psi^i, proximity phi^i and task goal g, over trajectories
tau = (s_0 .. s_{H-1}) and tasks m drawn from the symbolic reset distribution:

- completion correctness       forall: g_{H-1} -> OR_t psi_t            (counterexample search)
- completion non-triviality    exists N distinct: AND_t not psi_t
- proximity correctness        forall: AND_{t<H-1} (not psi_t and psi_{t+1}) -> phi_t
- proximity non-triviality     exists N distinct: AND_t not phi_t
- non-regressive maximal reward (the table's "composition persistence")
                               exists N distinct: g_{H-1} and AND_t AND_i (psi^i_t -> psi^i_{t+1})
  The table writes an implication inside the existential, which any trajectory that misses the
  goal satisfies; the text ("the existence of N distinct solutions such that if the task is
  complete ... each psi persists") and the LockedRoom example (psi_1 = "door open" must fail)
  only make sense with the goal required, so it is a conjunction here.

"N distinct" means N solutions with pairwise different decision variables: by default the
initial state and task (the paper's choice), or with `distinct="trajectory"` the initial state,
task and action sequence. After each solution a blocking clause on those variables is added
(inside push/pop), so the N solver calls are N different queries.

One solver holds the unrolling; every check runs inside push/pop with its own timeout. A
timeout is "inconclusive", never silently a pass.
"""

from __future__ import annotations

import dataclasses
import time
from typing import Sequence

import z3

from mrbt_jax.logic import ir
from verify import counterexample as cx
from verify.minigrid_model import MiniGridModel
from verify.z3_backend import encode

SPEC_NAMES = ("completion_correctness", "completion_nontriviality", "proximity_correctness",
              "proximity_nontriviality", "maximal_reward")


@dataclasses.dataclass(frozen=True)
class SubtaskFormulas:
    name: str
    completion: ir.Formula
    proximity: ir.Formula | None = None


@dataclasses.dataclass
class CheckResult:
    spec: str
    subtask: int | None
    verdict: str  # pass | fail | inconclusive
    seconds: float
    counterexample: dict | None = None
    debug_prompt: str | None = None
    detail: str = ""
    solutions: int | None = None  # distinct solutions found (existential specs)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "CheckResult":
        return cls(**d)


class Checker:
    """All checks of one spec over one model. `step_model` (optional) is the same model built with
    free_start=True and horizon 2: universal one-step specs are first tried by induction on it
    (a proof there holds for every reachable state and every horizon); only if that finds a
    (possibly unreachable) violation does the bounded search on `model` run."""

    def __init__(self, model: MiniGridModel, subtasks: Sequence[SubtaskFormulas], n_distinct: int = 10,
                 distinct: str = "initial", seed: int = 0, step_model: MiniGridModel | None = None):
        if distinct not in ("initial", "trajectory"):
            raise ValueError(f"distinct must be 'initial' or 'trajectory', got {distinct!r}")
        if n_distinct < 1:
            raise ValueError("n_distinct must be >= 1")
        self.m, self.subtasks, self.N, self.distinct = model, list(subtasks), n_distinct, distinct
        z3.set_param("smt.random_seed", seed)
        z3.set_param("sat.random_seed", seed)
        logic = getattr(model, "logic", "QF_FD")  # the Fetch model mixes reals and bit-vectors
        self.solver = z3.SolverFor(logic) if logic else z3.Solver()
        self.solver.add(model.constraints)
        self._defs: list = []  # label definitions, shared with the existential solver
        self.psi: list[list] = []
        self.phi: list[list | None] = []
        for i, st in enumerate(self.subtasks):
            self.psi.append(self._define(f"psi{i}", st.completion))
            self.phi.append(self._define(f"phi{i}", st.proximity) if st.proximity is not None else None)
        ex = None if getattr(model, "free_start", False) else getattr(model, "existential_constraints", None)
        self._ex_base = None if ex is None else list(ex()) + self._defs
        self.step = None
        if step_model is not None:
            if not step_model.free_start or step_model.H != 2:
                raise ValueError("step_model must be built with free_start=True and horizon=2")
            self.step = Checker(step_model, subtasks, n_distinct, distinct, seed)

    def _define(self, name: str, f: ir.Formula) -> list:
        out = []
        for t in range(self.m.H):
            b = z3.Bool(f"{name}_{t}")
            d = b == encode(f, self.m.views[t], self.m.space)
            self.solver.add(d)
            self._defs.append(d)
            out.append(b)
        return out

    # -- solver plumbing -----------------------------------------------------------------------
    def _check(self, deadline: float, solver=None):
        solver = self.solver if solver is None else solver
        left_ms = int(max(1.0, (deadline - time.monotonic()) * 1000))
        solver.set("timeout", left_ms)
        return solver.check()

    def _blocking(self, model: z3.ModelRef):
        vs = self.m.decision_vars()
        if self.distinct == "trajectory":
            vs = vs + self.m.actions
        return z3.Or([v != model.eval(v, model_completion=True) for v in vs])

    def _labels(self) -> dict:
        out = {}
        for i in range(len(self.subtasks)):
            out[f"psi_{i}"] = self.psi[i]
            if self.phi[i] is not None:
                out[f"phi_{i}"] = self.phi[i]
        return out

    def _forall(self, negation, timeout_s: float):
        """(verdict, model) for a universal spec whose violation is `negation`."""
        deadline = time.monotonic() + timeout_s
        if self._ex_base is not None:
            # a counterexample of the nominal sub-model (Fetch) is one of the model, and far cheaper to
            # find: search there first with half the budget; only "no counterexample" needs the model
            nominal = z3.Solver()
            nominal.add(self._ex_base)
            nominal.add(negation)
            if self._check(time.monotonic() + timeout_s / 2, nominal) == z3.sat:
                return "fail", nominal.model()
        self.solver.push()
        try:
            self.solver.add(negation)
            r = self._check(deadline)
            if r == z3.sat:
                return "fail", self.solver.model()
            if r == z3.unsat:
                return "pass", None
            return "inconclusive", None
        finally:
            self.solver.pop()

    def _exists_n(self, prop, timeout_s: float, n: int | None = None):
        """(verdict, solutions found, first model) for an exists-N-distinct spec.

        Models with a nominal sub-model (`existential_constraints`, Fetch) answer existential specs
        on it, in a fresh solver per query (no push, so Z3 preprocesses the equalities away): each of
        its witnesses is a trajectory of the full model. When the nominal model runs out of
        solutions, the search continues on the full model (same blocking clauses), so "fail" is a
        verdict about the full model. Such models may
        also give `existential_hints`: constraint lists tried first as assumptions (simple witnesses,
        e.g. "never close"), each dropped once unsatisfiable, and after each solution its action
        sequence is tried first from another initial state (linear arithmetic only, near instant); a
        solution under a hint is a solution of the query.
        MiniGrid models have neither and use the shared unrolling inside push/pop."""
        n = self.N if n is None else n
        deadline = time.monotonic() + timeout_s
        found, first = 0, None
        hints = []  # assumption literals of the model's search hints, tried first, dropped once unsat
        blocks = []  # blocking clauses of the solutions found
        if self._ex_base is not None:
            solver, pushed = z3.Solver(), False
            solver.add(self._ex_base)
            for k, h in enumerate(getattr(self.m, "existential_hints", list)()):
                lit = z3.Bool(f"hint_{k}")
                solver.add(z3.Implies(lit, z3.And(h)))
                hints.append(lit)
        else:
            solver, pushed = self.solver, True
            solver.push()
        try:
            solver.add(prop)
            while found < n:
                r = None
                for lit in list(hints):
                    solver.set("timeout", int(max(1.0, (deadline - time.monotonic()) * 1000)))
                    r = solver.check(lit)
                    if r == z3.sat:
                        break
                    if r == z3.unsat:
                        hints.remove(lit)
                if r != z3.sat:
                    r = self._check(deadline, solver)
                if r == z3.unsat and not pushed:
                    # the nominal sub-model has no more: ask the full model (push/pop on the shared
                    # unrolling) for the rest, so that "fail" is a verdict about the model
                    solver, pushed, hints = self.solver, True, []
                    solver.push()
                    solver.add(prop, *blocks)
                    r = self._check(deadline, solver)
                if r == z3.sat:
                    mdl = solver.model()
                    first = mdl if first is None else first
                    found += 1
                    blocks.append(self._blocking(mdl))
                    solver.add(blocks[-1])
                    if not pushed:  # next, try this plan from another initial state
                        lit = z3.Bool(f"replan_{found}")
                        solver.add(z3.Implies(lit, z3.And([a == mdl.eval(a, model_completion=True)
                                                           for a in self.m.actions])))
                        hints = [lit] + [h for h in hints if not str(h).startswith("replan_")]
                elif r == z3.unsat:
                    return "fail", found, first
                else:
                    return "inconclusive", found, first
            return "pass", found, first
        finally:
            if pushed:
                solver.pop()

    # -- the five specifications ----------------------------------------------------------------
    def run(self, spec: str, subtask: int | None, timeout_s: float) -> CheckResult:
        if spec not in SPEC_NAMES:
            raise ValueError(f"unknown specification {spec!r}; known: {', '.join(SPEC_NAMES)}")
        if spec == "maximal_reward":
            if subtask is not None:
                raise ValueError("maximal_reward is checked over all subtasks at once: subtask must be None")
        else:
            if subtask is None or not 0 <= subtask < len(self.subtasks):
                raise ValueError(f"{spec} needs a subtask index in 0..{len(self.subtasks) - 1}, got {subtask!r}")
            if spec.startswith("proximity") and self.phi[subtask] is None:
                raise ValueError(f"subtask {subtask} has no proximity formula: {spec} cannot be checked")
        t0 = time.monotonic()
        res = getattr(self, "_" + spec)(subtask, timeout_s)
        res.seconds = round(time.monotonic() - t0, 3)
        if res.verdict == "inconclusive":
            res.detail = (res.detail + " " if res.detail else "") + f"solver timeout after {timeout_s:g} s"
        return res

    def _formulas_text(self, i: int, with_phi: bool = True) -> dict:
        st = self.subtasks[i]
        out = {f"completion psi_{i}": st.completion.source}
        if with_phi and st.proximity is not None:
            out[f"proximity phi_{i}"] = st.proximity.source
        out["task goal g"] = self.m.space.goal
        return out

    def _preds_of(self, formulas) -> list[str]:
        names = {"agent_pos", "agent_dir", "grip_pos", "block_pos", "gripper_closed", "finger_width"}  # always shown
        for f in formulas:
            if f is not None:
                names |= ir.predicates_used(f.expr)
        names |= ir.predicates_used(self.m._goal_formula.expr)
        order = [p.name for p in self.m.space.schema.predicates]
        return [n for n in order if n in names]

    def _cex(self, spec, i, model, what, focus, formulas, label_names):
        traj = cx.decode_trajectory(self.m, model, self._labels())
        name = self.subtasks[i].name if i is not None else None
        prompt = cx.debug_prompt(spec, i, name, formulas, what, traj, self.m.space, self._preds_of(
            [st.completion for st in self.subtasks] + [st.proximity for st in self.subtasks]
            if i is None else [self.subtasks[i].completion, self.subtasks[i].proximity]), label_names, focus)
        traj["violation"] = {"steps": list(focus), "what": what}
        return traj, prompt

    def _induction(self, violation_of, timeout_s: float) -> bool:
        """True if the one-step violation is impossible from every state of the invariant."""
        if self.step is None:
            return False
        verdict, _ = self.step._forall(violation_of(self.step), timeout_s)
        return verdict == "pass"

    def _completion_correctness(self, i, timeout_s):
        H = self.m.H
        deadline = time.monotonic() + timeout_s
        # induction: no step reaches the goal from a non-goal state with psi false at both ends
        step_bad = lambda c: z3.And(z3.Not(c.m.goal_at[0]), c.m.goal_at[1], z3.Not(c.psi[i][0]),  # noqa: E731
                                    z3.Not(c.psi[i][1]))
        if self._induction(step_bad, timeout_s / 4):
            return CheckResult("completion_correctness", i, "pass", 0.0,
                               detail="proved by one-step induction (holds at every horizon)")
        psi = self.psi[i]
        verdict, mdl = self._forall(z3.And(self.m.goal_at[H - 1], z3.Not(z3.Or(psi))),
                                    max(0.1, deadline - time.monotonic()))
        res = CheckResult("completion_correctness", i, verdict, 0.0)
        if mdl is not None:
            t_goal = next(t for t in range(H) if z3.is_true(mdl.eval(self.m.goal_at[t], model_completion=True)))
            what = (f"the task goal is reached at step {t_goal} (and holds at the last step {H - 1}) but "
                    f"psi_{i} is false at every step 0..{H - 1}")
            res.counterexample, res.debug_prompt = self._cex(
                "completion_correctness", i, mdl, what, [max(0, t_goal - 1), t_goal],
                self._formulas_text(i, False), [f"psi_{i}"])
            res.detail = what
        elif verdict == "pass":
            res.detail = f"no counterexample up to horizon H={H} (bounded search)"
        return res

    def _nontriviality(self, spec, i, terms, label, timeout_s):
        verdict, found, _ = self._exists_n(z3.And([z3.Not(b) for b in terms]), timeout_s)
        res = CheckResult(spec, i, verdict, 0.0, solutions=found)
        if verdict == "fail":
            what = (f"only {found} distinct {'initial states/tasks' if self.distinct == 'initial' else 'trajectories'} "
                    f"(of the {self.N} required) have a trajectory on which {label} is never true: {label} is "
                    f"(almost) always true, e.g. already true in every initial state")
            res.detail = what
            res.debug_prompt = cx.debug_prompt(spec, i, self.subtasks[i].name, self._formulas_text(i), what, None,
                                               self.m.space, [], [])
        else:
            res.detail = f"{found} distinct solutions"
        return res

    def _completion_nontriviality(self, i, timeout_s):
        return self._nontriviality("completion_nontriviality", i, self.psi[i], f"psi_{i}", timeout_s)

    def _proximity_nontriviality(self, i, timeout_s):
        return self._nontriviality("proximity_nontriviality", i, self.phi[i], f"phi_{i}", timeout_s)

    def _proximity_correctness(self, i, timeout_s):
        H = self.m.H
        deadline = time.monotonic() + timeout_s
        step_bad = lambda c: z3.And(z3.Not(c.psi[i][0]), c.psi[i][1], z3.Not(c.phi[i][0]))  # noqa: E731
        if self._induction(step_bad, timeout_s / 4):
            return CheckResult("proximity_correctness", i, "pass", 0.0,
                               detail="proved by one-step induction (holds at every horizon)")
        psi, phi = self.psi[i], self.phi[i]
        bad = z3.Or([z3.And(z3.Not(psi[t]), psi[t + 1], z3.Not(phi[t])) for t in range(H - 1)])
        verdict, mdl = self._forall(bad, max(0.1, deadline - time.monotonic()))
        res = CheckResult("proximity_correctness", i, verdict, 0.0)
        if mdl is not None:
            ev = lambda b: z3.is_true(mdl.eval(b, model_completion=True))  # noqa: E731
            t = next(t for t in range(H - 1) if not ev(psi[t]) and ev(psi[t + 1]) and not ev(phi[t]))
            what = (f"psi_{i} is false at step {t} and true at step {t + 1}, but phi_{i} is false at step {t}: the "
                    f"subtask completed without the agent being in proximity of its object first")
            res.counterexample, res.debug_prompt = self._cex(
                "proximity_correctness", i, mdl, what, [t, t + 1], self._formulas_text(i), [f"psi_{i}", f"phi_{i}"])
            res.detail = what
        elif verdict == "pass":
            res.detail = f"no counterexample up to horizon H={H} (bounded search)"
        return res

    def _persist(self, subtasks: Sequence[int]):
        H = self.m.H
        return z3.And([z3.Implies(self.psi[i][t], self.psi[i][t + 1]) for i in subtasks for t in range(H - 1)]
                      or [z3.BoolVal(True)])

    def _maximal_reward(self, _i, timeout_s):
        H, k = self.m.H, len(self.subtasks)
        deadline = time.monotonic() + timeout_s
        goal = self.m.goal_at[H - 1]
        verdict, found, _ = self._exists_n(z3.And(goal, self._persist(range(k))), timeout_s)
        res = CheckResult("maximal_reward", None, verdict, 0.0, solutions=found)
        if verdict != "fail":
            res.detail = f"{found} distinct solutions"
            return res
        left = lambda: max(0.1, deadline - time.monotonic())  # noqa: E731
        # which subtask breaks it: the first i for which goal + persistence of psi_0..psi_i has too few solutions
        culprit = None
        for i in range(-1, k):
            v, f, _ = self._exists_n(z3.And(goal, self._persist(range(i + 1))), left())
            if v == "fail":
                culprit = (i, f)
                break
            if v == "inconclusive":
                break
        if culprit is None:
            res.detail = f"only {found} distinct solutions; the failing subtask could not be isolated in time"
            return res
        i, f = culprit
        if i == -1:
            what = (f"the task goal can be reached within H={H} steps from only {f} distinct initial states/tasks "
                    f"(of {self.N} required) even ignoring the subtasks: raise the horizon")
            res.detail = what
            res.debug_prompt = cx.debug_prompt("maximal_reward", None, None, {"task goal g": self.m.space.goal},
                                               what, None, self.m.space, [], [])
            return res
        # a trajectory that reaches the goal, keeps psi_0..psi_{i-1} persistent, and shows psi_i regress
        regress = z3.Or([z3.And(self.psi[i][t], z3.Not(self.psi[i][t + 1])) for t in range(H - 1)])
        v, _, mdl = self._exists_n(z3.And(goal, self._persist(range(i)), regress), left(), n=1)
        what = (f"psi_{i} is the first subtask that does not persist: only {f} distinct initial states/tasks "
                f"(of {self.N} required) have a trajectory that reaches the goal by step {H - 1} while psi_0..psi_{i} "
                f"never switch from true back to false")
        focus = []
        if mdl is not None:
            ev = lambda b: z3.is_true(mdl.eval(b, model_completion=True))  # noqa: E731
            t = next(t for t in range(H - 1) if ev(self.psi[i][t]) and not ev(self.psi[i][t + 1]))
            what += f". Example: psi_{i} is true at step {t} and false at step {t + 1} on the way to the goal"
            focus = [t, t + 1]
            res.counterexample, res.debug_prompt = self._cex("maximal_reward", i, mdl, what, focus,
                                                             self._formulas_text(i, False), [f"psi_{i}"])
        else:
            res.debug_prompt = cx.debug_prompt("maximal_reward", i, self.subtasks[i].name,
                                               self._formulas_text(i, False), what, None, self.m.space, [], [])
        res.detail = what
        return res
