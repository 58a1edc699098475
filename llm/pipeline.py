"""The generate-verify-refine loop of the paper's automated pipeline, with no human in it.

One chat conversation per run: the system prompt (instructions, MRBT template, formula grammar,
the task space's own schema), then staged requests: the subtask list; per subtask its completion
formula psi_i, its proximity formula phi_i and its two masks. Each reply is parsed and validated
(`llm.replies`); an unusable reply gets a correction request, at most `max_corrections` times per
request. Each formula is verified as soon as it is accepted: psi_i with the completion checks on
the spec built so far, phi_i with the proximity checks. A failed check sends the verifier's debug
prompt (the failing spec, what happened, the counterexample) back to the model, which revises
that formula; after `max_rounds` proposals of one formula the run stops and reports what still
fails. Once every subtask is in, the whole spec is verified once more (all five specifications).

Nothing the model writes is executed: formulas are data for `parse_formula` and the verifier.
"""

from __future__ import annotations

import dataclasses
import datetime
import time
from typing import Callable, Sequence

from llm.client import ChatClient, ChatRequest, LLMError, with_images
from llm.prompts import PromptSet
from llm.replies import ReplyError, parse_formula_reply, parse_masks, parse_subtasks
from llm.verifier import COMPLETION_SPECS, PROXIMITY_SPECS, Check, Verification, Verifier
from mrbt_jax.schema import TaskSpace
from mrbt_jax.spec import FORMAT, MAX_SUBTASKS

NOT_VERIFIED_ACCEPTED = "not verified (inconclusive accepted)"
FIELD_OF_SPEC = {**{s: "completion" for s in COMPLETION_SPECS}, **{s: "proximity" for s in PROXIMITY_SPECS},
                 "mask_liveness": "masks", "mask_traps": "masks",
                 "mask_progress": "masks"}


@dataclasses.dataclass(frozen=True)
class LoopSettings:
    max_subtasks: int = 8
    max_corrections: int = 3  # correction requests per staged request
    max_rounds: int = 5  # verified proposals per formula (and full-spec rounds at the end)
    require_task_vars: bool = True  # no fixed object (GREEN) where task variables name objects
    completion_checks: tuple[str, ...] = COMPLETION_SPECS
    proximity_checks: tuple[str, ...] = PROXIMITY_SPECS
    final_check: bool = True
    temperature: float | None = 0.0
    seed: int | None = 0
    max_tokens: int | None = None
    json_mode: bool = False
    #: attach the failed checks' counterexample pictures to debug requests (multimodal models only)
    images: bool = False
    max_images: int = 4  # per request: each is a few hundred kB of base64

    def __post_init__(self):
        if not 1 <= self.max_subtasks <= MAX_SUBTASKS:
            raise ValueError(f"pipeline.max_subtasks must be in [1, {MAX_SUBTASKS}], got {self.max_subtasks}")
        if self.max_corrections < 0:
            raise ValueError(f"pipeline.max_corrections must be >= 0, got {self.max_corrections}")
        if self.max_rounds < 1:
            raise ValueError(f"pipeline.max_rounds must be >= 1, got {self.max_rounds}")
        if self.max_images < 1:
            raise ValueError(f"llm.max_images must be >= 1, got {self.max_images}")
        # the range the OpenAI API accepts; a server would refuse the first request otherwise
        if self.temperature is not None and not 0 <= self.temperature <= 2:
            raise ValueError(f"pipeline.temperature must be in [0, 2] or null, got {self.temperature}")
        if self.max_tokens is not None and self.max_tokens < 1:
            raise ValueError(f"pipeline.max_tokens must be >= 1 or null, got {self.max_tokens}")
        for name, allowed in (("completion_checks", COMPLETION_SPECS), ("proximity_checks", PROXIMITY_SPECS)):
            bad = [c for c in getattr(self, name) if c not in allowed]
            if bad:
                raise ValueError(f"pipeline.{name}: unknown check(s) {bad}; valid: {list(allowed)}")


@dataclasses.dataclass
class SubtaskDraft:
    name: str
    description: str = ""
    completion: str | None = None
    proximity: str | None = None
    navigate_mask: list[str] | None = None
    interact_mask: list[str] | None = None

    def to_spec(self) -> dict:
        out = {"name": self.name}
        for k in ("completion", "proximity", "navigate_mask", "interact_mask"):
            if getattr(self, k) is not None:
                out[k] = getattr(self, k)
        return out

    @property
    def complete(self) -> bool:
        return None not in (self.completion, self.proximity, self.navigate_mask, self.interact_mask)


