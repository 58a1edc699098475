"""verify_spec: run the paper's five specifications and the mask checks on an MRBT spec and
return a Report.

    from verify import verify_spec, VerifyConfig, Report
    report = verify_spec(spec, VerifyConfig(horizon=25, n_distinct=10, timeout_s=60.0,
                                            inconclusive="reject"), checks=None)

`spec` is a `mrbt_jax.spec.Spec` (or anything `load_spec` accepts: a path or a mapping).
`checks` = None runs everything the (possibly partial) spec allows; otherwise a list of
(spec_name, subtask_index | None), subtask indices 0-based into spec.subtasks.
"""

from __future__ import annotations

import dataclasses
import datetime
import json
import time
from pathlib import Path
from typing import Callable, Iterable, Mapping, Sequence

from mrbt_jax.logic import ir, parse_formula
from mrbt_jax.schema import TaskSpace, get_task_space
from verify import fetch_model as fm
from verify import fetch_progress
from verify import minigrid_model as mm
from verify.properties import MASK_SPECS, SPEC_NAMES, Checker, CheckResult, SubtaskFormulas

INCONCLUSIVE_POLICIES = ("reject", "accept")
NOT_VERIFIED_ACCEPTED = "not verified (inconclusive accepted)"


@dataclasses.dataclass(frozen=True)
class VerifyConfig:
    horizon: int = 25
    n_distinct: int = 10
    timeout_s: float = 60.0  # per specification check
    inconclusive: str = "reject"  # reject: inconclusive = not passed | accept (the paper's policy: passes, but
    #                              the report says "not verified (inconclusive accepted)")
    distinct: str = "initial"  # what N distinct solutions differ in: initial | trajectory
    induction: bool = True  # try one-step induction before bounded search for universal specs
    symmetry: str = "auto"  # auto: fix LockedRoom's colouring when no formula names a colour | off
    seed: int = 0
    trap_seeds: int = 4  # mask_traps: the explicit-state search from reset seeds 0..trap_seeds-1 (0: not run)
    trap_max_states: int = 200_000  # mask_traps: states per search before it stops (inconclusive)

    def __post_init__(self):
        if self.inconclusive not in INCONCLUSIVE_POLICIES:
            raise ValueError(f"inconclusive must be one of {INCONCLUSIVE_POLICIES}, got {self.inconclusive!r}")
        if self.distinct not in ("initial", "trajectory"):
            raise ValueError(f"distinct must be 'initial' or 'trajectory', got {self.distinct!r}")
        if self.symmetry not in ("auto", "off"):
            raise ValueError(f"symmetry must be 'auto' or 'off', got {self.symmetry!r}")
        if self.horizon < 2:
            raise ValueError("horizon must be >= 2")
        if self.n_distinct < 1:
            raise ValueError("n_distinct must be >= 1")
        if not self.timeout_s > 0:
            raise ValueError("timeout_s must be > 0")
        if self.trap_seeds < 0:
            raise ValueError("trap_seeds must be >= 0")
        if self.trap_max_states < 1:
            raise ValueError("trap_max_states must be >= 1")


