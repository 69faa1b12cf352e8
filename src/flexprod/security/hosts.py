"""Host names: which ``Host`` headers a service answers, which hosts a twin may send calls to.

Two allowlists. For ``Host`` headers the loopback names (``localhost``, ``127.0.0.1``,
``::1``) are one host: a service bound to 127.0.0.1 is reached as ``localhost`` as well. Where
a token or a call is *sent* (:func:`origin_of`, :class:`ControlHosts`), hosts are compared
exactly: another local user may listen on ``[::1]`` or ``127.0.0.2`` at the same port, and
must get neither the token nor the call.

- :class:`HostAllowlist` closes DNS rebinding: a page on ``evil.example`` whose name later
  resolves to 127.0.0.1 still sends ``Host: evil.example``, which no service answers.
- :class:`ControlHosts` keeps calls in the plant: the MES and the verifier reach only URLs on
  the plant's control hosts, whatever a twin says (DESIGN.md's hard rule).
"""

from __future__ import annotations

import ipaddress
import os
import re
import socket
from collections.abc import Iterable
from dataclasses import dataclass
from urllib.parse import urlsplit

import httpx

from flexprod.errors import SecurityError

__all__ = ["CONTROL_SCHEMES", "DEFAULT_PORTS", "ENV_CONTROL_HOSTS", "LOOPBACK_NAMES",
           "UNREADABLE_PORT", "ControlHosts", "HostAllowlist", "exact_host", "host_of_header",
           "normal_host", "origin_of", "sent_origin"]

ENV_CONTROL_HOSTS = "FLEXPROD_CONTROL_HOSTS"
LOOPBACK_NAMES = frozenset({"localhost", "127.0.0.1", "::1"})
_LOOPBACK = "loopback"
_WILDCARD_BINDS = frozenset({"", "0.0.0.0", "::"})
#: the schemes a plant's control address may have, with their default ports (OPC UA: 4840)
DEFAULT_PORTS: dict[str, int] = {"http": 80, "https": 443, "opc.tcp": 4840}
CONTROL_SCHEMES = frozenset(DEFAULT_PORTS)


_HOST_HEADER = re.compile(r"^(?:\[([0-9A-Fa-f:.]+)\]|([A-Za-z0-9._-]+))(?::(\d{1,5}))?$")


def exact_host(host: str) -> str:
    """Lower case, no brackets, no trailing dot: a host as a connection reaches it."""
    return host.strip().lower().strip("[]").rstrip(".")


def normal_host(host: str) -> str:
    """:func:`exact_host`, with the loopback names as one (for ``Host`` headers only)."""
    name = exact_host(host)
    if name in LOOPBACK_NAMES:
        return _LOOPBACK
    try:
        if ipaddress.ip_address(name).is_loopback:
            return _LOOPBACK
    except ValueError:
        pass
    return name


def host_of_header(value: str) -> str | None:
    """The host name of a ``Host`` header (``name``, ``name:port``, ``[v6]:port``), or None
    for anything else (``[::1]evil``, ``localhost:evil``)."""
    match = _HOST_HEADER.match(value.strip())
    if match is None:
        return None
    return normal_host(match.group(1) or match.group(2))


#: the port of a URL whose port is not plain digits: no port a host is allowed on
UNREADABLE_PORT = -1


def origin_of(url: str) -> tuple[str, str, int | None]:
    """(scheme, exact host, port) of a URL, the port explicit (80/443/4840 when omitted;
    :data:`UNREADABLE_PORT` for ``:+80``, ``:1_0`` or other scripts' digits, which other
    parsers, httpx's among them, read as a port: never the default)."""
    try:
        parts = urlsplit(url)
    except ValueError:  # e.g. an IPv4 address in brackets
        return "", "", UNREADABLE_PORT
    try:
        port = parts.port
    except ValueError:
        port = UNREADABLE_PORT
    scheme = parts.scheme.lower()
    if port is None:
        port = DEFAULT_PORTS.get(scheme)
    return scheme, exact_host(parts.hostname or ""), port


