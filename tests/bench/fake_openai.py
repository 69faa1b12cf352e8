"""A tiny OpenAI-compatible chat server on a loopback port, answering from a script.

Each request to ``/v1/chat/completions`` gets the next canned completion. ``http://CONTROL`` in
a completion is replaced by the control-service base URL found in the prompt, so canned
operator answers can be written before the stack (and its free ports) exists.
:func:`script_for` writes the canned answers for a task from the built-in planner: the manager's
chain (optionally a flawed first answer that needs a repair round) and each operator's calls.
"""

from __future__ import annotations

import json
import re
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any

from flexprod.model.description import PlantDescription
from flexprod.model.semantics import apply_call
from flexprod.model.state import PlantState

CONTROL = "http://CONTROL"
_URL = re.compile(r"(https?://[^/\s\"']+)/[a-z][a-z0-9_]*/functionalities/")


class FakeOpenAI:
    def __init__(self, answers: list[str]) -> None:
        self.answers = list(answers)
        self.prompts: list[str] = []
        self.lock = threading.Lock()

    def next_answer(self, prompt: str) -> str:
        with self.lock:
            self.prompts.append(prompt)
            i = len(self.prompts) - 1
            text = self.answers[i] if i < len(self.answers) else "Refused: the script ran out"
        found = _URL.search(prompt)
        if found:
            text = text.replace(CONTROL, found.group(1))
        return text


@contextmanager
def serve(answers: list[str]) -> Iterator[tuple[str, FakeOpenAI]]:
    """Run the fake on 127.0.0.1:<free port>; yields (base URL ending in /v1, the fake)."""
    fake = FakeOpenAI(answers)

    class Handler(BaseHTTPRequestHandler):
        def log_message(self, *args: Any) -> None:
            pass

        def do_POST(self) -> None:  # noqa: N802 - the http.server API
            body = json.loads(self.rfile.read(int(self.headers.get("Content-Length", 0))))
            if not self.path.endswith("/chat/completions"):
                self.send_response(404)
                self.end_headers()
                return
            prompt = "\n".join(str(m.get("content", "")) for m in body.get("messages", []))
            text = fake.next_answer(prompt)
            reply = {
                "id": f"chatcmpl-{len(fake.prompts)}", "object": "chat.completion",
                "created": 0, "model": body.get("model", "fake"),
                "choices": [{"index": 0, "finish_reason": "stop",
                             "message": {"role": "assistant", "content": text}}],
                "usage": {"prompt_tokens": len(prompt) // 4 + 1,
                          "completion_tokens": len(text) // 4 + 1,
                          "total_tokens": len(prompt) // 4 + len(text) // 4 + 2},
            }
            data = json.dumps(reply).encode()
            self.send_response(200)
            self.send_header("Content-Type", "application/json")
            self.send_header("Content-Length", str(len(data)))
            self.end_headers()
            self.wfile.write(data)

    server = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        yield f"http://127.0.0.1:{server.server_address[1]}/v1", fake
    finally:
        server.shutdown()
        server.server_close()


def script_for(task: str, plant: PlantDescription, state: PlantState,
               flawed_first: list[str] | None = None) -> tuple[list[str], PlantState]:
    """Canned answers for one order of ``task``: manager chain, then each operator's calls.

    With ``flawed_first`` (a skill chain), the manager's first answer is that chain and the
    second the planner's (the repair round). Returns the answers and the state after the order.
    """
    from flexprod.agents.operator_search import search_calls
    from flexprod.agents.planner import plan_task
    from flexprod.twin.view import twin_from_description

    twin = twin_from_description(plant, CONTROL)
    plan = plan_task(task, twin, state)
    if not plan.planned:
        return [f"Refused: {plan.reason}"], state
    chain = "{" + " – ".join(f"({s.skill})" for s in plan.steps) + "}"
    answers = []
    if flawed_first is not None:
        answers.append("{" + " – ".join(f"({s})" for s in flawed_first) + "}")
    answers.append(chain)
    st = state.copy()
    for step in plan.steps:
        calls = search_calls(twin, st, step)
        answers.append(json.dumps([c.model_dump() for c in calls]))
        for c in calls:
            st = apply_call(plant, st, step.module, c.action, c.params).state
    return answers, st