@dataclasses.dataclass
class Report:
    task_space: str
    config: VerifyConfig
    results: list[CheckResult]
    subtasks: list[dict]  # name, completion, proximity (formula text)
    total_seconds: float = 0.0
    created: str = ""
    model: dict = dataclasses.field(default_factory=dict)  # what the symbolic model assumed
    warnings: list[str] = dataclasses.field(default_factory=list)

    @property
    def passed(self) -> bool:
        ok = ("pass", "inconclusive") if self.config.inconclusive == "accept" else ("pass",)
        return all(r.verdict in ok for r in self.results)

    @property
    def verified(self) -> bool:
        """Every check passed (no inconclusive verdict, whatever the policy)."""
        return all(r.verdict == "pass" for r in self.results)

    @property
    def inconclusive(self) -> list[CheckResult]:
        return [r for r in self.results if r.verdict == "inconclusive"]

    @property
    def status(self) -> str:
        """verified | failed (a check failed) | inconclusive (rejected) | not verified (inconclusive accepted)."""
        if any(r.verdict == "fail" for r in self.results):
            return "failed"
        if self.verified:
            return "verified"
        return NOT_VERIFIED_ACCEPTED if self.config.inconclusive == "accept" else "inconclusive"

    @property
    def failures(self) -> list[CheckResult]:
        return [r for r in self.results if r.verdict == "fail"]

    def to_dict(self) -> dict:
        return {"format": "mrbt-verification/1", "task_space": self.task_space,
                "config": dataclasses.asdict(self.config), "passed": self.passed,
                "verified": self.verified, "status": self.status,
                "total_seconds": self.total_seconds, "created": self.created, "subtasks": self.subtasks,
                "model": self.model, "warnings": self.warnings, "results": [r.to_dict() for r in self.results]}

    def to_json(self, indent: int | None = 1) -> str:
        return json.dumps(self.to_dict(), indent=indent)

    @classmethod
    def from_json(cls, data: str | bytes | Mapping) -> "Report":
        d = json.loads(data) if isinstance(data, (str, bytes)) else dict(data)
        if d.get("format") != "mrbt-verification/1":
            raise ValueError(f"not a verification report (format {d.get('format')!r})")
        return cls(task_space=d["task_space"], config=VerifyConfig(**d["config"]),
                   results=[CheckResult.from_dict(r) for r in d["results"]], subtasks=d["subtasks"],
                   total_seconds=d["total_seconds"], created=d["created"], model=d.get("model", {}),
                   warnings=d.get("warnings", []))

    def table(self) -> str:
        rows = [("spec", "subtask", "verdict", "seconds", "detail")]
        for r in self.results:
            sub = "all" if r.subtask is None else f"{r.subtask} {self.subtasks[r.subtask]['name']}"
            rows.append((r.spec, sub, r.verdict, f"{r.seconds:.2f}", r.detail[:70]))
        widths = [max(len(x[i]) for x in rows) for i in range(4)]
        out = []
        for k, row in enumerate(rows):
            out.append("  ".join(c.ljust(w) for c, w in zip(row[:4], widths)) + "  " + row[4])
            if k == 0:
                out.append("-" * (sum(widths) + 8 + 6))
        verdict = {"verified": "PASSED (verified)", "failed": "FAILED", "inconclusive": "FAILED (inconclusive)",
                   NOT_VERIFIED_ACCEPTED: "PASSED, " + NOT_VERIFIED_ACCEPTED}[self.status]
        out.append(f"{verdict} ({self.task_space}, H={self.config.horizon}, N={self.config.n_distinct}, "
                   f"timeout {self.config.timeout_s:g} s, inconclusive={self.config.inconclusive}) "
                   f"in {self.total_seconds:.1f} s")
        return "\n".join(out)


# -- spec plumbing --------------------------------------------------------------------------

def _resolve_spec(spec):
    if hasattr(spec, "subtasks") and hasattr(spec, "task_space"):
        return spec
    from mrbt_jax.spec import load_spec  # the lead's loader (validates formulas and masks)

    return load_spec(spec)


def _formula(x, space: TaskSpace) -> ir.Formula | None:
    if x is None:
        return None
    if isinstance(x, ir.Formula):
        return x
    if isinstance(x, str):
        return parse_formula(x, space)
    raise TypeError(f"expected formula text or a parsed Formula, got {type(x).__name__}")


