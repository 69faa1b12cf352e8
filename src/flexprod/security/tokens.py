"""Bearer tokens and roles: who may do what on a flexprod service.

Roles are ordered, each including the one before it::

    viewer     reads: plant state, events, the twin, orders
    operator   + orders, skills, functionality calls, AAS operation invocations
    admin      + plant reset, faults, peers

``peer`` is apart: a token for the plant processes of a distributed plant to hand workpieces
over to each other (``/_peer/*``) and nothing else (an admin token may do it as well).

Where the tokens of a service come from, first match wins (:func:`service_tokens`):

1. a tokens file (``--tokens FILE`` or ``FLEXPROD_TOKENS_FILE``): named tokens with roles;
2. ``FLEXPROD_TOKEN``: one admin token for every service of a deployment;
3. a random admin token made for this start (:func:`generated_tokens`), which the command
   that made it publishes in a file only the user can read (:mod:`flexprod.security.runtime`).
"""

from __future__ import annotations

import enum
import hashlib
import os
import secrets
import stat
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from flexprod.errors import SecurityError
from flexprod.model.yaml_limits import load_yaml_file

__all__ = ["ENV_TOKEN", "ENV_TOKENS_FILE", "MIN_TOKEN_LENGTH", "Principal", "Role", "TokenSet",
           "generated_tokens", "load_tokens_file", "new_token", "service_tokens"]

ENV_TOKEN = "FLEXPROD_TOKEN"
ENV_TOKENS_FILE = "FLEXPROD_TOKENS_FILE"
#: shorter secrets can be guessed; generated ones have 32 URL-safe characters (192 bits)
MIN_TOKEN_LENGTH = 16


class Role(enum.Enum):
    """What a token may do; ``includes`` says whether it may do what another role may.

    ``requester`` is for agents (an MCP host): it plans and orders, but every order it
    submits waits for a person's approval, and it can neither approve nor reach a machine.
    """

    VIEWER = "viewer"
    REQUESTER = "requester"
    OPERATOR = "operator"
    ADMIN = "admin"
    PEER = "peer"

    def includes(self, needed: Role) -> bool:
        if needed is Role.PEER:
            return self in (Role.PEER, Role.ADMIN)
        if self is Role.PEER:
            return False
        return _RANK[self] >= _RANK[needed]


_RANK = {Role.VIEWER: 1, Role.REQUESTER: 2, Role.OPERATOR: 3, Role.ADMIN: 4}


@dataclass(frozen=True)
class Principal:
    """Who asked: a token's name and role (what the audit trail records)."""

    name: str
    role: Role

    def __str__(self) -> str:
        return f"{self.name} ({self.role.value})"


def _digest(secret: str) -> str:
    return hashlib.sha256(secret.encode("utf-8", "surrogatepass")).hexdigest()


class TokenSet:
    """The tokens a service accepts, looked up by a digest of the secret.

    Comparing digests in a dict rather than the secrets themselves leaks no timing about how
    much of a guess was right.
    """

    def __init__(self, entries: Iterable[tuple[str, Principal]] = ()) -> None:
        self._by_digest: dict[str, Principal] = {}
        names: set[str] = set()
        for secret, principal in entries:
            if len(secret) < MIN_TOKEN_LENGTH:
                raise SecurityError(f"token {principal.name!r} is too short: a token has at "
                                    f"least {MIN_TOKEN_LENGTH} characters")
            if principal.name in names:
                raise SecurityError(f"two tokens are named {principal.name!r}")
            if _digest(secret) in self._by_digest:  # which role would it have?
                raise SecurityError(f"token {principal.name!r} has the same secret as "
                                    f"{self._by_digest[_digest(secret)].name!r}")
            names.add(principal.name)
            self._by_digest[_digest(secret)] = principal

    def extended(self, entries: Iterable[tuple[str, Principal]]) -> TokenSet:
        """These tokens and ``entries`` (a set is never changed once a service uses it)."""
        out = TokenSet(entries)
        clash = {p.name for p in out._by_digest.values()} & \
            {p.name for p in self._by_digest.values()}
        if clash:
            raise SecurityError(f"two tokens are named {sorted(clash)[0]!r}")
        if set(out._by_digest) & set(self._by_digest):
            raise SecurityError("two tokens have the same secret")
        out._by_digest.update(self._by_digest)
        return out

    def principal(self, secret: str) -> Principal | None:
        """Who holds ``secret``, or None for a secret this service does not know."""
        return self._by_digest.get(_digest(secret))

    def __len__(self) -> int:
        return len(self._by_digest)


def new_token() -> str:
    """A fresh random secret (what ``flexprod demo`` and ``serve`` make when none is given)."""
    return secrets.token_urlsafe(24)


def generated_tokens(secret: str) -> TokenSet:
    return TokenSet([(secret, Principal("local", Role.ADMIN))])


def _role(value: Any, where: str) -> Role:
    try:
        return Role(str(value))
    except ValueError:
        roles = ", ".join(r.value for r in Role)
        raise SecurityError(f"{where}: unknown role {value!r} (roles: {roles})") from None


def _check_private(path: Path) -> None:
    """A tokens file others can read gives their holders away, as ssh refuses such keys."""
    mode = path.stat().st_mode
    if os.name == "posix" and mode & (stat.S_IRWXG | stat.S_IRWXO):
        raise SecurityError(f"{path}: the tokens file can be read by others (mode "
                            f"{stat.S_IMODE(mode):o}); make it private: chmod 600 {path}")


def load_tokens_file(path: str | Path) -> TokenSet:
    """Named tokens with roles from a YAML or JSON file::

        tokens:
          - {name: mes, role: operator, token: "..."}
          - {name: alice, role: viewer, token: "..."}
    """
    file = Path(path)
    try:
        _check_private(file)
        data = load_yaml_file(file)
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        raise SecurityError(f"{file}: cannot read the tokens file: {exc}") from exc
    items = data.get("tokens") if isinstance(data, Mapping) else None
    if not isinstance(items, list) or not items:
        raise SecurityError(f"{file}: expected 'tokens:' with a list of "
                            "{name, role, token} entries")
    entries = []
    for i, item in enumerate(items):
        where = f"{file}: tokens[{i}]"
        if not isinstance(item, Mapping) or set(item) != {"name", "role", "token"}:
            raise SecurityError(f"{where}: each entry has exactly 'name', 'role' and 'token'")
        entries.append((str(item["token"]), Principal(str(item["name"]), _role(item["role"],
                                                                                 where))))
    return TokenSet(entries)


def service_tokens(tokens_file: str | Path | None = None,
                   env: Mapping[str, str] | None = None) -> tuple[TokenSet, str | None]:
    """The tokens a service accepts, and the secret it made when none was configured.

    The second value is None when the tokens come from a file or ``FLEXPROD_TOKEN``: only a
    generated secret needs publishing.
    """
    env = os.environ if env is None else env
    file = tokens_file or env.get(ENV_TOKENS_FILE) or None
    if file:
        return load_tokens_file(file), None
    given = env.get(ENV_TOKEN, "").strip()
    if given:
        return TokenSet([(given, Principal(ENV_TOKEN, Role.ADMIN))]), None
    secret = new_token()
    return generated_tokens(secret), secret
