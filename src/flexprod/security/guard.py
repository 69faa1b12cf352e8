"""The guard in front of every flexprod service: who may ask, from where, and with what body.

One ASGI middleware, installed by each app factory with the service's policy, checks in
this order and answers the first failure in the service's own error shape:

1. the ``Host`` header is on the allowlist (400): no DNS rebinding;
2. a bearer token the service knows (401), whose role covers the route (403);
3. a ``POST``/``PUT``/``PATCH`` with a body says ``Content-Type: application/json`` (415; one
   without a body may say nothing): a cross-site form or ``text/plain`` request, which
   browsers send without asking, never gets through;
4. the body fits the service's cap (413) and is strict, bounded JSON (422).

Only then does the route run, with the caller's :class:`Principal` in ``request.state``
(:func:`principal_of`) for the audit trail. Refusals are logged to ``flexprod.audit``.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from starlette.datastructures import Headers
from starlette.middleware.cors import CORSMiddleware
from starlette.requests import Request
from starlette.responses import JSONResponse, RedirectResponse
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from flexprod.security.hosts import HostAllowlist
from flexprod.security.strict_json import BodyRefused, check_json
from flexprod.security.tokens import Principal, Role, TokenSet

__all__ = ["CONSOLE_HEADER", "DEFAULT_MAX_BODY", "ENV_MAX_BODY_KIB", "SESSION_COOKIE",
           "AccessConfig", "ErrorBody", "Policy", "flexprod_error_body", "install_guard",
           "principal_of", "token_of"]

log = logging.getLogger("flexprod.audit")

#: the cap on a request body (a functionality call's parameters, an order, an invocation)
DEFAULT_MAX_BODY = 64 * 1024
ENV_MAX_BODY_KIB = "FLEXPROD_MAX_BODY_KIB"
_BODY_METHODS = frozenset({"POST", "PUT", "PATCH"})
_READ_METHODS = frozenset({"GET", "HEAD", "OPTIONS"})
_NOT_A_TOKEN = "\0"  # an Authorization header of another scheme: never valid
_ANONYMOUS_ADMIN = Principal("anonymous", Role.ADMIN)
_ANONYMOUS = Principal("anonymous", Role.VIEWER)  # on an open route only

#: (method, path) -> the role a route needs
#: the role a (method, path) needs; None: open to anyone (a page that shows no data)
Policy = Callable[[str, str], Role | None]
#: (HTTP status, error type, message, where in the body) -> the service's status and body
ErrorBody = Callable[[int, str, str, str | None], tuple[int, dict[str, Any]]]


def flexprod_error_body(status: int, kind: str, message: str, where: str | None = None
                        ) -> tuple[int, dict[str, Any]]:
    """The MES's error shape."""
    return status, {"error": {"type": kind, "message": message}}


def _env_max_body() -> int:
    raw = os.environ.get(ENV_MAX_BODY_KIB, "").strip()
    return int(float(raw) * 1024) if raw and float(raw) > 0 else DEFAULT_MAX_BODY


@dataclass(frozen=True)
class AccessConfig:
    """What a deployment decides: the tokens, the host names, the body cap, CORS.

    ``tokens=None`` is an open service (anyone is admin): only for tests in one process,
    which reach the app through ``httpx.ASGITransport``; no command starts one.
    """

    tokens: TokenSet | None
    hosts: HostAllowlist = field(default_factory=lambda: HostAllowlist.for_bind("127.0.0.1"))
    max_body: int = field(default_factory=_env_max_body)
    cors_origins: tuple[str, ...] = ()
    anonymous_read: bool = False  # viewer rights without a token (AAS clients read so)

    @classmethod
    def open(cls) -> AccessConfig:
        return cls(tokens=None, hosts=HostAllowlist(frozenset({"*"})))


def principal_of(request: Request) -> Principal | None:
    """Who made this request (None when the app runs without the guard)."""
    return getattr(request.state, "principal", None)


def token_of(request: Request) -> str | None:
    """The token this request came with (to act for its caller on another service that
    knows the same tokens, e.g. the MES forwarding an admin's fault to the plant)."""
    return getattr(request.state, "token", None)


#: the web console's session: the token in an HttpOnly, SameSite=Strict cookie (a browser's
#: EventSource cannot send an Authorization header)
SESSION_COOKIE = "flexprod_session"
#: a write authorised by the session cookie must carry this header: a cross-site page cannot
#: send it without a CORS preflight, which the service does not grant
CONSOLE_HEADER = "x-flexprod-console"


