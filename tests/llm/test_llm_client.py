"""The OpenAI-compatible client against a local scripted server; record and replay."""

import json
import socket

import pytest

from llm.client import (
    ChatRequest,
    LLMConfigError,
    LLMRequestError,
    LLMUnavailableError,
    OpenAIChatClient,
    ServerSettings,
    resolve_server,
)
from llm.transcript import RecordingClient, ReplayClient, ReplayMissError, TranscriptError
from tests.llm.chat_server import ScriptedChatServer

REQ = ChatRequest((("system", "you are a test"), ("user", "say hi")), temperature=0.0, seed=7, max_tokens=50)


def client_for(server, **kw):
    kw.setdefault("timeout_s", 2.0)
    kw.setdefault("max_retries", 2)
    kw.setdefault("backoff_s", 0.0)
    return OpenAIChatClient(ServerSettings(server.base_url, "test-key", "test-model"), **kw)


def test_real_client_speaks_chat_completions():
    with ScriptedChatServer(['{"ok": 1}']) as server:
        reply = client_for(server).complete(REQ)
    assert reply.content == '{"ok": 1}'
    assert reply.model == "scripted-test-server" and reply.finish_reason == "stop"
    body = server.requests[0]
    assert body["model"] == "test-model"
    assert body["messages"] == [{"role": "system", "content": "you are a test"}, {"role": "user", "content": "say hi"}]
    assert body["temperature"] == 0.0 and body["seed"] == 7 and body["max_tokens"] == 50
    assert "response_format" not in body
    assert server.headers[0]["authorization"] == "Bearer test-key"


def test_json_mode_asks_for_a_json_object():
    with ScriptedChatServer(["{}"]) as server:
        client_for(server).complete(ChatRequest((("user", "x"),), json_mode=True))
    assert server.requests[0]["response_format"] == {"type": "json_object"}


def test_http_500_then_success_is_retried():
    delays = []
    with ScriptedChatServer([{"status": 500}, {"status": 503}, "fine"]) as server:
        reply = client_for(server, backoff_s=0.5, sleep=delays.append).complete(REQ)
    assert reply.content == "fine"
    assert len(server.requests) == 3
    assert delays == [0.5, 1.0]  # exponential backoff, through the injected sleep


def test_timeout_then_success_is_retried():
    with ScriptedChatServer([{"sleep": 1.5, "content": "late"}, "in time"]) as server:
        reply = client_for(server, timeout_s=0.3).complete(REQ)
    assert reply.content == "in time"
    assert len(server.requests) == 2


def test_persistent_server_errors_give_a_clean_error():
    with ScriptedChatServer([{"status": 500}] * 3) as server:
        with pytest.raises(LLMUnavailableError, match=r"after 3 attempt\(s\).*HTTP 500"):
            client_for(server).complete(REQ)
    assert len(server.requests) == 3 and server.exhausted == 0


def test_persistent_timeouts_give_a_clean_error():
    with ScriptedChatServer([{"sleep": 1.0, "content": "x"}] * 2) as server:
        with pytest.raises(LLMUnavailableError, match="timed out after 0.2s"):
            client_for(server, timeout_s=0.2, max_retries=1).complete(REQ)


def test_client_errors_are_not_retried():
    with ScriptedChatServer([{"status": 401}, "never"]) as server:
        with pytest.raises(LLMRequestError, match="HTTP 401"):
            client_for(server).complete(REQ)
    assert len(server.requests) == 1


def test_reply_without_choices_is_retried_then_reported():
    with ScriptedChatServer([{"no_choices": True}, "ok"]) as server:
        assert client_for(server).complete(REQ).content == "ok"
    with ScriptedChatServer([{"no_choices": True}] * 3) as server:
        with pytest.raises(LLMUnavailableError, match="without choices"):
            client_for(server).complete(REQ)


def test_connection_refused_is_a_clean_error():
    with socket.socket() as s:  # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    client = OpenAIChatClient(ServerSettings(f"http://127.0.0.1:{port}/v1", "k", "m"), timeout_s=1.0,
                              max_retries=1, backoff_s=0.0)
    with pytest.raises(LLMUnavailableError, match="connection failed"):
        client.complete(REQ)


