"""The twin the MCP server describes the plant from: read once from the AAS server the MES
names, with the first caller's token (a viewer suffices), in a thread (the twin client is
synchronous)."""

from __future__ import annotations

import asyncio
from typing import Protocol

import anyio
import httpx

from flexprod.errors import FlexprodError
from flexprod.mcp_server.mes_link import MesLink, MesRefused
from flexprod.twin.client import TwinClient
from flexprod.twin.view import TwinPlant

__all__ = ["TwinCache"]


class _Caller(Protocol):
    @property
    def token(self) -> str | None: ...


class TwinCache:
    """The :class:`TwinPlant` of the MES's AAS server, read on first use."""

    def __init__(self, link: MesLink) -> None:
        self.link = link
        self._twin: TwinPlant | None = None
        self._lock = asyncio.Lock()

    async def twin(self, caller: _Caller) -> TwinPlant:
        async with self._lock:
            if self._twin is None:
                url = await self.link.aas_url(caller.token)
                auth = self.link.auth(caller.token)
                self._twin = await anyio.to_thread.run_sync(self._read, url, auth)
            return self._twin

    @staticmethod
    def _read(url: str, auth: httpx.Auth) -> TwinPlant:
        try:
            with TwinClient(url, auth=auth) as client:
                return client.plant()
        except FlexprodError as exc:
            raise MesRefused(f"cannot read the plant's twin from {url}: {exc}") from exc