def subtask_formulas(spec) -> tuple[TaskSpace, list[SubtaskFormulas]]:
    space = spec.task_space if isinstance(spec.task_space, TaskSpace) else get_task_space(spec.task_space)
    subs = []
    for i, st in enumerate(spec.subtasks):
        comp = _formula(getattr(st, "completion", None), space)
        if comp is None:
            raise ValueError(f"subtasks[{i}] has no completion formula: nothing can be verified for it")
        masks = []
        for field in ("navigate_mask", "interact_mask"):
            names = getattr(st, field, None)
            masks.append(None if names is None else tuple(space.action_index(a) for a in names))
        subs.append(SubtaskFormulas(getattr(st, "name", f"subtask {i}"), comp,
                                    _formula(getattr(st, "proximity", None), space), *masks))
    return space, subs


def has_masks(subs: Sequence[SubtaskFormulas]) -> bool:
    return bool(subs) and all(s.proximity is not None and s.navigate_mask is not None and s.interact_mask is not None
                              for s in subs)


#: the universal mask check: explicit-state search of the MiniGrid env under the compiled tree
TRAP_SPEC = "mask_traps"
#: the universal check of the navigation masks on Fetch (verify/fetch_progress.py), per subtask
PROGRESS_SPEC = fetch_progress.SPEC
CHECK_NAMES = (*SPEC_NAMES, TRAP_SPEC, PROGRESS_SPEC)


def explicit_env(task_space: str):
    """The JAX env that the trap search steps for a MiniGrid task space (deterministic dynamics),
    None where there is none (Fetch: continuous states)."""
    size = mm.doorkey_size(task_space)
    if size is not None:
        from envs.minigrid.doorkey import DoorKey

        return DoorKey(size=size)
    if task_space in ("lockedroom", "dronesupplier"):
        import envs

        return envs.make(task_space)
    return None


def default_checks(subs: Sequence[SubtaskFormulas], space: TaskSpace | None = None,
                   config: VerifyConfig | None = None) -> list[tuple[str, int | None]]:
    """The paper's five for what the spec has, then the mask checks when every subtask has its masks
    (mask liveness per subtask, subtask order; for MiniGrid task spaces with config.trap_seeds > 0
    the trap search, for Fetch the navigation masks' progress per subtask)."""
    out: list[tuple[str, int | None]] = []
    for i, st in enumerate(subs):
        out += [("completion_correctness", i), ("completion_nontriviality", i)]
        if st.proximity is not None:
            out += [("proximity_correctness", i), ("proximity_nontriviality", i)]
    out.append(("maximal_reward", None))
    if has_masks(subs):
        out += [("mask_liveness", i) for i in range(len(subs))] + [("subtask_order", None)]
        traps = (config or VerifyConfig()).trap_seeds > 0
        if traps and space is not None and (space.name in mm.MODELS or mm.doorkey_size(space.name) is not None):
            out.append((TRAP_SPEC, None))
        if space is not None and fetch_progress.applicable(space, subs):
            out += [(PROGRESS_SPEC, i) for i in range(len(subs))]
    return out


