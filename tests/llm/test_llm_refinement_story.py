"""The paper's LockedRoom refinement story, end to end over HTTP.

The first reply gives psi_1 = "door open" only; verification fails because the door's cell reads
-1 while the agent stands in the doorway (psi_1 does not persist); the next request carries the
counterexample; the second reply adds "or door_state == -1"; the pipeline writes a spec that
verifies. Run once against a verifier whose truth is a hand-computed trajectory (always), and
once against the project's Z3 verifier (when verify.verify_spec exists).
"""

import json

import pytest

from llm.client import OpenAIChatClient, ServerSettings
from llm.output import write_outputs
from llm.pipeline import Pipeline
from llm.prompts import PromptSet
from llm.verifier import Z3Verifier
from mrbt_jax.spec import load_spec
from tests.llm.chat_server import ScriptedChatServer
from tests.llm.fakes import LOCKEDROOM, PSI1_FIXED, PSI1_WRONG, TraceVerifier, good_script

PROMPTS = PromptSet.load("v1")


def story_script(seen: dict, counterexample_marks: list[str]):
    """Replies of the story; the fix is only given if the request carries the counterexample."""
    script = good_script(psi1_first=PSI1_WRONG)

    def fix(body):
        last = body["messages"][-1]["content"]
        seen["debug_request"] = last
        missing = [m for m in counterexample_marks if m not in last]
        if missing:  # a model without the counterexample would not know what to fix
            return json.dumps({"completion": PSI1_WRONG})
        return script_fix

    script_fix = script[2]
    script[2] = fix
    return script


def run_story(tmp_path, verifier, marks):
    seen = {}
    with ScriptedChatServer(story_script(seen, marks)) as server:
        client = OpenAIChatClient(ServerSettings(server.base_url, "k", "story-model"), timeout_s=5.0, max_retries=1,
                                  backoff_s=0.0)
        result = Pipeline(LOCKEDROOM, client, verifier, PROMPTS).run()
    return result, seen, server


def check_story(tmp_path, result, seen, server, verifier):
    assert result.status == "verified", (result.reason, result.still_failing)
    assert server.last_user_message(1).startswith('Subtask 1 of 4: "open key-room door"')
    debug = seen["debug_request"]
    assert "The verifier rejected the completion formula of subtask 1" in debug and PSI1_WRONG in debug
    assert "maximal_reward" in debug
    first_verify = next(e for e in result.events if e["kind"] == "verify")
    assert first_verify["formula"] == PSI1_WRONG and not first_verify["passed"]
    assert result.subtasks[0].completion == PSI1_FIXED
    assert result.report()["refinement_rounds"] == 1

    paths = write_outputs(result, tmp_path, transcript=None, live_llm=False)
    spec = load_spec(paths["spec"])
    assert spec.subtasks[0].completion == PSI1_FIXED and spec.k == 4
    assert spec.provenance.source == "hand-written"  # the replies were written by us, not by a model
    assert spec.provenance.model == "scripted-test-server"
    # the written spec is the one the final full check passed
    final = result.final_verification
    assert final.passed and final.outcomes
    assert json.loads((tmp_path / "verification.json").read_text())
    assert spec.provenance.verification_report.endswith("verification.json")
    return spec


def test_lockedroom_story_against_a_hand_computed_trace(tmp_path):
    verifier = TraceVerifier()
    result, seen, server = run_story(tmp_path, verifier, ["t=2", "door_state[GREEN]=-1", "does not persist"])
    spec = check_story(tmp_path, result, seen, server, verifier)
    assert "door_pos[GREEN]=(-1, -1)" in seen["debug_request"]
    assert verifier.check(spec.to_dict(), None).passed  # and verifies again from the file


def _z3_ready() -> bool:
    try:
        from verify import verify_spec  # noqa: F401
    except ImportError:
        return False
    return True


@pytest.mark.slow
@pytest.mark.skipif(not _z3_ready(), reason="verify.verify_spec (verification helper) is not available yet")
def test_lockedroom_story_against_z3(tmp_path):
    verifier = Z3Verifier(horizon=18, n_distinct=10, timeout_s=120.0, inconclusive="reject")
    result, seen, server = run_story(tmp_path, verifier, ["non-regressive maximal reward", "does not persist",
                                                          "Counterexample task:", "Per-step predicate values"])
    check_story(tmp_path, result, seen, server, verifier)
    assert "psi_0" in seen["debug_request"] and "subtask 1 here" in seen["debug_request"]
