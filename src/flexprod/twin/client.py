"""Read the plant from ANY AAS API v3.0 server: ours, or an Eclipse BaSyx AAS Environment.

Only the standard endpoints are used (``/shells`` and ``/submodels`` with paging, and
``/shells/{id}``, ``/submodels/{id}`` with base64url ids), so the client works the same
against every conforming server. What it read is cached until :meth:`TwinClient.refresh`.

    with TwinClient("http://127.0.0.1:8081") as client:
        twin = client.plant()          # a TwinPlant: description, URLs, shell ids

Or it starts from an AAS Registry (``registry=True``), as clients of BaSyx deployments do:
``/shell-descriptors`` lists the shells, and each shell and submodel is read from the endpoint
its descriptor names, which may be another server.
"""

from __future__ import annotations

import re
import time
from collections.abc import Iterator
from contextlib import contextmanager
from types import TracebackType
from typing import Any, TypeVar
from urllib.parse import urlsplit

import httpx
from basyx.aas import model

from flexprod.errors import SecurityError, TwinConnectionError, TwinNotFoundError
from flexprod.security.client import BearerAuth
from flexprod.security.hosts import ControlHosts
from flexprod.twin.ids import b64url_encode
from flexprod.twin.reader import find_plant_shell, read_plant
from flexprod.twin.values import aas_object
from flexprod.twin.view import TwinPlant

__all__ = ["TwinClient", "descriptor_url"]

T = TypeVar("T", bound=model.Identifiable)


