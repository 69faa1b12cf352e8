"""The MES's adapter to the plant's control services, at the URLs the twin holds only.

Every request goes through :meth:`PlantClient._guard`: a URL that is not in
``twin.allowed_urls`` is refused before anything is sent. The URL's scheme picks the
transport: ``http(s)://`` goes through httpx, ``opc.tcp://`` through
:class:`~flexprod.mes.opcua_client.OpcUaPlantClient` (same outcomes). httpx errors become
:class:`~flexprod.errors.ExecutionError` here; HTTP error answers are returned as a
:class:`CallOutcome` (the executor decides: retry, re-plan, hold), not raised.
"""

from __future__ import annotations

import asyncio
import json
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import httpx

from flexprod.errors import ExecutionError, InvariantError
from flexprod.model.state import PlantState
from flexprod.security.client import BearerAuth, client_token
from flexprod.twin.interfaces import OPCUA_SCHEME
from flexprod.twin.view import TwinPlant, state_from_statuses

if TYPE_CHECKING:
    from flexprod.mes.opcua_client import OpcUaPlantClient

__all__ = ["CallOutcome", "PlantClient", "is_opcua"]


def is_opcua(url: str) -> bool:
    """Whether ``url`` is an OPC UA address (``opc.tcp://…``)."""
    return url[:len(OPCUA_SCHEME) + 3].lower() == OPCUA_SCHEME + "://"


@dataclass(frozen=True)
class CallOutcome:
    """What became of one functionality call."""

    ok: bool
    http_status: int | None  # None: no answer (timeout, connection lost)
    body: Any
    error_type: str | None = None  # the plant's error type, or "timeout" / "connection"
    retryable: bool = False
    message: str = ""

    @property
    def answered(self) -> bool:
        """Whether the plant answered at all (so the outcome is known)."""
        return self.http_status is not None