def sent_origin(url: str) -> tuple[str, str, int | None] | None:
    """The origin httpx connects to for ``url`` (it sends the MES's calls), or None if it
    cannot read it: a URL is allowed only if this and :func:`origin_of` agree."""
    try:
        parsed = httpx.URL(url)
    except (httpx.InvalidURL, TypeError, ValueError):
        return None
    scheme = parsed.scheme.lower()
    return scheme, exact_host(parsed.host), parsed.port or DEFAULT_PORTS.get(scheme)


def _local_addresses(host: str) -> set[str]:
    """What ``localhost`` resolves to on this machine (from its hosts file, no DNS)."""
    if host != "localhost":
        return set()
    try:
        infos = socket.getaddrinfo(host, None, type=socket.SOCK_STREAM)
    except OSError:
        return set()
    return {exact_host(str(info[4][0])) for info in infos}


@dataclass(frozen=True)
class HostAllowlist:
    """The ``Host`` names a service answers; ``*`` answers any (behind a trusted proxy)."""

    names: frozenset[str]

    @classmethod
    def for_bind(cls, bind_host: str, extra: Iterable[str] = ()) -> HostAllowlist:
        """Loopback, the host the service is bound to (unless a wildcard), and ``extra``."""
        names = {_LOOPBACK}
        for entry in extra:  # a name, or a name with a port (the port does not matter)
            if entry == "*":
                names.add("*")
            elif (name := host_of_header(entry)) is not None:
                names.add(name)
            else:
                raise SecurityError(f"--allow-host {entry!r} is not a host name")
        if bind_host not in _WILDCARD_BINDS:
            names.add(normal_host(bind_host))
        return cls(frozenset(names))

    def allows(self, header: str | None) -> bool:
        if "*" in self.names:
            return True
        return header is not None and host_of_header(header) in self.names


@dataclass(frozen=True)
class ControlHosts:
    """The hosts (optionally with a port) a plant's functionality URLs may point at, over
    HTTP(S) or OPC UA (``opc.tcp``): a host allowed is allowed for either protocol, a port
    given is compared exactly."""

    hosts: frozenset[tuple[str, int | None]]

    @classmethod
    def parse(cls, specs: Iterable[str]) -> ControlHosts:
        """``host`` or ``host:port`` items (``[::1]:5010`` for IPv6); an URL gives its origin."""
        found: set[tuple[str, int | None]] = set()
        for spec in specs:
            text = spec.strip()
            if "://" not in text:
                text = f"http://{text}"
            parts = urlsplit(text)
            try:
                port = parts.port
            except ValueError:
                raise SecurityError(f"control host {spec!r}: the port is not a number "
                                    "0..65535") from None
            if not parts.hostname:
                raise SecurityError(f"control host {spec!r}: no host name")
            found.add((exact_host(parts.hostname), port))
        return cls(frozenset(found))

    @classmethod
    def configured(cls, aas_url: str) -> ControlHosts:
        """``FLEXPROD_CONTROL_HOSTS`` (comma-separated ``host[:port]``), else the AAS
        server's host, any port (a plant's twin runs on its control host)."""
        given = [h for h in os.environ.get(ENV_CONTROL_HOSTS, "").split(",") if h.strip()]
        return cls.parse(given) if given else cls.host_of(aas_url)

    @classmethod
    def host_of(cls, url: str) -> ControlHosts:
        """The host of ``url``, any port (the default: the twin's own host); ``localhost``
        also as the addresses it resolves to here (its twin may name them)."""
        host = origin_of(url)[1]
        return cls(frozenset((h, None) for h in {host, *_local_addresses(host)}))

    @classmethod
    def of_urls(cls, urls: Iterable[str]) -> ControlHosts:
        """Exactly the origins of ``urls`` (a plant started here: its services' addresses)."""
        return cls(frozenset((h, p) for _, h, p in map(origin_of, urls)))

    def allows(self, url: str) -> bool:
        """A control scheme, an allowed host and port, and a URL that the checking parser
        and the sending one read alike (else the check and the connection could differ)."""
        origin = origin_of(url)
        scheme, host, port = origin
        return scheme in CONTROL_SCHEMES and port != UNREADABLE_PORT \
            and sent_origin(url) == origin and any(
                h == host and (p is None or p == port) for h, p in self.hosts)

    def describe(self) -> str:
        shown = sorted((f"[{h}]" if ":" in h else h) + (f":{p}" if p else "")
                       for h, p in self.hosts)
        return ", ".join(shown) or "none"