class TwinClient:
    """A caching reader of the plant's twin from an AAS server at ``base_url`` + ``prefix``.

    ``plant_id`` picks the plant if the server describes several; ``prefetch`` reads all
    shells and submodels page by page (few requests) instead of one request per object.
    """

    def __init__(self, base_url: str, *, prefix: str = "", timeout: float = 10.0,
                 transport: httpx.BaseTransport | None = None, plant_id: str | None = None,
                 page_size: int = 100, prefetch: bool = True, auth: httpx.Auth | None = None,
                 control_hosts: ControlHosts | None = None, list_deadline_s: float = 60.0,
                 registry: bool = False):
        self.base_url = base_url.rstrip("/")
        self.registry = registry  # base_url + prefix is an AAS Registry, not a repository
        self.prefix = ("/" + prefix.strip("/")) if prefix.strip("/") else ""
        self.aas_url = self.base_url + self.prefix
        self.plant_id = plant_id
        self.page_size = page_size
        self.prefetch = prefetch
        self.list_deadline_s = list_deadline_s  # for all pages of one list
        # where the twin's functionality URLs may point: given, else FLEXPROD_CONTROL_HOSTS,
        # else the AAS server's host (a plant's twin and its control services run there)
        self.control_hosts = control_hosts or ControlHosts.configured(self.base_url)
        # where a registry's descriptors may lead this client, and its token: the registry's
        # host (any port: BaSyx runs its repository beside it) and the control hosts
        self.twin_hosts = ControlHosts(ControlHosts.host_of(self.base_url).hosts
                                       | self.control_hosts.hosts)
        # the token: ``auth``, else FLEXPROD_TOKEN or the one the AAS server published
        self._http = httpx.Client(base_url=self.aas_url, timeout=timeout, transport=transport,
                                  auth=auth or BearerAuth())
        self._shells: dict[str, model.AssetAdministrationShell] = {}
        self._submodels: dict[str, model.Submodel] = {}
        self._all_shells: list[model.AssetAdministrationShell] | None = None
        self._plant: TwinPlant | None = None
        self._submodel_urls: dict[str, str] = {}  # from the registry's descriptors

    # --- lifecycle -------------------------------------------------------------------------
    def close(self) -> None:
        self._http.close()

    def __enter__(self) -> TwinClient:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    # --- the plant -------------------------------------------------------------------------
    def plant(self, *, refresh: bool = False) -> TwinPlant:
        """The plant as the twin describes it (cached; ``refresh=True`` reads again)."""
        if refresh:
            self.clear()
        if self._plant is None:
            shells = self.shells()
            if self.prefetch and not self.registry:
                for sm in self._list("/submodels", model.Submodel):
                    self._submodels[str(sm.id)] = sm
            plant_shell = find_plant_shell(shells, self.plant_id)
            plant = read_plant(plant_shell, self.shell, self.submodel, aas_url=self.aas_url)
            outside = plant.urls_outside(self.control_hosts)
            if outside:
                raise SecurityError(
                    f"the twin at {self.aas_url} points calls outside the plant's control "
                    f"hosts ({self.control_hosts.describe()}): {', '.join(outside[:3])}"
                    + (f" and {len(outside) - 3} more" if len(outside) > 3 else "")
                    + "; refused (name the plant's control hosts with --control-host)")
            self._plant = plant
        return self._plant

    def refresh(self) -> TwinPlant:
        """Forget everything read and read the plant again (e.g. after a module was added)."""
        return self.plant(refresh=True)

    def clear(self) -> None:
        """Forget the cache."""
        self._shells.clear()
        self._submodels.clear()
        self._all_shells = None
        self._plant = None
        self._submodel_urls.clear()

    # --- objects ---------------------------------------------------------------------------
    def shells(self) -> list[model.AssetAdministrationShell]:
        """All shells on the server or in the registry (every page)."""
        if self._all_shells is None:
            if self.registry:
                self._all_shells = [self._shell_of(d) for d in
                                    self._list_json("/shell-descriptors")]
            else:
                self._all_shells = self._list("/shells", model.AssetAdministrationShell)
            for shell in self._all_shells:
                self._shells[str(shell.id)] = shell
        return list(self._all_shells)

    def shell(self, shell_id: str) -> model.AssetAdministrationShell:
        if shell_id not in self._shells:
            path = f"/shells/{b64url_encode(shell_id)}"
            self._shells[shell_id] = (
                self._shell_of(self._get_json(f"/shell-descriptors/{b64url_encode(shell_id)}"))
                if self.registry else self._get_object(path, model.AssetAdministrationShell))
        return self._shells[shell_id]

    def submodel(self, submodel_id: str) -> model.Submodel:
        if submodel_id not in self._submodels:
            url = (self._submodel_url(submodel_id) if self.registry
                   else f"/submodels/{b64url_encode(submodel_id)}")
            self._submodels[submodel_id] = self._get_object(url, model.Submodel)
        return self._submodels[submodel_id]

    def _submodel_url(self, submodel_id: str) -> str:
        """Where a submodel is: its shell's descriptor said, else the Submodel Registry."""
        if submodel_id not in self._submodel_urls:
            where = self._where("submodel descriptor")
            self._submodel_urls[submodel_id] = self._followed(descriptor_url(
                self._get_json(f"/submodel-descriptors/{b64url_encode(submodel_id)}"),
                "SUBMODEL", "/submodels/", where), where)
        return self._submodel_urls[submodel_id]

    def _shell_of(self, descriptor: Any) -> model.AssetAdministrationShell:
        """The shell a registry's descriptor points at; its submodels' endpoints are noted."""
        where = self._where("shell descriptor")
        url = self._followed(descriptor_url(descriptor, "AAS", "/shells/", where), where)
        for sm in descriptor.get("submodelDescriptors") or []:
            if isinstance(sm, dict) and isinstance(sm.get("id"), str):
                self._submodel_urls[sm["id"]] = self._followed(
                    descriptor_url(sm, "SUBMODEL", "/submodels/", where), where)
        return self._get_object(url, model.AssetAdministrationShell)

    def _followed(self, url: str, where: str) -> str:
        """``url`` if this client may go there with its token; :class:`SecurityError` before
        anything is sent if a descriptor leads off the registry's and the plant's hosts."""
        if not self.twin_hosts.allows(url):
            raise SecurityError(
                f"{where}: the endpoint {url} is on none of the hosts this client may send "
                f"its token to ({self.twin_hosts.describe()}); refused (name that host with "
                "--control-host if the repository is there)")
        return url

    def _where(self, what: str) -> str:
        return f"{'AAS registry' if self.registry else 'AAS server'} {self.aas_url}: {what}"

    # --- HTTP ------------------------------------------------------------------------------
    @contextmanager
    def _translate(self, what: str) -> Iterator[None]:
        """httpx errors become TwinConnectionError (the adapter's one translation point)."""
        try:
            yield
        except httpx.HTTPError as exc:
            raise TwinConnectionError(f"{self._where(what)}: {exc}") from exc

    def _get_json(self, path: str, params: dict[str, Any] | None = None) -> Any:
        with self._translate(f"GET {path}"):
            response = self._http.get(path, params=params)
        if response.status_code == 404:
            raise TwinNotFoundError(f"{self._where(f'GET {path}')}: not found")
        if not response.is_success:
            raise TwinConnectionError(
                f"{self._where(f'GET {path}')}: HTTP {response.status_code} "
                f"{response.text[:300]}")
        try:
            return response.json()
        except ValueError as exc:
            raise TwinConnectionError(
                f"{self._where(f'GET {path}')}: not JSON") from exc

    def _decode(self, data: Any, cls: type[T], where: str) -> T:
        obj = aas_object(data, TwinConnectionError, where)
        if not isinstance(obj, cls):
            raise TwinConnectionError(f"{where}: expected a {cls.__name__}, "
                                      f"got {type(obj).__name__}")
        return obj

    def _get_object(self, path: str, cls: type[T]) -> T:
        return self._decode(self._get_json(path), cls, f"GET {path}")

    def _list(self, path: str, cls: type[T]) -> list[T]:
        return [self._decode(d, cls, f"GET {path}") for d in self._list_json(path)]

    def _list_json(self, path: str) -> list[Any]:
        """Every item of a paged list endpoint.

        Paging ends without a cursor, on an empty page (the Eclipse BaSyx Python SDK server
        returns a cursor after the last page too), or on a cursor seen before; it may not
        take longer than ``list_deadline_s`` in all.
        """
        items: list[Any] = []
        cursor: str | None = None
        seen: set[str] = set()
        deadline = time.monotonic() + self.list_deadline_s
        where = self._where(f"GET {path}")
        while True:
            params: dict[str, Any] = {"limit": self.page_size}
            if cursor is not None:
                params["cursor"] = cursor
            page = self._get_json(path, params)
            if not isinstance(page, dict) or not isinstance(page.get("result"), list):
                raise TwinConnectionError(f"{where}: not a paged result")
            items.extend(page["result"])
            meta = page.get("paging_metadata") or {}
            cursor = meta.get("cursor") if isinstance(meta, dict) else None
            if not cursor or not page["result"] or cursor in seen:
                return items
            seen.add(str(cursor))
            if time.monotonic() > deadline:
                raise TwinConnectionError(
                    f"{where}: paging did not end within {self.list_deadline_s:g} s "
                    f"({len(seen) + 1} pages, {len(items)} items so far)")


