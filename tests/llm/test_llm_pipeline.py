"""The refinement loop's logic, with an in-process scripted model and fake verifiers."""

import json

import pytest

from llm.client import LLMUnavailableError
from llm.output import write_outputs
from llm.pipeline import LoopSettings, Pipeline
from llm.prompts import PromptSet
from llm.verifier import CheckOutcome, Verification
from mrbt_jax.spec import load_spec
from tests.llm.fakes import (
    FORMULAS,
    LOCKEDROOM,
    PSI1_WRONG,
    PassingVerifier,
    RejectingVerifier,
    ScriptedClient,
    completion_reply,
    good_script,
)

PROMPTS = PromptSet.load("v1")


def run(script, verifier, **settings):
    client = ScriptedClient(script)
    events = []
    result = Pipeline(LOCKEDROOM, client, verifier, PROMPTS, LoopSettings(**settings),
                      progress=lambda stage, msg: events.append((stage, msg))).run()
    return result, client, events


def test_good_replies_give_a_verified_spec_with_staged_requests(tmp_path):
    verifier = PassingVerifier()
    result, client, progress = run(good_script(), verifier)
    assert result.status == "verified", result.reason
    assert result.requests == 1 + 4 * 3 and result.corrections == 0
    # one conversation: every request extends the previous one
    for a, b in zip(client.requests, client.requests[1:]):
        assert b.messages[: len(a.messages)] == a.messages
    assert client.requests[0].messages[0][0] == "system"
    assert "door_state[color]" in client.requests[0].messages[0][1]  # the schema, rendered
    assert "Step 1: list the subtasks" in client.requests[0].last_user_message
    assert 'Subtask 1 of 4: "open key-room door"' in client.requests[1].last_user_message
    assert "proximity formula" in client.requests[2].last_user_message
    assert "navigate_mask" in client.requests[3].last_user_message

    # each formula is verified when proposed, on the spec built so far; then the whole spec
    checks = [c for _, c in verifier.calls]
    assert checks[0] == [("completion_correctness", 0), ("completion_nontriviality", 0), ("maximal_reward", None)]
    assert checks[1] == [("proximity_correctness", 0), ("proximity_nontriviality", 0)]
    assert verifier.calls[0][0]["subtasks"] == [{"name": "open key-room door", "completion": FORMULAS[0][0]}]
    assert len(verifier.calls[2][0]["subtasks"]) == 2
    assert checks[-1] is None and len(verifier.calls) == 4 * 2 + 1
    assert any(stage == "subtask 3/4 proximity" for stage, _ in progress)

    paths = write_outputs(result, tmp_path, transcript=str(tmp_path / "t.json"), live_llm=True)
    spec = load_spec(paths["spec"])
    assert [s.completion for s in spec.subtasks] == [f[0] for f in FORMULAS]
    assert spec.subtasks[1].interact_mask == ("left", "right", "pickup")
    assert spec.provenance.source == "generated" and spec.provenance.model == "scripted-in-process"
    assert spec.provenance.verification_report.endswith("verification.json")
    report = json.loads((tmp_path / "pipeline_report.json").read_text())
    assert report["status"] == "verified" and report["requests"] == 13


def test_scripted_replies_never_make_a_generated_spec(tmp_path):
    result, _, _ = run(good_script(), PassingVerifier())
    spec = load_spec(write_outputs(result, tmp_path, None, live_llm=False)["spec"])
    assert spec.provenance.source == "hand-written"
    assert "not by an LLM" in spec.provenance.notes


def test_a_failed_check_sends_the_debug_prompt_and_the_revision_is_kept():
    class FailsWrongPsi(PassingVerifier):
        def check(self, spec, checks):
            self.calls.append((spec, checks))
            if spec["subtasks"][0]["completion"] == PSI1_WRONG and checks:
                return Verification(False, (CheckOutcome("maximal_reward", 0, "fail", 0.1, "COUNTEREXAMPLE t=2"),
                                            CheckOutcome("completion_correctness", 0, "pass")))
            return super().check(spec, checks)

    result, client, _ = run(good_script(psi1_first=PSI1_WRONG), FailsWrongPsi())
    assert result.status == "verified"
    debug = client.requests[2].last_user_message
    assert "rejected the completion formula of subtask 1" in debug
    assert PSI1_WRONG in debug and "maximal_reward (subtask 1): fail" in debug and "COUNTEREXAMPLE t=2" in debug
    assert "completion_correctness" not in debug  # only what failed is sent
    assert result.subtasks[0].completion == FORMULAS[0][0]
    assert result.report()["refinement_rounds"] == 1


def test_inconclusive_checks_explain_themselves_under_reject():
    class TimesOut(PassingVerifier):
        def check(self, spec, checks):
            self.calls.append((spec, checks))
            if spec["subtasks"][0]["completion"] == PSI1_WRONG and checks:
                return Verification(False, (CheckOutcome("maximal_reward", None, "inconclusive", 60.0,
                                                         detail="solver timeout after 60 s"),),
                                    reject_inconclusive=True)
            return super().check(spec, checks)

    result, client, _ = run(good_script(psi1_first=PSI1_WRONG), TimesOut())
    assert result.status == "verified"
    debug = client.requests[2].last_user_message
    assert "- maximal_reward: inconclusive" in debug and "(solver timeout after 60 s)" in debug


