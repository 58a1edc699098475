"""The issue's corpus of bad replies, through the real HTTP client and a local scripted server.

Each bad reply must get a precise correction request (or, for transport failures, a retry), the
run must go on to a verified spec once a good reply follows, and nothing the model wrote may be
executed.
"""

import json
import os

import pytest

from llm.client import OpenAIChatClient, ServerSettings
from llm.pipeline import LoopSettings, Pipeline
from llm.prompts import PromptSet
from tests.llm.chat_server import ScriptedChatServer
from tests.llm.fakes import LOCKEDROOM, PassingVerifier, good_script

PROMPTS = PromptSet.load("v1")
SUBTASKS, PSI1, PHI1, MASKS1 = 0, 1, 2, 3  # positions in good_script()


def http_client(server, timeout_s=2.0):
    return OpenAIChatClient(ServerSettings(server.base_url, "k", "m"), timeout_s=timeout_s, max_retries=2,
                            backoff_s=0.0)


def formula(field, text):
    return json.dumps({field: text})


def masks(nav, inter):
    return json.dumps({"navigate_mask": nav, "interact_mask": inter})


MARKER = "/tmp/mrbt-llm-test-executed"
CORPUS = {
    "no JSON": (SUBTASKS, "The subtasks are: open the door, pick up the key, unlock the door, reach the goal.",
                "no JSON object found in the reply"),
    "truncated JSON": (SUBTASKS, '{"subtasks": [{"name": "open key-room door", "description": "open th',
                       "the JSON object is malformed or incomplete"),
    "__import__": (PSI1, formula("completion", f"__import__('os').system('touch {MARKER}') == 0"),
                   "only the built-in formula functions can be called"),
    "bare __import__": (PSI1, formula("completion", "__import__ == 0"), "name '__import__' is not allowed"),
    "exec call": (PSI1, formula("completion", "exec('import os') == 0"), "unknown function 'exec'"),
    "python function": (PSI1, formula("completion", "def psi(s):\n    return s.door == 1"), "syntax error"),
    "lambda": (PSI1, formula("completion", "(lambda: door_state)()[task.room_color] == OPEN"),
               "only the built-in formula functions can be called"),
    "attribute access": (PSI1, formula("completion", "door_state.__class__.__bases__ == 0"),
                         "attribute access `.__bases__` is not allowed"),
    "unknown predicate": (PSI1, formula("completion", "door_open[task.room_color] == OPEN"),
                          "unknown name 'door_open'"),
    "wrong mask length": (MASKS1, masks([1, 1, 1, 0, 0], ["left", "right", "toggle"]),
                          "0/1 vector of length 5, but there are 7 actions"),
    "unknown action": (MASKS1, masks(["left", "right", "jump"], ["left", "right", "toggle"]),
                       "navigate_mask[2] is the unknown action 'jump'"),
    "100 subtasks": (SUBTASKS, json.dumps({"subtasks": [{"name": f"step {i}", "description": ""} for i in range(100)]}),
                     "'subtasks' has 100 entries; give between 1 and 8"),
    "empty reply": (PHI1, "", "the reply was empty"),
    "null content": (PHI1, {"content": None}, "the reply was empty"),
    "wrong key": (PHI1, formula("completion", "True"), "missing key 'proximity'"),
}


@pytest.mark.parametrize("case", list(CORPUS))
def test_bad_reply_gets_a_correction_request(case, monkeypatch):
    calls = []
    monkeypatch.setattr(os, "system", lambda *a: calls.append(a) or 0)
    at, bad, expected = CORPUS[case]
    script = good_script()
    script.insert(at, bad)
    with ScriptedChatServer(script) as server:
        result = Pipeline(LOCKEDROOM, http_client(server), PassingVerifier(), PROMPTS).run()
    assert result.status == "verified", result.reason
    assert result.corrections == 1 and server.exhausted == 0 and len(server.requests) == len(script)
    correction = server.last_user_message(at + 1)
    assert correction.startswith("Your previous reply could not be used:")
    assert expected in correction, correction
    # the conversation shows the model its own bad reply before the correction
    assert server.requests[at + 1]["messages"][-2]["role"] == "assistant"
    assert not calls and not os.path.exists(MARKER)


@pytest.mark.parametrize("case", ["HTTP 500 then success", "timeout then success"])
def test_transport_failures_are_retried_without_a_correction(case):
    failure = {"status": 500} if case.startswith("HTTP") else {"sleep": 1.0, "content": "{}"}
    script = good_script()
    script.insert(PSI1, failure)
    with ScriptedChatServer(script) as server:
        result = Pipeline(LOCKEDROOM, http_client(server, timeout_s=0.3), PassingVerifier(), PROMPTS).run()
    assert result.status == "verified", result.reason
    assert result.corrections == 0 and result.requests == len(script) - 1
    assert server.requests[PSI1] == server.requests[PSI1 + 1]  # the same request, sent again


def test_endless_bad_replies_end_cleanly():
    script = good_script()[:1] + ["not json"] * 3
    with ScriptedChatServer(script) as server:
        result = Pipeline(LOCKEDROOM, http_client(server), PassingVerifier(), PROMPTS,
                          LoopSettings(max_corrections=2)).run()
    assert result.status == "failed"
    assert "completion: no usable reply after 2 correction request(s)" in result.reason
    assert "no JSON object" in result.reason and server.exhausted == 0


def test_a_server_that_stays_down_ends_cleanly():
    with ScriptedChatServer([good_script()[0]] + [{"status": 502}] * 3) as server:
        result = Pipeline(LOCKEDROOM, http_client(server), PassingVerifier(), PROMPTS).run()
    assert result.status == "error" and "LLMUnavailableError" in result.reason and "HTTP 502" in result.reason
    assert result.subtasks and result.subtasks[0].completion is None