class PlantClient:
    """Calls functionalities and reads live status, through one ``httpx.AsyncClient``."""

    def __init__(self, twin: TwinPlant, client: httpx.AsyncClient | None = None, *,
                 timeout_s: float = 60.0, auth: httpx.Auth | None = None) -> None:
        self.twin = twin
        self.timeout_s = timeout_s
        self._own = client is None
        # the token: ``auth``, else FLEXPROD_TOKEN or the one each control service published
        self._auth = auth
        self._client = client or httpx.AsyncClient(timeout=timeout_s,
                                                   auth=auth or BearerAuth())
        self._opcua: OpcUaPlantClient | None = None

    def _token_for(self, url: str) -> str | None:
        """The token an OPC UA session sends as its password: the one REST would send."""
        if isinstance(self._auth, BearerAuth) and self._auth.token:
            return self._auth.token
        return client_token(url)

    @property
    def opcua(self) -> OpcUaPlantClient:
        """The OPC UA transport (asyncua is imported only when a twin holds opc.tcp URLs)."""
        if self._opcua is None:
            from flexprod.mes.opcua_client import OpcUaPlantClient

            self._opcua = OpcUaPlantClient(self._token_for, self.timeout_s)
        return self._opcua

    async def aclose(self) -> None:
        if self._opcua is not None:
            await self._opcua.aclose()
            self._opcua = None
        if self._own:
            await self._client.aclose()

    def _guard(self, url: str) -> None:
        if url not in self.twin.allowed_urls:
            raise ExecutionError(f"refused to call {url!r}: the digital twin holds no such URL")

    async def call(self, url: str, params: dict[str, Any], idempotency_key: str,
                   timeout_s: float | None = None) -> CallOutcome:
        """POST one functionality with its idempotency key; never raises for HTTP errors."""
        if url not in self.twin.call_urls:
            raise ExecutionError(f"refused to call {url!r}: the digital twin holds no "
                                 "functionality at that URL")
        if is_opcua(url):
            return await self.opcua.call(url, params, idempotency_key, timeout_s)
        try:
            resp = await self._client.post(
                url, json=params, headers={"Idempotency-Key": idempotency_key},
                timeout=timeout_s or self.timeout_s)
        except httpx.TimeoutException as exc:
            return CallOutcome(False, None, None, "timeout", True,
                               f"no answer within {timeout_s or self.timeout_s:g} s ({exc!r})")
        except httpx.HTTPError as exc:
            return CallOutcome(False, None, None, "connection", True, f"{exc!r}")
        try:
            body = resp.json()
        except ValueError:
            body = {"text": resp.text[:500]}
        if resp.is_success:
            return CallOutcome(True, resp.status_code, body)
        err = body.get("error", {}) if isinstance(body, dict) else {}
        return CallOutcome(False, resp.status_code, body, str(err.get("type") or "http"),
                           bool(err.get("retryable", False)),
                           str(err.get("message") or f"HTTP {resp.status_code}"))

    async def status(self, module: str) -> dict[str, Any]:
        url = self.twin.status_urls.get(module)
        if url is None:
            raise ExecutionError(f"the digital twin holds no status URL for {module!r}")
        self._guard(url)
        try:
            if is_opcua(url):
                body = json.loads(await self.opcua.read_text(url))
            else:
                resp = await self._client.get(url, timeout=self.timeout_s)
                resp.raise_for_status()
                body = resp.json()
        except (httpx.HTTPError, ValueError) as exc:
            raise ExecutionError(f"cannot read the live status of {module} at {url}: "
                                 f"{exc!r}") from exc
        if not isinstance(body, dict):
            raise ExecutionError(f"the status of {module} at {url} is not a JSON object")
        return body

    async def events_since(self, seq: int, last: int | None = None) -> list[dict[str, Any]]:
        """The plant's events after ``seq`` (JSON records; only the ``last`` N if given),
        from the twin's events service."""
        url = self.twin.events_url
        if url is None:
            raise ExecutionError("the digital twin holds no events service")
        self._guard(url)
        try:
            if is_opcua(url):
                body = json.loads(await self.opcua.call_text(url, _event_args(seq, last)))
            else:
                params: dict[str, int] = {"since": seq} | ({"last": last} if last else {})
                resp = await self._client.get(url, params=params, timeout=self.timeout_s)
                resp.raise_for_status()
                body = resp.json()
        except (httpx.HTTPError, ValueError) as exc:
            raise ExecutionError(f"cannot read the plant's events at {url}: {exc!r}") from exc
        if not isinstance(body, list):
            raise ExecutionError(f"the events at {url} are not a JSON list")
        return [e for e in body if isinstance(e, dict)]

    async def recent_events(self, module: str, last: int = 8) -> list[str]:
        """The module's last events in the paper's log form (what an LLM operator is shown
        to react to the unexpected); empty if the twin holds no events service."""
        url = self.twin.events_url
        if url is None:
            return []
        self._guard(url)
        try:
            if is_opcua(url):
                text = await self.opcua.call_text(url, _event_args(0, last, module, "text"))
            else:
                resp = await self._client.get(url, params={"module": module, "last": last,
                                                           "format": "text"},
                                              timeout=self.timeout_s)
                resp.raise_for_status()
                text = resp.text
        except httpx.HTTPError as exc:
            raise ExecutionError(f"cannot read the events of {module} at {url}: {exc!r}"
                                 ) from exc
        return [line for line in text.splitlines() if line.strip()]

    async def faults(self, method: str, body: Any = None, *, token: str | None = None
                     ) -> tuple[int, Any]:
        """The plant's disturbance service, acting for the caller: ``GET`` the armed faults,
        ``POST`` one, ``DELETE`` them all. ``token`` is the caller's own (the plant decides
        whether it may: injecting is an admin's right there too); (status, answer)."""
        url = self.twin.faults_url
        if url is None:
            raise ExecutionError("the digital twin holds no faults service for this plant")
        self._guard(url)

        def as_caller(request: httpx.Request) -> httpx.Request:
            if token is not None:
                request.headers["Authorization"] = f"Bearer {token}"
            return request

        try:
            resp = await self._client.request(method, url, json=body, timeout=self.timeout_s,
                                              auth=as_caller if token is not None
                                              else httpx.USE_CLIENT_DEFAULT)
        except httpx.HTTPError as exc:
            raise ExecutionError(f"cannot reach the plant's faults service at {url}: "
                                 f"{exc!r}") from exc
        try:
            return resp.status_code, resp.json()
        except ValueError:
            return resp.status_code, {"error": {"type": "plant", "message": resp.text[:300]}}

    async def statuses(self, modules: list[str] | None = None) -> dict[str, dict[str, Any]]:
        """The live status of every module, or of ``modules`` (read concurrently)."""
        names = list(self.twin.status_urls) if modules is None else list(modules)
        bodies = await asyncio.gather(*(self.status(m) for m in names))
        return dict(zip(names, bodies, strict=True))

    async def live_state(self, attempts: int = 8) -> PlantState:
        """The plant state rebuilt from the status services, as one consistent snapshot.

        The modules are read one by one while other orders' calls go on, so a workpiece that
        moved between two reads shows up twice (at the robot and at the module). Such a
        torn snapshot is read again; the modules an order's step works on are held by that
        order, so they cannot change under it.
        """
        for _ in range(attempts):
            state = state_from_statuses(await self.statuses())
            try:
                state.check_invariant()
            except InvariantError:
                await asyncio.sleep(0.005)
                continue
            return state
        raise ExecutionError(f"no consistent snapshot of the plant in {attempts} reads: "
                             "workpieces keep moving between the status reads")


def _event_args(since: int, last: int | None, module: str = "", fmt: str = "json"
                ) -> list[Any]:
    """The arguments of the plant object's ``events_since`` method (docs/opcua.md)."""
    from asyncua import ua

    return [ua.Variant(int(since), ua.VariantType.Int64),
            ua.Variant(int(last or 0), ua.VariantType.Int64),
            ua.Variant(module, ua.VariantType.String), ua.Variant(fmt, ua.VariantType.String)]
