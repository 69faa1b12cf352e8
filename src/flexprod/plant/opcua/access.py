"""Who may use the OPC UA server: the REST services' tokens and roles, mirrored.

With tokens configured a session activates only with a UserName identity whose password is
a token the plant knows (the user name is free; anonymous is refused unless the deployment
allows anonymous reads). Every request but session management needs ``viewer``; writes and
node management are refused to all (nothing in the address space is writable); a method
needs the role the REST policy gives its route (:func:`method_role`).

asyncua hands a method callback no session, so the permission check, which runs for each
request in the task that then runs it, leaves the caller in a context variable
(:func:`caller`) for the method to read.
"""

from __future__ import annotations

import contextvars
import logging
from dataclasses import dataclass
from typing import Any

from asyncua import ua
from asyncua.crypto.permission_rules import USER_TYPES, SimpleRoleRuleset, User, UserRole
from asyncua.server.user_managers import UserManager

from flexprod.security.guard import AccessConfig
from flexprod.security.policies import plant_policy
from flexprod.security.tokens import Principal, Role, TokenSet

__all__ = ["OPEN_PRINCIPAL", "PlantRuleset", "TokenUser", "TokenUserManager", "caller",
           "identity_tokens", "method_role"]

audit = logging.getLogger("flexprod.audit")
#: the caller of an open server (no tokens: tests in one process), as the REST guard says
OPEN_PRINCIPAL = Principal("anonymous", Role.ADMIN)
_ANONYMOUS_VIEWER = Principal("anonymous", Role.VIEWER)
_CALLER: contextvars.ContextVar[Principal | None] = contextvars.ContextVar(
    "flexprod_opcua_caller", default=None)
_WRITE = ua.NodeId(ua.Int32(ua.ObjectIds.WriteRequest_Encoding_DefaultBinary))


@dataclass
class TokenUser(User):
    """An asyncua user that carries the flexprod principal its token names."""

    principal: Principal = OPEN_PRINCIPAL


class TokenUserManager(UserManager):
    """Activates a session whose password is a known token; anything else is refused."""

    def __init__(self, tokens: TokenSet, anonymous_read: bool = False) -> None:
        self.tokens, self.anonymous_read = tokens, anonymous_read

    def get_user(self, iserver: Any, username: str | None = None,
                 password: str | None = None, certificate: Any = None) -> User | None:
        if password:
            who = self.tokens.principal(password)
            if who is not None:
                return TokenUser(UserRole.User, who.name, who)
            audit.warning("refused OPC UA session: the token is not valid for this service")
            return None
        if username is None and self.anonymous_read:
            return TokenUser(UserRole.User, "anonymous", _ANONYMOUS_VIEWER)
        audit.warning("refused OPC UA session: no token (UserName identity, password TOKEN)")
        return None


class PlantRuleset(SimpleRoleRuleset):
    """Reads, browsing, subscriptions and calls for viewers and up; no writes, no node
    management; records the caller of each request for the method callbacks."""

    def __init__(self, open_access: bool) -> None:
        super().__init__()
        self.open_access = open_access  # no tokens: anyone is admin, as on REST
        self._allowed = {ua.NodeId(ua.Int32(t)) for t in USER_TYPES} - {_WRITE}

    def check_validity(self, user: Any, action_type_id: Any, body: Any) -> bool:
        if isinstance(user, TokenUser):
            principal: Principal | None = user.principal
        else:  # with tokens, a session not activated with one is nobody
            principal = OPEN_PRINCIPAL if self.open_access else None
        _CALLER.set(principal)
        return principal is not None and action_type_id in self._allowed \
            and principal.role.includes(Role.VIEWER)


def caller() -> Principal | None:
    """Who made the request now running (None: nobody known, refuse)."""
    return _CALLER.get()


def method_role(module: str | None, functionality: str) -> Role:
    """The role a method needs: a functionality's is the REST call's, ``events_since`` the
    REST ``GET /events``'s."""
    if module is None:
        return plant_policy("GET", "/events") or Role.VIEWER
    return plant_policy("POST", f"/{module}/functionalities/{functionality}") or Role.ADMIN


def identity_tokens(access: AccessConfig | None) -> list[type] | None:
    """The identity token types the endpoint offers (None: asyncua's default, all)."""
    if access is None or access.tokens is None:
        return None
    kinds: list[type] = [ua.UserNameIdentityToken]
    if access.anonymous_read:
        kinds.insert(0, ua.AnonymousIdentityToken)
    return kinds
