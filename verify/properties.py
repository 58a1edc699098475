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
(inside push/pop), so the N solver calls are N different queries; search hints (assumptions that
narrow a query, never widen it) are tried before each, so they change which solutions are found,
not how many exist.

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
              "proximity_nontriviality", "maximal_reward", "mask_liveness", "subtask_order")
#: the checks of the masks (beyond the paper's five): they need both masks of every subtask
MASK_SPECS = ("mask_liveness", "subtask_order")


@dataclasses.dataclass(frozen=True)
class SubtaskFormulas:
    name: str
    completion: ir.Formula
    proximity: ir.Formula | None = None
    navigate_mask: tuple[int, ...] | None = None  # eta^{i,1}: allowed action indices while phi is false
    interact_mask: tuple[int, ...] | None = None  # eta^{i,2}: allowed action indices while phi is true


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
    reason: str = ""  # why an inconclusive verdict is inconclusive (timeout after how long, or Z3's reason)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "CheckResult":
        return cls(**d)


_TIMEOUT_REASONS = ("timeout", "canceled", "cancelled", "interrupted", "max. resource limit exceeded")


def inconclusive_reason(z3_reason: str | None, seconds: float, timeout_s: float) -> str:
    """One line saying why a check is inconclusive: the solver ran out of time (after how long), or
    it gave up for its own reason (e.g. on a mixed integer/real problem) long before the limit."""
    r = (z3_reason or "").strip().splitlines()[0].strip() if (z3_reason or "").strip() else ""
    r = r.lstrip("(").strip()
    if len(r) > 120:
        r = r[:117] + "..."
    if not r or r.lower() in _TIMEOUT_REASONS or seconds >= 0.95 * timeout_s:
        return f"solver timeout after {seconds:.1f} s (limit {timeout_s:g} s)"
    return f"Z3 gave up after {seconds:.2f} s (limit {timeout_s:g} s): {r}"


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
        self.has_masks = bool(self.subtasks) and all(
            st.proximity is not None and st.navigate_mask is not None and st.interact_mask is not None
            for st in self.subtasks)
        self._masked_cache: list | None = None
        #: maximal_reward first looks for mask-obeying solutions (set when the mask checks run too: one
        #: query then answers maximal_reward, subtask_order and mask_liveness on a spec that passes)
        self.reuse_mask_witnesses = False
        self._order_cache: tuple | None = None  # (verdict, found, witnesses) of the subtask_order query
        self._combined_cache: tuple | None = None  # the same for masked + goal + non-regressive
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
    def _check(self, deadline: float, solver=None, *assumptions):
        solver = self.solver if solver is None else solver
        left_ms = int(max(1.0, (deadline - time.monotonic()) * 1000))
        solver.set("timeout", left_ms)
        r = solver.check(*assumptions)
        if r == z3.unknown:
            self._note_unknown(solver)
        return r

    def _note_unknown(self, solver) -> None:
        """Keep Z3's own reason for the last `unknown` (e.g. "timeout", "canceled", or giving up on
        a theory: "smt tactic failed to show goal to be sat/unsat", "incomplete quantifiers")."""
        try:
            self._unknown_reason = str(solver.reason_unknown()) or "unknown"
        except z3.Z3Exception:
            self._unknown_reason = "unknown"

    _unknown_reason: str | None = None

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

    def _exists_n(self, prop, timeout_s: float, n: int | None = None, models: list | None = None,
                  blocked: Sequence = (), prefer: Sequence = ()):
        """(verdict, solutions found, first model) for an exists-N-distinct spec.

        Models with a nominal sub-model (`existential_constraints`, Fetch) answer existential specs
        on it, in a fresh solver per query (no push, so Z3 preprocesses the equalities away): each of
        its witnesses is a trajectory of the full model. When the nominal model runs out of
        solutions, the search continues on the full model (same blocking clauses), so "fail" is a
        verdict about the full model. Such models may
        also give `existential_hints`: constraint lists tried first as assumptions (simple witnesses,
        e.g. "never close"; `existential_plans`, scripted witnesses that fix every decision, are
        among them and tried together with `prefer` before it), each
        dropped once unsatisfiable, and after each solution its action
        sequence is tried first from another initial state (linear arithmetic only, near instant); a
        solution under a hint is a solution of the query.
        MiniGrid models have neither and use the shared unrolling inside push/pop; they give
        `neighbour_hints(model)` instead: after each solution, assumption literals for the same
        plan one step later and for the same layout, each tried with a fifth of the remaining
        budget before the unrestricted query (dropped once unsatisfiable, replaced after the next
        solution), so a solution rarely needs a new plan searched from scratch.
        `prefer`: extra constraints (a list of Bool) tried first under one assumption with half
        of the remaining budget and dropped for good once that fails: solutions the caller can reuse
        for more checks when they exist, never a condition of the verdict."""
        n = self.N if n is None else n
        deadline = time.monotonic() + timeout_s
        found, first = 0, None
        # the model's search hints, each a tuple of assumption literals tried together before the
        # unrestricted query, and dropped once unsatisfiable
        hints: list[tuple] = []
        blocks = []  # blocking clauses of the solutions found
        if self._ex_base is not None:
            solver, pushed = z3.Solver(), False
            solver.add(self._ex_base)
            plans = []  # with a preference, these are tried with it first (below)
            if prefer:
                for k, h in enumerate(getattr(self.m, "existential_plans", list)()):
                    lit = z3.Bool(f"plan_{k}")
                    solver.add(z3.Implies(lit, z3.And(h)))
                    plans.append(lit)
            for k, h in enumerate(getattr(self.m, "existential_hints", list)()):
                lit = z3.Bool(f"hint_{k}")
                solver.add(z3.Implies(lit, z3.And(h)))
                hints.append((lit,))
        else:
            solver, pushed, plans = self.solver, True, []
            solver.push()
        blocks.extend(blocked)  # solutions found elsewhere, already counted by the caller
        try:
            solver.add(prop, *blocks)
            if prefer:
                pref = z3.Bool("prefer")
                solver.add(z3.Implies(pref, z3.And(list(prefer))))
                # a scripted plan fixes every decision, so each try is a propagation, not a search:
                # first the plans that also meet the preference, then the preference searched for
                hints = [(p, pref) for p in plans] + [(pref,)] + hints
            while found < n:
                r = None
                for lits in list(hints):
                    # a neighbour hint or plan gets a fifth of what is left and the preference half: a hard
                    # query under either must not eat the budget of the query that decides the verdict
                    name = str(lits[0])
                    share = 0.2 if name.startswith(("near_", "plan_")) else 0.5 if name == "prefer" else 1.0
                    cap = time.monotonic() + share * max(0.0, deadline - time.monotonic())
                    r = self._check(cap, solver, *lits)
                    if r == z3.sat:
                        break
                    if r == z3.unsat or name == "prefer":
                        hints.remove(lits)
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
                    if models is not None:
                        models.append(mdl)
                    blocks.append(self._blocking(mdl))
                    solver.add(blocks[-1])
                    near = []  # next, the same layout first (MiniGridModel.neighbour_hints)
                    for j, h in enumerate(getattr(self.m, "neighbour_hints", lambda _m: [])(mdl)):
                        lit = z3.Bool(f"near_{found}_{j}")
                        solver.add(z3.Implies(lit, z3.And(h)))
                        near.append((lit,))
                    hints = near + [h for h in hints if not str(h[0]).startswith("near_")]
                    if not pushed:  # next, try this plan from another initial state
                        lit = z3.Bool(f"replan_{found}")
                        solver.add(z3.Implies(lit, z3.And([a == mdl.eval(a, model_completion=True)
                                                           for a in self.m.actions])))
                        hints = [(lit,)] + [h for h in hints if not str(h[0]).startswith("replan_")]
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
        if spec in MASK_SPECS and not self.has_masks:
            raise ValueError(f"{spec} needs the proximity formula and both masks of every subtask")
        if spec in ("maximal_reward", "subtask_order"):
            if subtask is not None:
                raise ValueError(f"{spec} is checked over all subtasks at once: subtask must be None")
        else:
            if subtask is None or not 0 <= subtask < len(self.subtasks):
                raise ValueError(f"{spec} needs a subtask index in 0..{len(self.subtasks) - 1}, got {subtask!r}")
            if spec.startswith("proximity") and self.phi[subtask] is None:
                raise ValueError(f"subtask {subtask} has no proximity formula: {spec} cannot be checked")
        t0 = time.monotonic()
        self._unknown_reason = None
        if self.step is not None:
            self.step._unknown_reason = None
        res = getattr(self, "_" + spec)(subtask, timeout_s)
        res.seconds = round(time.monotonic() - t0, 3)
        if res.verdict == "inconclusive":
            res.reason = inconclusive_reason(self._unknown_reason, res.seconds, timeout_s)
            res.detail = (res.detail + "; " if res.detail else "") + res.reason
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
        reused = []
        if self.has_masks and self.reuse_mask_witnesses:  # mask-obeying solutions first: they answer the mask checks
            reused = self._combined_solutions(timeout_s / 2)[2][: self.N]
        res = self._top_up(reused, z3.And(goal, self._persist(range(k))), max(0.1, deadline - time.monotonic()),
                           "maximal_reward", None, "mask-obeying")
        if res.verdict != "fail":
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
            res.detail = f"only {res.solutions} distinct solutions; the failing subtask could not be isolated in time"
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

    # -- the masks (checks beyond the paper's five) ---------------------------------------------
    def ticked(self, i: int, t: int):
        """Subtask i is the one the MRBT ticks at step t: psi_0..psi_{i-1} hold, psi_i does not."""
        return z3.And([self.psi[j][t] for j in range(i)] + [z3.Not(self.psi[i][t])])

    def _allowed(self, a, actions):
        return z3.Or([a == z3.BitVecVal(k, a.size()) for k in actions]) if actions else z3.BoolVal(False)

    def masked(self) -> list:
        """Every action obeys the mask the MRBT emits at its step (until the goal ends the episode):
        the ticked subtask's navigation mask while its phi is false, its interaction mask while phi
        is true, every action once all psi hold (the last condition leaf is ticked)."""
        if self._masked_cache is None:
            k, out = len(self.subtasks), []
            for t in range(self.m.H - 1):
                a = self.m.actions[t]
                by_subtask = [z3.And(self.ticked(i, t), z3.If(self.phi[i][t],
                                                              self._allowed(a, self.subtasks[i].interact_mask),
                                                              self._allowed(a, self.subtasks[i].navigate_mask)))
                              for i in range(k)]
                all_done = z3.And([self.psi[j][t] for j in range(k)])
                out.append(z3.Or([self.m.goal_at[t], all_done] + by_subtask))
            self._masked_cache = out
        return self._masked_cache

    def _mask_text(self, i: int) -> dict:
        names = self.m.space.actions
        st = self.subtasks[i]
        out = self._formulas_text(i)
        out[f"navigate_mask eta^{{{i},1}}"] = "[" + ", ".join(names[a] for a in st.navigate_mask) + "]"
        out[f"interact_mask eta^{{{i},2}}"] = "[" + ", ".join(names[a] for a in st.interact_mask) + "]"
        return out

    def _mask_labels(self, i: int | None) -> dict:
        labels = self._labels()
        for j in range(len(self.subtasks)) if i is None else [i]:
            labels[f"ticked_{j}"] = [self.ticked(j, t) for t in range(self.m.H)]
        return labels

    def _mask_cex(self, spec, i, mdl, what, focus, formulas, label_names, tick_of):
        traj = cx.decode_trajectory(self.m, mdl, self._mask_labels(tick_of))
        pool = [st.completion for st in self.subtasks] + [st.proximity for st in self.subtasks]
        prompt = cx.debug_prompt(spec, i, None if i is None else self.subtasks[i].name, formulas, what, traj,
                                 self.m.space, self._preds_of(pool), label_names, focus)
        traj["violation"] = {"steps": list(focus), "what": what}
        return traj, prompt

    def _first_step(self, mdl, terms) -> int | None:
        ev = lambda b: z3.is_true(mdl.eval(b, model_completion=True))  # noqa: E731
        return next((t for t, b in enumerate(terms) if ev(b)), None)

    def _combined_solutions(self, timeout_s: float):
        """Witnesses of exists N distinct: mask-obeying, goal-reaching, non-regressive trajectories,
        computed once per Checker. Each is a solution of maximal_reward, of subtask_order and, when
        subtask i completes on it while ticked, of mask_liveness(i): on a spec that passes, this one
        query answers all of them (the masked search is no slower than maximal reward's own)."""
        if self._combined_cache is None or (self._combined_cache[0] == "inconclusive"
                                             and self._combined_cache[1] < self.N):
            models: list = []
            H, k = self.m.H, len(self.subtasks)
            # Fetch (a nominal sub-model): its first witnesses need not complete the last psi while
            # ticked, and preferring ones that do lets this query answer every mask_liveness(i)
            # (PickAndPlace: 31 s in all instead of 46 s). MiniGrid's witnesses already do, and the
            # preference there only slows the search (LockedRoom maximal reward 3.4 s -> 18 s).
            prefer = [self._completes_ticked(i) for i in range(k)] if self._ex_base is not None else []
            v, found, _ = self._exists_n(z3.And(self.masked() + [self.m.goal_at[H - 1], self._persist(range(k))]),
                                         timeout_s, models=models, prefer=prefer)
            self._combined_cache = (v, found, models)
        return self._combined_cache

    def _order_solutions(self, timeout_s: float):
        """(verdict, found, witnesses) of exists N distinct mask-obeying goal-reaching trajectories,
        computed once per Checker: subtask_order's query, whose witnesses also count for mask liveness."""
        if self._order_cache is None or self._order_cache[0] == "inconclusive":
            deadline = time.monotonic() + timeout_s
            _, _, reused = self._combined_solutions(timeout_s / 2)
            models = list(reused[: self.N])
            v, found = "pass", len(models)
            if found < self.N:
                v, more, _ = self._exists_n(z3.And(self.masked() + [self.m.goal_at[self.m.H - 1]]),
                                            max(0.1, deadline - time.monotonic()), n=self.N - found, models=models,
                                            blocked=[self._blocking(w) for w in models])
                found += more
            self._order_cache = (v, found, models)
        return self._order_cache

    def _completes_ticked(self, i: int):
        H = self.m.H
        return z3.Or([z3.And(self.ticked(i, t), z3.Not(self.m.goal_at[t]), self.psi[i][t + 1]) for t in range(H - 1)])

    def _top_up(self, reused: list, prop, timeout_s: float, spec: str, i: int | None, reused_are: str) -> CheckResult:
        """N distinct solutions of `prop`, counting `reused` (solutions already found by another
        query) first and searching only for the rest, blocked from repeating them."""
        verdict, found = "pass", len(reused)
        if found < self.N:
            verdict, more, _ = self._exists_n(prop, timeout_s, n=self.N - found,
                                              blocked=[self._blocking(w) for w in reused])
            found += more
        res = CheckResult(spec, i, verdict, 0.0, solutions=found)
        if verdict != "fail":
            res.detail = f"{found} distinct solutions" + (f" ({len(reused)} of them {reused_are})" if reused else "")
        return res

    def _mask_liveness(self, i, timeout_s):
        """exists N distinct: a mask-obeying trajectory on which subtask i is ticked at some step t
        (before the goal) and psi_i holds at t+1. On failure, why: never ticked (an earlier subtask
        blocks it), the navigation mask never reaches phi_i while it is ticked, or the interaction
        mask never completes psi_i from phi_i within the horizon."""
        H = self.m.H
        deadline = time.monotonic() + timeout_s
        left = lambda: max(0.1, deadline - time.monotonic())  # noqa: E731
        live = [self.ticked(i, t) for t in range(H)]
        done = self._completes_ticked(i)
        # the subtask_order witnesses (mask-obeying, goal-reaching) on which subtask i completes while ticked
        # count first: in the usual case they are all N solutions and no further query runs
        _, _, witnesses = self._order_solutions(timeout_s / 2)
        reused = [w for w in witnesses if z3.is_true(w.eval(done, model_completion=True))][: self.N]
        res = self._top_up(reused, z3.And(self.masked() + [done]), left(), "mask_liveness", i,
                           "witnesses of subtask_order")
        if res.verdict != "fail":
            return res
        found = res.solutions
        st, names = self.subtasks[i], self.m.space.actions
        nav = ", ".join(names[a] for a in st.navigate_mask)
        act = ", ".join(names[a] for a in st.interact_mask)
        few = (f"only {found} distinct initial states/tasks (of {self.N} required) have" if found
               else "no initial state/task has")
        if found:
            res.detail = (f"{few} a mask-obeying trajectory that completes psi_{i} within H={H} steps (subtask {i} "
                          f"is ticked and completed under its masks only from those)")
            res.debug_prompt = cx.debug_prompt("mask_liveness", i, st.name, self._mask_text(i), res.detail, None,
                                               self.m.space, [], [])
            return res
        ticked_at = [z3.And(live[t], z3.Not(self.m.goal_at[t])) for t in range(H)]
        v1, _, m1 = self._exists_n(z3.And(self.masked() + [z3.Or(ticked_at)]), left(), n=1)
        if v1 == "fail":
            what = (f"{few} a mask-obeying trajectory that completes psi_{i}: subtask {i} is never even ticked "
                    f"within H={H} steps (an earlier subtask cannot be completed under its masks, or is undone; "
                    f"see subtask_order and the earlier subtasks' mask_liveness)")
            res.detail = what
            res.debug_prompt = cx.debug_prompt("mask_liveness", i, st.name, self._mask_text(i), what, None,
                                               self.m.space, [], [])
            return res
        near = [z3.And(ticked_at[t], self.phi[i][t]) for t in range(H)]
        v2, _, m2 = self._exists_n(z3.And(self.masked() + [z3.Or(near)]), left(), n=1)
        if v2 == "fail" and m1 is not None:
            t0 = self._first_step(m1, ticked_at)
            what = (f"{few} a mask-obeying trajectory that completes psi_{i}: subtask {i} is ticked (e.g. from step "
                    f"{t0} below), but its navigation mask [{nav}] never reaches phi_{i} while it is ticked, within "
                    f"H={H} steps")
            res.counterexample, res.debug_prompt = self._mask_cex(
                "mask_liveness", i, m1, what, [t0], self._mask_text(i), [f"ticked_{i}", f"psi_{i}", f"phi_{i}"], i)
        elif m2 is not None:
            t0 = self._first_step(m2, near)
            what = (f"{few} a mask-obeying trajectory that completes psi_{i}: the navigation mask reaches phi_{i} "
                    f"(e.g. at step {t0} below), but from there the interaction mask [{act}] never makes psi_{i} "
                    f"true within H={H} steps (does it lack the action the subtask needs?)")
            res.counterexample, res.debug_prompt = self._mask_cex(
                "mask_liveness", i, m2, what, [t0], self._mask_text(i), [f"ticked_{i}", f"psi_{i}", f"phi_{i}"], i)
        else:
            what = f"{few} a mask-obeying trajectory that completes psi_{i} within H={H} steps"
            res.debug_prompt = cx.debug_prompt("mask_liveness", i, st.name, self._mask_text(i), what, None,
                                               self.m.space, [], [])
        res.detail = what
        return res

    def _subtask_order(self, _i, timeout_s):
        """exists N distinct: a mask-obeying trajectory that reaches the task goal by step H-1."""
        H, k = self.m.H, len(self.subtasks)
        deadline = time.monotonic() + timeout_s
        left = lambda: max(0.1, deadline - time.monotonic())  # noqa: E731
        verdict, found, _ = self._order_solutions(timeout_s)
        res = CheckResult("subtask_order", None, verdict, 0.0, solutions=found)
        if verdict != "fail":
            res.detail = f"{found} distinct solutions"
            return res
        few = (f"only {found} distinct initial states/tasks (of {self.N} required) have" if found
               else "no initial state/task has")
        # how far the tree gets: the last subtask that a mask-obeying trajectory can tick
        reach, mdl = -1, None
        for i in range(k):
            ticked_at = z3.Or([z3.And(self.ticked(i, t), z3.Not(self.m.goal_at[t])) for t in range(H)])
            v, _, m_i = self._exists_n(z3.And(self.masked() + [ticked_at]), left(), n=1)
            if v != "pass":
                break
            reach, mdl = i, m_i
        formulas = {f"subtask {j}": self.subtasks[j].name for j in range(k)}
        formulas["task goal g"] = self.m.space.goal
        if reach == -1:
            what = f"{few} a mask-obeying trajectory that reaches the task goal within H={H} steps"
            res.detail = what
            res.debug_prompt = cx.debug_prompt("subtask_order", None, None, formulas, what, None, self.m.space, [], [])
            return res
        if reach < k - 1:
            what = (f"{few} a mask-obeying trajectory that reaches the task goal within H={H} steps: the tree never "
                    f"gets past subtask {reach} ({self.subtasks[reach].name!r}), so subtask {reach + 1} "
                    f"({self.subtasks[reach + 1].name!r}) is never ticked; is the order of the subtasks right, and "
                    f"do subtask {reach}'s masks allow completing it?")
        else:
            what = (f"{few} a mask-obeying trajectory that reaches the task goal within H={H} steps, though every "
                    f"subtask is ticked on some trajectory; the last one, {reach} ({self.subtasks[reach].name!r}), "
                    f"does not lead to the goal under its masks")
        t0 = self._first_step(mdl, [z3.And(self.ticked(reach, t), z3.Not(self.m.goal_at[t])) for t in range(H)])
        res.counterexample, res.debug_prompt = self._mask_cex(
            "subtask_order", None, mdl, what, [t0], formulas,
            [f"ticked_{j}" for j in range(k)] + [f"psi_{j}" for j in range(k)], None)
        res.detail = what
        return res
