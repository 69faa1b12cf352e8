"""A local client cannot write another address into the audit trail: found by attacking, a
request with ``X-Forwarded-For: 6.6.6.6`` was logged as coming from 6.6.6.6 (uvicorn believes
forwarding headers from 127.0.0.1 by default, and every local user is 127.0.0.1)."""

from __future__ import annotations

import logging

import httpx
import pytest
from fastapi import FastAPI, Request

from flexprod.security.guard import AccessConfig, install_guard
from flexprod.security.hosts import HostAllowlist
from flexprod.security.tokens import Principal, Role, TokenSet
from flexprod.stack import ServerThread

FORGED = {"X-Forwarded-For": "6.6.6.6", "X-Forwarded-Proto": "https",
          "Forwarded": "for=6.6.6.6;proto=https"}


def _app() -> FastAPI:
    app = FastAPI()

    @app.get("/whoami")
    async def whoami(request: Request) -> dict[str, str]:
        return {"client": request.client.host if request.client else "",
                "scheme": request.url.scheme}

    return app


def test_forwarding_headers_are_not_believed(caplog: pytest.LogCaptureFixture) -> None:
    token = "forwarded-test-token-0001"
    access = AccessConfig(tokens=TokenSet([(token, Principal("tester", Role.ADMIN))]),
                          hosts=HostAllowlist.for_bind("127.0.0.1"))
    app = _app()
    install_guard(app, access, lambda method, path: Role.VIEWER)
    server = ServerThread(app, name="forwarded test").start()
    try:
        seen = httpx.get(server.url + "/whoami", headers={
            **FORGED, "Authorization": f"Bearer {token}"}).json()
        assert seen == {"client": "127.0.0.1", "scheme": "http"}
        with caplog.at_level(logging.WARNING, logger="flexprod"):
            assert httpx.get(server.url + "/whoami", headers=FORGED).status_code == 401
        refused = [r.getMessage() for r in caplog.records if "refused" in r.getMessage()]
        assert refused and all("127.0.0.1" in m and "6.6.6.6" not in m for m in refused)
    finally:
        server.stop()
