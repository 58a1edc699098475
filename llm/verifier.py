"""The refinement loop's view of the verifier: a small interface, and its adapter to `verify/`.

The loop asks one question: "does this (possibly partial) spec pass these checks?" and needs the
debug prompt of each failed check. `Verifier.check(spec_dict, checks)` answers it. Tests of the
loop plug in fakes; `Z3Verifier` calls `verify.verify_spec` (its API: docs/verification.md).

Partial specs: while the loop builds a spec, later subtasks do not exist yet and the current one
may only have `completion` (or `completion` and `proximity`). `mrbt_jax.spec` only loads complete
subtasks; `verify.verify_spec` also reads partial ones (anything with task_space and subtasks of
name / completion / proximity), so a partial spec goes to it as a `PartialSpec` and the loop names
only checks that read what exists.
"""

from __future__ import annotations

import dataclasses
import json
from typing import Callable, Protocol

COMPLETION_SPECS = ("completion_correctness", "completion_nontriviality", "maximal_reward")
PROXIMITY_SPECS = ("proximity_correctness", "proximity_nontriviality")
ALL_SPECS = COMPLETION_SPECS + PROXIMITY_SPECS

Check = tuple[str, int | None]


@dataclasses.dataclass(frozen=True)
class CheckOutcome:
    spec: str
    subtask: int | None
    verdict: str  # pass | fail | inconclusive
    seconds: float = 0.0
    debug_prompt: str | None = None
    detail: str = ""  # the verifier's one-line account (e.g. "solver timeout after 60 s")
    images: tuple[str, ...] = ()  # PNG pictures of the counterexample (Z3Verifier with images_dir)

    def to_json(self) -> dict:
        return dataclasses.asdict(self)


@dataclasses.dataclass(frozen=True)
class Verification:
    passed: bool
    outcomes: tuple[CheckOutcome, ...]
    #: the verifier's own JSON report (what is written next to the spec), if it has one
    report: dict | None = None
    #: the inconclusive policy the verdicts were judged under ("reject": inconclusive = failed)
    reject_inconclusive: bool = False

    @property
    def failures(self) -> tuple[CheckOutcome, ...]:
        bad = ("fail", "inconclusive") if self.reject_inconclusive else ("fail",)
        return tuple(o for o in self.outcomes if o.verdict in bad)

    def to_json(self) -> dict:
        return {"passed": self.passed, "reject_inconclusive": self.reject_inconclusive,
                "outcomes": [o.to_json() for o in self.outcomes], "report": self.report}


class Verifier(Protocol):
    #: how the verifier's debug text numbers the first subtask (0: "subtask 0", "psi_0");
    #: check() always takes and returns 0-based subtask indices
    subtask_base: int

    def check(self, spec: dict, checks: list[Check] | None) -> Verification: ...

    def describe(self) -> str: ...


@dataclasses.dataclass(frozen=True)
class PartialSubtask:
    name: str
    completion: str
    proximity: str | None = None


@dataclasses.dataclass(frozen=True)
class PartialSpec:
    """A spec under construction: what `verify.verify_spec` reads (task space, names, formulas)."""

    task_space: str
    subtasks: tuple[PartialSubtask, ...]


def as_verifiable(spec: dict):
    """A complete spec dict loads through `mrbt_jax.spec.load_spec` (full validation); a partial
    one (the loop's spec so far) becomes a PartialSpec, with no placeholder formulas."""
    from mrbt_jax.spec import load_spec

    subs = spec["subtasks"]
    keys = ("completion", "proximity", "navigate_mask", "interact_mask")
    if all(all(s.get(k) is not None for k in keys) for s in subs):
        return load_spec(spec)
    return PartialSpec(spec["task_space"], tuple(PartialSubtask(s["name"], s["completion"], s.get("proximity"))
                                                 for s in subs))


class Z3Verifier:
    """`verify.verify_spec` behind the loop's interface (imported lazily: Z3 models are heavy)."""

    subtask_base = 0  # verify/counterexample.py writes "subtask 0", "psi_0"

    def __init__(self, horizon: int = 25, n_distinct: int = 10, timeout_s: float = 60.0,
                 inconclusive: str = "reject", progress: Callable[[str], None] | None = None,
                 images_dir: str | None = None, **extra):
        """`extra`: further VerifyConfig fields (distinct, induction, symmetry, seed). `images_dir`:
        draw each counterexample there (verify.pictures) and name its PNG in the outcome."""
        from verify import VerifyConfig

        self.images_dir = images_dir
        self._checks_run = 0

        self.config = VerifyConfig(horizon=horizon, n_distinct=n_distinct, timeout_s=float(timeout_s),
                                   inconclusive=inconclusive, **extra)  # validates every setting now
        self.inconclusive = inconclusive
        self._progress = progress

    def describe(self) -> str:
        c = self.config
        return (f"Z3 (verify.verify_spec, horizon {c.horizon}, {c.n_distinct} distinct, timeout "
                f"{c.timeout_s:g}s per check, inconclusive={c.inconclusive})")

    def check(self, spec: dict, checks: list[Check] | None) -> Verification:
        from verify import verify_spec

        def each(k, n, r):
            if self._progress is not None:
                sub = "" if r.subtask is None else f"[{r.subtask + 1}]"  # 1-based, as in the loop's progress
                self._progress(f"check {k}/{n} {r.spec}{sub}: {r.verdict} ({r.seconds:.1f}s)")

        report = verify_spec(as_verifiable(spec), self.config, checks=None if checks is None else list(checks),
                             progress=each)
        self._checks_run += 1
        if self.images_dir is not None and report.failures:
            import pathlib

            from verify.pictures import report_pictures

            # one file stem per verifier call: a later round must not overwrite what an earlier
            # request attached (the transcript keys requests by the image bytes)
            report_pictures(report, pathlib.Path(self.images_dir) / f"check{self._checks_run:03d}")
        outcomes = tuple(
            CheckOutcome(spec=r.spec, subtask=r.subtask, verdict=r.verdict, seconds=float(r.seconds or 0.0),
                         debug_prompt=r.debug_prompt, detail=str(getattr(r, "detail", "") or ""),
                         images=tuple([r.counterexample["pictures"]["png"]]
                                      if r.counterexample and "pictures" in r.counterexample else ()))
            for r in report.results)
        raw = report.to_json()
        if isinstance(raw, str):
            raw = json.loads(raw)
        return Verification(passed=bool(report.passed), outcomes=outcomes, report=raw,
                            reject_inconclusive=self.inconclusive == "reject")