class _Guard:
    def __init__(self, app: ASGIApp, access: AccessConfig, policy: Policy,
                 error_body: ErrorBody, sign_in: str | None = None) -> None:
        self.app, self.access, self.policy, self.error_body = app, access, policy, error_body
        self.sign_in = sign_in  # where a browser without a session is sent (a page)

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] == "websocket":  # no service has one: never an unguarded way in
            await send({"type": "websocket.close", "code": 1008})
            return
        if scope["type"] != "http":  # lifespan
            await self.app(scope, receive, send)
            return
        headers = Headers(scope=scope)
        method, path = scope["method"], scope["path"]
        if not self.access.hosts.allows(headers.get("host")):
            host = (headers.get("host") or "")[:100]
            await self._refuse(scope, receive, send, 400, "host", f"the Host {host!r} is not "
                               "served here (start the service with --allow-host NAME)")
            return
        secret, by_cookie = _secret_of(headers)
        principal, status, message = self._principal(secret, self.policy(method, path))
        if principal is not None and by_cookie and method not in _READ_METHODS \
                and headers.get(CONSOLE_HEADER) != "1":
            principal, status, message = None, 403, (
                f"a write with the console's session needs the {CONSOLE_HEADER} header")
        if principal is None:
            if status == 401 and self.sign_in and method == "GET" \
                    and "text/html" in (headers.get("accept") or ""):
                await RedirectResponse(self.sign_in, status_code=303)(scope, receive, send)
                return
            await self._refuse(scope, receive, send, status, "unauthorized" if status == 401
                               else "forbidden", message)
            return
        scope.setdefault("state", {})["principal"] = principal
        scope["state"]["token"] = secret
        if method in _BODY_METHODS:
            refusal = await self._read_body(scope, receive, headers)
            if isinstance(refusal, tuple):
                await self._refuse(scope, receive, send, *refusal)
                return
            receive = refusal
        await self.app(scope, receive, send)

    def _principal(self, secret: str | None, needed: Role | None
                   ) -> tuple[Principal | None, int, str]:
        tokens = self.access.tokens
        if tokens is None:
            return _ANONYMOUS_ADMIN, 200, ""
        if needed is None:  # open: whoever it is (a valid token still names them)
            return (tokens.principal(secret) if secret else None) or _ANONYMOUS, 200, ""
        if not secret:
            if self.access.anonymous_read and Role.VIEWER.includes(needed):
                return Principal("anonymous", Role.VIEWER), 200, ""
            return None, 401, ("a bearer token is required (Authorization: Bearer TOKEN; "
                               "see docs/security.md)")
        who = tokens.principal(secret)
        if who is None:
            return None, 401, "the bearer token is not valid for this service"
        if not who.role.includes(needed):
            return None, 403, (f"the token {who.name!r} has the role {who.role.value}; "
                               f"this needs {needed.value}")
        return who, 200, ""

    async def _read_body(self, scope: Scope, receive: Receive, headers: Headers
                         ) -> Receive | tuple[int, str, str] | tuple[int, str, str, str | None]:
        """A receive that replays the checked body, or the refusal (status, type, message,
        where in the body)."""
        kind = (headers.get("content-type") or "").split(";")[0].strip().lower()
        declared = headers.get("content-length")
        bodiless = kind == "" and declared in (None, "0") and "transfer-encoding" not in headers
        if not bodiless and not (kind == "application/json" or (
                kind.startswith("application/") and kind.endswith("+json"))):
            return 415, "media_type", (f"send the body as application/json (got "
                                       f"{kind[:60] or 'no Content-Type'})")
        cap = self.access.max_body
        if declared is not None and declared.isdigit() and int(declared) > cap:
            return 413, "too_large", f"the body is larger than {cap // 1024} KiB"
        chunks, size = [], 0
        while True:
            message = await receive()
            if message["type"] != "http.request":
                break
            chunk = message.get("body", b"")
            size += len(chunk)
            if size > cap:
                return 413, "too_large", f"the body is larger than {cap // 1024} KiB"
            chunks.append(chunk)
            if not message.get("more_body", False):
                break
        body = b"".join(chunks)
        if body.strip():
            try:
                check_json(body)
            except BodyRefused as exc:
                return 422, "request", str(exc), exc.where
        return _replay(body, receive)

    async def _refuse(self, scope: Scope, receive: Receive, send: Send, status: int,
                      kind: str, message: str, where: str | None = None) -> None:
        client = scope.get("client") or ("?", 0)
        # %r: a path or a reason quoting the request is data, never a line of its own
        log.warning("refused %s %r from %s: %d %r", scope["method"][:10], scope["path"][:200],
                    client[0], status, message[:300])
        headers = {"WWW-Authenticate": 'Bearer realm="flexprod"'} if status == 401 else None
        status, body = self.error_body(status, kind, message, where)
        response = JSONResponse(body, status_code=status, headers=headers)
        await response(scope, receive, send)


def _secret_of(headers: Headers) -> tuple[str | None, bool]:
    """The bearer token of a request, and whether it came in the session cookie.

    An Authorization header that is not a bearer token is no token (401), never the cookie's.
    """
    auth = headers.get("authorization")
    if auth is not None:
        scheme, _, secret = auth.partition(" ")
        if scheme.lower() != "bearer":
            return _NOT_A_TOKEN, False
        return secret.strip() or None, False
    for part in (headers.get("cookie") or "").split(";"):
        name, _, value = part.strip().partition("=")
        if name == SESSION_COOKIE and value:
            return value, True
    return None, False


def _replay(body: bytes, receive: Receive) -> Receive:
    sent = False

    async def replayed() -> Message:
        nonlocal sent
        if not sent:
            sent = True
            return {"type": "http.request", "body": body, "more_body": False}
        return await receive()  # after the body: wait for the disconnect, as ASGI does

    return replayed


def install_guard(app: Any, access: AccessConfig | None, policy: Policy,
                  error_body: ErrorBody = flexprod_error_body,
                  sign_in: str | None = None) -> None:
    """Put the guard (and CORS, only if origins are configured) in front of ``app``;
    ``sign_in``: the page a browser is sent to instead of a 401 (the web console's)."""
    access = access or AccessConfig.open()
    app.add_middleware(_Guard, access=access, policy=policy, error_body=error_body,
                       sign_in=sign_in)
    if access.cors_origins:  # outermost: a preflight is answered before the token is asked
        app.add_middleware(CORSMiddleware, allow_origins=list(access.cors_origins),
                           allow_methods=["GET", "POST", "DELETE"],
                           allow_headers=["Authorization", "Content-Type", "Idempotency-Key"])
