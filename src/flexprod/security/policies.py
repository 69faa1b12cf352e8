"""Which role each route of each service needs: the whole table of rights in one place.

=================  ==========================  ==============================  ============
service            viewer                      operator                        admin
=================  ==========================  ==============================  ============
plant control      GET anything                POST /{m}/functionalities/{f}   /faults,
                                                                               /admin/*
MES                GET anything                POST /orders/{id}/*,            /plant/faults
                   (requester: POST /orders,   /{m}/skills/{s}
                   /plans; its orders always
                   wait for approval)
AAS server         GET anything                POST …/invoke, …/invoke/$value  —
MCP server         /mcp (each tool's request   —                               —
                   to the MES is checked there
                   with the same token)
=================  ==========================  ==============================  ============

The roles rank viewer < requester < operator < admin: each may do what the ones below it may.

``/_peer/*`` of a distributed plant needs ``peer`` (or ``admin``). The console's sign-in page,
its static assets and ``POST /console/session`` (which checks the token it is given) are open
to anyone (``None``): they show no data. Anything not listed that
changes state needs ``admin``: a route added later is closed until it is given a role here.
"""

from __future__ import annotations

import re

from flexprod.security.tokens import Role

__all__ = ["aas_policy", "mcp_policy", "mes_policy", "plant_policy"]

_READ = frozenset({"GET", "HEAD", "OPTIONS"})
_FUNCTIONALITY = re.compile(r"^/[^/]+/functionalities/[^/]+/?$")
_MES_REQUESTER = re.compile(r"^/(orders|plans)/?$")
_MES_OPERATOR = re.compile(r"^/(orders/[^/]+/(cancel|recover|approve)/?|"
                           r"[^/]+/skills/[^/]+/?)$")
_INVOKE = re.compile(r"/submodel-elements/.+/invoke(/\$value)?/?$")


def plant_policy(method: str, path: str) -> Role:
    if path.startswith("/_peer/"):
        return Role.PEER
    if method in _READ:
        return Role.VIEWER
    if method == "POST" and _FUNCTIONALITY.match(path):
        return Role.OPERATOR
    return Role.ADMIN


_CONSOLE_PUBLIC = re.compile(r"^/console/(login|static/[^/]+|session)/?$")


def mes_policy(method: str, path: str) -> Role | None:
    if _CONSOLE_PUBLIC.match(path) and method in (*_READ, "POST", "DELETE"):
        return None
    if method in _READ:
        return Role.VIEWER
    if method == "POST" and _MES_REQUESTER.match(path):
        return Role.REQUESTER  # a requester's order always waits for approval (mes.api)
    if method == "POST" and _MES_OPERATOR.match(path):
        return Role.OPERATOR
    return Role.ADMIN


def aas_policy(method: str, path: str) -> Role:
    if method in _READ:
        return Role.VIEWER
    if method == "POST" and _INVOKE.search(path):
        return Role.OPERATOR
    return Role.ADMIN


def mcp_policy(method: str, path: str) -> Role:
    """A viewer may use the MCP endpoint; what each tool may do is the MES's to decide, with
    the same token (a viewer's submit is refused there, with the reason)."""
    return Role.VIEWER