def trap_check(spec, space: TaskSpace, subs: Sequence[SubtaskFormulas], config: VerifyConfig) -> CheckResult:
    """mask_traps: from every state that a mask-obeying agent reaches from reset seeds
    0..trap_seeds-1 of the training env, the masks still let it reach the goal (verify/stochastic_search.py,
    deterministic dynamics). Universal over those states, where mask liveness is existential."""
    from envs.minigrid.schema import OBJECT_TYPES
    from verify import counterexample as cx
    from verify.stochastic_search import TrapSearch

    DIRECTIONS = ("east", "south", "west", "north")  # agent_dir 0..3 (envs.minigrid.constants.DIR_TO_VEC)

    t0 = time.perf_counter()
    res = CheckResult(TRAP_SPEC, None, "pass", 0.0)
    env = explicit_env(space.name)
    if env is None:
        raise ValueError(f"{TRAP_SPEC} needs a MiniGrid task space; {space.name!r} has no explicit-state env")
    if not has_masks(subs):
        raise ValueError(f"{TRAP_SPEC} needs the proximity formula and both masks of every subtask")
    if config.trap_seeds < 1:
        raise ValueError(f"{TRAP_SPEC} needs trap_seeds >= 1")
    searcher = TrapSearch(env, spec, "mrbt", max_states=config.trap_max_states, keep=3)
    deadline = t0 + config.timeout_s
    states = 0
    for seed in range(config.trap_seeds):
        found = searcher.run(seed, deadline=deadline)
        states += found.reachable
        if not found.complete:
            over_time = time.perf_counter() > deadline
            res.verdict = "inconclusive"
            res.reason = (f"timeout after {time.perf_counter() - t0:.1f} s (limit timeout_s)" if over_time else
                          f"the search from reset seed {seed} passed {config.trap_max_states} states "
                          "(limit trap_max_states)")
            res.detail = f"search incomplete from reset seed {seed}: {res.reason}"
            break
        if found.num_traps:
            trap = found.traps[0]
            i = trap["ticked"]
            res.verdict, res.subtask = "fail", i
            carried = "nothing" if trap["carrying_type"] <= 1 else OBJECT_TYPES[trap["carrying_type"]]
            names = space.actions
            what = (f"from the reset state of seed {seed}, {found.num_traps} of the {found.reachable} states that "
                    f"an agent reaches by taking only the actions the MRBT allows are traps: from them no "
                    f"mask-obeying path reaches the task goal. First trap: agent at {tuple(trap['agent_pos'])} "
                    f"facing {DIRECTIONS[trap['agent_dir']]}, carrying {carried}, "
                    + (f"subtask {i} ({subs[i].name!r}) ticked" if i is not None else "every subtask complete")
                    + f", allowed actions [{', '.join(trap['allowed'])}]")
            res.detail = what
            res.counterexample = {"seed": seed, "reachable": found.reachable, "num_traps": found.num_traps,
                                  "traps": found.traps}
            formulas = {"task goal g": space.goal}
            if i is not None:
                st = subs[i]
                formulas.update({f"psi_{i}": st.completion.source, f"phi_{i}": st.proximity.source,
                                 f"navigate_mask eta^{{{i},1}}": "[" + ", ".join(names[a] for a in st.navigate_mask)
                                 + "]",
                                 f"interact_mask eta^{{{i},2}}": "[" + ", ".join(names[a] for a in st.interact_mask)
                                 + "]"})
            res.debug_prompt = cx.debug_prompt(TRAP_SPEC, i, None if i is None else subs[i].name, formulas, what,
                                               None, space, [], [])
            break
    if res.verdict == "pass":
        res.detail = (f"no trap among the {states} states reachable under the masks from reset seeds "
                      f"0..{config.trap_seeds - 1}")
    res.seconds = round(time.perf_counter() - t0, 3)
    return res


def _names_a_colour(subs: Sequence[SubtaskFormulas], space: TaskSpace) -> bool:
    def walk(e: ir.Expr) -> bool:
        if isinstance(e, ir.Const) and e.type.kind == "enum" and e.type.domain == "color":
            return True
        return any(walk(c) for c in ir.children(e))

    fs = [s.completion for s in subs] + [s.proximity for s in subs if s.proximity is not None]
    fs.append(parse_formula(space.goal, space))
    return any(walk(f.expr) for f in fs)


def build_models(space: TaskSpace, subs: Sequence[SubtaskFormulas], config: VerifyConfig):
    """(bounded model, one-step model or None, notes) for a task space."""
    if space.name in fm.MODELS:
        bmc = fm.make_model(space.name, horizon=config.horizon)
        step = fm.make_model(space.name, horizon=2, free_start=True) if config.induction else None
        return bmc, step, ["Fetch: over-approximating abstraction of the MuJoCo dynamics (verify/fetch_model.py); "
                            "existential specs and first counterexample searches use its nominal sub-model"]
    if not mm.has_model(space.name):
        raise NotImplementedError(f"no symbolic model for task space {space.name!r} yet "
                                  f"(models: {', '.join([*mm.MODELS, *fm.MODELS])}, doorkey-<n>x<n>)")
    kw = {}
    notes = []
    if space.name == "lockedroom" and config.symmetry == "auto" and not _names_a_colour(subs, space):
        kw["fix_colors"] = True
        notes.append("colour symmetry: no formula names a colour constant, so room r's door has colour r "
                     "without loss of generality")
    bmc = mm.make_model(space.name, horizon=config.horizon, **kw)
    step = mm.make_model(space.name, horizon=2, free_start=True, **kw) if config.induction else None
    return bmc, step, notes


