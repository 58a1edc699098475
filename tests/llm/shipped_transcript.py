"""The replay transcript that ships as llm/transcripts/lockedroom.json, so that
`python -m llm.generate config=lockedroom llm.mode=replay` runs offline on a fresh clone.

Its replies are the test suite's scripted LockedRoom model (tests/llm/fakes.good_script: the
hand-written formulas and masks of the shipped spec, right the first time), recorded through
`llm.generate llm.mode=record` against the scripted chat server. The file says `scripted: true`,
so a spec generated from it says `provenance.source: hand-written`: no LLM wrote any of it. A
change to the prompts or to llm/configs/lockedroom.yaml changes the requests and makes the
replay miss; tests/llm/test_llm_cli.py notices, and this module records the file again:

    python -m tests.llm.shipped_transcript
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

import llm.generate as generate
from tests.llm.chat_server import ScriptedChatServer
from tests.llm.fakes import good_script

SHIPPED = Path(generate.TRANSCRIPT_DIR) / "lockedroom.json"
SERVER_ENV = ("MRBT_LLM_BASE_URL", "OPENAI_BASE_URL", "MRBT_LLM_API_KEY", "OPENAI_API_KEY", "MRBT_LLM_MODEL")


def record(path: Path) -> int:
    """Record the scripted model's LockedRoom run into `path`; the exit status of llm.generate.
    Verification is off while recording: every scripted reply passes it, so the requests are the
    ones a verified run sends."""
    saved = {k: os.environ.pop(k) for k in SERVER_ENV if k in os.environ}  # only the scripted server
    try:
        with ScriptedChatServer(good_script()) as server, tempfile.TemporaryDirectory() as out:
            return generate.main(["config=lockedroom", "llm.mode=record", f"llm.base_url={server.base_url}",
                                  f"llm.model={server.model}", "llm.scripted=true", f"llm.transcript={path}",
                                  f"out={out}",
                                  "verify.enabled=false", "llm.backoff_s=0"])
    finally:
        os.environ.update(saved)


def conversation(path: Path) -> list[tuple[str, str]]:
    """(request key, reply text) of every exchange: what a replay depends on (not the times)."""
    data = json.loads(Path(path).read_text())
    return [(ex["key"], ex["reply"]["content"]) for ex in data["exchanges"]]


if __name__ == "__main__":
    raise SystemExit(record(SHIPPED))