def test_nothing_configured_is_a_clear_error():
    with pytest.raises(LLMConfigError, match="no LLM server configured.*MRBT_LLM_BASE_URL.*llm.mode=replay"):
        resolve_server(environ={})
    with pytest.raises(LLMConfigError, match="no model configured"):
        resolve_server(base_url="http://127.0.0.1:1/v1", environ={})
    with pytest.raises(LLMConfigError, match="timeout_s must be positive"):
        OpenAIChatClient(ServerSettings("http://127.0.0.1:1/v1", "k", "m"), timeout_s=0)


def test_settings_come_from_arguments_then_environment():
    env = {"MRBT_LLM_BASE_URL": "http://env/v1", "OPENAI_API_KEY": "sk-env", "MRBT_LLM_MODEL": "env-model"}
    s = resolve_server(environ=env)
    assert (s.base_url, s.api_key, s.model) == ("http://env/v1", "sk-env", "env-model")
    s = resolve_server("http://arg/v1", "arg-model", environ=env)
    assert (s.base_url, s.model) == ("http://arg/v1", "arg-model")
    s = resolve_server(api_key_env="MY_KEY", environ={**env, "MY_KEY": "sk-mine"})
    assert s.api_key == "sk-mine"
    # a local server without a key: a placeholder key is sent
    assert resolve_server("http://local/v1", "m", environ={}).api_key == "no-key"


def test_request_key_is_canonical_and_sensitive():
    same = ChatRequest((("system", "you are a test"), ("user", "say hi")), temperature=0.0, seed=7, max_tokens=50)
    assert same.key() == REQ.key() and len(REQ.key()) == 64
    assert ChatRequest.from_json(json.loads(json.dumps(REQ.to_json()))).key() == REQ.key()
    for other in (ChatRequest((("system", "you are a test"), ("user", "say hi!")), 0.0, 7, 50),
                  ChatRequest(REQ.messages, 0.5, 7, 50), ChatRequest(REQ.messages, 0.0, 8, 50)):
        assert other.key() != REQ.key()


def test_record_then_replay(tmp_path):
    path = tmp_path / "t.json"
    second = ChatRequest(REQ.messages + (("assistant", "hi"), ("user", "again")))
    with ScriptedChatServer(["hi", "again"]) as server:
        rec = RecordingClient(client_for(server), path, notes="test")
        rec.complete(REQ)
        rec.complete(second)
    data = json.loads(path.read_text())
    assert data["format"] == "mrbt-llm-transcript/1" and len(data["exchanges"]) == 2
    ex = data["exchanges"][0]
    assert ex["key"] == REQ.key() and ex["request"] == REQ.to_json()
    assert ex["reply"]["content"] == "hi" and ex["model"] == "scripted-test-server" and ex["time"]

    replay = ReplayClient(path)
    assert replay.complete(second).content == "again"  # keyed by request, not by order
    assert replay.complete(REQ).content == "hi"
    assert replay.models == ["scripted-test-server"]
    with pytest.raises(ReplayMissError, match="already served"):
        replay.complete(REQ)
    with pytest.raises(ReplayMissError, match=r"(?s)is not in it.*llm.mode=record.*say something else"):
        ReplayClient(path).complete(ChatRequest((("user", "say something else"),)))


def test_broken_transcripts_fail_loudly(tmp_path):
    with pytest.raises(TranscriptError, match="not found"):
        ReplayClient(tmp_path / "missing.json")
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(TranscriptError, match="invalid JSON at line"):
        ReplayClient(bad)
    bad.write_text(json.dumps({"format": "other"}))
    with pytest.raises(TranscriptError, match="expected format"):
        ReplayClient(bad)
    # an edited request no longer matches its key
    ex = {"key": REQ.key(), "request": {**REQ.to_json(), "seed": 1}, "reply": {"content": "x", "model": "m"}}
    bad.write_text(json.dumps({"format": "mrbt-llm-transcript/1", "exchanges": [ex]}))
    with pytest.raises(TranscriptError, match="does not match"):
        ReplayClient(bad)