def model_facts(m) -> dict:
    if hasattr(m, "facts"):
        return m.facts()
    return {"family": "minigrid", "task_space": m.space.name, "size": m.size, "horizon": m.H,
            "dynamics": "Farama minigrid 3.x step rules, deterministic (no stochastic key drops); "
                        "an episode freezes once the task goal holds",
            "reset": (type(m).__doc__ or "").strip()}


def verify_spec(spec, config: VerifyConfig | None = None, checks: Iterable[tuple[str, int | None]] | None = None,
                progress: Callable[[int, int, CheckResult], None] | None = None) -> Report:
    config = config or VerifyConfig()
    spec = _resolve_spec(spec)
    space, subs = subtask_formulas(spec)
    checks = default_checks(subs, space, config) if checks is None else [(str(a), b) for a, b in checks]
    for name, idx in checks:
        if name not in CHECK_NAMES:
            raise ValueError(f"unknown specification {name!r}; known: {', '.join(CHECK_NAMES)}")
        if name == TRAP_SPEC and idx is not None:
            raise ValueError(f"{TRAP_SPEC} is one check of the whole tree; give it without a subtask index")
        if name == PROGRESS_SPEC:
            if idx is None or not 0 <= idx < len(subs):
                raise ValueError(f"{PROGRESS_SPEC} is checked per subtask: give a subtask index in "
                                 f"0..{len(subs) - 1}, got {idx}")
            if not fetch_progress.applicable(space, subs):
                raise ValueError(f"{PROGRESS_SPEC} needs a Fetch task space, and proximity formulas and "
                                 "navigation masks of every subtask made of float comparisons, and, or")
    t0 = time.monotonic()
    bmc, step, notes = build_models(space, subs, config)
    checker = Checker(bmc, subs, n_distinct=config.n_distinct, distinct=config.distinct, seed=config.seed,
                      step_model=step)
    checker.reuse_mask_witnesses = any(name in MASK_SPECS for name, _ in checks)
    results = []
    for k, (name, idx) in enumerate(checks):
        if name == TRAP_SPEC:
            r = trap_check(spec, space, subs, config)
        elif name == PROGRESS_SPEC:
            r = fetch_progress.check_subtask(space, subs, idx, config.timeout_s)
        else:
            r = checker.run(name, idx, config.timeout_s)
        results.append(r)
        if progress is not None:
            progress(k + 1, len(checks), r)
    warnings = list(notes)
    for r in results:
        if r.verdict == "inconclusive":
            sub = "" if r.subtask is None else f" subtask {r.subtask}"
            policy = ("accepted: the spec is NOT verified" if config.inconclusive == "accept"
                      else "rejected (inconclusive=reject)")
            warnings.append(f"{r.spec}{sub}: inconclusive ({r.reason or r.detail}), {policy}")
    return Report(task_space=space.name, config=config, results=results,
                  subtasks=[{"name": s.name, "completion": s.completion.source,
                             "proximity": s.proximity.source if s.proximity is not None else None} for s in subs],
                  total_seconds=round(time.monotonic() - t0, 3),
                  created=datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
                  model=model_facts(bmc), warnings=warnings)


def load_report(path: str | Path) -> Report:
    return Report.from_json(Path(path).read_text())
