"""``HEAD`` wherever ``GET`` is served, and ``OPTIONS`` that says which methods a resource has
(HTTP semantics, RFC 9110 §9.3.2 and §9.3.7).

FastAPI routes answer only the methods they declare, so a ``HEAD`` of a resource the server
reads out with ``GET`` would be a 405 (AAS clients use it to ask whether a shell exists), and
so would ``OPTIONS``. A CORS preflight is answered before this, by the CORS middleware.
"""

from __future__ import annotations

from starlette.types import ASGIApp, Message, Receive, Scope, Send

__all__ = ["HeadAndOptions"]


class HeadAndOptions:
    """Serve ``HEAD`` as ``GET`` without its body; answer ``OPTIONS`` with 204 and ``Allow``."""

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or scope["method"] not in ("HEAD", "OPTIONS"):
            await self.app(scope, receive, send)
            return
        if scope["method"] == "OPTIONS":
            await self.app(scope, receive, _options_answer(send))
            return

        async def headers_only(message: Message) -> None:
            if message["type"] == "http.response.body":
                if not message.get("more_body", False):
                    await send({"type": "http.response.body", "body": b""})
                return
            await send(message)

        await self.app({**scope, "method": "GET"}, receive, headers_only)


def _options_answer(send: Send) -> Send:
    """The routes answer ``OPTIONS`` with a 405 that names their methods in ``Allow``: that
    becomes a 204 with those methods, ``HEAD`` with ``GET``, and ``OPTIONS``. Any other answer
    (404: no such resource) goes out as it is."""
    state = {"rewritten": False}

    async def rewrite(message: Message) -> None:
        if message["type"] == "http.response.start":
            headers = dict(message.get("headers", []))
            allow = headers.get(b"allow")
            if message["status"] == 405 and allow is not None:
                methods = {m.strip() for m in allow.decode().split(",") if m.strip()}
                if "GET" in methods:
                    methods.add("HEAD")
                state["rewritten"] = True
                await send({"type": "http.response.start", "status": 204, "headers": [
                    (b"allow", ", ".join(sorted(methods | {"OPTIONS"})).encode())]})
                return
        elif state["rewritten"]:
            if not message.get("more_body", False):
                await send({"type": "http.response.body", "body": b""})
            return
        await send(message)

    return rewrite
