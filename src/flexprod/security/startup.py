"""The access a command starts its services with: tokens, host names, and what to publish.

``flexprod demo``, ``serve``, ``plant serve`` and ``twin serve`` call :func:`service_access`
once per start. Without a tokens file or ``FLEXPROD_TOKEN`` a random admin token is made and
published for the user's own clients (:mod:`flexprod.security.runtime`), so nothing needs
setting up; services started together in one process (``demo``, ``serve``) also share an
``internal`` operator token that never leaves the process, for their calls to each other.
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from flexprod.security.guard import AccessConfig
from flexprod.security.hosts import HostAllowlist
from flexprod.security.runtime import PublishedToken
from flexprod.security.tokens import (
    ENV_TOKEN,
    ENV_TOKENS_FILE,
    Principal,
    Role,
    new_token,
    service_tokens,
)

if TYPE_CHECKING:
    import uvicorn

__all__ = ["ServiceAccess", "server_config", "service_access"]


def server_config(app: Any, **options: Any) -> uvicorn.Config:
    """How every service of ours runs under uvicorn: 3 s to finish on SIGTERM, and no
    ``X-Forwarded-*`` header believed (uvicorn believes them from 127.0.0.1 by default, so
    any local client could write another address into the audit trail)."""
    import uvicorn  # not at import: the CLI starts without it

    return uvicorn.Config(app, log_level="warning", timeout_graceful_shutdown=3,
                          proxy_headers=False, **options)


@dataclass
class ServiceAccess:
    """Access for the services of one start, and the token the user needs (if made here)."""

    access: AccessConfig
    source: str  # where the tokens come from, for the start-up message
    generated: str | None = None  # the token made for this start (None: the user has theirs)
    internal: str | None = None  # in-process services' token for each other
    published: PublishedToken | None = None

    def for_aas(self, anonymous_read: bool) -> AccessConfig:
        """The AAS server's access: reads may be open to anyone (AAS clients often read so)."""
        return dataclasses.replace(self.access, anonymous_read=anonymous_read)

    def publish(self, service: str, urls: Iterable[str]) -> PublishedToken | None:
        """Write the generated token where this user's clients look for it."""
        if self.generated is not None and self.published is None:
            self.published = PublishedToken(service, urls, self.generated)
        return self.published

    def close(self) -> None:
        if self.published is not None:
            self.published.remove()
            self.published = None


def service_access(*, tokens_file: str | Path | None = None, bind_host: str = "127.0.0.1",
                   allow_hosts: Iterable[str] = (), cors_origins: Iterable[str] = (),
                   internal: bool = False) -> ServiceAccess:
    """Tokens (file, ``FLEXPROD_TOKEN`` or generated) and host names for one start."""
    tokens_file = tokens_file or os.environ.get(ENV_TOKENS_FILE) or None
    tokens, generated = service_tokens(tokens_file)
    secret = new_token() if internal else None
    if secret is not None:
        tokens = tokens.extended([(secret, Principal("internal", Role.OPERATOR))])
    source = (f"tokens file {tokens_file}" if tokens_file else
              "a token generated for this start" if generated else ENV_TOKEN)
    access = AccessConfig(tokens=tokens, hosts=HostAllowlist.for_bind(bind_host, allow_hosts),
                          cors_origins=tuple(cors_origins))
    return ServiceAccess(access, source, generated, secret)
