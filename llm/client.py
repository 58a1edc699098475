"""Chat-completion clients: an OpenAI-compatible HTTP client and the request/reply records.

Every exchange goes through `ChatClient.complete(ChatRequest) -> ChatReply`. The request is a
plain record with a canonical JSON form; its SHA-256 is the key under which transcripts store
the reply (see `llm.transcript`). The model name is not part of the key, so a transcript
replays under any configured model name; the model that answered is stored with each reply.

Configuration (first match wins): explicit arguments or config keys, then the environment
variables MRBT_LLM_BASE_URL / OPENAI_BASE_URL (server), the variable named by `api_key_env`
(default MRBT_LLM_API_KEY, then OPENAI_API_KEY) for the key, MRBT_LLM_MODEL for the model.
Keys are never read from config files nor written anywhere.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import time
from typing import Callable, Protocol

DEFAULT_KEY_ENV = "MRBT_LLM_API_KEY"
FALLBACK_KEY_ENV = "OPENAI_API_KEY"
BASE_URL_ENVS = ("MRBT_LLM_BASE_URL", "OPENAI_BASE_URL")
MODEL_ENV = "MRBT_LLM_MODEL"
#: sent when a server is configured without a key (local servers commonly ignore it)
NO_KEY_PLACEHOLDER = "no-key"


class LLMError(RuntimeError):
    """Base class of the pipeline's client errors (clean, reportable failures)."""


class LLMConfigError(LLMError):
    """No server, key or model configured, or an invalid setting."""


class LLMUnavailableError(LLMError):
    """The server did not give a usable answer after every retry (timeouts, 5xx, connection)."""


class LLMRequestError(LLMError):
    """The server refused the request (4xx other than 408/429): retrying would not help."""


def image_part(path) -> dict:
    """An OpenAI-compatible content part carrying a PNG file inline, as a base64 data URL (a local
    server cannot fetch our files, and the request key then covers the image bytes)."""
    import base64
    import pathlib

    data = base64.b64encode(pathlib.Path(path).read_bytes()).decode("ascii")
    return {"type": "image_url", "image_url": {"url": f"data:image/png;base64,{data}"}}


def with_images(text: str, images=()) -> str | tuple[dict, ...]:
    """A message's content: the text alone, or a content list of the text and one part per image."""
    if not images:
        return text
    return ({"type": "text", "text": text}, *(image_part(p) for p in images))


def content_text(content) -> str:
    """The text of a message's content, whether a string or a content list."""
    if isinstance(content, str):
        return content
    return "\n".join(part.get("text", "") for part in content if part.get("type") == "text")


@dataclasses.dataclass(frozen=True)
class ChatRequest:
    # (role, content): content is a string, or a tuple of content parts (text and image_url dicts)
    messages: tuple[tuple[str, str | tuple[dict, ...]], ...]
    temperature: float | None = 0.0
    seed: int | None = 0
    max_tokens: int | None = None
    json_mode: bool = False

    def to_json(self) -> dict:
        return {
            "messages": [{"role": r, "content": c if isinstance(c, str) else list(c)} for r, c in self.messages],
            "temperature": self.temperature,
            "seed": self.seed,
            "max_tokens": self.max_tokens,
            "json_mode": self.json_mode,
        }

    @classmethod
    def from_json(cls, d: dict) -> "ChatRequest":
        return cls(
            messages=tuple((m["role"], m["content"] if isinstance(m["content"], str) else tuple(m["content"]))
                           for m in d["messages"]),
            temperature=d.get("temperature"),
            seed=d.get("seed"),
            max_tokens=d.get("max_tokens"),
            json_mode=bool(d.get("json_mode", False)),
        )

    def key(self) -> str:
        """SHA-256 of the canonical JSON of the request (sorted keys, no whitespace)."""
        canon = json.dumps(self.to_json(), sort_keys=True, separators=(",", ":"), ensure_ascii=True)
        return hashlib.sha256(canon.encode()).hexdigest()

    @property
    def last_user_message(self) -> str:
        for role, content in reversed(self.messages):
            if role == "user":
                return content_text(content)
        return ""


