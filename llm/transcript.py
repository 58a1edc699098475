"""Transcripts: record every exchange with a model, and replay them offline.

File format (JSON):
    {"format": "mrbt-llm-transcript/1", "created": ISO time, "notes": str,
     "scripted": true when the replies were written by people (a test server), not by an LLM,
     "exchanges": [{"key": sha256 of the request, "request": ChatRequest.to_json(),
                    "reply": ChatReply.to_json(), "model": str, "time": ISO time}, ...]}

`RecordingClient` wraps a live client and rewrites the file after every exchange, so a run that
dies midway keeps what it got. `ReplayClient` serves replies by request key and raises
`ReplayMissError` on any request it has not seen: a changed prompt, config or reply invalidates
a transcript loudly instead of silently asking something else.
"""

from __future__ import annotations

import datetime
import json
import pathlib
from collections import defaultdict, deque

from llm.client import ChatClient, ChatReply, ChatRequest, LLMError

FORMAT = "mrbt-llm-transcript/1"
#: the largest transcript read (the shipped LockedRoom one is 0.15 MB)
TRANSCRIPT_MAX_BYTES = 50_000_000


class TranscriptError(LLMError):
    """A transcript file that is missing or malformed."""


class ReplayMissError(LLMError):
    """A request that the replayed transcript does not hold."""


def now_iso() -> str:
    return datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")


class RecordingClient:
    def __init__(self, inner: ChatClient, path: str | pathlib.Path, notes: str = "", scripted: bool = False):
        self.inner = inner
        self.scripted = scripted
        self.model = inner.model
        self.path = pathlib.Path(path)
        self.created = now_iso()
        self.notes = notes
        self.exchanges: list[dict] = []

    def complete(self, request: ChatRequest) -> ChatReply:
        reply = self.inner.complete(request)
        self.exchanges.append({"key": request.key(), "request": request.to_json(), "reply": reply.to_json(),
                               "model": reply.model, "time": now_iso()})
        self.save()
        return reply

    def save(self) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        data = {"format": FORMAT, "created": self.created, "notes": self.notes, "scripted": self.scripted,
                "exchanges": self.exchanges}
        tmp = self.path.with_suffix(self.path.suffix + ".tmp")
        tmp.write_text(json.dumps(data, indent=1) + "\n")
        tmp.replace(self.path)


def load_transcript(path: str | pathlib.Path) -> dict:
    path = pathlib.Path(path)
    if not path.is_file():
        raise TranscriptError(f"transcript {path} not found")
    from mrbt_jax.safe_yaml import InputFileError, load_json_text, read_text_file

    try:  # transcripts hold whole prompts and replies: a larger limit than config files
        data = load_json_text(read_text_file(path, "transcript", TRANSCRIPT_MAX_BYTES), f"transcript {path}",
                              TRANSCRIPT_MAX_BYTES)
    except InputFileError as e:
        raise TranscriptError(str(e)) from None
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        got = data.get("format") if isinstance(data, dict) else type(data).__name__
        raise TranscriptError(f"transcript {path}: expected format {FORMAT!r}, got {got!r}")
    exchanges = data.get("exchanges")
    if not isinstance(exchanges, list):
        raise TranscriptError(f"transcript {path}: 'exchanges' must be a list")
    for i, ex in enumerate(exchanges):
        for k in ("key", "request", "reply"):
            if not isinstance(ex, dict) or k not in ex:
                raise TranscriptError(f"transcript {path}: exchanges[{i}] lacks {k!r}")
        if ChatRequest.from_json(ex["request"]).key() != ex["key"]:
            raise TranscriptError(f"transcript {path}: exchanges[{i}] key does not match its request "
                                  "(edited by hand?)")
    return data


class ReplayClient:
    """Serves recorded replies; requests with the same key are served in recorded order."""

    model = None

    def __init__(self, path: str | pathlib.Path):
        self.path = pathlib.Path(path)
        self.data = load_transcript(self.path)
        self._queues: dict[str, deque] = defaultdict(deque)
        for ex in self.data["exchanges"]:
            self._queues[ex["key"]].append(ex)
        self.served = 0
        self.scripted = bool(self.data.get("scripted", False))

    def complete(self, request: ChatRequest) -> ChatReply:
        key = request.key()
        queue = self._queues.get(key)
        if not queue:
            seen = "was already served" if key in self._queues else "is not in it"
            raise ReplayMissError(
                f"replay miss: request {key[:16]}... ({len(request.messages)} messages, after {self.served} "
                f"served) {seen}; transcript {self.path} has {len(self.data['exchanges'])} exchanges. The prompts, "
                "config or an earlier reply differ from the recorded run; record a new transcript "
                "(llm.mode=record). Last message of the request:\n" + request.last_user_message[:600])
        self.served += 1
        return ChatReply.from_json(queue.popleft()["reply"])

    @property
    def models(self) -> list[str]:
        return sorted({ex.get("model") or ex["reply"].get("model") or "" for ex in self.data["exchanges"]} - {""})