@dataclasses.dataclass
class PipelineResult:
    #: verified: every check passed; unverified: complete spec, verification off;
    #: failed: stopped (round or correction limit); error: the client failed (no answer, replay miss)
    status: str
    reason: str
    task_space: str
    subtasks: list[SubtaskDraft]
    models: list[str]
    events: list[dict]
    still_failing: list[dict]
    final_verification: Verification | None
    requests: int
    corrections: int
    seconds: float
    prompt_version: str
    verifier: str | None
    date: str

    @property
    def ok(self) -> bool:
        return self.status in ("verified", "unverified")

    def spec_dict(self, provenance: dict | None = None) -> dict:
        out = {"format": FORMAT, "task_space": self.task_space}
        if provenance is not None:
            out["provenance"] = provenance
        out["subtasks"] = [s.to_spec() for s in self.subtasks]
        return out

    def report(self) -> dict:
        return {
            "task_space": self.task_space,
            "status": self.status,
            "reason": self.reason,
            "models": self.models,
            "prompt_version": self.prompt_version,
            "verifier": self.verifier,
            "date": self.date,
            "requests": self.requests,
            "corrections": self.corrections,
            "refinement_rounds": sum(1 for e in self.events if e["kind"] == "verify" and not e["passed"]),
            "seconds": round(self.seconds, 3),
            "still_failing": self.still_failing,
            "subtasks": [dataclasses.asdict(s) for s in self.subtasks],
            "events": self.events,
        }


class VerifierCrashed(Exception):
    """The verifier raised instead of returning verdicts (a bug or an unsupported spec)."""


class PipelineStopped(Exception):
    def __init__(self, reason: str, still_failing: list[dict] | None = None):
        self.reason = reason
        self.still_failing = still_failing or []
        super().__init__(reason)