@dataclasses.dataclass(frozen=True)
class ChatReply:
    content: str  # "" when the server returned no text
    model: str
    finish_reason: str | None = None
    seconds: float = 0.0

    def to_json(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_json(cls, d: dict) -> "ChatReply":
        return cls(content=d.get("content") or "", model=d.get("model") or "", finish_reason=d.get("finish_reason"),
                   seconds=float(d.get("seconds") or 0.0))


class ChatClient(Protocol):
    #: the model name the client asks for (None for replay, where the transcript says)
    model: str | None

    def complete(self, request: ChatRequest) -> ChatReply: ...


@dataclasses.dataclass(frozen=True)
class ServerSettings:
    base_url: str | None
    api_key: str
    model: str


def resolve_server(base_url: str | None = None, model: str | None = None,
                   api_key_env: str | None = None, environ: dict | None = None) -> ServerSettings:
    """Server, key and model from arguments and the environment; a clear error when unset."""
    env = os.environ if environ is None else environ
    base_url = base_url or next((env[v] for v in BASE_URL_ENVS if env.get(v)), None)
    key_envs = [api_key_env] if api_key_env else [DEFAULT_KEY_ENV, FALLBACK_KEY_ENV]
    api_key = next((env[v] for v in key_envs if env.get(v)), None)
    model = model or env.get(MODEL_ENV)
    if not base_url and not api_key:
        raise LLMConfigError(
            "no LLM server configured: set llm.base_url=<url> (or MRBT_LLM_BASE_URL) for an "
            "OpenAI-compatible server, and/or put an API key in "
            + " or ".join(key_envs)
            + "; to run without a server use llm.mode=replay with a recorded transcript"
        )
    if not model:
        raise LLMConfigError(f"no model configured: set llm.model=<name> or {MODEL_ENV}")
    return ServerSettings(base_url=base_url, api_key=api_key or NO_KEY_PLACEHOLDER, model=model)


class OpenAIChatClient:
    """Chat completions over HTTP with the `openai` package, with our own bounded retries.

    The openai package's built-in retries are turned off so that the attempts, their backoff and
    their errors are ours to count, log and test. Retried: timeouts, connection errors, HTTP 408,
    409, 429 and 5xx, and replies without any choice. Not retried: other 4xx (a bad key or an
    unknown model will not get better).
    """

    def __init__(self, settings: ServerSettings, timeout_s: float = 120.0, max_retries: int = 3,
                 backoff_s: float = 2.0, sleep: Callable[[float], None] = time.sleep,
                 log: Callable[[str], None] | None = None):
        import openai  # imported here: replay needs no HTTP stack

        if timeout_s <= 0:
            raise LLMConfigError(f"llm.timeout_s must be positive, got {timeout_s}")
        if max_retries < 0:
            raise LLMConfigError(f"llm.max_retries must be >= 0, got {max_retries}")
        if backoff_s < 0:  # time.sleep refuses a negative delay, at the first retry
            raise LLMConfigError(f"llm.backoff_s must be >= 0, got {backoff_s}")
        self._openai = openai
        self.settings = settings
        self.model = settings.model
        self.timeout_s = float(timeout_s)
        self.max_retries = int(max_retries)
        self.backoff_s = float(backoff_s)
        self._sleep = sleep
        self._log = log or (lambda msg: None)
        self._client = openai.OpenAI(api_key=settings.api_key, base_url=settings.base_url,
                                     timeout=self.timeout_s, max_retries=0)

    def complete(self, request: ChatRequest) -> ChatReply:
        errors = []
        for attempt in range(self.max_retries + 1):
            if attempt:
                delay = min(self.backoff_s * 2 ** (attempt - 1), 60.0)
                self._log(f"retry {attempt}/{self.max_retries} in {delay:.1f}s after: {errors[-1]}")
                self._sleep(delay)
            t0 = time.monotonic()
            try:
                reply = self._call(request)
            except _Retryable as e:
                errors.append(str(e))
                continue
            return dataclasses.replace(reply, seconds=time.monotonic() - t0)
        # one bounded line however many attempts: each distinct error once, with its count
        counts = {e: errors.count(e) for e in errors}
        summary = "; ".join(e if n == 1 else f"{e} ({n} times)" for e, n in counts.items())
        raise LLMUnavailableError(_short(
            f"no answer from {self.settings.base_url or 'the OpenAI API'} (model {self.model}) after "
            f"{self.max_retries + 1} attempt(s): {summary}", 480))

    def _call(self, request: ChatRequest) -> ChatReply:
        o = self._openai
        kwargs = dict(model=self.model, messages=request.to_json()["messages"])
        if request.temperature is not None:
            kwargs["temperature"] = request.temperature
        if request.seed is not None:
            kwargs["seed"] = request.seed
        if request.max_tokens is not None:
            kwargs["max_tokens"] = request.max_tokens
        if request.json_mode:
            kwargs["response_format"] = {"type": "json_object"}
        try:
            resp = self._client.chat.completions.create(**kwargs)
        except o.APITimeoutError:
            raise _Retryable(f"timed out after {self.timeout_s:g}s") from None
        except o.APIConnectionError as e:
            raise _Retryable(f"connection failed ({e})") from None
        except o.APIStatusError as e:
            code = e.status_code
            detail = _short(getattr(e, "message", "") or str(e))
            if code in (408, 409, 429) or code >= 500:
                raise _Retryable(f"HTTP {code}: {detail}") from None
            raise LLMRequestError(f"the server refused the request: HTTP {code}: {detail}") from None
        except o.APIResponseValidationError as e:
            raise _Retryable(f"malformed response ({_short(str(e))})") from None
        except ValueError as e:  # the SDK parses the body itself: an HTTP 200 whose body is not JSON
            raise _Retryable(f"HTTP 200 whose body is not JSON ({_short(str(e), 100)})") from None
        if isinstance(resp, (str, bytes)):  # a body the SDK could not read as an object (text/html)
            raise _Retryable(f"HTTP 200 whose body is not a chat completion: {_short(repr(resp), 100)}")
        choices = getattr(resp, "choices", None) or []
        if not isinstance(choices, list):
            raise _Retryable(f"malformed response: choices is {type(choices).__name__}, not a list")
        if not choices:
            raise _Retryable("response without choices")
        msg = getattr(choices[0], "message", None)
        if msg is None:
            raise _Retryable("malformed response: a choice without a message")
        content = getattr(msg, "content", None) or ""
        if not isinstance(content, str):
            raise _Retryable(f"malformed response: message content is {type(content).__name__}, not text")
        return ChatReply(content=content, model=getattr(resp, "model", None) or self.model,
                         finish_reason=getattr(choices[0], "finish_reason", None))


class _Retryable(Exception):
    pass


def _short(text: str, n: int = 300) -> str:
    text = " ".join(str(text).split())
    return text if len(text) <= n else text[: n - 3] + "..."
