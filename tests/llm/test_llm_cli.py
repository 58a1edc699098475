"""`python -m llm.generate`: record against a local server, replay offline, clear errors."""

import json
import runpy
import sys

import pytest

import llm.generate as generate
from llm.config import ConfigError, load_config
from mrbt_jax.spec import load_spec
from tests.llm.chat_server import ScriptedChatServer
from tests.llm.fakes import PSI1_FIXED, PSI1_WRONG, TraceVerifier, good_script

ENV_VARS = ("MRBT_LLM_BASE_URL", "OPENAI_BASE_URL", "MRBT_LLM_API_KEY", "OPENAI_API_KEY", "MRBT_LLM_MODEL")


@pytest.fixture
def clean_env(monkeypatch):
    for v in ENV_VARS:
        monkeypatch.delenv(v, raising=False)
    # the CLI's verifier, swapped for the hand-computed-trace one (no Z3 in the default run)
    monkeypatch.setattr(generate, "Z3Verifier", lambda *a, **k: TraceVerifier())


def test_record_then_replay_gives_the_same_spec(tmp_path, clean_env, capsys):
    transcript = tmp_path / "lockedroom.json"
    with ScriptedChatServer(good_script(psi1_first=PSI1_WRONG)) as server:
        code = generate.main(["config=lockedroom", "llm.mode=record", f"llm.base_url={server.base_url}",
                              "llm.model=test-model", "llm.scripted=true", f"llm.transcript={transcript}",
                              f"out={tmp_path / 'rec'}", "llm.backoff_s=0"])
    out, err = capsys.readouterr()
    assert code == 0, err
    assert "status: verified" in out
    for stage in ("[start]", "[subtasks]", "[subtask 1/4 completion]", "FAILED", "[subtask 4/4 masks]", "[final]",
                  "[done] verified"):
        assert stage in err
    recorded = load_spec(tmp_path / "rec" / "spec.yaml")
    assert recorded.subtasks[0].completion == PSI1_FIXED
    assert recorded.provenance.transcript.endswith("lockedroom.json")
    assert recorded.provenance.source == "hand-written"  # scripted replies, said so
    data = json.loads(transcript.read_text())
    assert data["scripted"] is True and len(data["exchanges"]) == 14

    code = generate.main(["config=lockedroom", "llm.mode=replay", f"llm.transcript={transcript}",
                          f"out={tmp_path / 'rep'}"])
    out, err = capsys.readouterr()
    assert code == 0, err
    replayed = load_spec(tmp_path / "rep" / "spec.yaml")
    assert replayed.subtasks == recorded.subtasks
    assert replayed.provenance.model == "scripted-test-server" and replayed.provenance.source == "hand-written"
    report = json.loads((tmp_path / "rep" / "pipeline_report.json").read_text())
    assert report["status"] == "verified" and report["refinement_rounds"] == 1

    # a changed request (another prompt version's text, here: another max_subtasks) misses loudly
    code = generate.main(["config=lockedroom", "llm.mode=replay", f"llm.transcript={transcript}",
                          "pipeline.max_subtasks=5", f"out={tmp_path / 'miss'}"])
    out, err = capsys.readouterr()
    assert code == 2 and "ReplayMissError" in err and "record a new transcript" in err
    assert not (tmp_path / "miss" / "spec.yaml").exists()


def test_nothing_configured_is_a_clear_error(tmp_path, clean_env, capsys):
    assert generate.main(["config=lockedroom", f"out={tmp_path}"]) == 2
    assert "no LLM server configured" in capsys.readouterr().err
    assert generate.main(["config=lockedroom", "llm.mode=replay", f"llm.transcript={tmp_path / 'none.json'}"]) == 2
    assert "not found" in capsys.readouterr().err


def test_config_errors_name_the_key():
    with pytest.raises(ConfigError, match="unknown key 'llm.temprature' .*; valid keys: task_space"):
        load_config(["config=lockedroom", "llm.temprature=0"])
    with pytest.raises(ConfigError, match="llm.max_retries must be an integer, got 'many'"):
        load_config(["config=lockedroom", "llm.max_retries=many"])
    with pytest.raises(ConfigError, match="llm.mode must be one of live, record, replay"):
        load_config(["config=lockedroom", "llm.mode=dream"])
    with pytest.raises(ConfigError, match="configs: doorkey, dronesupplier, lockedroom, pickandplace, pickandplace2"):
        load_config(["config=nowhere"])
    with pytest.raises(ConfigError, match="not key=value"):
        load_config(["lockedroom"])
    cfg = load_config(["config=doorkey", "pipeline.max_rounds=2", "llm.base_url=http://x/v1"])
    assert cfg["task_space"] == "doorkey" and cfg["pipeline.max_rounds"] == 2 and cfg["llm.base_url"] == "http://x/v1"


def test_module_entry_point_runs(monkeypatch, capsys):
    # what `python -m llm.generate --help` runs, in this process (a subprocess re-imports JAX: slow)
    monkeypatch.setattr(sys, "argv", ["llm.generate", "--help"])
    monkeypatch.delitem(sys.modules, "llm.generate")  # run_module executes a fresh copy
    with pytest.raises(SystemExit) as e:
        runpy.run_module("llm.generate", run_name="__main__")
    assert e.value.code == 0 and "llm.mode=live|record|replay" in capsys.readouterr().out


def test_the_shipped_transcript_matches_todays_prompts(tmp_path, clean_env):
    """llm/transcripts/lockedroom.json (what README's replay command serves) holds exactly the
    requests that today's prompts and config send, answered by the scripted model."""
    from tests.llm.shipped_transcript import SHIPPED, conversation, record

    assert record(tmp_path / "lockedroom.json") == 0
    assert conversation(tmp_path / "lockedroom.json") == conversation(SHIPPED), \
        "the prompts or llm/configs/lockedroom.yaml changed: run python -m tests.llm.shipped_transcript"
    assert json.loads(SHIPPED.read_text())["scripted"] is True