def descriptor_url(descriptor: Any, interface: str, collection: str, where: str) -> str:
    """The URL of the object a registry descriptor describes (IDTA 01002 3.0 §12.2).

    The endpoint of the right interface (``AAS-3.0`` for ``interface="AAS"``,
    ``SUBMODEL-3.0`` for ``"SUBMODEL"``, any version; else the first one)
    gives ``href``: the object's own URL (``…/shells/{id}``), or the repository's base URL,
    to which the object's path is added. Only http and https are followed.
    """
    if not isinstance(descriptor, dict) or not isinstance(descriptor.get("id"), str):
        raise TwinConnectionError(f"{where}: not a descriptor with an id")
    endpoints = [e for e in descriptor.get("endpoints") or [] if isinstance(e, dict)]
    chosen = next((e for e in endpoints
                   if re.fullmatch(rf"{interface}-\d+(\.\d+)*", str(e.get("interface", "")))),
                  endpoints[0] if endpoints else None)
    info = chosen.get("protocolInformation") if chosen else None
    href = info.get("href") if isinstance(info, dict) else None
    if not isinstance(href, str) or urlsplit(href).scheme not in ("http", "https"):
        raise TwinConnectionError(
            f"{where} {descriptor['id']!r}: no http(s) endpoint (interface {interface}-3.0)")
    own = collection + b64url_encode(descriptor["id"])
    return href if urlsplit(href).path.rstrip("/").endswith(own) else href.rstrip("/") + own