class Pipeline:
    def __init__(self, space: TaskSpace, client: ChatClient, verifier: Verifier | None,
                 prompts: PromptSet, settings: LoopSettings = LoopSettings(),
                 progress: Callable[[str, str], None] | None = None):
        self.space, self.client, self.verifier, self.prompts, self.settings = space, client, verifier, prompts, settings
        self.progress = progress or (lambda stage, msg: None)
        self.messages: list[tuple[str, str | tuple[dict, ...]]] = []
        self.subtasks: list[SubtaskDraft] = []
        self.events: list[dict] = []
        self.models: list[str] = []
        self.requests = 0
        self.corrections = 0
        self.final: Verification | None = None
        self.inconclusive_accepted = False

    # -- entry point ------------------------------------------------------------------------------
    def run(self) -> PipelineResult:
        t0 = time.monotonic()
        status, reason, still = "verified" if self.verifier else "unverified", "", []
        try:
            self._generate()
            if self.verifier is None:
                reason = "verification disabled: the spec was not checked"
            elif self.settings.final_check:
                self._final_check()
            else:
                reason = "each formula verified on its own; the full-spec check was turned off"
            if not reason:
                reason = "every check passed"
            if self.inconclusive_accepted:
                status, reason = "unverified", NOT_VERIFIED_ACCEPTED + " (" + reason.replace(
                    "every check passed", "no check failed") + ")"
        except PipelineStopped as e:
            status, reason, still = "failed", e.reason, e.still_failing
        except (LLMError, VerifierCrashed) as e:
            status, reason = "error", f"{type(e).__name__}: {e}"
        self.progress("done", f"{status}: {reason}")
        return PipelineResult(
            status=status, reason=reason, task_space=self.space.name, subtasks=self.subtasks,
            models=self.models, events=self.events, still_failing=still, final_verification=self.final,
            requests=self.requests, corrections=self.corrections, seconds=time.monotonic() - t0,
            prompt_version=self.prompts.version, verifier=self.verifier.describe() if self.verifier else None,
            date=datetime.date.today().isoformat())

    # -- stages -----------------------------------------------------------------------------------
    def _generate(self) -> None:
        s = self.settings
        self.messages = [("system", self.prompts.system(self.space))]
        self.progress("subtasks", "asking for the subtask list")
        listed = self._ask("subtasks", self.prompts.subtasks(s.max_subtasks),
                           lambda text, fr: parse_subtasks(text, s.max_subtasks, fr))
        self.subtasks = [SubtaskDraft(name, desc) for name, desc in listed]
        k = len(self.subtasks)
        self.progress("subtasks", f"{k} subtasks: " + "; ".join(d.name for d in self.subtasks))
        for i, d in enumerate(self.subtasks):
            self._formula(i, "completion", self.prompts.completion(i + 1, k, d.name, d.description))
            self._formula(i, "proximity", self.prompts.proximity(i + 1, k, d.name, d.completion))
            stage = f"subtask {i + 1}/{k} masks"
            self.progress(stage, "asking for the action masks")
            d.navigate_mask, d.interact_mask = self._ask(
                "masks", self.prompts.masks(self.space, i + 1, k, d.name),
                lambda text, fr: parse_masks(text, self.space, fr))
            self.progress(stage, f"navigate {d.navigate_mask}, interact {d.interact_mask}")

    def _formula(self, i: int, field: str, request_text: str) -> None:
        d = self.subtasks[i]
        stage = f"subtask {i + 1}/{len(self.subtasks)} {field}"
        rejected: dict[str, Verification] = {}  # formula -> its failed verification
        request_images: tuple[str, ...] = ()
        for round_ in range(1, self.settings.max_rounds + 1):
            self.progress(stage, f"asking for the formula (round {round_})")
            formula = self._ask(field, request_text, lambda text, fr: parse_formula_reply(
                text, field, self.space, self.settings.require_task_vars, fr), request_images)
            setattr(d, field, formula)
            self.progress(stage, f"proposed: {formula}")
            if self.verifier is None:
                return
            checks = self._checks(i, field)
            if not checks:
                return
            repeated = formula in rejected
            if repeated:  # the same formula again: same verdicts, no need to ask the solver twice
                result = rejected[formula]
                self.progress(stage, "the same formula as an earlier rejected one")
                self.events.append({"kind": "repeat", "stage": stage, "subtask": i, "field": field,
                                    "round": round_, "formula": formula})
            else:
                result = self._verify(self._partial_spec(i), checks, stage)
                self._log_verify(stage, i, field, round_, formula, result)
            if result.passed:
                return
            rejected[formula] = result
            failures = self._failure_texts(result)
            if round_ == self.settings.max_rounds:
                raise PipelineStopped(
                    f"subtask {i + 1} {field}: still failing verification after {round_} round(s)",
                    [self._still_failing(i, field, result)])
            request_text = self.prompts.debug(field, i + 1, d.name, formula, failures, self._verifier_base)
            if repeated:
                request_text = self.prompts.repeat(request_text)
            request_images = self._images(result.failures)

    def _final_check(self) -> None:
        spec = self._partial_spec(len(self.subtasks) - 1)
        for round_ in range(1, self.settings.max_rounds + 1):
            result = self._verify(spec, None, "final")
            self.final = result
            self._log_verify("final", None, None, round_, None, result)
            if result.passed:
                return
            target = next((f for f in result.failures if f.subtask is not None), None)
            if target is None:
                raise PipelineStopped("the full spec fails a check that names no subtask",
                                      [{"subtask": None, "field": None, "formula": None,
                                        "failures": [o.to_json() for o in result.failures]}])
            i, field = target.subtask, FIELD_OF_SPEC[target.spec]
            if round_ == self.settings.max_rounds:
                raise PipelineStopped(f"the full spec still fails verification after {round_} round(s)",
                                      [self._still_failing(i, field, result)])
            d = self.subtasks[i]
            stage = f"final: subtask {i + 1} {field}"
            failures = [t for o, t in zip(result.failures, self._failure_texts(result)) if o.subtask == i]
            images = self._images([o for o in result.failures if o.subtask == i])
            if field == "masks":  # a mask check failed: ask for the two masks again, with what failed
                text = ("Verification of the masks failed:\n\n" + "\n\n".join(failures) + "\n\n"
                        + self.prompts.masks(self.space, i + 1, len(self.subtasks), d.name))
                d.navigate_mask, d.interact_mask = self._ask(
                    "masks", text, lambda t, fr: parse_masks(t, self.space, fr), images)
                self.progress(stage, f"revised: navigate {d.navigate_mask}, interact {d.interact_mask}")
                spec = self._partial_spec(len(self.subtasks) - 1)
                continue
            text = self.prompts.debug(field, i + 1, d.name, getattr(d, field), failures, self._verifier_base)
            formula = self._ask(field, text, lambda t, fr: parse_formula_reply(
                t, field, self.space, self.settings.require_task_vars, fr), images)
            setattr(d, field, formula)
            self.progress(stage, f"revised: {formula}")
            spec = self._partial_spec(len(self.subtasks) - 1)

    # -- one request with its corrections ---------------------------------------------------------
    def _ask(self, stage: str, text: str, parse: Callable, images: Sequence[str] = ()):
        self.messages.append(("user", with_images(text, images)))
        s = self.settings
        for attempt in range(s.max_corrections + 1):
            request = ChatRequest(tuple(self.messages), temperature=s.temperature, seed=s.seed,
                                  max_tokens=s.max_tokens, json_mode=s.json_mode)
            self.requests += 1
            reply = self.client.complete(request)
            if reply.model and reply.model not in self.models:
                self.models.append(reply.model)
            self.messages.append(("assistant", reply.content))
            try:
                value = parse(reply.content, reply.finish_reason)
            except ReplyError as e:
                self.events.append({"kind": "correction", "stage": stage, "attempt": attempt + 1,
                                    "problems": e.problems, "reply": reply.content[:2000]})
                self.progress(stage, "reply rejected: " + "; ".join(e.problems)[:300])
                if attempt == s.max_corrections:
                    raise PipelineStopped(f"{stage}: no usable reply after {s.max_corrections} correction "
                                          f"request(s); last problems: " + "; ".join(e.problems)) from None
                self.corrections += 1
                self.messages.append(("user", self.prompts.correction(stage, e.problems)))
                continue
            self.events.append({"kind": "accepted", "stage": stage, "attempt": attempt + 1, "value": value})
            return value
        raise AssertionError("unreachable")

    # -- verification helpers ---------------------------------------------------------------------
    def _images(self, failures) -> tuple[str, ...]:
        """The pictures to attach to a debug request: none unless settings.images is on."""
        if not self.settings.images:
            return ()
        return tuple(p for o in failures for p in getattr(o, "images", ()))[: self.settings.max_images]

    @property
    def _verifier_base(self) -> int:
        return int(getattr(self.verifier, "subtask_base", 1))

    def _checks(self, i: int, field: str) -> list[Check]:
        names = self.settings.completion_checks if field == "completion" else self.settings.proximity_checks
        # maximal reward is a property of the whole sequence built so far, not of one subtask
        return [(n, None if n == "maximal_reward" else i) for n in names]

    def _partial_spec(self, last: int) -> dict:
        return {"format": FORMAT, "task_space": self.space.name,
                "subtasks": [d.to_spec() for d in self.subtasks[: last + 1]]}

    def _verify(self, spec: dict, checks: list[Check] | None, stage: str) -> Verification:
        what = "all checks" if checks is None else ", ".join(n if j is None else f"{n}[{j + 1}]" for n, j in checks)
        self.progress(stage, f"verifying: {what}")
        t0 = time.monotonic()
        try:
            result = self.verifier.check(spec, checks)
        except Exception as e:  # noqa: BLE001 - reported as the run's error, with what was being checked
            raise VerifierCrashed(f"{stage}: the verifier raised {type(e).__name__}: {e} (checks {checks})") from e
        verdicts = ", ".join(f"{o.spec}{'' if o.subtask is None else f'[{o.subtask + 1}]'}={o.verdict}"
                             for o in result.outcomes)
        self.progress(stage, f"{'passed' if result.passed else 'FAILED'} in {time.monotonic() - t0:.1f}s: {verdicts}")
        if result.passed and any(o.verdict == "inconclusive" for o in result.outcomes):
            self.inconclusive_accepted = True  # passed only because inconclusive=accept
        return result

    def _log_verify(self, stage, i, field, round_, formula, result: Verification) -> None:
        self.events.append({"kind": "verify", "stage": stage, "subtask": i, "field": field, "round": round_,
                            "formula": formula, "passed": result.passed,
                            "outcomes": [o.to_json() for o in result.outcomes]})

    def _failure_texts(self, result: Verification) -> list[str]:
        out = []
        for o in result.failures:
            where = "" if o.subtask is None else f" (subtask {o.subtask + 1})"
            if o.debug_prompt:
                body = o.debug_prompt
            elif o.verdict == "inconclusive":
                body = self.prompts.inconclusive(o.detail)
            else:
                body = o.detail or "the verifier gave no details"
            out.append(f"- {o.spec}{where}: {o.verdict}\n{body}")
        return out

    def _still_failing(self, i: int, field: str, result: Verification) -> dict:
        return {"subtask": i, "name": self.subtasks[i].name, "field": field,
                "formula": getattr(self.subtasks[i], field) if field != "masks" else
                {"navigate_mask": self.subtasks[i].navigate_mask, "interact_mask": self.subtasks[i].interact_mask},
                "failures": [o.to_json() for o in result.failures]}
