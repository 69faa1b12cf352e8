"""Who may reach which service, and with what: tokens, roles, host allowlists, strict input.

- :mod:`.tokens`: roles and the tokens a service accepts (file, ``FLEXPROD_TOKEN``, generated)
- :mod:`.runtime`: where a generated token is published for the user's own clients
- :mod:`.client`: the token an HTTP client of ours sends (:class:`BearerAuth`)
- :mod:`.hosts`: ``Host`` header allowlist and the plant's control hosts
- :mod:`.strict_json`: request bodies as strict, bounded JSON
- :mod:`.guard`: the ASGI middleware every service installs; :mod:`.policies`: its rights table
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from flexprod.security.client import BearerAuth, client_token
    from flexprod.security.guard import AccessConfig, install_guard, principal_of
    from flexprod.security.hosts import ControlHosts, HostAllowlist
    from flexprod.security.policies import aas_policy, mes_policy, plant_policy
    from flexprod.security.runtime import PublishedToken, runtime_dir, token_for
    from flexprod.security.tokens import Principal, Role, TokenSet, new_token, service_tokens

#: where each name lives: imported on first use, so that a command that only needs the roles
#: or the host rules does not load httpx and starlette (the guard, the client) at start-up
_HOME = {
    "BearerAuth": "client", "client_token": "client",
    "AccessConfig": "guard", "install_guard": "guard", "principal_of": "guard",
    "ControlHosts": "hosts", "HostAllowlist": "hosts",
    "aas_policy": "policies", "mes_policy": "policies", "plant_policy": "policies",
    "PublishedToken": "runtime", "runtime_dir": "runtime", "token_for": "runtime",
    "Principal": "tokens", "Role": "tokens", "TokenSet": "tokens", "new_token": "tokens",
    "service_tokens": "tokens",
}


def __getattr__(name: str) -> Any:
    if name not in _HOME:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{_HOME[name]}"), name)
    globals()[name] = value
    return value


__all__ = ["AccessConfig", "BearerAuth", "ControlHosts", "HostAllowlist", "Principal",
           "PublishedToken", "Role", "TokenSet", "aas_policy", "client_token", "install_guard",
           "mes_policy", "new_token", "plant_policy", "principal_of", "runtime_dir",
           "service_tokens", "token_for"]
