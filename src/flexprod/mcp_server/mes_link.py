"""The MCP server's one way to the plant: the MES's HTTP API, with the caller's token.

Every tool is a request to the MES (which verifies, plans, runs and records who asked) or a
read of the AAS server the MES names; the MCP server never holds a plant URL. A refusal of
the MES (401, 403, 409, 422 …) becomes :class:`MesRefused` with the MES's own message, so the
agent host shows why.
"""

from __future__ import annotations

from typing import Any
from urllib.parse import urlsplit

import httpx

from flexprod.errors import FlexprodError
from flexprod.mcp_server.redact import only_known_origins
from flexprod.security.client import BearerAuth

__all__ = ["MesLink", "MesRefused"]


class MesRefused(FlexprodError):
    """The MES (or the AAS server) said no; ``status`` is its HTTP status, None: no answer."""

    def __init__(self, message: str, status: int | None = None) -> None:
        super().__init__(message)
        self.status = status


def _refusal(resp: httpx.Response, what: str) -> MesRefused:
    try:
        err = resp.json().get("error", {})
        message = str(err.get("message") or resp.text[:300])
    except (ValueError, AttributeError):
        message = resp.text[:300] or resp.reason_phrase
    return MesRefused(f"{what} answered {resp.status_code}: {message}", resp.status_code)


class MesLink:
    """An async client of one MES (and of the AAS server it names), for MCP tools.

    ``token``: the token this process acts with (stdio); None: ``FLEXPROD_TOKEN`` or the one
    the MES published. A tool called over HTTP passes its caller's own token instead.
    """

    def __init__(self, mes_url: str, *, token: str | None = None, timeout_s: float = 30.0,
                 transport: httpx.AsyncBaseTransport | None = None) -> None:
        self.mes_url = mes_url.rstrip("/")
        self._auth = BearerAuth(token)
        self._http = httpx.AsyncClient(timeout=timeout_s, transport=transport)
        self._aas_url: str | None = None
        self._whoami: str | None = None

    async def aclose(self) -> None:
        await self._http.aclose()

    def auth(self, token: str | None) -> httpx.Auth:
        """The caller's token, or (None) this process's own."""
        return BearerAuth(token) if token is not None else self._auth

    async def _send(self, method: str, url: str, what: str, token: str | None,
                    **kwargs: Any) -> httpx.Response:
        auth = self.auth(token)
        try:
            resp = await self._http.request(method, url, auth=auth, **kwargs)
        except httpx.HTTPError as exc:
            raise MesRefused(f"cannot reach {what} at {url}: {exc!r}") from exc
        if not resp.is_success:
            raise _refusal(resp, what)
        return resp

    async def mes(self, method: str, path: str, *, token: str | None = None,
                  **kwargs: Any) -> Any:
        """The JSON answer of one MES request, naming no address but the MES's and the AAS
        server's (a reason that names a control service shows it as ``<plant>``)."""
        try:
            resp = await self._send(method, self.mes_url + path, "the MES", token, **kwargs)
            answer = resp.json()
        except MesRefused as exc:
            raise MesRefused(only_known_origins(str(exc), self._origins()), exc.status
                             ) from exc
        except ValueError as exc:
            raise MesRefused(f"the MES at {self.mes_url} answered {path} with no JSON") from exc
        return only_known_origins(answer, self._origins())

    def _origins(self) -> set[str]:
        """The origins a host may see: the MES's and (once asked) the AAS server's."""
        urls = [self.mes_url, *([self._aas_url] if self._aas_url else [])]
        return {f"{p.scheme}://{p.netloc}".lower() for p in map(urlsplit, urls)}

    async def whoami(self) -> str | None:
        """Who this process's own token names, "name (role)" (None: the MES does not know
        it; each tool call then says why)."""
        if self._whoami is None:
            try:
                me = await self.mes("GET", "/whoami")
            except MesRefused:
                return None
            self._whoami = f"{me.get('name') or 'anyone'} ({me.get('role')})"
        return self._whoami

    async def aas_url(self, token: str | None = None) -> str:
        """The AAS server the MES reads its twin from (asked once)."""
        if self._aas_url is None:
            try:  # as the MES wrote it: the answers shown to a host are told apart by it
                index = (await self._send("GET", self.mes_url + "/", "the MES", token)).json()
            except ValueError as exc:
                raise MesRefused(f"the MES at {self.mes_url} answered / with no JSON") from exc
            url = index.get("aas_url") if isinstance(index, dict) else None
            if not isinstance(url, str) or not url.startswith(("http://", "https://")):
                raise MesRefused("the MES names no AAS server (GET / has no aas_url)")
            self._aas_url = url.rstrip("/")
        return self._aas_url

    async def aas(self, path: str, *, token: str | None = None,
                  params: dict[str, Any] | None = None) -> Any:
        """The JSON answer of a read of the AAS server (``path`` below its base)."""
        base = await self.aas_url(token)
        resp = await self._send("GET", base + path, "the AAS server", token, params=params)
        return resp.json()

    async def aas_list(self, path: str, *, token: str | None = None) -> list[dict[str, Any]]:
        """Every item of a paged AAS list (``/shells``, ``/submodels``)."""
        items: list[dict[str, Any]] = []
        cursor: str | None = None
        for _ in range(1000):  # a server that pages forever is stopped
            page = await self.aas(path, token=token,
                                  params={"limit": 200, **({"cursor": cursor} if cursor else {})})
            items += [i for i in page.get("result", []) if isinstance(i, dict)]
            cursor = (page.get("paging_metadata") or {}).get("cursor")
            if not cursor or not page.get("result"):
                return items
        raise MesRefused(f"the AAS server's {path} never ends (1000 pages)")
