"""A chat-completions server on 127.0.0.1 that plays scripted replies, for offline client tests.

It speaks the part of the OpenAI protocol the client uses: POST <base>/chat/completions with a
JSON body, answered by a `chat.completion` object. Each script step is one of
    "text"                            reply with this assistant content
    {"status": 500}                   an HTTP error (JSON error body)
    {"sleep": 1.0, "content": "x"}    answer late (the client's timeout fires first)
    {"no_choices": True}              a 200 answer without choices
    {"raw": b"<html>", "status": 200}  these bytes as the body (content_type: application/json)
    {"body": {...}}                   this JSON object as the 200 body, whatever it holds
    callable(body) -> step            decide from the request (e.g. check what it carries)
Every request body is kept in `requests`; a request after the script ends gets HTTP 500 with
"script exhausted" and is counted in `exhausted` so tests notice.
"""

from __future__ import annotations

import json
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer


class ScriptedChatServer:
    def __init__(self, script=(), model: str = "scripted-test-server"):
        self.script = list(script)
        self.model = model
        self.requests: list[dict] = []
        self.headers: list[dict] = []
        self.exhausted = 0
        self._lock = threading.Lock()
        server = self

        class Handler(BaseHTTPRequestHandler):
            def do_POST(self):  # noqa: N802 (http.server API)
                n = int(self.headers.get("Content-Length") or 0)
                body = json.loads(self.rfile.read(n) or b"{}")
                with server._lock:
                    server.requests.append(body)
                    server.headers.append({k.lower(): v for k, v in self.headers.items()})
                    step = server.script.pop(0) if server.script else None
                    if step is None:
                        server.exhausted += 1
                if not self.path.endswith("/chat/completions"):
                    return self._send(404, {"error": {"message": f"no route {self.path}"}})
                if step is None:
                    return self._send(500, {"error": {"message": "script exhausted"}})
                if callable(step):
                    step = step(body)
                if isinstance(step, str):
                    step = {"content": step}
                if "sleep" in step:
                    time.sleep(step["sleep"])
                if "raw" in step:
                    return self._send_raw(step.get("status", 200), step["raw"],
                                          step.get("content_type", "application/json"))
                if "body" in step:
                    return self._send(200, step["body"])
                if "status" in step:
                    return self._send(step["status"], {"error": {"message": f"scripted HTTP {step['status']}"}})
                choices = [] if step.get("no_choices") else [{
                    "index": 0, "finish_reason": step.get("finish_reason", "stop"),
                    "message": {"role": "assistant", "content": step.get("content", "")}}]
                self._send(200, {"id": "cmpl-test", "object": "chat.completion", "created": 0,
                                 "model": server.model, "choices": choices,
                                 "usage": {"prompt_tokens": 0, "completion_tokens": 0, "total_tokens": 0}})

            def _send(self, code, obj):
                self._send_raw(code, json.dumps(obj).encode(), "application/json")

            def _send_raw(self, code, data, content_type):
                try:
                    self.send_response(code)
                    self.send_header("Content-Type", content_type)
                    self.send_header("Content-Length", str(len(data)))
                    self.end_headers()
                    self.wfile.write(data)
                except (BrokenPipeError, ConnectionResetError):  # the client gave up (timeout)
                    pass

            def log_message(self, *args):
                pass

        self.httpd = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.httpd.daemon_threads = True
        self.thread = threading.Thread(target=self.httpd.serve_forever, daemon=True)

    @property
    def base_url(self) -> str:
        return f"http://127.0.0.1:{self.httpd.server_address[1]}/v1"

    def __enter__(self):
        self.thread.start()
        return self

    def __exit__(self, *exc):
        self.httpd.shutdown()
        self.httpd.server_close()

    def last_user_message(self, i: int = -1) -> str:
        msgs = self.requests[i]["messages"]
        return next(m["content"] for m in reversed(msgs) if m["role"] == "user")