def test_round_limit_stops_with_a_report_of_what_fails(tmp_path):
    script = good_script()[:1] + [completion_reply(PSI1_WRONG)] * 3
    verifier = RejectingVerifier()
    result, client, _ = run(script, verifier, max_rounds=3)
    assert result.status == "failed"
    assert len(verifier.calls) == 1  # a repeated formula is not verified again ...
    assert client.requests[3].last_user_message.startswith("You proposed a formula that was already rejected")
    assert "completion_nontriviality fails (scripted)" in client.requests[3].last_user_message  # ... but explained
    assert "subtask 1 completion: still failing verification after 3 round(s)" in result.reason
    assert len(client.requests) == 4 and client.replies == []
    (still,) = result.still_failing
    assert still["formula"] == PSI1_WRONG and still["field"] == "completion"
    assert {f["spec"] for f in still["failures"]} == {"completion_correctness", "completion_nontriviality",
                                                      "maximal_reward"}
    paths = write_outputs(result, tmp_path, None, live_llm=True)
    assert "spec" not in paths and "draft" in paths  # nothing that looks shippable
    assert json.loads((tmp_path / "pipeline_report.json").read_text())["still_failing"][0]["formula"] == PSI1_WRONG


def test_final_full_check_refines_the_formula_it_names():
    class FinalFailsOnce(PassingVerifier):
        def check(self, spec, checks):
            self.calls.append((spec, checks))
            if checks is None and spec["subtasks"][2]["proximity"] == FORMULAS[2][1]:
                return Verification(False, (CheckOutcome("proximity_correctness", 2, "fail", 1.0, "TOO FAR"),))
            return super().check(spec, checks)

    wider = "manhattan(agent_pos, door_pos[task.door_color]) <= 2 or missing(door_pos[task.door_color])"
    script = good_script() + [json.dumps({"proximity": wider})]
    result, client, _ = run(script, FinalFailsOnce())
    assert result.status == "verified"
    last = client.requests[-1].last_user_message
    assert "proximity formula of subtask 3" in last and "TOO FAR" in last
    assert result.subtasks[2].proximity == wider


def test_no_verifier_gives_an_unverified_spec():
    result, _, _ = run(good_script(), None)
    assert result.status == "unverified" and "not checked" in result.reason and result.ok


def test_a_crashing_verifier_is_a_clean_error():
    class Crashes(PassingVerifier):
        def check(self, spec, checks):
            raise RuntimeError("solver exploded")

    result, _, _ = run(good_script(), Crashes())
    assert result.status == "error" and "VerifierCrashed" in result.reason and "solver exploded" in result.reason


def test_client_failure_is_a_clean_error():
    class Down:
        model = "down"

        def complete(self, request):
            raise LLMUnavailableError("no answer after 4 attempt(s): HTTP 500")

    result = Pipeline(LOCKEDROOM, Down(), PassingVerifier(), PROMPTS).run()
    assert result.status == "error" and "HTTP 500" in result.reason and not result.ok


def test_settings_are_validated():
    with pytest.raises(ValueError, match="max_rounds"):
        LoopSettings(max_rounds=0)
    with pytest.raises(ValueError, match="unknown check"):
        LoopSettings(completion_checks=("proximity_correctness",))
    with pytest.raises(ValueError, match="max_subtasks"):
        LoopSettings(max_subtasks=100)


def test_accepted_inconclusive_is_written_as_not_verified(tmp_path):
    class AcceptsInconclusive(PassingVerifier):
        def check(self, spec, checks):
            self.calls.append((spec, checks))
            if checks is None:  # the full-spec check: one inconclusive verdict, accepted by the policy
                return Verification(True, (CheckOutcome("maximal_reward", None, "inconclusive", 60.0,
                                                        detail="solver timeout after 60.0 s (limit 60 s)"),),
                                    reject_inconclusive=False)
            return super().check(spec, checks)

    result, _, _ = run(good_script(), AcceptsInconclusive())
    assert result.status == "unverified" and result.ok
    assert "not verified (inconclusive accepted)" in result.reason
    paths = write_outputs(result, tmp_path, transcript=None, live_llm=True)
    spec = load_spec(paths["spec"])
    assert "not verified (inconclusive accepted)" in spec.provenance.notes
    assert "every check passed" not in spec.provenance.notes


def test_inconclusive_debug_prompt_names_z3s_reason():
    text = PROMPTS.inconclusive("Z3 gave up after 0.11 s (limit 60 s): sat.giveup interpreted functions")
    assert "Z3 gave up after 0.11 s" in text and "sat.giveup" in text and "float" in text
    assert "in time" not in text
    assert "A simpler formula" in PROMPTS.inconclusive("solver timeout after 60.0 s (limit 60 s)")


def test_a_failed_mask_check_asks_for_the_masks_again():
    from tests.llm.fakes import masks_reply

    class WantsPickup(PassingVerifier):
        """Fails mask liveness of subtask 2 (0-based 1) until its interact mask has pickup."""
        def check(self, spec, checks):
            self.calls.append((spec, checks))
            if checks is None and "pickup" not in spec["subtasks"][1]["interact_mask"]:
                return Verification(False, (CheckOutcome("mask_liveness", 1, "fail", 1.0,
                                                         debug_prompt="the interaction mask [left, right] never makes "
                                                                      "psi_1 true"),))
            return super().check(spec, checks)

    script = good_script()
    # subtask 2's masks first come without pickup; the revision after the failed check adds it
    script[1 + 3 * 1 + 2] = masks_reply(["left", "right", "forward"], ["left", "right"])
    script.append(masks_reply(["left", "right", "forward"], ["left", "right", "pickup"]))
    result, client, _ = run(script, WantsPickup())
    assert result.status == "verified", result.reason
    last = client.requests[-1].last_user_message
    assert "Verification of the masks failed" in last and "never makes psi_1 true" in last and "interact_mask" in last
    assert result.subtasks[1].interact_mask == ["left", "right", "pickup"] or \
        tuple(result.subtasks[1].interact_mask) == ("left", "right", "pickup")
